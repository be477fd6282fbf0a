"""Slowing for turns (``TaskConfig.turn_speed``, ``turn_angle``, ``turn_preview``).

The controller is given ``u_d (1 - (1 - f) ρ)`` instead of the episode's u_d, with the
turn demand ρ of docs/model.md (*Slowing for turns*). The states below are placed by hand
on a path with one 90° turn, so that every error, distance and angle that ρ reads is
known, and the observation's u_e entry is checked against the formula worked by hand.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import ConfigError, TaskConfig, make_core

# a 200 m leg east, then a 90° turn north (flat, 20 m deep)
WP = np.array([[0.0, 0.0, 20.0], [200.0, 0.0, 20.0], [200.0, 200.0, 20.0]])
U_D, U = 1.2, 1.0
U_E_DIVISOR = 2.5  # obs_max.u_e: the paper observation's last entry is u_e / 2.5


def _u_e(cfg, x, y, theta, psi, segment=0):
    """The observation's u_e [m/s] at a hand-placed state (u = 1.0, u_d = 1.2 m/s)."""
    core = make_core("fixed", cfg, waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    s = s._replace(
        eta=jnp.asarray([x, y, 20.0, theta, psi], s.eta.dtype),
        nu=jnp.asarray([U, 0.0, 0.0, 0.0, 0.0], s.nu.dtype),
        u_d=jnp.asarray(U_D, s.u_d.dtype),
        segment=jnp.asarray(segment, s.segment.dtype),
    )
    return float(core.observe(s)[9]) * U_E_DIVISOR


def _want(rho, f=0.6):
    return U_D * (1.0 - (1.0 - f) * rho) - U


@pytest.mark.parametrize(
    ("x", "theta", "psi", "rho"),
    [
        (100.0, 0.0, 0.0, 0.0),  # on the leg, on course: the full speed
        (100.0, 0.0, 0.5, 0.5),  # |ψ_e| = 0.5 rad of χ_0 = 1 rad
        (100.0, -0.3, 0.1, 0.3),  # |θ_e| = 0.3 > |ψ_e| = 0.1: the larger error counts
        (100.0, 0.0, 2.0, 1.0),  # beyond χ_0: the demand saturates at 1
    ],
)
def test_the_demand_reads_the_larger_guidance_error(x, theta, psi, rho):
    cfg = TaskConfig(turn_speed=0.6, turn_angle=1.0)
    # on the first leg (y = 0, z = 20) LOS asks for ψ_d = 0, θ_d = 0: ψ_e = -ψ, θ_e = -θ
    assert _u_e(cfg, x, 0.0, theta, psi) == pytest.approx(_want(rho), abs=1e-5)


def test_the_preview_ramps_in_the_next_turn_before_the_waypoint():
    cfg = TaskConfig(turn_speed=0.6, turn_angle=1.0, turn_preview=40.0)
    # 10 m before the 90° turn, on course: ρ = (1 - 10/40) · min(1, (π/2)/1) = 0.75
    assert _u_e(cfg, 190.0, 0.0, 0.0, 0.0) == pytest.approx(_want(0.75), abs=1e-5)
    # 30 m before it: 0.25; 50 m before it, beyond D: 0
    assert _u_e(cfg, 170.0, 0.0, 0.0, 0.0) == pytest.approx(_want(0.25), abs=1e-5)
    assert _u_e(cfg, 150.0, 0.0, 0.0, 0.0) == pytest.approx(_want(0.0), abs=1e-5)
    # a wider χ_0 weighs the same turn less: α / χ_0 = (π/2) / 3 at 10 m
    wide = TaskConfig(turn_speed=0.6, turn_angle=3.0, turn_preview=40.0)
    rho = 0.75 * (math.pi / 2) / 3.0
    assert _u_e(wide, 190.0, 0.0, 0.0, 0.0) == pytest.approx(_want(rho), abs=1e-5)
    # the larger of the two demands counts: 0.25 ahead against |ψ_e| = 0.5 now
    assert _u_e(cfg, 170.0, 0.0, 0.0, 0.5) == pytest.approx(_want(0.5), abs=1e-5)


def test_the_demand_ramps_out_over_d_after_the_corner():
    cfg = TaskConfig(turn_speed=0.6, turn_angle=1.0, turn_preview=40.0)
    # on the second leg, 10 m past the corner, on course (ψ = π/2): (1 - 10/40) · 1
    u_e = _u_e(cfg, 200.0, 10.0, 0.0, math.pi / 2, segment=1)
    assert u_e == pytest.approx(_want(0.75), abs=1e-5)
    # just switched, still short of the corner (s < 0): the full demand
    u_e = _u_e(cfg, 200.0, -3.0, 0.0, math.pi / 2, segment=1)
    assert u_e == pytest.approx(_want(1.0), abs=1e-5)


def test_the_last_leg_has_no_turn_ahead():
    cfg = TaskConfig(turn_speed=0.6, turn_angle=1.0, turn_preview=40.0)
    # 10 m before the last waypoint, heading north along the leg: no demand
    u_e = _u_e(cfg, 200.0, 190.0, 0.0, math.pi / 2, segment=1)
    assert u_e == pytest.approx(_want(0.0), abs=1e-5)


def test_no_schedule_and_a_full_fraction_give_the_episodes_speed():
    plain = _u_e(TaskConfig(), 190.0, 0.0, 0.0, 0.7)
    assert plain == pytest.approx(U_D - U, abs=1e-6)
    one = _u_e(TaskConfig(turn_speed=1.0, turn_preview=40.0), 190.0, 0.0, 0.0, 0.7)
    assert one == plain


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"turn_speed": 0.0},
            r"turn_speed = 0\.0 is out of range: must be in \(0, 1\] \(a fraction of u_d",
        ),
        ({"turn_speed": 1.5}, r"turn_speed = 1\.5 is out of range: must be in \(0, 1\]"),
        ({"turn_speed": True}, r"turn_speed = True must be a number in \(0, 1\]"),
        (
            {"turn_speed": 0.6, "turn_angle": 0.0},
            r"turn_angle = 0\.0 is out of range: must be in \(0, 3\.14159\] rad",
        ),
        ({"turn_speed": 0.6, "turn_angle": float("nan")}, r"turn_angle = nan is out of range"),
        (
            {"turn_speed": 0.6, "turn_preview": -1.0},
            r"turn_preview = -1\.0 is out of range: must be in \[0, 1000\] m",
        ),
        ({"turn_angle": 0.5}, r"turn_angle = 0\.5 needs turn_speed"),
        ({"turn_preview": 20.0}, r"turn_preview = 20\.0 needs turn_speed"),
    ],
)
def test_bad_schedules_are_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TaskConfig(**kwargs)


def test_the_schedule_is_a_controller_field_a_pid_file_can_carry(tmp_path):
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.controllers import controller_task
    from auvpf.tasks.config import CONTROLLER_FIELDS

    assert {"turn_speed", "turn_angle", "turn_preview"} <= set(CONTROLLER_FIELDS)
    from auvpf.control.pid import PID_SLOW
    from auvpf.evaluation.controllers import parse_named_policy, resolve_policy

    # the named pid-slow: the tuned gains under the schedule docs/results/controller chose
    assert parse_named_policy("pid-slow") == ("pid-slow", "pid-slow")
    assert controller_task(resolve_policy("pid-slow")) == {
        **PID_SLOW, "waypoint_switching": "passing",
    }  # fmt: skip
    assert controller_task(resolve_policy("pid-slow-sphere")) == PID_SLOW
    assert PID_SLOW == {"turn_speed": 0.5, "turn_angle": 1.0, "turn_preview": 20.0}
    assert resolve_policy("pid-slow").gains == load_pid().gains
    TaskConfig(**PID_SLOW)  # a valid schedule
    # a PID rebuilt for a core (another vehicle's limits) keeps that core's schedule
    from auvpf.control.pid import PidPolicy

    core = make_core("path", TaskConfig(turn_speed=0.6, turn_preview=20.0))
    assert controller_task(PidPolicy.for_core(core)) == {
        "turn_speed": 0.6, "turn_angle": 1.0, "turn_preview": 20.0}  # fmt: skip
    task = {"turn_speed": 0.6, "turn_angle": 1.0, "turn_preview": 20.0}
    path = tmp_path / "slow.json"
    path.write_text(json.dumps({"gains": {"heading_kp": 40.0}, "task": task}))
    pid = load_pid(path)
    assert controller_task(pid) == task
    assert pid.gains.heading_kp == 40.0
    # a tuning result (gains and its record, no task) still loads, with no task settings
    rec = tmp_path / "tuned.json"
    rec.write_text(json.dumps({"gains": {"heading_kp": 40.0}, "cost": 1.0, "history": []}))
    assert controller_task(load_pid(rec)) == {}
    for bad, match in (
        ({"gains": {}, "task": {"residual": 0.3}}, r"slow\.json: task\.residual is not a PID"),
        ({"gains": {}, "task": {"turn_speed": 2.0}}, r"slow\.json: .*turn_speed = 2\.0"),
        ({"gains": {}, "task": [1]}, r"slow\.json: task must be a mapping"),
        ({"heading_kp": 1.0, "task": task}, r"slow\.json: .* holds its gains under 'gains'"),
    ):
        path.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=match):
            load_pid(path)


@pytest.mark.slow
def test_the_engine_runs_the_pid_at_the_scheduled_speed_through_the_turn(tmp_path):
    """The engine steps a PID file's own task: with f = 0.6 the PID slows to about
    0.6 u_d at the 90° corner of a path run at u_d = 1 m/s (the drag-only deceleration
    takes ≈ 10 s, so a 30 m ramp reaches it), and it is back at u_d on the next leg; the
    plain PID stays at u_d throughout. It arrives later."""
    from auvpf.evaluation.comparison import resolve_policy
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario

    path = tmp_path / "turn.csv"
    path.write_text("x,y,z\n0,0,20\n200,0,20\n200,200,20\n")
    slow = tmp_path / "slow.json"
    slow.write_text(json.dumps({"gains": {}, "task": {"turn_speed": 0.6, "turn_preview": 30.0}}))
    sc = make_scenario(path, max_time_s=600.0)
    plain, sched = (ls[0] for ls in run_policies(
        sc, [resolve_policy("pid"), resolve_policy(f"pid:{slow}")], keep=[[0], [0]]))  # fmt: skip
    assert plain.metrics["completed"] and sched.metrics["completed"]
    for lane, low, high in ((plain, 0.95, 1.05), (sched, 0.55, 0.66)):
        c = lane.trajectory.columns
        t, u = np.asarray(c["time"]), np.asarray(c["u"])
        turn = (t > 150.0) & (t < 260.0)  # the corner is reached after ≈ 200 s
        assert low <= u[turn].min() <= high
        assert abs(u[-100:].mean() - 1.0) < 0.03  # the last leg's end: u_d again
    assert sched.metrics["completion_time_s"] > plain.metrics["completion_time_s"] + 5.0
