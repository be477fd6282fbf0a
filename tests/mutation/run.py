"""Mutation testing of one core module with Cosmic Ray (docs/testing.md).

``python tests/mutation/run.py NAME [--session FILE]`` runs the mutants of the module that
``tests/mutation/NAME.toml`` names against that module's fast tests, in a throw-away copy of
``src`` and ``tests`` (Cosmic Ray edits the module on disk; the working tree is never
touched), and prints the score and the diff of every surviving mutant.

The ``.toml`` files are plain Cosmic Ray configurations (``cosmic-ray init NAME.toml ...``
works on them as they are); two project keys narrow the run:

* ``[cosmic-ray.filters.operators-filter] exclude-operators``: Cosmic Ray's own filter
  (replacements that only raise a ``TypeError`` on floats, and ``|`` in annotations,
  which ``from __future__ import annotations`` never evaluates);
* ``[cosmic-ray.filters.definitions] include``: the functions whose mutants are run (the
  others are skipped); all of them when absent.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


def _skip_outside(session: Path, cfg: dict) -> int:
    """Mark as skipped the mutants outside ``filters.definitions.include``; their number."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    include = cfg.get("filters", {}).get("definitions", {}).get("include")
    if not include:
        return 0
    skipped = 0
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item in list(db.pending_work_items):
            if any(m.definition_name not in include for m in item.mutations):
                out = WorkResult(worker_outcome=WorkerOutcome.SKIPPED, output="not included")
                db.set_result(item.job_id, out)
                skipped += 1
    return skipped


def _has_work(session: Path) -> bool:
    """Whether ``session`` is a database with its mutants (an interrupted ``init`` leaves
    an empty file)."""
    import sqlite3

    if not session.is_file():
        return False
    try:
        with sqlite3.connect(session) as db:
            return db.execute("SELECT count(*) FROM work_items").fetchone()[0] > 0
    except sqlite3.DatabaseError:
        return False


def _forget_survivors(session: Path) -> int:
    """Make the survivors of ``session`` pending again; their number."""
    import sqlite3

    with sqlite3.connect(session) as db:
        return db.execute("DELETE FROM work_results WHERE test_outcome != 'KILLED'"
                          " AND worker_outcome != 'SKIPPED'").rowcount  # fmt: skip


def _report(session: Path) -> tuple[int, int, list[str]]:
    """(killed, run, diffs of the survivors) of a finished session."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    killed, run, survivors = 0, 0, []
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item, result in db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            run += 1
            m = item.mutations[0]
            if result.test_outcome == TestOutcome.KILLED:
                killed += 1
            else:  # survived, or the tests could not run (counted as not killed)
                survivors.append(f"{result.test_outcome} {m.operator_name} in "
                                 f"{m.definition_name}:\n{result.diff}")  # fmt: skip
    return killed, run, survivors


def main(argv: list[str] | None = None) -> int:
    """Run one module's mutants; 0 when none survived."""
    import tomllib

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name", help="a configuration in tests/mutation/ (without .toml)")
    ap.add_argument("--session", type=Path, help="the result database (resumed when it exists)")
    ap.add_argument(
        "--retest",
        action="store_true",
        help="run the survivors of an earlier session again (after adding tests)",
    )
    args = ap.parse_args(argv)
    cfg_file = HERE / f"{args.name}.toml"
    cfg = tomllib.loads(cfg_file.read_text())["cosmic-ray"]
    session = (args.session or Path.cwd() / f"mutation-{args.name}.sqlite").resolve()
    path = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
    env = {**os.environ, "PATH": path}  # the test command sets PYTHONPATH=src (the copy)
    with tempfile.TemporaryDirectory(prefix="auvpf-mutation-") as tmp:
        work = Path(tmp)
        ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
        for part in ("src", "tests", "docs"):  # tests read docs/ (documented values)
            shutil.copytree(ROOT / part, work / part, ignore=ignore)
        for name in ("pyproject.toml", "README.md"):
            shutil.copy2(ROOT / name, work / name)
        # the tests must pass on the unchanged code there, or every mutant would be "killed"
        clean = subprocess.run(shlex.split(cfg["test-command"]), cwd=work, env=env, check=False)
        if clean.returncode != 0:
            print(f"{args.name}: the tests fail on the unchanged code: no mutant is run")
            return 2

        def cr(*cmd: str) -> None:
            subprocess.run([sys.executable, "-m", *cmd], cwd=work, env=env, check=True)

        if not _has_work(session):
            cr("cosmic_ray.cli", "init", str(cfg_file), str(session))
            cr("cosmic_ray.tools.filters.operators_filter", str(session), str(cfg_file))
            print(f"{_skip_outside(session, cfg)} mutants outside the included functions")
        elif args.retest:
            print(f"{_forget_survivors(session)} survivors to run again")
        cr("cosmic_ray.cli", "exec", str(cfg_file), str(session))
    killed, run, survivors = _report(session)
    print(f"{args.name}: {killed}/{run} mutants killed, {len(survivors)} survived")
    for s in survivors:
        print(s)
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
