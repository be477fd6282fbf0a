"""``auvpf paper`` run twice into one folder, through the CLI entry: the second run replaces
the first's output without ``--overwrite`` only when the folder holds nothing but that
output, unchanged (``auvpf.cli.paper.own_earlier_output``); every other folder is refused
before anything is computed, and nothing in it is touched.

To stay fast the command runs two PIDs on the paper's test path cut at 10 s: the controller
table and the scenario are replaced, the command's own code path (the check, the staged
output, the manifest) is the real one."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys

import pytest

import auvpf.cli.paper as paper
import auvpf.evaluation.scenarios as scenarios
from auvpf.cli import main

MANIFEST = ".auvpf-output.json"


def auvpf(*args: str) -> int:
    """The console script ``auvpf ARGS``: :func:`auvpf.cli.main` on ``sys.argv`` (which the
    outputs record as the command that wrote them)."""
    saved = sys.argv
    sys.argv = ["auvpf", *args]
    try:
        return main()
    finally:
        sys.argv = saved


@pytest.fixture
def tiny(monkeypatch):
    """``auvpf paper`` on 10 s of the test path with ``pid`` (and ``pid-slow`` when asked)."""
    real = scenarios.make_scenario
    monkeypatch.setattr(scenarios, "make_scenario", lambda spec, **kw: real(spec, max_time_s=10.0))

    def use(*names: str) -> None:
        monkeypatch.setattr(paper, "PAPER_CONTROLLERS", {n: n for n in names})

    use("pid")
    return use


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """One ``auvpf paper`` output (pid only); each test works on a copy of it."""
    mp = pytest.MonkeyPatch()
    real = scenarios.make_scenario
    mp.setattr(scenarios, "make_scenario", lambda spec, **kw: real(spec, max_time_s=10.0))
    mp.setattr(paper, "PAPER_CONTROLLERS", {"pid": "pid"})
    out = tmp_path_factory.mktemp("first") / "paper"
    try:
        assert auvpf("paper", "--out", str(out)) == 0
    finally:
        mp.undo()
    return out


def _copy(first, tmp_path):
    out = tmp_path / "paper"
    shutil.copytree(first, out, symlinks=True)
    return out


def _snapshot(out):
    """Every file under ``out`` -> its SHA-256 (links by their target's name)."""
    snap = {}
    for p in sorted(out.rglob("*")):
        rel = p.relative_to(out).as_posix()
        if p.is_symlink():
            snap[rel] = "link:" + os.readlink(p)
        elif p.is_file():
            snap[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return snap


def _error_line(err: str) -> str:
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ln.startswith("auvpf paper: error:")]
    assert len(errors) == 1, err
    return errors[0]


def test_the_first_run_writes_an_output_that_is_its_own(first):
    files = json.loads((first / MANIFEST).read_text())["files"]
    assert {"metrics.json", "report.md"} <= set(files)
    assert any(name.startswith("figures/") for name in files)
    for name, digest in files.items():  # the manifest is the folder's content
        assert hashlib.sha256((first / name).read_bytes()).hexdigest() == digest, name
    assert list(json.loads((first / "metrics.json").read_text())["controllers"]) == ["pid"]
    assert paper.own_earlier_output(first)


def test_a_second_run_replaces_its_own_unchanged_output_without_overwrite(
    first, tmp_path, tiny, capsys
):
    out = _copy(first, tmp_path)
    tiny("pid", "pid-slow")  # the second run has one controller more: a visible replacement
    assert auvpf("paper", "--out", str(out)) == 0
    err = capsys.readouterr().err
    assert "holds only an earlier auvpf paper's output, unchanged: replacing it" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["controllers"]) == ["pid", "pid-slow"]
    # pid's numbers are those of the first run (same scenario, same controller)
    before = json.loads((first / "metrics.json").read_text())["controllers"]["pid"]
    assert metrics["controllers"]["pid"]["path_error_rms_m"] == before["path_error_rms_m"]
    assert paper.own_earlier_output(out)  # and it is again its own, for a third run
    assert not [p for p in tmp_path.iterdir() if p.name != "paper"]  # no staging left


@pytest.mark.parametrize(
    "change",
    ["user file", "edited report", "missing figure", "symlink", "edited manifest"],
)
def test_a_second_run_into_a_changed_output_is_refused_and_touches_nothing(
    first, tmp_path, tiny, capsys, change
):
    out = _copy(first, tmp_path)
    if change == "user file":
        (out / "figures" / "notes.txt").write_text("mine\n")
    elif change == "edited report":
        (out / "report.md").write_text("# my edits\n")
    elif change == "missing figure":
        next((out / "figures").glob("*.png")).unlink()
    elif change == "symlink":  # the same bytes, but the user's link
        keep = tmp_path / "my_report.md"
        shutil.copy2(out / "report.md", keep)
        (out / "report.md").unlink()
        os.symlink(keep, out / "report.md")
    else:  # a manifest that lists a user's file as the command's own
        (out / "notes.txt").write_text("mine\n")
        m = json.loads((out / MANIFEST).read_text())
        m["files"]["notes.txt"] = hashlib.sha256(b"other\n").hexdigest()
        (out / MANIFEST).write_text(json.dumps(m))
    assert not paper.own_earlier_output(out)
    before = _snapshot(out)
    assert auvpf("paper", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in _error_line(err)
    assert "completed=" not in err  # refused before any run
    assert _snapshot(out) == before


def test_another_commands_output_is_refused(tmp_path, tiny, capsys):
    out = tmp_path / "cmp"
    assert auvpf("compare", "pid", "--scenario", "paper", "--max-time", "10", "--no-figures",
                 "--out", str(out)) == 0  # fmt: skip
    assert not paper.own_earlier_output(out)
    before = _snapshot(out)
    capsys.readouterr()
    assert auvpf("paper", "--out", str(out)) == 2
    assert "--overwrite" in _error_line(capsys.readouterr().err)
    assert _snapshot(out) == before


def test_overwrite_replaces_the_commands_files_and_keeps_the_users(first, tmp_path, tiny):
    out = _copy(first, tmp_path)
    (out / "report.md").write_text("# my edits\n")  # this command's file: replaced
    (out / "notes.txt").write_text("mine\n")  # a user's file: kept
    assert auvpf("paper", "--out", str(out), "--overwrite") == 0
    assert (out / "notes.txt").read_text() == "mine\n"
    assert (out / "report.md").read_text().startswith("# ")
    assert (out / "report.md").read_text() != "# my edits\n"


def test_an_empty_folder_is_written(tmp_path, tiny):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert auvpf("paper", "--out", str(empty)) == 0
    assert paper.own_earlier_output(empty)
