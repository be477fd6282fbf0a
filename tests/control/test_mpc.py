"""The MPC (``mpc``): its planning model, its runs in the engine, its options and its name."""

from __future__ import annotations

import dataclasses
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.control.functional import functional_controller
from auvpf.control.mpc import MpcConfig, MpcPolicy, load_mpc, model_step, rollout_cost
from auvpf.control.pid import PidPolicy
from auvpf.evaluation.controllers import parse_named_policy, resolve_controller, resolve_policy
from auvpf.evaluation.engine import plan_groups, run_policies
from auvpf.evaluation.rollout import rollout
from auvpf.evaluation.scenarios import make_scenario
from auvpf.tasks import TaskConfig, make_core

#: a cheap MPC for the closed-loop tests (the defaults cost ~4 ms a step)
SMALL = MpcConfig(horizon_s=4.0, knot_s=1.0, samples=8)


@pytest.fixture
def short_path_file(tmp_path):
    """A three-point CSV path (about 100 m) with a descent and a 90 degree turn."""
    p = tmp_path / "short.csv"
    p.write_text("x,y,z\n0,0,20\n60,0,26\n60,40,26\n")
    return p


def test_the_planners_step_is_the_cores_step_with_a_current_and_a_waypoint_switch():
    # the same model: 300 steps under random actions, through a switch at the first waypoint
    cfg = TaskConfig(current=(0.2, -0.1, 0.0), max_steps=1000)
    core = make_core("fixed", cfg, waypoints=[[0, 0, 20], [20, 0, 22], [20, 60, 22]])
    s, _ = core.reset(jax.random.key(3), jnp.asarray([0.0, 0.0, 1.0, 1.0]))
    actions = jax.random.uniform(jax.random.key(4), (300, 3), minval=-1.0, maxval=1.0)

    @jax.jit
    def both(s):
        def body(c, a):
            ref, mine = c
            return (core.step(ref, a)[0], model_step(core, mine, a)[0]), None

        return jax.lax.scan(body, (s, s), actions)[0]

    s, mine = both(s)
    assert int(s.segment) == 1  # the switch happened, in both
    # stated tolerance: float32 rounding of two separately compiled programs over 300 steps
    for name in ("eta", "nu", "tau", "time"):
        np.testing.assert_allclose(getattr(mine, name), getattr(s, name), rtol=1e-5, atol=1e-4,
                                   err_msg=name)  # fmt: skip
    assert int(mine.segment) == int(s.segment) and int(mine.steps) == int(s.steps)


def test_the_rollout_cost_of_the_plain_pid_on_the_path_is_the_path_left():
    # on the line, heading along it, at the desired speed: (almost) no path error, so the
    # cost is the path length left at the horizon's end, 10 m nearer after 10 s at 1 m/s
    core = make_core("fixed", TaskConfig(), waypoints=[[0, 0, 20], [500, 0, 20]])
    s, _ = core.reset(jax.random.key(0), jnp.asarray([0.0, 0.0, 1.0, 1.0]))
    cfg = dataclasses.replace(MpcConfig(), w_speed=0.0, w_smooth=0.0, horizon_s=10.0)
    off = jnp.zeros((2, 100, 3)).at[1, :, 2].set(0.5)  # the plain PID; a yaw offset of 0.5
    costs = jax.jit(jax.vmap(lambda o: rollout_cost(core, cfg, s, jnp.zeros(3), o)))(off)
    assert float(costs[0]) == pytest.approx(500.0 - 10.0, abs=0.5)
    assert float(costs[1]) > float(costs[0]) + 1.0  # steering off the line costs more


def run_mpc(spec, policies, **kw):
    return run_policies(make_scenario(str(spec), max_time_s=kw.pop("max_time_s", 400.0)),
                        policies, **kw)  # fmt: skip


@pytest.mark.slow
def test_on_a_straight_line_started_on_the_path_it_holds_the_path(tmp_path):
    line = tmp_path / "line.csv"
    line.write_text("x,y,z\n0,0,20\n120,0,20\n")
    (lane,) = run_mpc(line, [MpcPolicy(SMALL)])[0]
    m = lane.metrics
    assert m["completed"]
    assert m["path_error_rms_m"] < 0.02  # [m]
    assert m["completion_time_s"] < 125.0  # [s] 115 m at about 1 m/s after the start at 0.2


@pytest.mark.slow
def test_same_seed_same_run_and_another_seed_another_run(short_path_file):
    a = MpcPolicy(SMALL)
    b = MpcPolicy(dataclasses.replace(SMALL, seed=7))
    first = run_mpc(short_path_file, [a, b], max_time_s=40.0)
    again = run_mpc(short_path_file, [MpcPolicy(SMALL)], max_time_s=40.0)
    assert first[0][0].metrics == again[0][0].metrics
    assert first[0][0].metrics["chattering_index"] != first[1][0].metrics["chattering_index"]


@pytest.mark.slow
def test_without_noise_it_is_the_pid_it_plans_around(short_path_file):
    # zero noise: every candidate is the zero plan, so the action is the PID's own (float32
    # on the true state, where the functional PID is float64 on the observation)
    quiet = dataclasses.replace(SMALL, noise_surge=0.0, noise_pitch=0.0, noise_yaw=0.0)
    mpc, pid = run_mpc(short_path_file, [MpcPolicy(quiet), PidPolicy()])
    m, p = mpc[0].metrics, pid[0].metrics
    assert m["completed"] and p["completed"]
    assert m["path_error_rms_m"] == pytest.approx(p["path_error_rms_m"], rel=1e-3, abs=1e-4)
    assert m["completion_time_s"] == pytest.approx(p["completion_time_s"], abs=0.21)


@pytest.mark.slow
def test_with_the_defaults_it_is_at_least_as_accurate_as_the_pid_on_a_turn(short_path_file):
    mpc, pid = run_mpc(short_path_file, [MpcPolicy(), PidPolicy()])
    assert mpc[0].metrics["completed"]
    assert mpc[0].metrics["path_error_rms_m"] <= pid[0].metrics["path_error_rms_m"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("samples", 1), ("horizon_s", 0.0), ("temperature", -1.0), ("noise_yaw", float("nan")),
     ("samples", 4.5), ("seed", True)],
)  # fmt: skip
def test_a_wrong_option_is_refused_with_a_one_line_message(field, value):
    with pytest.raises(
        ValueError,
        match=rf"^mpc\.{field} = .* (is out of range: )?must be (an integer |a number )?in \[",
    ) as err:
        MpcConfig(**{field: value})
    assert "\n" not in str(err.value)


def test_a_horizon_that_is_not_whole_steps_or_shorter_than_a_knot_is_refused():
    with pytest.raises(ValueError, match=re.escape("knot_s = 5.0 must be at most horizon_s = 2.0")):
        MpcConfig(horizon_s=2.0, knot_s=5.0)
    with pytest.raises(ValueError, match=re.escape("horizon_s = 2.05 is not a whole number")):
        MpcPolicy(MpcConfig(horizon_s=2.05))


def test_an_options_file_is_read_and_a_wrong_one_names_the_file_and_field(tmp_path):
    good = tmp_path / "mpc.json"
    good.write_text(json.dumps({"samples": 16, "horizon_s": 6.0}))
    pol = resolve_policy(f"mpc:{good}")
    assert isinstance(pol, MpcPolicy)
    assert (pol.config.samples, pol.config.horizon_s, pol.config.knot_s) == (16, 6.0, 1.0)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"sample": 16}))
    with pytest.raises(ValueError, match=re.escape(f"{bad}: unknown key 'mpc.sample'")):
        load_mpc(bad)
    bad.write_text(json.dumps({"samples": 0}))
    with pytest.raises(
        ValueError, match=re.escape(f"{bad}: mpc.samples = 0 is out of range: must be in [2, 4096]")
    ):
        load_mpc(bad)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_mpc(tmp_path / "none.json")


def test_mpc_resolves_by_name():
    assert isinstance(resolve_policy("mpc"), MpcPolicy)
    assert resolve_policy("mpc").config == MpcConfig()
    assert isinstance(resolve_controller("mpc"), MpcPolicy)
    assert parse_named_policy("mpc") == ("mpc", "mpc")
    assert parse_named_policy("bound=mpc") == ("bound", "mpc")
    fn, params = functional_controller(MpcPolicy())
    assert fn.kind == "mpc" and fn.reads_state and params.shape == (0,)


def test_the_gymnasium_loop_refuses_it_with_one_line():
    env = make_scenario("paper").make_env()
    try:
        with pytest.raises(ValueError, match="runs in the evaluation engine only") as err:
            rollout(MpcPolicy(), env, seed=0)
    finally:
        env.close()
    assert "\n" not in str(err.value)


def test_a_pid_never_rides_in_the_mpc_group():
    mpc, _ = functional_controller(MpcPolicy())
    pid, _ = functional_controller(PidPolicy())
    core = make_scenario("paper").make_core()
    assert [g[1] for g in plan_groups([(core, mpc), (core, pid)], 1)] == [(mpc,), (pid,)]
