"""The actuator chain of a step, by hand: the action-to-torque map of eq. (12) and the
first-order filter of eq. (13), ``τ = (1 - α) τ_prev + α τ_cmd`` with ``α = Δt / (T_f +
Δt)``, on τ_q and τ_r (and τ_u only with ``filter_surge``)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import TaskConfig, make_core

WP = np.array([[0.0, 0.0, 20.0], [200.0, 0.0, 20.0]])


def test_alpha_is_dt_over_the_time_constant_plus_dt():
    assert TaskConfig().filter_alpha == pytest.approx(0.1 / (0.2 + 0.1))  # T_f = 0.2 s
    assert TaskConfig(dt=0.05, filter_time_constant=0.45).filter_alpha == pytest.approx(0.1)
    assert TaskConfig(filter_time_constant=0.0).filter_alpha == 1.0  # off: the command


def test_actions_map_affinely_onto_the_torque_limits_and_are_clipped():
    core = make_core("fixed", TaskConfig(), waypoints=WP)
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    a = jnp.array([-1.0, 0.5, 0.0])
    want = lo + 0.5 * (np.asarray(a) + 1.0) * (hi - lo)
    np.testing.assert_allclose(core.action_to_tau(a), want, rtol=1e-6)
    np.testing.assert_allclose(core.action_to_tau(jnp.array([1.0, 1.0, 1.0])), hi, rtol=1e-6)
    np.testing.assert_allclose(core.action_to_tau(jnp.array([3.0, -2.0, 1.5])),
                               [hi[0], lo[1], hi[2]], rtol=1e-6)  # fmt: skip
    assert lo[1] < 0 < hi[1]  # and the limits are a real range (docs/model.md)


@pytest.mark.parametrize("surge", [False, True])
def test_the_filter_is_first_order_on_the_filtered_channels(surge):
    cfg = TaskConfig(dt=0.1, filter_time_constant=0.3, filter_surge=surge)  # α = 0.25
    core = make_core("fixed", cfg, waypoints=WP)
    prev, cmd = jnp.array([2.0, -1.0, 4.0]), jnp.array([6.0, 3.0, -4.0])
    got = np.asarray(core.filter_tau(prev, cmd))
    q_r = [0.75 * -1.0 + 0.25 * 3.0, 0.75 * 4.0 + 0.25 * -4.0]  # 0.0 and 2.0
    u = 0.75 * 2.0 + 0.25 * 6.0 if surge else 6.0  # unfiltered: the command
    np.testing.assert_allclose(got, [u, *q_r], rtol=1e-6, atol=1e-7)
    # the filter off (T_f = 0): the command on every channel
    off = make_core("fixed", TaskConfig(filter_time_constant=0.0, filter_surge=surge),
                    waypoints=WP)  # fmt: skip
    np.testing.assert_allclose(off.filter_tau(prev, cmd), cmd, rtol=1e-6)
