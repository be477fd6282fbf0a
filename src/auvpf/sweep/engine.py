"""The sweep on Optuna: one study in a storage, workers that each run ``study.optimize``.

* Storage: by default Optuna's journal file ``DIR/study.journal``
  (``JournalStorage(JournalFileBackend(...))``: embedded, no server, and safe for
  several processes on one machine, which SQLite is not under concurrent writers);
  ``--storage URL`` is an Optuna RDB URL (PostgreSQL, MySQL, SQLite) that workers
  on other machines share, with Optuna's heartbeat so that a trial whose worker
  died is failed and retried (``RetryHeartbeatStaleTrialCallback``).
* Samplers: ``GridSampler`` for a grid, ``TPESampler(seed=...)`` for a search.
* A trial is a real ``auvpf train`` run (a child process) in ``DIR/trials/<number>/``;
  its objective is the trained policies' validation score (:mod:`auvpf.sweep.spec`).
* ``--workers N`` starts N processes that each run ``study.optimize`` against the
  same storage (Optuna's own distributed mode); Optuna hands out the trials.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

from auvpf.storage import pid_alive
from auvpf.sweep.spec import SweepSpec, objective_value

__all__ = [
    "PASSWORD_ENV",
    "TrialError",
    "count_budget",
    "make_storage",
    "open_study",
    "optimize",
    "progress",
    "public_url",
    "trial_dir",
]

#: where a sweep folder keeps its study by default
JOURNAL_NAME = "study.journal"
#: the environment variable that holds the password of an RDB ``--storage`` URL
#: (docs/sweeps.md); the URL that ``sweep.json``, the lock and the workers' command lines
#: hold has none, and a URL given with one is used only in memory
PASSWORD_ENV = "AUVPF_STORAGE_PASSWORD"
#: heartbeat of an RDB storage [s]: a trial silent for GRACE_S is failed and retried
HEARTBEAT_S = 60
GRACE_S = 180
#: how often a killed trial is retried
MAX_RETRY = 3


class TrialError(RuntimeError):
    """A trial's training or scoring failed (the trial is FAIL; the sweep goes on)."""


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ValueError(
            "auvpf sweep needs Optuna: pip install 'auvpf[sweep]' (or pip install optuna)"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _retry_callback() -> Any:
    import warnings

    storages = _optuna().storages
    cls = getattr(storages, "RetryHeartbeatStaleTrialCallback", None)  # Optuna >= 4.9
    cls = cls or storages.RetryFailedTrialCallback
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "experimental" (since Optuna 2.8)
        return cls(max_retry=MAX_RETRY)


def public_url(url: str) -> tuple[str, str | None]:
    """``url`` without its password, and the password (None when it holds none).

    Raises
    ------
    ValueError
        When ``url`` is not a database URL (the message does not repeat it: it may hold
        a password).
    """
    from sqlalchemy.engine import make_url

    try:
        parsed = make_url(url)
    except Exception:  # sqlalchemy's ArgumentError, or a ValueError of a bad port
        raise ValueError(
            "--storage: not a database URL (expected e.g. postgresql://user@host/db; the "
            f"password goes in ${PASSWORD_ENV} or the driver's ~/.pgpass)"
        ) from None
    if parsed.password is None:
        return url, None
    public = parsed._replace(password=None).render_as_string(hide_password=False)
    return public, str(parsed.password)


def _connect_url(url: str) -> tuple[str, str | None]:
    """The URL to connect with (``$AUVPF_STORAGE_PASSWORD`` added when set) and the
    password in it."""
    from sqlalchemy.engine import make_url

    password = os.environ.get(PASSWORD_ENV)
    if not password:
        return url, None
    return make_url(url).set(password=password).render_as_string(hide_password=False), password


def make_storage(out: Path, url: str | None, heartbeat_s: float = HEARTBEAT_S) -> Any:
    """The study's storage: ``out/study.journal`` or the RDB at ``url`` (a URL without
    password: the password comes from ``$AUVPF_STORAGE_PASSWORD``, or the driver's own
    files such as PostgreSQL's ``~/.pgpass``).

    An RDB storage has Optuna's heartbeat: each running trial records one every
    ``heartbeat_s`` seconds, and one silent for ``3 * heartbeat_s`` (``GRACE_S`` at the
    default 60 s) is failed and retried by the next worker that looks.
    """
    if not heartbeat_s > 0:
        raise ValueError(f"--heartbeat = {heartbeat_s}: must be > 0 seconds")
    optuna = _optuna()
    if url is None:
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(str(out / JOURNAL_NAME)))
    import warnings

    connect, password = _connect_url(url)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(
                connect, heartbeat_interval=max(1, round(heartbeat_s)),
                grace_period=max(1, round(GRACE_S * heartbeat_s / HEARTBEAT_S)),
                **{("heartbeat_stale_trial_callback" if hasattr(optuna.storages,
                   "RetryHeartbeatStaleTrialCallback") else "failed_trial_callback"):
                   _retry_callback()},
            )  # fmt: skip
    except Exception as exc:  # a bad URL, a missing driver, no server: one line
        why = str(exc).replace(password, "***") if password else str(exc)
        raise ValueError(f"--storage {url}: cannot open ({type(exc).__name__}: {why})") from None


def machine_offset() -> int:
    """The sampler-seed offset of a ``--worker-only`` process (from its host and pid).

    TPE's first trials are random draws from its seed: two machines whose workers both
    counted from ``sampler_seed`` drew the same parameters for their first trials.
    """
    digest = hashlib.sha256(f"{socket.gethostname()}:{os.getpid()}".encode()).digest()
    return 1000 + int.from_bytes(digest[:4], "big") % 1_000_000


def sampler(spec: SweepSpec, worker: int = 0) -> Any:
    """GridSampler over the grid, or TPESampler seeded ``sampler_seed + worker``."""
    optuna = _optuna()
    if spec.mode == "grid":
        return optuna.samplers.GridSampler(spec.grid(), seed=spec.sampler_seed)
    return optuna.samplers.TPESampler(seed=spec.sampler_seed + worker)


def open_study(spec: SweepSpec, storage: Any, create: bool, worker: int = 0) -> Any:
    optuna = _optuna()
    if create:
        return optuna.create_study(study_name=spec.name, storage=storage, direction="minimize",
                                   sampler=sampler(spec, worker), load_if_exists=True)  # fmt: skip
    try:
        return optuna.load_study(study_name=spec.name, storage=storage,
                                 sampler=sampler(spec, worker))  # fmt: skip
    except KeyError:
        raise ValueError(f"study {spec.name!r}: not in the storage (start the sweep with "
                         "'auvpf sweep FILE --out DIR --storage URL' first)") from None  # fmt: skip


def trial_dir(out: Path, number: int) -> Path:
    return out / "trials" / str(number)


def _retried(trials: list[Any]) -> set[int]:
    """Numbers of failed trials that a later trial retries."""
    done: set[int] = set()
    for t in trials:
        done.update(t.system_attrs.get("retry_history", []))
    return done


def count_budget(study: Any) -> int:
    """Trials that use the sweep's budget: complete, running, waiting, pruned and failed
    (a failed trial that is retried counts once, through its retry)."""
    trials = study.get_trials(deepcopy=False)
    retried = _retried(trials)
    return sum(1 for t in trials if _counts(t, retried))


def has_work(study: Any, spec: SweepSpec) -> bool:
    """Whether a worker should start a trial: the study holds fewer than ``n_trials``, or a
    retry of a killed trial waits."""
    from optuna.trial import TrialState

    if study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        return True
    return count_budget(study) < spec.n_trials


def _counts(t: Any, retried: set[int]) -> bool:
    if t.user_attrs.get("beyond_budget"):
        return False
    return not (t.state.name == "FAIL" and t.number in retried)


def fail_dead_trials(study: Any, stale_after_s: float = 120.0) -> list[int]:
    """Fail and retry the RUNNING trials of workers on this host that are gone.

    Each trial records its worker's host and pid (user attribute ``worker``); a
    trial whose worker no longer runs is set to FAIL and retried with the same
    parameters through Optuna's retry callback. A RUNNING trial without the
    record (its worker died in the instant after Optuna created it) counts as
    dead once it is ``stale_after_s`` old. Returns the failed trial numbers.
    """
    optuna = _optuna()
    from optuna.trial import TrialState

    host, now, failed = socket.gethostname(), time.time(), []
    callback = _retry_callback()
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        who = t.user_attrs.get("worker")
        if who is None:
            start = t.datetime_start.timestamp() if t.datetime_start else now
            dead = now - start > stale_after_s
        else:
            dead = who.get("host") == host and not pid_alive(int(who.get("pid", -1)))
        if not dead:
            continue
        try:
            study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        except (optuna.exceptions.UpdateFinishedTrialError, RuntimeError):
            continue  # another process got there first
        callback(study, study._storage.get_trial(t._trial_id))
        failed.append(t.number)
    return failed


def launch_command(train: list[str]) -> list[str]:
    """The child process's command line for ``train`` (``auvpf train ...`` words): it dies
    with its worker (:func:`auvpf.training.pool.launch_command`), so a killed worker's
    training stops too."""
    from auvpf.training.pool import launch_command as launch

    return launch(train[1:])


def train_command(spec: SweepSpec, values: dict[str, Any], out: Path) -> list[str]:
    """The ``auvpf train`` command of one trial (its words; :func:`launch_command` runs it)."""
    cmd = ["auvpf", "train", "--quiet", "--algo", spec.algo]
    if spec.config is not None:
        cmd += ["--config", str(spec.config)]
    if spec.part:
        cmd += ["--part", str(spec.part)]
    if len(spec.seeds) == 1:
        cmd += ["--seed", str(spec.seeds[0]), "--out", str(out / f"seed_{spec.seeds[0]}")]
    else:
        cmd += ["--seeds", ",".join(map(str, spec.seeds)), "--parallel", "vmap",
                "--out", str(out)]  # fmt: skip
    for section, keys in spec.overrides(values).items():
        for key, value in keys.items():
            cmd += ["--set", f"{section}.{key}={json.dumps(value)}"]
    return cmd


def seed_dirs(spec: SweepSpec, out: Path) -> list[Path]:
    return [out / f"seed_{s}" for s in spec.seeds]


def score_trial(spec: SweepSpec, folders: list[Path]) -> dict[str, Any]:
    """The validation score of a trial's policies (one per seed), pooled over the seeds."""
    import numpy as np

    from auvpf.evaluation.scoring import score_policies
    from auvpf.training.ship import ship_scenario

    scen = ship_scenario(spec.scenario, spec.paths or None, spec.max_time_s)
    scores = score_policies([str(f) for f in folders], scen, spectral=False)
    rms = [r["path_error_rms_m"] for s in scores for r in s["per_run"].values()]
    chat = [r["chattering_index"] for s in scores for r in s["per_run"].values()]
    done = sum(s["completed"] for s in scores)
    runs = sum(s["runs"] for s in scores)
    cr, mean_rms = done / runs, float(np.mean(rms))
    return {
        "objective": objective_value(cr, mean_rms),
        "completion_rate": cr,
        "path_error_rms_m": mean_rms,
        "chattering_index": float(np.mean(chat)),
        "per_seed": [
            {
                "seed": s,
                "completion_rate": x["completion_rate"],
                "path_error_rms_m": x["path_error_rms_m"],
            }
            for s, x in zip(spec.seeds, scores, strict=True)
        ],
    }


def make_objective(spec: SweepSpec, out: Path, log: Any = None) -> Any:
    optuna = _optuna()
    say = log or (lambda _m: None)
    from auvpf.storage import crash, fault_point, hold_point

    def objective(trial: Any) -> float:
        trial.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        values = {p.key: p.suggest(trial) for p in spec.params}
        if _beyond_budget(trial, spec) or (spec.mode == "grid" and _duplicate_grid_point(trial)):
            trial.set_user_attr("beyond_budget", True)
            raise optuna.TrialPruned("beyond the sweep's trials (another worker took the last)")
        folder = trial_dir(out, trial.number)
        cmd = train_command(spec, values, folder)
        trial.set_user_attr("folder", str(folder.relative_to(out)))
        trial.set_user_attr("command", cmd)
        log = out / "logs" / f"trial_{trial.number}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        shown = ", ".join(f"{k}={v!r}" for k, v in values.items())
        say(f"auvpf sweep: trial {trial.number} started ({shown}); its log: {log}")
        hold_point("sweep-trial")  # tests: this worker waits, its first trial claimed
        t0 = time.time()
        with open(log, "ab") as fh:
            proc = subprocess.Popen(launch_command(cmd), stdout=fh, stderr=subprocess.STDOUT)
            if fault_point("sweep-trial"):  # tests: the worker dies mid-training
                crash()
            rc = proc.wait()
        if rc != 0:
            tail = log.read_text(errors="replace").strip().splitlines()[-1:] or [""]
            raise TrialError(f"trial {trial.number}: auvpf train exited {rc}: {tail[0]} "
                             f"(log: {log})")  # fmt: skip
        wall = time.time() - t0
        try:
            score = score_trial(spec, seed_dirs(spec, folder))
        except (ValueError, FileNotFoundError) as exc:
            raise TrialError(f"trial {trial.number}: scoring failed: {exc}") from None
        for key in ("completion_rate", "path_error_rms_m", "chattering_index", "per_seed"):
            trial.set_user_attr(key, score[key])
        trial.set_user_attr("wall_time_s", wall)
        return float(score["objective"])

    return objective


def _beyond_budget(trial: Any, spec: SweepSpec) -> bool:
    """Whether the trials numbered below this one already fill the sweep (two workers that
    started their last trial at once): the later one does not train."""
    trials = trial.study.get_trials(deepcopy=False)
    retried = _retried(trials)
    before = sum(1 for t in trials if t.number < trial.number and _counts(t, retried))
    return before >= spec.n_trials


def _duplicate_grid_point(trial: Any) -> bool:
    """Whether an earlier trial (lower number) already runs or ran this grid point:
    older Optuna versions may hand one point to two workers at once."""
    from optuna.trial import TrialState

    study = trial.study
    gid = study._storage.get_trial(trial._trial_id).system_attrs.get("grid_id")
    if gid is None:
        return False
    for t in study.get_trials(deepcopy=False,
                              states=(TrialState.RUNNING, TrialState.COMPLETE)):  # fmt: skip
        if t.number < trial.number and t.system_attrs.get("grid_id") == gid:
            return True
    return False


def progress(spec: SweepSpec, study: Any) -> str:
    """One line: trials done / running / failed of the whole study and the best so far."""
    trials = study.get_trials(deepcopy=False)
    retried = _retried(trials)
    mine = [t for t in trials if not t.user_attrs.get("beyond_budget")]
    done = [t for t in mine if t.state.name == "COMPLETE"]
    running = sum(t.state.name == "RUNNING" for t in mine)
    waiting = sum(t.state.name == "WAITING" for t in mine)
    failed = sum(t.state.name == "FAIL" and t.number not in retried for t in mine)
    again = sum(t.state.name == "FAIL" and t.number in retried for t in mine)
    line = (f"auvpf sweep: {len(done)}/{spec.n_trials} trials done, {running} running, "
            f"{failed} failed")  # fmt: skip
    if again or waiting:
        line += f" ({again} killed and retried{f', {waiting} waiting' if waiting else ''})"
    if done:
        best = min(done, key=lambda t: t.value)
        line += (f"; best so far: trial {best.number}, objective {best.value:.6g} (completion "
                 f"{best.user_attrs.get('completion_rate', float('nan')):.3f}, mean RMS "
                 f"{best.user_attrs.get('path_error_rms_m', float('nan')):.3f} m)")  # fmt: skip
    return line


def _running_elsewhere(study: Any) -> bool:
    from optuna.trial import TrialState

    return bool(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))


def optimize(
    spec: SweepSpec, out: Path, storage: Any, worker: int = 0, log: Any = None,
    poll_s: float = 2.0,
) -> None:  # fmt: skip
    """One worker: run trials until the study holds ``spec.n_trials`` (Optuna hands them out),
    then wait for the trials other workers still run, so that the results written after it
    hold every trial: a trial whose worker died (its heartbeat stopped, or its pid on this
    host is gone) is failed and its retry is taken here. ``log`` gets a progress line
    (:func:`progress`) after each trial and whenever the study changes while waiting."""
    study = open_study(spec, storage, create=False, worker=worker)
    objective = make_objective(spec, out, log)
    optuna = _optuna()
    say = log or (lambda _m: None)
    last = ""
    while True:
        if has_work(study, spec):
            # a waiting trial (a retry) is taken first; each optimize call runs one trial
            study.optimize(objective, n_trials=1, catch=(TrialError,))
        elif _running_elsewhere(study):
            time.sleep(poll_s)
            optuna.storages.fail_stale_trials(study)  # RDB: a silent heartbeat
            for n in fail_dead_trials(study):  # this host: a dead pid
                say(f"auvpf sweep: trial {n} was killed mid-run: marked failed, retried")
        else:
            break
        line = progress(spec, study)
        if line != last:
            say(line)
            last = line


def worker_env(core: int | None) -> dict[str, str]:
    """One worker per core: XLA single-threaded, as auvpf train's per-core processes."""
    from auvpf.xla import flags_env

    return flags_env(one_thread=True)
