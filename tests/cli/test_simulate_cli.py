"""``auvpf simulate`` on real files."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.guidance import paper_path


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_simulate_paper_with_constant_controller_writes_the_trajectory(tmp_path, capsys):
    out = tmp_path / "sim"
    rc = main(["simulate", "--scenario", "paper", "--controller", "constant",
               "--action", "0,0,0", "--steps", "200", "--out", str(out)])  # fmt: skip
    assert rc == 0
    t = read_csv(out / "trajectory.csv")
    expected = (
        "time x y z theta psi u v w q r tau_u tau_q tau_r path_error along_track_error "
        "horizontal_cross_track_error vertical_track_error waypoint_index"
    ).split()
    for col in expected:
        assert col in t
    assert len(t["time"]) == 200 and t["time"][-1] == pytest.approx(20.0, abs=1e-4)
    np.testing.assert_allclose(t["tau_u"], 5.0)  # action 0 -> 5 N
    np.testing.assert_allclose(t["tau_q"], 0.0)
    # heading 0, no torque: straight north from the start at constant depth
    assert t["x"][-1] > 200.0 + 5.0 and abs(t["y"][-1]) < 1e-3 and abs(t["z"][-1] - 80) < 1e-3
    np.testing.assert_array_equal(np.loadtxt(out / "waypoints.csv", delimiter=",", skiprows=1),
                                  paper_path())  # fmt: skip
    assert "not complete" in capsys.readouterr().out


def test_simulate_zero_controller_on_a_path_file_stays_put(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("waypoints:\n  - [0, 0, 10]\n  - [100, 0, 10]\n")
    out = tmp_path / "z"
    assert main(["simulate", "--scenario", str(path), "--controller", "zero", "--steps", "50",
                 "--out", str(out)]) == 0  # fmt: skip
    t = read_csv(out / "trajectory.csv")
    np.testing.assert_allclose(t["tau_u"], 0.0)
    assert np.all(t["waypoint_index"] == 1)


def test_simulate_reports_bad_inputs_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["simulate", "--scenario", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0,0,0\n0,0,0\n")
    assert main(["simulate", "--scenario", str(bad), "--out", str(out)]) == 2
    assert "row 2 repeats row 1" in capsys.readouterr().err
    assert main(["simulate", "--action", "0,2,0", "--steps", "5", "--out", str(out)]) == 2
    assert "[-1, 1]" in capsys.readouterr().err
    assert not out.exists()
