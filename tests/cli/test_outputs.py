"""Output folders and non-finite results of simulate / evaluate / compare / paper.

Each test is a defect of the first hostile audit made a regression test: it fails on
the code before the fix (deleted folders, exit 0 on a NaN trajectory, tracebacks, unclear messages).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from auvpf.cli import main

MANIFEST_NAME = ".auvpf-output.json"  # auvpf.storage.MANIFEST_NAME

SHORT_PATH = "x,y,z\n0,0,20\n60,0,26\n60,40,26\n"


def one_error_line(err: str, command: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    errors = [ln for ln in lines if ln.startswith(f"auvpf {command}: error:")]
    assert len(errors) == 1, err
    return errors[0]


# ----------------------------------------------------------------------- defect 1
def test_simulate_never_deletes_an_existing_folder(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.tex").write_text("x")
    assert main(["simulate", "--scenario", "paper", "--steps", "5", "--out", str(d)]) == 2
    err = one_error_line(capsys.readouterr().err, "simulate")
    assert "not empty" in err and "--overwrite" in err and str(d) in err
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]
    # --overwrite writes the command's own files beside the user's, which stay as they are
    assert main(["simulate", "--scenario", "paper", "--steps", "5", "--out", str(d),
                 "--overwrite"]) == 0  # fmt: skip
    assert (d / "thesis.tex").read_text() == "x"
    assert sorted(p.name for p in d.iterdir()) == [MANIFEST_NAME, "thesis.tex",
                                                   "trajectory.csv", "waypoints.csv"]  # fmt: skip
    assert len((d / "trajectory.csv").read_text().splitlines()) == 6


def test_simulate_into_the_current_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.md").write_text("keep")
    assert main(["simulate", "--steps", "3", "--out", "."]) == 2
    one_error_line(capsys.readouterr().err, "simulate")
    assert main(["simulate", "--steps", "3", "--out", ".", "--overwrite"]) == 0
    assert (tmp_path / "notes.md").read_text() == "keep"
    assert (tmp_path / "trajectory.csv").is_file()
    assert not [p for p in tmp_path.iterdir() if "staging" in p.name]


def test_paper_refuses_an_existing_output_by_default_before_computing(tmp_path, capsys):
    out = tmp_path / "paper"
    out.mkdir()
    (out / "old.md").write_text("mine")
    assert main(["paper", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in one_error_line(err, "paper")
    assert "completed=" not in err  # refused before any run
    assert [p.name for p in out.iterdir()] == ["old.md"]


def test_evaluate_and_compare_check_the_output_before_computing(tmp_path, capsys):
    path = tmp_path / "short.csv"
    path.write_text(SHORT_PATH)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    for cmd in (["evaluate", "--policy", "pid"], ["compare", "pid"]):
        assert main([*cmd, "--scenario", str(path), "--no-figures", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "not empty" in one_error_line(err, cmd[0])
        assert "completed=" not in err  # no run was computed


# ----------------------------------------------------------------------- defect 6
def test_simulate_refuses_an_impossible_current_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "sim"
    for current, what in (("0,0,2", "vertical current of 2 m/s"),
                          ("0,0,1.5", "vertical current of 1.5 m/s"),
                          ("10,0,0", "current = [10.0, 0.0, 0.0] is out of range: each item "
                                     "must be in [-3, 3] m/s")):  # fmt: skip
        rc = main(["simulate", "--scenario", "paper", "--current", current, "--steps", "100",
                   "--out", str(out)])  # fmt: skip
        assert rc == 2
        assert what in one_error_line(capsys.readouterr().err, "simulate")
    assert not out.exists()


def test_simulate_exits_non_zero_on_a_non_finite_trajectory(tmp_path, capsys):
    # 2 m/s across the vehicle's heading: physical, but beyond what one RK4 step of 0.1 s
    # integrates stably; the state goes non-finite and the run must not pass silently
    out = tmp_path / "sim"
    rc = main(["simulate", "--scenario", "paper", "--current", "0,2,0", "--steps", "100",
               "--out", str(out)])  # fmt: skip
    assert rc == 1
    captured = capsys.readouterr()
    err = one_error_line(captured.err, "simulate")
    assert "diverged" in err and "not finite" in err and "substeps" in err
    assert "failed: non-finite state" in captured.out
    assert "reached the last waypoint" not in captured.out
    data = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert not np.all(np.isfinite(data["u"]))  # written, for diagnosis


def test_evaluate_exits_non_zero_on_a_non_finite_run(tmp_path, capsys):
    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", "pid", "--scenario", "paper", "--current", "0,2,0",
               "--max-time", "10", "--no-figures", "--out", str(out)])  # fmt: skip
    assert rc == 1
    err = one_error_line(capsys.readouterr().err, "evaluate")
    assert "diverged" in err and "pid/paper" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["controllers"]["pid"]["path_error_rms_m"] is None


# ----------------------------------------------------------------------- defect 8
def test_a_path_at_utm_scale_is_refused_in_one_line(tmp_path, capsys):
    utm = tmp_path / "utm.csv"
    utm.write_text("x,y,z\n5500000,300000,20\n5500100,300000,20\n")
    assert main(["simulate", "--scenario", str(utm), "--steps", "50",
                 "--out", str(tmp_path / "o")]) == 2  # fmt: skip
    err = one_error_line(capsys.readouterr().err, "simulate")
    assert str(utm) in err and "row 1" in err and "x = 5500000" in err and "local frame" in err
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------- also
def test_max_time_below_one_step_is_one_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--policy", "pid", "--scenario", "paper", "--max-time", "0.01",
              "--out", str(tmp_path / "o")])  # fmt: skip
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--max-time" in err and "at least 0.1 s" in err and "Traceback" not in err


def test_a_non_utf8_path_file_names_the_file(tmp_path, capsys):
    bad = tmp_path / "latin1.csv"
    bad.write_bytes("x,y,z\n0,0,1\n10,0,1 # d\xe9part\n".encode("latin-1"))
    assert main(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = one_error_line(capsys.readouterr().err, "simulate")
    assert str(bad) in err and "not UTF-8" in err and "0xe9" in err


def _mount(where, options):
    where.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                       capture_output=True, text=True)  # fmt: skip
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder no file can be created in: chmod for a user, a read-only tmpfs for root."""
    ro = tmp_path / "ro"
    if os.geteuid() != 0:
        ro.mkdir()
        ro.chmod(0o555)
        yield ro
        ro.chmod(0o755)
        return
    _mount(ro, "ro,size=1m")
    yield ro
    subprocess.run(["umount", "-l", str(ro)], check=False)


def test_a_read_only_output_folder_is_one_line_for_every_command(read_only_folder, capsys):
    ro = read_only_folder
    for cmd in (
        ["simulate", "--steps", "3", "--out", str(ro / "sim")],
        ["evaluate", "--policy", "pid", "--scenario", "paper", "--out", str(ro / "ev")],
        ["train", "--out", str(ro / "run"), "--total-steps", "10"],
    ):
        assert main(cmd) == 2, cmd
        err = one_error_line(capsys.readouterr().err, cmd[0])
        assert str(ro) in err and ("read-only" in err.lower() or "permission" in err.lower())
    assert list(ro.iterdir()) == []


@pytest.fixture
def tiny_disk(tmp_path):
    disk = tmp_path / "disk"
    _mount(disk, "size=64k")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_is_one_line_and_leaves_nothing(tiny_disk, capsys):
    out = tiny_disk / "sim"  # 2,000 rows of trajectory do not fit in 64 kB
    assert main(["simulate", "--steps", "2000", "--out", str(out)]) == 2
    err = one_error_line(capsys.readouterr().err, "simulate")
    assert "No space left on device" in err
    assert list(tiny_disk.iterdir()) == []  # the staging folder is gone too


def test_the_summary_counts_completions_aligns_names_and_lists_every_output(tmp_path, capsys):
    from auvpf.cli.common import print_summary

    (tmp_path / "figures").mkdir()
    metrics = {"controllers": {
        "td3": {"completed": False, "path_error_rms_m": 20.305, "completion_time_s": 700.04,
                "runs": {"a": {"completed": True}, "b": {"completed": False}}},
        "pid-slow": {"completed": True, "path_error_rms_m": 0.444, "completion_time_s": None},
    }}  # fmt: skip
    print_summary(metrics, str(tmp_path))
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("td3       completed 1/2  mean path error RMS 20.305 m  "
                        "mean completion time 700.0 s")  # fmt: skip
    assert lines[1] == "pid-slow  completed 1/1  path error RMS 0.444 m  completion time n/a"
    assert lines[2] == (f"wrote {tmp_path}/metrics.json, {tmp_path}/report.md, "
                        f"{tmp_path}/figures/")  # fmt: skip


def test_quiet_prints_no_progress_lines(tmp_path, capsys):
    from auvpf.cli import main

    out = tmp_path / "o"
    args = ["evaluate", "--policy", "pid", "--scenario", "suite:loop-val", "--seeds", "2",
            "--max-time", "20", "--no-figures", "--quiet", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    assert cap.out.splitlines()[0].startswith("pid  completed 0/2  mean path error RMS ")
    assert (out / "metrics.json").is_file()
