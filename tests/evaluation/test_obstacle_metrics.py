"""Metrics among obstacles: per run in the engine, per controller in metrics.json/report.md."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.pid import PidPolicy
from auvpf.evaluation.engine import ended_reason, run_policies
from auvpf.evaluation.obstacle_metrics import (
    controller_obstacle_summary,
    run_obstacle_metrics,
    trajectory_obstacle_metrics,
)
from auvpf.evaluation.scenarios import make_scenario
from auvpf.tasks.obstacles import FAR

PATH = "waypoints: [[0, 0, 30], [160, 0, 30]]\n"


def _scene(tmp_path, obstacles: str, name: str = "scene.yaml"):
    path = tmp_path / name
    path.write_text(PATH + "obstacles:\n" + obstacles)
    return path


def test_run_metrics_from_their_sums_are_finite_or_none():
    m = run_obstacle_metrics(False, 12.5, 30, 400, 400 * 0.25, 0.1)
    assert m == {"collided": False, "min_clearance_m": 12.5, "time_near_obstacles_s": 3.0,
                 "path_error_rms_clear_m": 0.5, "clear_rows": 400}  # fmt: skip
    none = run_obstacle_metrics(False, FAR, 0, 0, 0.0, 0.1)
    assert none["min_clearance_m"] is None and none["path_error_rms_clear_m"] is None
    runs = {"a": {**m, "collided": True, "min_clearance_m": 0.7}, "b": m, "c": none}
    assert controller_obstacle_summary(runs) == {"collisions": 1, "min_clearance_m": 0.7}
    assert controller_obstacle_summary({"a": {"completed": True}}) == {}


def test_pid_runs_into_a_sphere_on_its_path_and_past_one_beside_it(tmp_path):
    """The PID has no avoidance: a sphere on the line ends its run as a collision; one 40 m
    beside the line leaves it a clearance of about 40 - 8 m. The engine's accumulated
    metrics equal those of its recorded trajectory."""
    on = make_scenario(_scene(tmp_path, "  - {type: sphere, center: [80, 0, 30], radius: 8}\n"),
                       max_time_s=400)  # fmt: skip
    beside = make_scenario(_scene(tmp_path, "  - {type: sphere, center: [80, 40, 30], "
                                  "radius: 8}\n", "beside.yaml"), max_time_s=400)  # fmt: skip
    pid = PidPolicy()
    hit = run_policies(on, [pid], keep=[[0]])[0][0]
    assert ended_reason(hit.metrics, hit.meta) == "collision" and hit.metrics["collided"]
    assert hit.metrics["min_clearance_m"] < 1.0  # the default safety radius
    # the run's scene travels with its trajectory (for Fig. 7 and the view)
    assert hit.trajectory.meta["obstacles"] == {"spheres": [[80.0, 0.0, 30.0, 8.0]],
                                                "cylinders": [], "seabed": None}  # fmt: skip
    pos = np.stack([hit.trajectory.columns[k] for k in ("x", "y", "z")], axis=1)
    clear = np.linalg.norm(pos - [80.0, 0.0, 30.0], axis=1) - 8.0
    assert hit.metrics["min_clearance_m"] == pytest.approx(clear.min(), abs=1e-3)
    # rows within 2 x the safety radius times the float32 clock's row interval (~0.1 s)
    near = hit.metrics["time_near_obstacles_s"]
    assert near == pytest.approx(0.1 * (clear < 2.0).sum(), abs=1e-4) and near > 0
    miss = run_policies(beside, [pid], keep=[[0]])[0][0]
    m = miss.metrics
    assert m["completed"] and not m["collided"] and miss.meta["failure"] == ""
    assert 31.0 < m["min_clearance_m"] < 32.5
    assert m["time_near_obstacles_s"] == 0.0
    assert 0 < m["clear_rows"] <= m["steps"]
    for lane, sc in ((hit, on), (miss, beside)):  # the engine's sums against the table's
        ref = trajectory_obstacle_metrics(lane.trajectory, sc.make_core().config.obstacles)
        for key in ("collided", "clear_rows"):
            assert lane.metrics[key] == ref[key]
        for key in ("min_clearance_m", "time_near_obstacles_s", "path_error_rms_clear_m"):
            assert lane.metrics[key] == pytest.approx(ref[key], rel=1e-4, abs=1e-4), key
    assert math.isfinite(m["path_error_rms_clear_m"])


def test_obstacle_free_metrics_have_no_obstacle_keys(tmp_path):
    path = tmp_path / "free.yaml"
    path.write_text(PATH)
    lane = run_policies(make_scenario(path, max_time_s=300), [PidPolicy()])[0][0]
    assert not {"collided", "min_clearance_m", "time_near_obstacles_s"} & set(lane.metrics)


def test_evaluate_writes_collisions_and_min_clearance_per_controller(tmp_path):
    scene = _scene(tmp_path, "  - {type: sphere, center: [80, 0, 30], radius: 8}\n")
    out = tmp_path / "eval"
    assert main(["evaluate", "--policy", "pid", "--scenario", str(scene), "--max-time", "400",
                 "--no-figures", "--quiet", "--out", str(out)]) == 0  # fmt: skip
    metrics = json.loads((out / "metrics.json").read_text())
    pid = metrics["controllers"]["pid"]
    assert pid["collisions"] == 1 and pid["ended"] == {"collision": 1}
    # the first row within the safety radius (1 m): at ~1 m/s, less than 0.15 m inside it
    assert 0.85 < pid["min_clearance_m"] < 1.0
    assert metrics["scenario"]["obstacles"]["spheres"] == 1
    report = (out / "report.md").read_text()
    assert "| collisions (runs) | 1/1 |" in report
    assert f"| min clearance [m] | {pid['min_clearance_m']:.2f} |" in report
    # --obstacles on a CSV, two seeds: a rate, a count and the smallest clearance
    csv_path = tmp_path / "p.csv"
    csv_path.write_text("x,y,z\n0,0,30\n160,0,30\n")
    extra = tmp_path / "extra.yaml"
    extra.write_text("obstacles:\n  - {type: sphere, center: [80, 40, 30], radius: 8}\n")
    out2 = tmp_path / "eval2"
    assert main(["compare", "pid", "--scenario", str(csv_path), "--seeds", "2",
                 "--obstacles", str(extra), "--max-time", "400", "--no-figures", "--quiet",
                 "--out", str(out2)]) == 0  # fmt: skip
    pid2 = json.loads((out2 / "metrics.json").read_text())["controllers"]["pid"]
    assert pid2["collisions"] == 0 and pid2["collision_rate"] == 0.0
    runs = pid2["runs"].values()
    assert pid2["min_clearance_m"] == min(r["min_clearance_m"] for r in runs)
