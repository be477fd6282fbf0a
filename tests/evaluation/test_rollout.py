"""Rollouts in the real environments: recording, CSV round trip, the paper path."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.control.pid import PidPolicy
from auvpf.evaluation.metrics import compute_metrics, path_errors
from auvpf.evaluation.rollout import rollout
from auvpf.evaluation.scenarios import make_scenario, parse_current
from auvpf.trajectory import BASE_COLUMNS, load_run, save_run


def test_rollout_records_every_step_and_matches_the_env_geometry(short_path_file, tmp_path):
    sc = make_scenario(short_path_file)
    _, seed, options = sc.runs[0]
    tr = rollout(PidPolicy(), sc.make_env(), seed=seed, options=options)
    n = len(tr)
    assert all(len(tr[c]) == n for c in tr.columns)
    assert set(BASE_COLUMNS) <= set(tr.columns)
    assert {"reward_path_following", "reward_smoothing", "terminated"} <= set(tr.columns)
    assert tr["time"] == pytest.approx(0.1 * np.arange(1, n + 1), abs=1e-3)
    # the recorded applied torques respect the actuator limits
    assert tr["tau_u"].min() >= 0.0 and tr["tau_u"].max() <= 10.0
    assert np.abs(tr["tau_q"]).max() <= 5.0 and np.abs(tr["tau_r"]).max() <= 5.0
    # the evaluation's own geometry agrees with the env's info, row by row
    err = path_errors(tr.positions, tr.waypoints, tr.meta["switch_radius"])
    assert err["distance"] == pytest.approx(tr["path_error"], abs=1e-3)
    assert err["cross"] == pytest.approx(tr["horizontal_cross_track_error"], abs=1e-3)
    assert err["vertical"] == pytest.approx(tr["vertical_track_error"], abs=1e-3)
    assert np.array_equal(err["segment"] + 1, tr["waypoint_index"].astype(int))
    # completion by the replayed switching is the env's termination
    m = compute_metrics(tr.columns, tr.waypoints)
    assert m["completed"] is True and tr.meta["terminated"] is True
    assert m["completion_time_s"] == pytest.approx(tr["time"][-1])
    # CSV round trip
    back = load_run(save_run(tr, tmp_path / "run"))
    assert back.waypoints == pytest.approx(tr.waypoints)
    for c in tr.columns:
        assert back[c] == pytest.approx(tr[c], rel=1e-7, abs=1e-9), c


def test_save_run_writes_what_numpy_savetxt_writes_byte_for_byte(tmp_path):
    from auvpf.trajectory import Trajectory

    rng = np.random.default_rng(7)
    cols = {
        "time": 0.1 * np.arange(1, 301),
        "x": rng.normal(size=300) * 1e3,
        "y": rng.normal(size=300) * 1e-6,
        "z": rng.integers(-5, 5, 300).astype(float),
    }
    cols["x"][[3, 4, 5, 6]] = [np.nan, np.inf, -np.inf, -0.0]
    tr = Trajectory(cols, np.array([[0.0, 0.0, 10.0], [1 / 3, 2e-9, 12.5]]))
    save_run(tr, tmp_path / "new")
    data = np.column_stack(list(cols.values()))
    np.savetxt(tmp_path / "ref.csv", data, fmt="%.8g", delimiter=",",
               header="time,x,y,z", comments="")  # fmt: skip
    assert (tmp_path / "new" / "trajectory.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    empty = Trajectory({k: v[:0] for k, v in cols.items()}, tr.waypoints)
    save_run(empty, tmp_path / "empty")
    np.savetxt(tmp_path / "ref0.csv", data[:0], fmt="%.8g", delimiter=",",
               header="time,x,y,z", comments="")  # fmt: skip
    assert (tmp_path / "empty" / "trajectory.csv").read_bytes() == (
        tmp_path / "ref0.csv"
    ).read_bytes()


def test_rollout_refuses_a_nan_action(short_path_file):
    class Broken:
        def predict(self, obs, deterministic=True):
            return np.array([0.0, np.nan, 0.0]), None

    sc = make_scenario(short_path_file)
    with pytest.raises(ValueError, match="3 finite numbers"):
        rollout(Broken(), sc.make_env(), seed=0)


def test_constant_current_pushes_the_vehicle_off_the_path(short_path_file):
    calm = make_scenario(short_path_file)
    windy = make_scenario(short_path_file, current=parse_current("0,0.3,0"))
    out = []
    for sc in (calm, windy):
        _, seed, options = sc.runs[0]
        tr = rollout(PidPolicy(), sc.make_env(), seed=seed, options=options)
        out.append(compute_metrics(tr.columns, tr.waypoints))
    assert windy.describe()["current"] == [0.0, 0.3, 0.0]
    assert out[1]["cross_track_rms_m"] > out[0]["cross_track_rms_m"]


def test_scenario_errors_are_clear(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such path file"):
        make_scenario(tmp_path / "nope.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0,0,0\n1,2\n")
    with pytest.raises(ValueError, match="row 2"):
        make_scenario(bad)
    with pytest.raises(ValueError, match="deterministic"):
        make_scenario("paper", seeds=3)
    with pytest.raises(ValueError, match="three"):
        parse_current("1,2")
    assert [r[1] for r in make_scenario("part2", seeds=3).runs] == [1000, 1001, 1002]


def test_pid_completes_the_paper_test_path():
    sc = make_scenario("paper")
    _, seed, options = sc.runs[0]
    tr = rollout(PidPolicy(), sc.make_env(), seed=seed, options=options)
    m = compute_metrics(tr.columns, tr.waypoints)
    assert m["completed"] is True and tr.meta["terminated"] is True
    assert m["completion_time_s"] < 3000.0
    assert tr["waypoint_index"][-1] == 10
    # it follows the path, not just reaches the end: RMS distance below the 2 m band
    assert m["path_error_rms_m"] < 2.0
