"""Third audit, defect 9 and the export-message minor case: every output location is
checked before the work starts (one line naming it), so nothing is computed for an
output that cannot be written."""

from __future__ import annotations

import os

import pytest

from auvpf.cli import main


def _one_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"auvpf {command}: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_computing(monkeypatch):
    """Any evaluation or search raises: an output refused after computing fails the test."""
    import auvpf.control.tuning as tuning
    import auvpf.evaluation.comparison as comparison
    import auvpf.training.ship as ship

    def boom(*_a, **_k):
        raise AssertionError("computed before checking the output")

    monkeypatch.setattr(tuning, "tune_pid", boom)
    monkeypatch.setattr(comparison, "run_comparison", boom)
    monkeypatch.setattr(ship, "ship_policy", boom)


def test_tune_pid_refuses_a_missing_folder_before_searching(tmp_path, capsys, no_computing):
    out = tmp_path / "missing_dir" / "gains.json"
    assert main(["tune-pid", "--out", str(out), "--paths", "1", "--random", "0",
                 "--rounds", "0"]) == 2  # fmt: skip
    assert f"the folder {out.parent} does not exist" in _one_error(capsys, "tune-pid")


def test_ship_refuses_a_file_or_read_only_out_dir_before_scoring(tmp_path, capsys, no_computing):
    f = tmp_path / "file"
    f.write_text("mine")
    run = tmp_path / "R"
    run.mkdir()
    assert main(["ship", "d", str(run), "--out-dir", str(f)]) == 2
    assert f"--out-dir {f}: exists and is not a folder" in _one_error(capsys, "ship")
    assert f.read_text() == "mine"


def test_a_folder_where_metrics_json_goes_is_refused_before_computing(
    tmp_path, capsys, no_computing
):
    out = tmp_path / "o"
    (out / "metrics.json").mkdir(parents=True)
    assert main(["evaluate", "--policy", "pid", "--scenario", "paper", "--max-time", "10",
                 "--out", str(out), "--overwrite"]) == 2  # fmt: skip
    assert f"{out / 'metrics.json'} is a folder" in _one_error(capsys, "evaluate")


def test_a_dangling_symlink_out_is_refused_before_computing(tmp_path, capsys, no_computing):
    out = tmp_path / "o"
    os.symlink(tmp_path / "nowhere", out)
    assert main(["compare", "pid", "--scenario", "paper", "--max-time", "10",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "is a symbolic link to" in _one_error(capsys, "compare")
    assert os.readlink(out) == str(tmp_path / "nowhere")


def test_a_name_too_long_is_refused_before_computing_and_a_long_one_is_staged(
    tmp_path, capsys, no_computing
):
    from auvpf.storage import staged_output

    out = tmp_path / ("x" * 256)
    assert main(["evaluate", "--policy", "pid", "--scenario", "paper", "--max-time", "10",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "256 bytes long, longer than the 255 bytes" in _one_error(capsys, "evaluate")
    long = tmp_path / ("y" * 250)  # fits, but its staging folder's name would not
    with staged_output(long) as stage:
        (stage / "a.txt").write_text("a")
    assert (long / "a.txt").read_text() == "a"


def test_export_names_a_file_in_the_way_of_its_folder(tmp_path, capsys):
    pytest.importorskip("onnx")
    f = tmp_path / "f"
    f.write_text("mine")
    assert main(["export", "td3", "--out", str(f / "t.onnx")]) == 2
    assert f"{f} is a file, not a folder" in _one_error(capsys, "export")
