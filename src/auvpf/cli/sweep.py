"""``auvpf sweep``: a grid or a search over ``auvpf train`` configs, on Optuna.

::

    auvpf sweep sweep_caps.toml --out runs/caps                 # this machine, one worker
    auvpf sweep sweep_caps.toml --out runs/caps --workers 2     # two workers, one per core
    auvpf sweep sweep_caps.toml --out runs/caps                 # again: continues the study
    auvpf sweep search.toml --out runs/s --storage postgresql://user@db/auvpf
    auvpf sweep search.toml --out runs/s --storage postgresql://user@db/auvpf --worker-only

Each trial is an ``auvpf train`` run in ``DIR/trials/<number>/seed_<s>/``, scored on
the sweep file's validation scenario; the study lives in ``DIR/study.journal``
(Optuna's journal file: no server) or in the ``--storage`` database, which
workers on other machines join with ``--worker-only``; its password comes from
``$AUVPF_STORAGE_PASSWORD`` or the driver's ``~/.pgpass`` and is never written to a
file (docs/sweeps.md). Rerunning the command
(or ``--resume``) continues the study: finished trials are kept, a trial whose
worker died is failed and retried. Outputs: ``results.csv``, ``results.md``,
``sweep.png`` (docs/sweeps.md).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]

#: what makes a folder a sweep folder
MARKER = "sweep.json"


def register(subparsers: Any) -> None:
    """Add the ``sweep`` sub-command."""
    from auvpf.cli.common import int_range, plain_text

    p = subparsers.add_parser(
        "sweep", help="a grid or search over training configs × seeds (Optuna)",
        description=plain_text(__doc__), formatter_class=argparse.RawTextHelpFormatter,
    )  # fmt: skip
    p.add_argument("file", type=Path, help="the sweep file (TOML; docs/sweeps.md)")
    p.add_argument("--out", type=Path, required=True, help="sweep folder (created, or continued)")
    p.add_argument("--workers", type=int_range(1, 256, "processes"), default=1,
                   help="worker processes on this machine (default 1)")  # fmt: skip
    p.add_argument(
        "--storage",
        metavar="URL",
        help="Optuna RDB URL shared by several machines (default: DIR/study.journal)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out (refused if it is not a sweep folder)",
    )
    p.add_argument(
        "--worker-only",
        action="store_true",
        help="join a study started elsewhere (with --storage): run trials, no setup",
    )
    p.add_argument(
        "--heartbeat",
        type=float,
        default=60.0,
        metavar="S",
        help="with --storage: a running trial's heartbeat every S seconds; one silent for 3 S "
        "(its machine died) is failed and retried (default 60)",
    )
    p.add_argument("--worker-index", type=int, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def _open_folder(args: argparse.Namespace, spec: Any) -> tuple[str | None, dict | None]:
    """Check ``--out``; returns the storage URL (None = journal) and, for a new sweep
    folder, the record that :func:`_start` writes as its ``sweep.json`` once the study
    is open (None for a sweep folder that exists)."""
    from auvpf.storage import OutputError, check_output

    out: Path = args.out
    marker = out / MARKER
    record = json.loads(json.dumps({"sweep": spec.describe(), "storage": args.storage}))
    if marker.is_file():
        try:
            old = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise OutputError(f"{marker}: corrupt ({exc})") from None
        if old.get("sweep") != record["sweep"]:
            diff = sorted(k for k in record["sweep"]
                          if old.get("sweep", {}).get(k) != record["sweep"][k])  # fmt: skip
            raise OutputError(
                f"{out}: holds another sweep (sweep file {args.file} differs in "
                f"{', '.join(diff) or 'its content'}); choose another --out"
            )
        url = args.storage if args.storage is not None else old.get("storage")
        if url != old.get("storage"):
            where = old.get("storage") or out / "study.journal"
            raise OutputError(f"{out}: its study is in {where}, not {url or 'the journal file'}")
        return url, None
    if args.resume:
        raise FileNotFoundError(f"{out}: not a sweep folder ({MARKER} is missing); nothing "
                                "to resume")  # fmt: skip
    if out.is_dir() and any(os.scandir(out)):
        raise OutputError(
            f"{out}: the folder exists, is not empty and is not a sweep folder (no {MARKER}); "
            "choose another --out (nothing in it is touched)"
        )
    check_output(out, overwrite=True)
    return args.storage, record


def _start(args: argparse.Namespace, spec: Any, url: str | None, record: dict | None) -> Any:
    """The study's storage; for a new sweep folder the folder, the study and then (the
    commit point) ``sweep.json``. A start that fails (an unreachable ``--storage``, an
    SQLite file that cannot be written) removes what it created, so that nothing of it
    blocks the next command."""
    from auvpf.storage import atomic_write
    from auvpf.sweep import engine

    out: Path = args.out
    if record is None:
        return engine.make_storage(out, url, args.heartbeat)
    made = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        storage = engine.make_storage(out, url, args.heartbeat)
        engine.open_study(spec, storage, create=not args.worker_only)
        atomic_write(out / MARKER, json.dumps(record, indent=1) + "\n")
    except BaseException:
        if not (out / MARKER).is_file():  # never committed: nothing of it is kept
            for p in out.glob(f"{engine.JOURNAL_NAME}*"):
                with contextlib.suppress(OSError):
                    p.unlink()
            for p in made:  # deepest first; only the folders this call made, if empty
                with contextlib.suppress(OSError):
                    p.rmdir()
        raise
    return storage


def _public_storage(args: argparse.Namespace) -> list[str]:
    """Take a password out of ``--storage`` (into ``$AUVPF_STORAGE_PASSWORD`` of this
    process and its workers, never a file or a log); returns the command line to record,
    with the URL without it."""
    from auvpf.sweep.engine import PASSWORD_ENV, public_url

    argv = ["auvpf", "sweep", *sys.argv[2:]]
    if args.storage is None:
        return argv
    given = args.storage
    args.storage, password = public_url(given)
    if password is None:
        return argv
    os.environ[PASSWORD_ENV] = password
    return [a.replace(given, args.storage) for a in argv]


def _cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def _spawn_workers(args: argparse.Namespace, url: str | None, base: int = 0) -> int:
    """``--workers N``: N processes that each run the study's ``optimize`` loop."""
    from auvpf.sweep.engine import worker_env
    from auvpf.training.pool import launch_command

    cores = _cores()
    procs = []
    for i in range(args.workers):
        cmd = ["sweep", str(args.file), "--out", str(args.out), "--worker-index", str(base + i)]
        if url:
            cmd += ["--storage", url, "--heartbeat", repr(args.heartbeat)]
        core = cores[i] if args.workers <= len(cores) else None
        # pinned before it starts training (its children inherit it); dies with this process
        proc = subprocess.Popen(launch_command(cmd, core), env=worker_env(core))
        procs.append(proc)
    return max(abs(p.wait()) for p in procs)


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _wrote(out: Path) -> str:
    return f"wrote {out / 'results.csv'}, {out / 'results.md'}, {out / 'sweep.png'}"


def run(args: argparse.Namespace) -> int:
    """Entry point of ``auvpf sweep``."""
    from auvpf.sweep import engine
    from auvpf.sweep.spec import read_sweep

    if args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    spec = read_sweep(args.file)  # every error before anything runs
    engine._optuna()
    command = _public_storage(args)
    url, record = _open_folder(args, spec)
    out: Path = args.out
    storage = _start(args, spec, url, record)
    if args.worker_index is not None:  # one of the processes that --workers started
        engine.optimize(spec, out, storage, worker=args.worker_index, log=_say)
        return 0
    if args.worker_only:  # another machine joins: its own workers, then its view of the results
        study = engine.open_study(spec, storage, create=False)
        engine.fail_dead_trials(study)
        _say(engine.progress(spec, study))
        base = engine.machine_offset()  # its sampler seeds differ from the other machines'
        if args.workers == 1:
            engine.optimize(spec, out, storage, worker=base, log=_say)
        elif rc := _spawn_workers(args, url, base):
            print(f"auvpf sweep: a worker exited with status {rc}", file=sys.stderr)
        from auvpf.sweep.results import write_results

        write_results(spec, study, out)
        print(f"{engine.count_budget(study)}/{spec.n_trials} trials in the study; results in "
              f"{out / 'results.md'}")  # fmt: skip
        print(_wrote(out))
        return 0

    from auvpf.storage import RunLock

    lock = RunLock(out, shlex.join(command)).acquire()
    try:
        study = engine.open_study(spec, storage, create=True)
        for n in engine.fail_dead_trials(study):
            print(f"auvpf sweep: trial {n} was killed mid-run: marked failed, retried",
                  file=sys.stderr)  # fmt: skip
        if not engine.has_work(study, spec):
            print(f"auvpf sweep: {out}: the study already holds its {spec.n_trials} trials",
                  file=sys.stderr)  # fmt: skip
        elif args.workers == 1:
            _say(engine.progress(spec, study))
            engine.optimize(spec, out, storage, log=_say)
        else:
            _say(engine.progress(spec, study))
            rc = _spawn_workers(args, url)
            if rc:
                print(f"auvpf sweep: a worker exited with status {rc}", file=sys.stderr)
        from auvpf.sweep.results import write_results

        rows = write_results(spec, study, out)
    finally:
        lock.release()
    done = [r for r in rows if r["state"] == "COMPLETE"]
    failed = [r for r in rows if r["state"] == "FAIL" and r["number"] not in
              {x["retry_of"] for x in rows}]  # fmt: skip
    if done:
        best = min(done, key=lambda r: r["objective"])
        vals = ", ".join(f"{p.key}={best[p.key]!r}" for p in spec.params)
        print(
            f"best: trial {best['number']} ({vals}): completion "
            f"{best['completion_rate']:.3f}, mean RMS {best['path_error_rms_m']:.3f} m"
        )
    print(f"{len(done)}/{spec.n_trials} trials complete; results in {out / 'results.md'}")
    print(_wrote(out))
    if failed:
        print(f"auvpf sweep: {len(failed)} trial(s) failed (see {out / 'logs'})",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0
