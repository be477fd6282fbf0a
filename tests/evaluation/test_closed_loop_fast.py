"""A fast closed-loop check (30 s of the paper's test path, 300 steps): the PID and the
shipped ``td3-paper`` policy in the evaluation engine against the Gymnasium loop, step by
step, and the Gymnasium loop's own PID run against laws written out here: the LOS angles
of eqs. (4)-(5) and the errors of eq. (10) from the recorded positions and the path's
geometry, the action-to-torque map of eq. (12) with the first-order filter of eq. (13),
and the classical RK4 step (docs/model.md) integrated by hand from each recorded state.

Stated tolerances (float32 state, values of up to ~100 m): positions 1e-4 m, angles and
speeds 1e-5; the engine and the Gymnasium loop run the same float32 core, so they agree
to the last few float32 digits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvpf.control.pid import PidPolicy
from auvpf.control.policy import load_policy
from auvpf.evaluation.comparison import controller_task
from auvpf.evaluation.engine import run_policies
from auvpf.evaluation.rollout import rollout
from auvpf.evaluation.scenarios import make_scenario
from auvpf.tasks.config import TaskConfig
from auvpf.vehicle.dynamics import THETA_MARGIN, state_derivative

STEPS = 300
ETA, NU = ("x", "y", "z", "theta", "psi"), ("u", "v", "w", "q", "r")
TAU, ACTION = ("tau_u", "tau_q", "tau_r"), ("action_u", "action_q", "action_r")


@pytest.fixture(scope="module")
def runs():
    """The scenario, and per controller (engine trajectory, Gymnasium trajectory)."""
    sc = make_scenario("paper", max_time_s=STEPS * TaskConfig().dt)
    policies = {"pid": PidPolicy(), "td3-paper": load_policy("td3-paper")}
    lanes = run_policies(sc, list(policies.values()), keep=[[0], [0]])
    out = {}
    for (name, pol), (lane,) in zip(policies.items(), lanes, strict=True):
        env = sc.make_env(controller_task(pol))
        ((_, seed, options),) = sc.runs
        out[name] = (lane.trajectory, rollout(pol, env, seed=seed, options=options))
        env.close()
    return sc, out


@pytest.mark.parametrize("name", ["pid", "td3-paper"])
def test_the_engine_is_the_gymnasium_loop_step_by_step(runs, name):
    _, out = runs
    eng, gym = out[name]
    assert len(eng) == len(gym) == STEPS
    for col in (*ETA, *NU, *TAU, *ACTION, "waypoint_index", "reward"):
        atol = 1e-4 if col in ("x", "y", "z") else 1e-5
        np.testing.assert_allclose(eng[col], gym[col], rtol=1e-6, atol=atol, err_msg=col)
    # and it is a run that moves: from 0.25 m/s, speeding up, never above 1.5 m/s for 30 s
    travelled = float(np.hypot(np.diff(gym["x"]), np.diff(gym["y"])).sum())
    assert 10.0 < travelled < 45.0, travelled


def test_the_pid_run_follows_the_los_angles_and_errors_by_hand(runs):
    sc, out = runs
    _, tr = out["pid"]
    wp = np.asarray(tr.waypoints, dtype=float)
    lk = TaskConfig().lookahead
    seg = tr["waypoint_index"].astype(int) - 1  # the targeted waypoint is P_{i+1}
    assert seg.min() >= 0
    pos = np.stack([tr[k] for k in ("x", "y", "z")], axis=1).astype(float)
    p0, p1 = wp[seg], wp[seg + 1]
    t_hat = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1)[:, None]
    s = np.sum((pos - p0) * t_hat, axis=1)
    d = p0 + (s + lk)[:, None] * t_hat - pos  # to the LOS point, Δ ahead of the projection
    psi_d = np.arctan2(d[:, 1], d[:, 0])
    theta_d = np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))  # NED: deeper is nose-down
    np.testing.assert_allclose(tr["psi_d"], psi_d, atol=1e-5)
    np.testing.assert_allclose(tr["theta_d"], theta_d, atol=1e-5)
    wrapped = np.remainder(psi_d - tr["psi"] + math.pi, 2 * math.pi) - math.pi
    np.testing.assert_allclose(tr["psi_e"], wrapped, atol=1e-5)
    np.testing.assert_allclose(tr["theta_e"], theta_d - tr["theta"], atol=1e-5)
    np.testing.assert_allclose(tr["u_e"], tr["u_d"] - tr["u"], atol=1e-5)


def test_the_pid_runs_torques_are_the_filtered_actions_by_hand(runs):
    sc, out = runs
    _, tr = out["pid"]
    core = sc.make_core(controller_task(PidPolicy()))
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    cfg = TaskConfig()
    alpha = cfg.dt / (cfg.filter_time_constant + cfg.dt)  # eq. (13): 0.1 / 0.3
    assert alpha == pytest.approx(1.0 / 3.0) and cfg.filter_surge is False
    a = np.stack([tr[k] for k in ACTION], axis=1).astype(float)
    tau = np.stack([tr[k] for k in TAU], axis=1).astype(float)
    cmd = lo + 0.5 * (np.clip(a, -1.0, 1.0) + 1.0) * (hi - lo)  # eq. (12)
    want = tau.copy()
    want[1:, 0] = cmd[1:, 0]  # surge: unfiltered
    want[1:, 1:] = (1 - alpha) * tau[:-1, 1:] + alpha * cmd[1:, 1:]
    np.testing.assert_allclose(tau[1:], want[1:], rtol=1e-5, atol=1e-5)
    assert np.ptp(tau[:, 2]) > 0.1  # the heading loop acts


def test_the_pid_run_is_the_rk4_step_integrated_by_hand(runs):
    sc, out = runs
    _, tr = out["pid"]
    core = sc.make_core(controller_task(PidPolicy()))
    assert not any(TaskConfig().current) and TaskConfig().substeps == 1  # no current
    h = TaskConfig().dt
    x = np.stack([tr[k] for k in (*ETA, *NU)], axis=1).astype(np.float32)
    tau = np.stack([tr[k] for k in TAU], axis=1).astype(np.float32)

    def f(state, t):
        return np.asarray(state_derivative(np.float32(state), t, core.vehicle), dtype=float)

    for k in range(0, STEPS - 1, 7):  # every 7th step of the run
        x0, t = x[k].astype(float), tau[k + 1]  # the torque applied during step k + 1
        k1 = f(x0, t)
        k2 = f(x0 + 0.5 * h * k1, t)
        k3 = f(x0 + 0.5 * h * k2, t)
        k4 = f(x0 + h * k3, t)
        nxt = x0 + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        lim = math.pi / 2 - THETA_MARGIN
        nxt[3] = min(max(nxt[3], -lim), lim)
        nxt[4] = math.remainder(nxt[4], 2 * math.pi)
        np.testing.assert_allclose(x[k + 1, :3], nxt[:3], atol=1e-4, err_msg=f"step {k + 1}")
        np.testing.assert_allclose(x[k + 1, 3:], nxt[3:], atol=1e-5, err_msg=f"step {k + 1}")
