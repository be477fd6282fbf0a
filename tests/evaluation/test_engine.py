"""The rollout engine against the Gymnasium loop (the reference), and its bookkeeping.

Equivalence: the same controllers on the same runs give the same actions,
states and every recorded value over the whole run, and the same metrics as
``compute_metrics`` on the Gymnasium loop's trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.control.functional import functional_controller
from auvpf.control.pid import PidGains, PidPolicy
from auvpf.control.policy import load_policy, save_policy
from auvpf.evaluation.comparison import controller_task
from auvpf.evaluation.engine import plan_groups, row_interval, run_policies
from auvpf.evaluation.metrics import compute_metrics
from auvpf.evaluation.outcomes import _time_column
from auvpf.evaluation.rollout import rollout
from auvpf.evaluation.scenarios import make_scenario
from auvpf.evaluation.signals import STRAIGHT_BIN_M

#: stated tolerances of the straight-leg metric between the engine and compute_metrics
STRAIGHT_TOLERANCE = {"straight_leg_median_error_m": STRAIGHT_BIN_M, "straight_leg_rows": 2}


def reference(policy, scenario):
    """Trajectories and metrics of every run by the Gymnasium loop."""
    env = scenario.make_env(controller_task(policy))
    out = []
    for _, seed, options in scenario.runs:
        tr = rollout(policy, env, seed=seed, options=options)
        out.append((tr, compute_metrics(tr.columns, tr.waypoints)))
    env.close()
    return out


#: recorded track errors are small differences of float32 positions of up to ~1 km (resolution
#: 6e-5 m): a program that orders the same float32 operations differently differs there
_GEOMETRY = ("along_track_error", "horizontal_cross_track_error", "vertical_track_error",
             "path_error")  # fmt: skip


def assert_same_run(lane, ref_traj, ref_metrics):
    tr = lane.trajectory
    assert tr is not None
    assert list(tr.columns) == list(ref_traj.columns)  # same columns, same order
    assert len(tr) == len(ref_traj)
    for col, ref in ref_traj.columns.items():
        atol = 1e-4 if col in _GEOMETRY else 1e-6
        np.testing.assert_allclose(tr[col], ref, rtol=1e-6, atol=atol, err_msg=col)
    np.testing.assert_allclose(tr.waypoints, ref_traj.waypoints, rtol=0, atol=1e-9)
    for key in ("seed", "terminated", "truncated", "failure", "dt", "switch_radius"):
        assert tr.meta[key] == ref_traj.meta[key], key
    assert_same_metrics(lane.metrics, ref_metrics)


def assert_same_metrics(got, ref):
    assert list(got) == list(ref)
    for key, value in ref.items():
        if key in STRAIGHT_TOLERANCE and value is not None:
            # the engine bins the core's float32 path error, compute_metrics its own float64
            # distance: a row may fall on the other side of a bin edge or of the row rule
            assert got[key] == pytest.approx(value, abs=STRAIGHT_TOLERANCE[key]), key
        elif value is None or isinstance(value, bool):
            assert got[key] == value, key
        elif isinstance(value, dict):
            assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
        else:
            assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


@pytest.mark.slow
def test_pid_and_the_shipped_td3_equal_the_gymnasium_loop_on_the_paper_path():
    sc = make_scenario("paper")
    policies = [PidPolicy(), load_policy("td3-paper")]
    lanes = run_policies(sc, policies, keep=[[0], [0]])
    for pol, (lane,) in zip(policies, lanes, strict=True):
        ((tr, m),) = reference(pol, sc)
        assert_same_run(lane, tr, m)
    # the two ends the paper path shows: the PID completes it, the shipped TD3 loses it
    # and chatters (bang-bang: the run amplifies any difference in an action)
    assert lanes[0][0].metrics["completed"] is True
    assert lanes[0][0].metrics["steps"] == 12811
    assert lanes[1][0].metrics["completed"] is False
    assert lanes[1][0].metrics["steps"] == 30000 and lanes[1][0].meta["truncated"] is True
    assert lanes[1][0].metrics["chattering_index"] > 3.0


def test_pid_and_the_shipped_td3_equal_the_gymnasium_loop_on_a_part2_path():
    sc = make_scenario("part2", seeds=1, seed_start=1000)
    policies = [PidPolicy(), load_policy("td3-paper")]
    lanes = run_policies(sc, policies, keep=[[0], [0]])
    for pol, (lane,) in zip(policies, lanes, strict=True):
        ((tr, m),) = reference(pol, sc)
        assert_same_run(lane, tr, m)
        assert lane.metrics["completed"] is True and lane.meta["terminated"] is True


@pytest.fixture
def tau_policy(tmp_path):
    """A tiny random-weight policy that reads the 13-entry ``invariant_tau`` observation."""
    rng = np.random.default_rng(7)
    layers = [(rng.normal(0, 0.4, (13, 16)), rng.normal(0, 0.1, 16)),
              (rng.normal(0, 0.4, (16, 3)), rng.normal(0, 0.1, 3))]  # fmt: skip
    task = {"kind": "path", "config": {"observation": "invariant_tau"}}
    meta = {"algorithm": "td3", "task": task}
    return load_policy(save_policy(tmp_path / "tau" / "policy", layers, meta))


def test_a_13_entry_observation_policy_equals_the_gymnasium_loop_on_a_suite_path(tau_policy):
    sc = make_scenario("suite:val", seeds=2, max_time_s=200.0)
    assert controller_task(tau_policy) == {"observation": "invariant_tau"}
    (lanes,) = run_policies(sc, [tau_policy], keep=[[0, 1]])
    ref = reference(tau_policy, sc)
    for lane, (tr, m) in zip(lanes, ref, strict=True):
        assert_same_run(lane, tr, m)
    # multi-leg paths are padded to the generator's rows; the trajectory holds the valid ones
    core = sc.make_core(controller_task(tau_policy))
    assert core.obs_size == 13 and core.n_waypoints == 9
    assert [len(lane.trajectory.waypoints) for lane in lanes] == [len(r[0].waypoints) for r in ref]
    assert len(ref[0][0].waypoints) < 9 or len(ref[1][0].waypoints) < 9


def test_lanes_that_end_early_leak_nothing_into_the_others(short_path_file):
    """Three starts and two gain sets in one batch, every lane ending at its own step:
    each lane's metrics are those of its own Gymnasium run."""
    sc = make_scenario(short_path_file, seeds=3)
    soft = PidPolicy(PidGains(heading_kp=4.0, heading_kd=4.0))
    batch = run_policies(sc, [PidPolicy(), soft])
    steps = set()
    for pol, lanes in zip((PidPolicy(), soft), batch, strict=True):
        for lane, (tr, m) in zip(lanes, reference(pol, sc), strict=True):
            assert lane.trajectory is None  # not asked for
            assert_same_metrics(lane.metrics, m)
            assert lane.metrics["steps"] == len(tr)
            steps.add(len(tr))
    assert len(steps) == 6  # every lane ends at its own step


def test_a_controller_with_only_predict_runs_in_the_gymnasium_loop():
    class Wrapped:  # not a known controller: the engine cannot run it
        def __init__(self):
            self.pid = PidPolicy()

        def reset(self):
            self.pid.reset()

        def predict(self, obs, deterministic=True):
            return self.pid.predict(obs)

    sc = make_scenario("part2", seeds=1, seed_start=1001)
    assert functional_controller(Wrapped()) is None
    fast, slow = run_policies(sc, [PidPolicy(), Wrapped()], keep=[[], [0]])
    assert slow[0].trajectory is not None and len(slow[0].trajectory) == slow[0].metrics["steps"]
    assert_same_metrics(fast[0].metrics, slow[0].metrics)


def test_a_non_finite_action_is_refused(tmp_path):
    # finite float32 weights (a policy file never holds NaN) whose forward pass
    # overflows: each hidden layer multiplies by 3e38 until it is inf (in float32 or
    # float64), and the output layer takes inf - inf = NaN
    big = 3e38
    hidden = [(np.eye(2) * big, np.zeros(2)) for _ in range(9)]
    layers = [(np.zeros((10, 2)), np.full(2, big)), *hidden,
              (np.array([[big] * 3, [-big] * 3]), np.zeros(3))]  # fmt: skip
    broken = load_policy(save_policy(tmp_path / "nan" / "policy", layers, {"algorithm": "td3"}))
    sc = make_scenario("part2", seeds=1, max_time_s=5.0)
    with pytest.raises(ValueError, match=r"non-finite action on run 0 \(seed 1000\)"):
        run_policies(sc, [broken])


def test_row_interval_is_the_median_row_interval_of_the_time_column():
    t = _time_column(0.1, 30_000)
    assert t[0] == np.float32(0.1) and t[-1] == pytest.approx(3000.0, abs=0.6)
    for rows in (2, 3, 4, 1000, 5121, 12811, 29999, 30_000):
        assert row_interval(0.1, rows, 30_000) == np.median(np.diff(t[:rows])), rows
    assert np.isnan(row_interval(0.1, 1, 30_000))


def test_plan_groups_merges_cheap_controllers_into_the_mlp_group_of_their_core():
    mlp, _ = functional_controller(load_policy("td3-paper"))
    pid, _ = functional_controller(PidPolicy())
    a, b = make_scenario("part2").make_core(), make_scenario("paper").make_core()
    # three MLP members and one PID on 100 runs: the PID's 100 lanes ride along
    groups = plan_groups([(a, mlp), (a, mlp), (a, mlp), (a, pid), (b, pid)], 100)
    assert [(g[0] is a, g[1], g[2]) for g in groups] == [
        (True, (mlp, pid), [0, 1, 2, 3]),
        (False, (pid,), [4]),
    ]
    # as many PID lanes as MLP lanes: a group of their own
    assert [g[1] for g in plan_groups([(a, mlp), (a, pid)], 100)] == [(mlp,), (pid,)]
    assert [g[1] for g in plan_groups([(a, mlp), (a, pid)], 1)] == [(mlp, pid)]


@pytest.mark.slow  # 53 s on one core: four controllers and their eight Gymnasium runs
def test_tasks_that_differ_in_switching_and_speed_schedule_share_one_group():
    """pid and pid-slow (switching by passing, the speed schedule), td3-residual and
    ddpg-residual (its schedule and passing): two groups of lane-guidance cores, not four,
    and every lane is its own task's run in the Gymnasium loop."""
    from auvpf.evaluation.comparison import resolve_policy

    sc = make_scenario("suite:val", seeds=2, max_time_s=150.0)
    names = ["pid", "pid-slow", "td3-residual", "ddpg-residual"]
    policies = [resolve_policy(n) for n in names]
    tasks = [controller_task(p) for p in policies]
    assert tasks[1]["waypoint_switching"] == "passing" and tasks[1]["turn_speed"] == 0.5
    assert tasks[3]["turn_preview"] == 20.0 and "turn_speed" not in tasks[2]
    lines = []
    lanes = run_policies(sc, policies, keep=[[0, 1]] * 4, log=lines.append)
    starts = [line for line in lines if "controller(s) x" in line]
    assert len(starts) == 2, starts
    for pol, runs in zip(policies, lanes, strict=True):
        for lane, (tr, m) in zip(runs, reference(pol, sc), strict=True):
            assert_same_run(lane, tr, m)
    # the schedule slows pid-slow down: in the same time it travels less far than pid
    for slow, plain in zip(lanes[1], lanes[0], strict=True):
        assert slow.metrics["distance_travelled_m"] < plain.metrics["distance_travelled_m"]


def test_merge_lanes_moves_only_cores_that_share_a_lane_core():
    from auvpf.evaluation.engine import merge_lanes
    from auvpf.tasks.core import lane_core, lane_vector

    mlp, _ = functional_controller(load_policy("td3-paper"))
    sc = make_scenario("part2")
    a, b = sc.make_core(), sc.make_core({"turn_speed": 0.6, "waypoint_switching": "passing"})
    c = sc.make_core({"observation": "invariant", "theta_d_max": 0.5})
    entries, lanes = merge_lanes([(a, mlp), (b, mlp), (c, mlp), (a, mlp)])
    assert lane_core(a) == lane_core(b) != lane_core(c)
    assert [e[0] for e in entries] == [lane_core(a), lane_core(a), c, lane_core(a)]
    assert lanes[2] is None
    np.testing.assert_array_equal(lanes[0], [0.0, 0.0, 1.0, 0.0])
    # 1 - turn_speed taken in float64, as the core's own constant (not 1 - float32(0.6))
    np.testing.assert_array_equal(lanes[1], np.float32([1.0, 1.0 - 0.6, 1.0, 0.0]))
    np.testing.assert_array_equal(lanes[3], lane_vector(a.config))
    # one core alone is left as it is
    assert merge_lanes([(a, mlp), (a, mlp)]) == ([(a, mlp), (a, mlp)], [None, None])


@pytest.mark.parametrize("spec", ["paper", "part2", "suite:val", "FILE"])
def test_a_scenarios_core_is_its_environments_core(spec, short_path_file):
    sc = make_scenario(short_path_file if spec == "FILE" else spec, current=(0.1, 0.0, 0.0))
    for task in ({}, {"observation": "invariant", "theta_d_max": 0.5}):
        env = sc.make_env(task)
        assert sc.make_core(task) == env.unwrapped.core
        env.close()


@pytest.mark.slow
def test_float32_lanes_give_the_float64_metrics_within_the_stated_tolerance():
    """The fast path's stated closed-loop tolerance (docs/evaluation.md, Precision): the
    same runs completed, and each run's 3D RMS within 2 % of the float64 run's (0.5 %
    measured on these policies); a run is no longer the same to the bit."""
    sc = make_scenario("part2", seeds=4, seed_start=1000, max_time_s=400.0)
    policies = [load_policy("td3"), load_policy("td3-residual"), PidPolicy()]
    exact = run_policies(sc, policies, spectral=False)
    fast = run_policies(sc, policies, spectral=False, precision="float32")
    differs = 0
    for a_runs, b_runs in zip(exact, fast, strict=True):
        for a, b in zip(a_runs, b_runs, strict=True):
            assert a.metrics["completed"] == b.metrics["completed"]
            rms = a.metrics["path_error_rms_m"]
            assert b.metrics["path_error_rms_m"] == pytest.approx(rms, rel=0.02)
            differs += b.metrics["path_error_rms_m"] != rms
    # the PID runs in float64 either way: its runs are the float64 runs (within the
    # equivalence tests' 1e-6: the two calls compile different programs around it)
    for a, b in zip(exact[2], fast[2], strict=True):
        assert b.metrics["path_error_rms_m"] == pytest.approx(a.metrics["path_error_rms_m"],
                                                              rel=1e-6)  # fmt: skip
    assert differs > 0
    with pytest.raises(ValueError, match="precision 'half' is not known"):
        run_policies(sc, policies, precision="half")
