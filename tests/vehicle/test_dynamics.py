"""Analytic checks of the 5-DOF dynamics, kinematics and RK4 (docs/model.md)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.vehicle import eta_dot, load_vehicle, nu_dot, rk4_step
from auvpf.vehicle.dynamics import current_in_body

jax.config.update("jax_enable_x64", False)
P = load_vehicle("remus100")


def simulate(tau, seconds, nu0=(0.0, 0.0, 0.0, 0.0, 0.0), eta0=(0.0,) * 5, p=P, current=None,
             dt=0.1):  # fmt: skip
    """Run RK4 with constant tau inside one jitted lax.scan; returns (T, 10) [eta, nu]."""
    cur = None if current is None else jnp.asarray(current, jnp.float32)

    @jax.jit
    def run(eta, nu):
        def body(c, _):
            e, n = rk4_step(c[0], c[1], jnp.asarray(tau, jnp.float32), p, dt, cur)
            return (e, n), jnp.concatenate([e, n])

        return jax.lax.scan(body, (eta, nu), None, length=int(round(seconds / dt)))[1]

    return np.asarray(run(jnp.asarray(eta0, jnp.float32), jnp.asarray(nu0, jnp.float32)))


def test_steady_surge_speed_is_root_of_thrust_equals_drag():
    tr = simulate([2.6, 0.0, 0.0], 200.0)
    u_expected = np.sqrt(2.6 / -P.X_uu)  # tau_u + X_u|u| u|u| = 0
    assert tr[-1, 5] == pytest.approx(u_expected, rel=1e-3)
    tr = simulate([10.0, 0.0, 0.0], 200.0)
    assert tr[-1, 5] == pytest.approx(np.sqrt(10.0 / 1.62), rel=1e-3)
    assert 2.4 < tr[-1, 5] < 2.6  # docs/model.md: full thrust gives u ~ 2.5 m/s


def test_neutral_vehicle_at_rest_stays_at_rest():
    tr = simulate([0.0, 0.0, 0.0], 60.0, eta0=(1.0, 2.0, 30.0, 0.0, 0.5))
    np.testing.assert_allclose(tr[-1], [1.0, 2.0, 30.0, 0.0, 0.5, 0, 0, 0, 0, 0], atol=1e-6)


def test_pitch_restoring_moment_returns_theta_toward_zero():
    acc = nu_dot(jnp.array([0, 0, 0, 0.3, 0.0]), jnp.zeros(5), jnp.zeros(3), P)
    assert float(acc[3]) < 0  # nose up -> pitched down
    acc = nu_dot(jnp.array([0, 0, 0, -0.3, 0.0]), jnp.zeros(5), jnp.zeros(3), P)
    assert float(acc[3]) > 0
    tr = simulate([0.0, 0.0, 0.0], 120.0, eta0=(0, 0, 0, 0.3, 0))
    assert abs(tr[-1, 3]) < 0.05 and np.max(np.abs(tr[:, 3])) <= 0.3 + 1e-6


def test_mirrored_torques_give_mirrored_motion():
    a = simulate([5.0, 1.5, 2.0], 40.0)
    b = simulate([5.0, 1.5, -2.0], 40.0)
    # yaw mirror: y, psi, v, r change sign; x, z, theta, u, w, q do not
    sign = np.array([1, -1, 1, 1, -1, 1, -1, 1, 1, -1])
    np.testing.assert_allclose(b, a * sign, atol=2e-4)


def test_kinematics_move_the_vehicle_along_heading_and_pitch():
    th, ps = 0.2, 0.7
    d = np.asarray(eta_dot(jnp.array([0, 0, 0, th, ps]), jnp.array([1.5, 0, 0, 0, 0])))
    np.testing.assert_allclose(
        d, [1.5 * np.cos(ps) * np.cos(th), 1.5 * np.sin(ps) * np.cos(th), -1.5 * np.sin(th), 0, 0],
        rtol=1e-6, atol=1e-7,
    )  # fmt: skip
    # nose up with z down: the vehicle climbs (z decreases); psi' = r / cos(theta)
    d = np.asarray(eta_dot(jnp.array([0, 0, 0, 0.5, 0]), jnp.array([0, 0, 0, 0.1, 0.2])))
    assert d[3] == pytest.approx(0.1) and d[4] == pytest.approx(0.2 / np.cos(0.5))


def test_rk4_error_shrinks_at_fourth_order():
    jax.config.update("jax_enable_x64", True)
    try:
        p = P
        # a smooth case (|.| terms are not differentiable where a velocity changes sign):
        # accelerating surge, with pitch restoring coupling heave and pitch
        nu0 = jnp.array([1.5, 0.0, 0.0, 0.0, 0.0], jnp.float64)
        eta0 = jnp.array([0, 0, 10, 0.1, 0.3], jnp.float64)
        tau = jnp.array([6.0, 0.0, 0.0], jnp.float64)
        step = jax.jit(lambda e, n, dt: rk4_step(e, n, tau, p, dt))

        def final(dt, t_end=2.0):
            e, n = eta0, nu0
            for _ in range(int(round(t_end / dt))):
                e, n = step(e, n, dt)
            return np.concatenate([np.asarray(e), np.asarray(n)])

        ref = final(0.002)
        errs = [np.max(np.abs(final(dt) - ref)) for dt in (0.2, 0.1, 0.05)]
        ratios = [errs[0] / errs[1], errs[1] / errs[2]]
        assert all(12.0 < r < 20.0 for r in ratios), (errs, ratios)  # 2^4 = 16
    finally:
        jax.config.update("jax_enable_x64", False)


def test_turn_radius_matches_spec_anchor():
    tr = simulate([2.6, 0.0, 2.0], 300.0)
    xy = tr[-600:, :2]
    centre = xy.mean(axis=0)
    radius = np.linalg.norm(xy - centre, axis=1).mean()
    assert radius == pytest.approx(6.0, rel=0.10)  # docs/model.md: ~6 m


def test_pitch_under_constant_torque_matches_static_balance_and_spec_peak():
    tr = simulate([2.6, 2.0, 0.0], 600.0)
    theta = tr[-3000:, 3]
    # the time-mean balances tau_q against the restoring moment z_g W sin(theta)
    balance = np.degrees(np.arcsin(2.0 / (P.z_g * P.weight)))
    assert np.degrees(theta.mean()) == pytest.approx(balance, rel=0.05)
    # the pitch does not settle: it oscillates; docs/model.md's "~26 deg" is its peak
    assert np.degrees(theta.max()) == pytest.approx(26.0, rel=0.10)


def test_yaw_is_slightly_unstable_for_the_bare_hull():
    tr = simulate([2.6, 0.0, 0.0], 300.0, nu0=(1.27, 0, 0, 0, 0.05))
    assert abs(tr[-1, 9]) > 0.05  # the disturbance grows into a turn


def test_passive_vehicle_drifts_with_the_current():
    current = np.array([0.3, -0.2, 0.05])
    eta0 = (0.0, 0.0, 20.0, 0.1, 0.4)
    # moving with the water: no relative velocity, no force, exact drift at V_c
    nu_c = np.asarray(current_in_body(jnp.asarray(eta0), jnp.asarray(current)))
    tr = simulate([0.0, 0.0, 0.0], 100.0, nu0=(*nu_c, 0.0, 0.0), eta0=eta0, current=current)
    np.testing.assert_allclose(tr[-1, :3], np.array(eta0[:3]) + 100.0 * current, atol=2e-3)
    # from rest, quadratic drag drags the vehicle up to the current's velocity
    tr = simulate([0.0, 0.0, 0.0], 300.0, eta0=eta0, current=current)
    ground = np.diff(tr[:, :3], axis=0) / 0.1
    along = ground @ current / (current @ current)
    assert along[0] < 0.5 and along[0] < along[10] < along[100]
    assert 0.85 < along[-1] < 1.15


def test_dynamics_batch_over_leading_dimensions_and_vmap():
    eta = jnp.zeros((4, 5))
    nu = jnp.tile(jnp.array([1.0, 0, 0, 0, 0.1]), (4, 1))
    tau = jnp.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 1, 0], [4.0, 0, -1]])
    batched = rk4_step(eta, nu, tau, P, 0.1)
    vmapped = jax.vmap(lambda e, n, t: rk4_step(e, n, t, P, 0.1))(eta, nu, tau)
    single = rk4_step(eta[2], nu[2], tau[2], P, 0.1)
    np.testing.assert_allclose(batched[0], vmapped[0], atol=1e-6)
    np.testing.assert_allclose(batched[1][2], single[1], atol=1e-6)
