"""Third audit, defect 3 and the symlinked-subfolder minor case: an ``--overwrite`` output
set is swapped in whole or not at all, and a symbolic link inside an output folder is
neither followed nor replaced."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from auvpf.storage import MANIFEST_NAME, OutputError, staged_output


def _earlier_output(out):
    with staged_output(out) as stage:
        (stage / "metrics.json").write_text("old metrics")
        (stage / "report.md").write_text("old report")
        (stage / "runs").mkdir()
        (stage / "runs" / "a.csv").write_text("old run")
    return {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def _new_output(stage):
    (stage / "metrics.json").write_text("new metrics")
    (stage / "report.md").write_text("new report")
    (stage / "runs").mkdir()
    (stage / "runs" / "a.csv").write_text("new run")


def _state(out):
    return {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}


@pytest.mark.parametrize("link_to", ["/nonexistent", "elsewhere"])
def test_a_symlinked_subfolder_is_refused_and_nothing_changes(tmp_path, link_to):
    out = tmp_path / "o"
    _earlier_output(out)
    import shutil

    shutil.rmtree(out / "runs")
    target = tmp_path / link_to if link_to == "elsewhere" else link_to
    if link_to == "elsewhere":
        (tmp_path / "elsewhere").mkdir()
    os.symlink(target, out / "runs")
    before = _state(out)
    with pytest.raises(OutputError) as exc:
        with staged_output(out, overwrite=True) as stage:
            _new_output(stage)
    msg = str(exc.value)
    assert "\n" not in msg
    assert f"{out / 'runs'} is a symbolic link" in msg and "nothing was written" in msg
    assert _state(out) == before  # metrics.json and report.md still the old ones
    assert os.readlink(out / "runs") == str(target)
    if link_to == "elsewhere":
        assert list((tmp_path / "elsewhere").iterdir()) == []  # not written through


def test_a_symlinked_file_is_neither_followed_nor_replaced(tmp_path):
    out = tmp_path / "o"
    _earlier_output(out)
    mine = tmp_path / "mine.md"
    mine.write_text("the user's own")
    (out / "report.md").unlink()
    os.symlink(mine, out / "report.md")
    with pytest.raises(OutputError, match=r"report\.md is a symbolic link"):
        with staged_output(out, overwrite=True) as stage:
            _new_output(stage)
    assert (out / "report.md").is_symlink() and mine.read_text() == "the user's own"
    assert (out / "metrics.json").read_text() == "old metrics"


def test_a_failure_part_way_through_the_swap_puts_every_file_back(tmp_path, monkeypatch):
    out = tmp_path / "o"
    before = _earlier_output(out)
    real = os.replace
    calls = {"n": 0}

    def failing(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:  # after two files of the new set are in place
            raise OSError(18, "Invalid cross-device link", str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError):
        with staged_output(out, overwrite=True) as stage:
            _new_output(stage)
    monkeypatch.setattr(os, "replace", real)
    assert _state(out) == before
    assert [p.name for p in out.iterdir() if "staging" in p.name] == []


def test_a_kill_part_way_through_the_swap_is_undone_by_the_next_command(tmp_path):
    out = tmp_path / "o"
    before = _earlier_output(out)
    code = f"""
import os
os.environ["AUVPF_FAULT"] = "output-swap=3"
from pathlib import Path
from auvpf.storage import staged_output
with staged_output(Path({str(out)!r}), overwrite=True) as stage:
    (stage / "metrics.json").write_text("new metrics")
    (stage / "report.md").write_text("new report")
    (stage / "runs").mkdir()
    (stage / "runs" / "a.csv").write_text("new run")
"""
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ})
    assert proc.returncode == -9
    assert _state(out) != before  # two files of the new set were in place
    with staged_output(out, overwrite=True) as stage:  # the next command: undoes, then writes
        (stage / "other.txt").write_text("x")
    after = _state(out)
    assert after.pop(__import__("pathlib").Path("other.txt")) == b"x"
    manifest = json.loads(after.pop(__import__("pathlib").Path(MANIFEST_NAME)))
    assert list(manifest["files"]) == ["other.txt"]
    before.pop(__import__("pathlib").Path(MANIFEST_NAME))
    assert after == before
