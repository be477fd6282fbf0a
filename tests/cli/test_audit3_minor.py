"""Third audit, the minor cases: each one line, refused or read as meant."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from auvpf.cli import main


def _one_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"auvpf {command}: error:")]
    assert len(lines) == 1, err
    return lines[0]


# ------------------------------------------------------------------ path files
def test_a_csv_number_with_an_underscore_is_not_read_as_another_number(tmp_path):
    from auvpf.guidance.path import PathFileError, load_waypoints

    f = tmp_path / "p.csv"
    f.write_text("x,y,z\n0,0,20\n5_0,0,20\n")
    with pytest.raises(PathFileError, match=r"row 2 is not numeric: '5_0,0,20' \(line 3\)"):
        load_waypoints(f)
    f.write_text("x,y,z\n0,0,20\n5.0e1,-.5,+20\n")  # the usual notations still read
    assert load_waypoints(f)[1].tolist() == [50.0, -0.5, 20.0]


def test_csv_messages_tell_the_header_line_from_the_first_row(tmp_path):
    from auvpf.guidance.path import PathFileError, load_waypoints

    f = tmp_path / "p.csv"
    f.write_text("a,b,c\n0,0,20\n")
    with pytest.raises(PathFileError, match=r"line 1 must be the header 'x,y,z'"):
        load_waypoints(f)
    f.write_text("x,y,z\n0,0\n")
    with pytest.raises(PathFileError, match=r"row 1 has 2 columns, expected 3 .* \(line 2\)"):
        load_waypoints(f)


def test_gym_waypoints_above_the_surface_or_complex_are_refused():
    import gymnasium as gym

    from auvpf.envs import register_envs
    from auvpf.guidance.path import PathFileError
    from auvpf.tasks.config import ConfigError

    register_envs()
    with pytest.raises(ConfigError, match=r"row 2 has z = -5 m, above the sea surface"):
        gym.make("auvpf/PathFollowing-v0", waypoints=[[0, 0, 20], [100, 0, -5]])
    with pytest.raises(PathFileError, match="complex"):
        gym.make("auvpf/PathFollowing-v0", waypoints=[[0, 0, 20], [100 + 3j, 0, 20]])
    with pytest.raises(PathFileError, match="complex"):
        gym.make("auvpf/PathFollowing-v0", waypoints=np.array([[0, 0, 20], [100 + 3j, 0, 20]]))


def test_simulate_refuses_a_path_that_never_leaves_the_start(tmp_path, capsys):
    f = tmp_path / "near.csv"
    f.write_text("x,y,z\n0,0,20\n3,0,20\n3,3,20\n")
    out = tmp_path / "o"
    assert main(["simulate", "--scenario", str(f), "--steps", "5", "--out", str(out)]) == 2
    assert "every waypoint is within 5 m of the start P0" in _one_error(capsys, "simulate")
    assert not out.exists()


# ------------------------------------------------------------------ options
def test_simulate_refuses_an_action_for_the_zero_controller(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "--controller", "zero", "--action", "1,1,1", "--steps", "5",
                 "--out", str(out)]) == 2  # fmt: skip
    assert "--controller zero applies no thrust" in _one_error(capsys, "simulate")
    assert not out.exists()


@pytest.mark.parametrize("scenario", ["suite:val", "paper"])
def test_seed_start_is_refused_for_a_scenario_with_fixed_seeds(tmp_path, capsys, scenario):
    out = tmp_path / "o"
    assert main(["evaluate", "--policy", "pid", "--scenario", scenario, "--seed-start", "7",
                 "--max-time", "10", "--out", str(out)]) == 2  # fmt: skip
    assert "--seed-start 7: scenario" in _one_error(capsys, "evaluate")
    assert not out.exists()


def test_none_is_read_as_unset_on_the_command_line():
    from auvpf.cli.common import cli_value

    assert cli_value("none") is None and cli_value("None") is None
    assert cli_value("0.5") == 0.5 and cli_value("passing") == "passing"


def test_an_unknown_fault_point_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("AUVPF_FAULT", "checkpoint-jsn-commit=1")
    out = tmp_path / "o"
    assert main(["simulate", "--steps", "3", "--out", str(out)]) == 2
    assert "'checkpoint-jsn-commit' is not a fault point" in _one_error(capsys, "simulate")
    assert not out.exists()


def test_ctrl_c_is_one_line_and_exit_status_130(tmp_path):
    code = (
        "import sys\n"
        "from auvpf.cli import main\n"
        "import auvpf.cli.simulate as sim\n"
        "def hit(*a, **k):  # Ctrl-C in the middle of the rollout\n"
        "    raise KeyboardInterrupt\n"
        "sim.ConstantController.predict = hit\n"
        f"sys.exit(main(['simulate', '--steps', '3', '--out', {str(tmp_path / 'o')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ}, timeout=300)  # fmt: skip
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "auvpf simulate: interrupted"
    assert not (tmp_path / "o").exists()


def test_a_non_ascii_out_under_an_ascii_locale_is_refused_before_computing(tmp_path):
    env = {**os.environ, "LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    out = tmp_path / "ü"
    proc = subprocess.run(
        [sys.executable, "-m", "auvpf.cli", "evaluate", "--policy", "pid", "--scenario", "paper",
         "--max-time", "5", "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "engine:" not in proc.stderr  # nothing computed
    assert "the name is not UTF-8 text" in proc.stderr.strip().splitlines()[-1]
    assert not out.exists()
