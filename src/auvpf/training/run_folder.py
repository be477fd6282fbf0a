"""Run folders of ``auvpf train``: opening a new run, resuming one, and their checks.

A run folder holds ``config.json`` (resolved config), ``command.txt`` (each
command line that worked on it), ``run.json`` (the plan: algorithm, seeds,
parts, backend, parallel mode, ``--init`` run; written last, so a folder with
it is a run) and, per seed, the layout of :mod:`auvpf.training.run` (the
folder itself for one seed, ``seed_<n>/`` for several).

:func:`start_run` refuses an existing run folder (:func:`resume_run` continues
it); another existing non-empty folder needs ``overwrite`` and must not hold a
file the run would write. What a killed start left before its ``run.json`` (the
lock, ``command.txt``, ``config.json``) is replaced by the next start. One
process at a time writes a run folder (a lock file, ``.auvpf.lock``, names it).
Several seeds run in one process (``vmap``) or as a pool of pinned child
processes (:mod:`auvpf.training.pool`), each with a seed folder of its own.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvpf.training.pool import spawn

__all__ = [
    "OWN_FILES",
    "RUN_NAMES",
    "START_NAMES",
    "child_command",
    "init_dirs",
    "new_plan",
    "open_new_run",
    "read_plan",
    "resume_run",
    "run_marker",
    "seed_dirs",
    "start_run",
]

#: what a run folder holds (besides checkpoint-<step>.npz and seed_<n>/)
RUN_NAMES = (
    "config.json", "run.json", "command.txt", "episodes.csv", "checkpoint.json",
    "checkpoint.prev.json", "policy.npz", "policy.json", "part1", "part2", "tb", "latest",
)  # fmt: skip
#: the files of a run folder that are written through a temporary ``<name>.tmp``
OWN_FILES = (
    "checkpoint*.npz", "checkpoint*.json", "episodes.csv", "config.json", "run.json",
    "policy*.npz", "policy*.json", "step_*.npz", "step_*.json",  # exported actors
)  # fmt: skip
#: what an interrupted start leaves (no run.json yet): replaced by the next start
START_NAMES = {"config.json", "command.txt"}


def _say(msg: str) -> None:
    print(f"auvpf train: {msg}", file=sys.stderr)


def seed_dirs(out: Path, seeds: Sequence[int]) -> list[Path]:
    """Each seed's folder: ``out`` itself for one seed, ``out/seed_<n>`` for several."""
    return [out] if len(seeds) == 1 else [out / f"seed_{s}" for s in seeds]


def init_dirs(init: Path | None, seeds: Sequence[int]) -> list[Path] | None:
    """The Part I checkpoint folder (``part1/``) of each seed in the run ``init``."""
    if init is None:
        return None
    dirs = []
    for s in seeds:
        base = init / f"seed_{s}" if (init / f"seed_{s}").is_dir() else init
        if not (base / "part1" / "checkpoint.json").is_file():
            raise FileNotFoundError(f"{base / 'part1'}: no Part I checkpoint to start from")
        dirs.append(base / "part1")
    return dirs


def _read_json(path: Path) -> Any:
    from auvpf.training.config import ConfigError

    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing (is {path.parent} a run folder?)") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: corrupt, not valid JSON ({exc})") from None


def read_plan(out: Path) -> dict[str, Any]:
    """The plan of the run folder ``out`` (its ``run.json``), checked."""
    from auvpf.training.config import ConfigError

    plan = _read_json(out / "run.json")
    ok = (
        isinstance(plan, dict)
        and isinstance(plan.get("seeds"), list)
        and plan["seeds"]
        and all(isinstance(x, int) and not isinstance(x, bool) for x in plan["seeds"])
        and isinstance(plan.get("parts"), list)
        and plan["parts"]
        and all(x in (1, 2) for x in plan["parts"])
    )
    if not ok:
        raise ConfigError(f"{out / 'run.json'}: corrupt plan (expected seeds and parts lists)")
    return plan


def run_marker(folder: Path) -> str | None:
    """What makes ``folder`` a run folder (``run.json`` or a checkpoint), or None."""
    for name in ("run.json", "checkpoint.json", "episodes.csv"):
        if (folder / name).is_file():
            return name
    for sub in sorted(folder.glob("seed_*")):
        if (sub / "run.json").is_file() or (sub / "checkpoint.json").is_file():
            return f"{sub.name}/"
    return None


def _interrupted_start(out: Path, entries: set[str]) -> bool:
    """Whether ``out`` holds only what a killed ``auvpf train --out`` wrote before its
    ``run.json``: its lock file, ``command.txt`` and an auvpf ``config.json``."""
    from auvpf.storage import LOCK_NAME

    if not (out / LOCK_NAME).is_file() or not entries <= START_NAMES:
        return False
    if "config.json" not in entries:
        return True
    try:
        data = json.loads((out / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and set(data) == {"agent", "train", "part1", "part2", "task"}


def _refuse_run(out: Path, marker: str) -> Exception:
    from auvpf.storage import OutputError

    return OutputError(
        f"{out}: is a training run folder (it holds {marker}); continue it with "
        f"'auvpf train --resume {out}', or choose another --out"
    )


def _check_existing(out: Path, overwrite: bool) -> None:
    """Refuse an existing folder ``out`` that a new run may not start in."""
    from auvpf.storage import LOCK_NAME, TMP_SUFFIX, OutputError, check_output

    marker = run_marker(out)
    if marker:
        raise _refuse_run(out, marker)
    entries = {e.name for e in os.scandir(out)} - {LOCK_NAME}
    entries -= {f"{n}{TMP_SUFFIX}" for n in ("config.json", "run.json")}
    if not entries or _interrupted_start(out, entries):
        return
    if not overwrite:
        raise OutputError(
            f"{out}: the folder exists and is not empty (it holds "
            f"{sorted(entries)[0]!r}{' and more' if len(entries) > 1 else ''}); pass "
            "--overwrite to train into it anyway (nothing in it is replaced), or "
            "choose another --out"
        )
    check_output(out, True)
    clash = sorted(
        e for e in entries
        if e in RUN_NAMES or e.startswith(("checkpoint-", "seed_"))
    )  # fmt: skip
    if clash:
        raise OutputError(
            f"{out / clash[0]}: exists, and auvpf train writes a file of that name; "
            "move it away or choose another --out"
        )


def open_new_run(out: Path, overwrite: bool, command: str) -> Any:
    """Check, create and lock a new run folder; returns the held lock.

    Refused: a run folder (:func:`resume_run` continues it), a non-empty folder
    without ``overwrite``, and, with it, one holding a name the run writes.
    """
    from auvpf.storage import OutputError, RunLock, check_output, describe_os_error

    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    if out.is_dir():
        _check_existing(out, overwrite)
    else:
        check_output(out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{out}: {describe_os_error(exc)}") from None
    lock = RunLock(out, command).acquire()
    marker = run_marker(out)  # a writer that finished while we waited
    if marker:
        lock.release()
        raise _refuse_run(out, marker)
    if lock.took_over:
        _say(lock.took_over)
    return lock


def _lock_run(out: Path, command: str) -> Any:
    """Lock an existing run folder to resume it."""
    from auvpf.storage import RunLock

    if not out.is_dir():
        raise FileNotFoundError(f"{out}: no such run folder")
    lock = RunLock(out, command).acquire()
    if lock.took_over:
        _say(lock.took_over)
    return lock


def _write_run(out: Path, cfg: Any, plan: dict[str, Any]) -> None:
    from auvpf.storage import atomic_write
    from auvpf.training.config import config_to_dict

    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "config.json", json.dumps(config_to_dict(cfg), indent=1) + "\n")
    atomic_write(out / "run.json", json.dumps(plan, indent=1) + "\n")  # last: a run now


def new_plan(
    algo: str | None, seeds: Sequence[int], part: int | None, backend: str | None,
    parallel: str | None, init: Path | None,
) -> dict[str, Any]:  # fmt: skip
    """The plan of a new run, as ``run.json`` records it (None: the default), checked.

    ``part``: only that part (None: both); ``init``: the run whose Part I state Part
    II starts from; ``parallel``: how several seeds run (``processes``, the default,
    or ``vmap``).
    """
    parts = [part] if part else [1, 2]
    if init is not None and parts[0] != 2:
        raise ValueError("--init starts Part II from a Part I run: use it with --part 2")
    if backend == "sb3" and init is not None:
        raise ValueError("--init is supported by the jax backend only")
    return {
        "algo": algo or "td3",
        "seeds": list(seeds),
        "parts": parts,
        "backend": backend or "jax",
        "parallel": (parallel or "processes") if len(seeds) > 1 else None,
        "init": str(init) if init else None,
    }


def child_command(out: Path, seed: int, plan: dict[str, Any]) -> list[str]:
    """The command of one seed's own process (a run folder ``out/seed_<n>`` of its own)."""
    cmd = [
        sys.executable, "-m", "auvpf.cli", "train", "--quiet", "--algo", plan.get("algo", "td3"),
        "--config", str(out / "config.json"), "--seed", str(seed),
        "--out", str(out / f"seed_{seed}"),
    ]  # fmt: skip
    if len(plan["parts"]) == 1:
        cmd += ["--part", str(plan["parts"][0])]
    if plan.get("init"):
        cmd += ["--init", str(init_dirs(Path(plan["init"]), [seed])[0].parent)]
    return cmd


def start_run(
    out: Path, cfg: Any, plan: dict[str, Any], *, overwrite: bool, command: str, quiet: bool
) -> int:
    """Open the new run folder ``out`` and train its ``plan`` under ``cfg``; returns the
    exit status (a child process's, with a pool).

    ``plan`` is what ``run.json`` records: ``algo``, ``seeds``, ``parts``,
    ``backend`` (``jax`` or ``sb3``), ``parallel`` (``processes``, ``vmap`` or None
    for one seed) and ``init`` (a run folder whose Part I Part II starts from, or
    None). ``command`` is recorded in ``command.txt`` and the lock.
    """
    from auvpf.storage import append_command

    seeds, parts = list(plan["seeds"]), list(plan["parts"])
    inits = init_dirs(Path(plan["init"]) if plan.get("init") else None, seeds)
    for folder in inits or []:
        check_init_config(folder, cfg)
    if cfg.train.validate_every:  # a bad validation scenario stops before anything is written
        from auvpf.training.validation import validation_scenario

        _check_step(cfg, validation_scenario(cfg.train))
    else:
        _check_step(cfg, None)
    lock = open_new_run(out, overwrite, command)
    try:
        append_command(out, command)
        _write_run(out, cfg, plan)
        if plan.get("backend", "jax") == "sb3":
            from auvpf.training.sb3 import train_sb3

            for s, d in zip(seeds, seed_dirs(out, seeds), strict=True):
                train_sb3(cfg, d, s, parts)
            return 0
        if len(seeds) > 1 and plan.get("parallel") == "processes":
            return spawn([child_command(out, s, plan) for s in seeds])
        from auvpf.training.run import train_seeds

        train_seeds(cfg, seed_dirs(out, seeds), seeds, parts, init=inits, quiet=quiet)
        return 0
    finally:
        lock.release()


def resume_run(out: Path, command: str, quiet: bool) -> int:
    """Continue the run in the folder ``out`` with its own config and plan; returns the
    exit status. ``command`` is recorded in ``command.txt`` and the lock."""
    lock = _lock_run(out, command)
    try:
        return _resume(out, command, quiet)
    finally:
        lock.release()


def _resume(out: Path, command: str, quiet: bool) -> int:
    from auvpf.storage import append_command, remove_stale_temporaries
    from auvpf.training.config import config_from_dict

    if not (out / "run.json").is_file():
        hint = (" (its start was interrupted: run the original command again)"
                if (out / "config.json").is_file() else "")  # fmt: skip
        raise FileNotFoundError(f"{out}: not a run folder (run.json is missing){hint}")
    plan = read_plan(out)
    cfg = config_from_dict(_read_json(out / "config.json"), str(out / "config.json"))
    if plan.get("backend", "jax") == "sb3":
        raise ValueError("--resume is supported by the jax backend only")
    seeds = list(plan["seeds"])
    _check_config(out, cfg, seeds)
    parallel = len(seeds) > 1 and plan.get("parallel") == "processes"
    if not parallel:
        for gone in remove_stale_temporaries(out, tmp_files=OWN_FILES):
            _say(f"removed {gone}, left by an interrupted write")
    append_command(out, command)
    if parallel:
        return spawn([_resume_command(out, s, plan) for s in seeds])
    from auvpf.training.run import train_seeds

    # --init matters only if no checkpoint was written yet (the run then starts again)
    dirs = seed_dirs(out, seeds)
    started = any(
        (d / n).is_file() for d in dirs for n in ("checkpoint.json", "checkpoint.prev.json")
    )
    init = init_dirs(Path(plan["init"]), seeds) if plan.get("init") and not started else None
    train_seeds(cfg, dirs, seeds, plan["parts"], init=init, resume=True, quiet=quiet)
    return 0


def _check_step(cfg: Any, scenario: Any) -> None:
    """A run at another control step Δt than the evaluation's: refused when its periodic
    validation would score it on ``scenario`` (which refuses a policy of another step,
    ``auvpf.evaluation.controllers.check_compatible``), else told once that ``evaluate``,
    ``compare`` and ``ship`` will refuse its policies (``export`` and the Gymnasium envs
    take them)."""
    from auvpf.tasks.config import TaskConfig
    from auvpf.training.config import task_config

    dt = task_config(cfg, cfg.part2).dt
    base = (scenario.env_kwargs.get("config") if scenario is not None else None) or TaskConfig()
    if abs(dt - base.dt) <= 1e-12:
        return
    if scenario is not None:
        raise ValueError(
            f"task.dt = {dt!r}: train.validate_every = {cfg.train.validate_every} scores the "
            f"policy on train.validate_scenario = {cfg.train.validate_scenario!r}, which steps "
            f"at {base.dt:g} s and cannot follow another step; set task.dt = {base.dt:g} or "
            "train.validate_every = 0"
        )
    from auvpf.training.pool import is_child

    if is_child():  # the parent said it
        return
    _say(f"note: task.dt = {dt!r} s: auvpf's evaluation scenarios step at {base.dt:g} s, so "
         "evaluate, compare and ship will refuse this run's policies (export and the "
         "Gymnasium envs built with its task take them)")  # fmt: skip


def check_init_config(folder: Path, cfg: Any) -> None:
    """Refuse to start Part II from the Part I checkpoint in ``folder`` (``--init``) when
    it was trained under other controller settings than this run's Part I (its
    observation, scales, filter, guidance, Δt: ``auvpf.tasks.config.CONTROLLER_FIELDS``
    and ``FIXED_CONTROLLER_FIELDS``): its networks and replay buffer hold another input."""
    from auvpf.tasks.config import CONTROLLER_FIELDS, FIXED_CONTROLLER_FIELDS
    from auvpf.training.checkpoint import read_checkpoint_meta
    from auvpf.training.config import config_from_dict, task_config

    meta = read_checkpoint_meta(folder)
    recorded = meta.get("config")
    if not isinstance(recorded, dict):
        return
    where = folder / "checkpoint.json"
    theirs_cfg = config_from_dict(recorded, str(where))
    theirs = task_config(theirs_cfg, theirs_cfg.part1).to_dict()
    ours = task_config(cfg, cfg.part1).to_dict()
    for key in (*CONTROLLER_FIELDS, *FIXED_CONTROLLER_FIELDS):
        if theirs.get(key) != ours.get(key):
            raise ValueError(
                f"--init {folder.parent}: {where} was trained with task.{key} = "
                f"{theirs.get(key)!r}, but this run has task.{key} = {ours.get(key)!r}; "
                "Part II continues Part I's networks and replay buffer, which hold its input"
            )


def _check_config(out: Path, cfg: Any, seeds: Sequence[int]) -> None:
    """Refuse a ``config.json`` edited since the run's checkpoints were written (each
    records the config; a seed of a process pool has its own ``config.json``, checked
    when its own resume starts)."""
    from auvpf.training.checkpoint import check_recorded_config
    from auvpf.training.config import config_from_dict, config_to_dict

    current = config_to_dict(cfg)

    def normalize(data: dict[str, Any]) -> dict[str, Any]:
        return config_to_dict(config_from_dict(data, "recorded config"))

    for d in seed_dirs(out, seeds):
        if d == out or not (d / "config.json").is_file():
            check_recorded_config(d, current, normalize, str(out / "config.json"))


def _resume_command(out: Path, seed: int, plan: dict[str, Any]) -> list[str]:
    """The command that continues one seed of a process-pool run in its own process."""
    folder = out / f"seed_{seed}"
    if (folder / "run.json").is_file():
        return [sys.executable, "-m", "auvpf.cli", "train", "--quiet", "--resume", str(folder)]
    return child_command(out, seed, plan)  # never started (or interrupted before its run.json)
