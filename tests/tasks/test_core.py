"""The pure env core: resets, action map and filter, reward terms, episode end."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import ConfigError, TaskConfig, from_mapping, make_core

KEY = jax.random.key(0)


def test_part1_reset_draws_within_table_2_ranges():
    core = make_core("attitude")
    s, obs = jax.vmap(core.reset)(jax.random.split(KEY, 2000))
    psi, theta, u = np.asarray(s.eta[:, 4]), np.asarray(s.eta[:, 3]), np.asarray(s.nu[:, 0])
    assert psi.min() >= -np.pi and psi.max() <= np.pi and np.ptp(psi) > 6.0
    assert np.abs(theta).max() <= np.pi / 12 + 1e-6 and np.ptp(theta) > 0.45
    assert u.min() >= 0 and u.max() <= 1
    u_d = np.asarray(s.u_d)
    assert u_d.min() >= 1.0 and u_d.max() <= 1.5
    assert np.abs(np.asarray(s.theta_target)).max() <= np.pi / 12 + 1e-6
    np.testing.assert_allclose(np.asarray(s.nu[:, 1:]), 0.0)
    assert obs.shape == (2000, 10) and obs.dtype == jnp.float32


def test_part2_reset_draws_the_two_waypoint_path_of_table_2():
    core = make_core("path")
    s, _ = jax.vmap(core.reset)(jax.random.split(KEY, 1000))
    wp = np.asarray(s.waypoints)
    np.testing.assert_array_equal(wp[:, :, 0], np.tile([0.0, 250.0, 500.0], (1000, 1)))
    assert wp[:, :, 1].min() >= 0 and wp[:, :, 1].max() <= 250 and np.ptp(wp[:, :, 1]) > 240
    assert wp[:, :, 2].min() >= 0 and wp[:, :, 2].max() <= 50
    np.testing.assert_allclose(np.asarray(s.eta[:, :3]), wp[:, 0])  # starts at P0


def test_paper_reset_is_table_3():
    core = make_core("paper", TaskConfig(max_steps=30_000))
    s, obs = core.reset(KEY)
    np.testing.assert_allclose(np.asarray(s.eta), [200, 0, 80, 0, 0])
    np.testing.assert_allclose(np.asarray(s.nu), [0.2, 0, 0, 0, 0], atol=1e-7)
    assert float(s.u_d) == 1.0
    # the first LOS point lies toward WP1 = (100, 70, 45): heading ~ atan2(70, -100)
    assert float(obs[8]) * np.pi == pytest.approx(np.arctan2(70, -100), abs=0.05)
    assert float(obs[9]) == pytest.approx(0.8 / 2.5)


def test_action_map_and_first_order_filter_eq_13():
    core = make_core("attitude")
    tau = np.asarray(core.action_to_tau(jnp.array([-1.0, 0.5, -1.0])))
    np.testing.assert_allclose(tau, [0.0, 2.5, -5.0])
    s, _ = core.reset(KEY)
    alpha = 0.1 / (0.2 + 0.1)
    s1, *_ = core.step(s, jnp.array([1.0, 1.0, -0.5]))
    np.testing.assert_allclose(np.asarray(s1.tau), [10.0, alpha * 5.0, alpha * -2.5], rtol=1e-5)
    s2, *_ = core.step(s1, jnp.array([1.0, 1.0, -0.5]))
    q2 = (1 - alpha) * alpha * 5.0 + alpha * 5.0
    assert float(s2.tau[1]) == pytest.approx(q2, rel=1e-5)
    unfiltered = make_core("attitude", TaskConfig(filter_time_constant=0.0))
    s1, *_ = unfiltered.step(s, jnp.array([0.0, 1.0, -0.5]))
    np.testing.assert_allclose(np.asarray(s1.tau), [5.0, 5.0, -2.5], rtol=1e-6)


def test_reward_terms_match_eqs_14_to_16_by_hand():
    core = make_core("attitude")
    s, _ = core.reset(KEY)
    s1, obs, reward, term, trunc, info = core.step(s, jnp.array([0.2, 0.6, -0.4]))
    th_e, ps_e, u_e = (float(info[k]) for k in ("theta_e", "psi_e", "u_e"))
    r_pf = -(3 * (abs(th_e) + abs(ps_e) + abs(u_e)) + 10 * np.arctan(th_e**2)
             + 10 * np.arctan(ps_e**2) + 30 * np.arctan(u_e**2))  # fmt: skip
    tq, tr = float(s1.tau[1]) / 5.0, float(s1.tau[2]) / 5.0  # previous tau was 0
    r_s = -0.1 * (abs(tq) + abs(tq / 0.1)) - 0.1 * (abs(tr) + abs(tr / 0.1))
    terms = info["reward_terms"]
    assert float(terms["path_following"]) == pytest.approx(r_pf, rel=1e-5)
    assert float(terms["smoothing"]) == pytest.approx(r_s, rel=1e-5)
    assert float(reward) == pytest.approx(r_pf + r_s, rel=1e-5)
    # the observation is eq. (8) over the maxima of eq. (11)
    assert float(obs[7]) == pytest.approx(th_e / np.pi, rel=1e-5)
    assert float(obs[9]) == pytest.approx(u_e / 2.5, rel=1e-5)
    assert float(obs[0]) == pytest.approx(float(s1.nu[0]) / 2.5, rel=1e-5)


def test_part1_never_terminates_and_truncates_at_max_steps():
    core = make_core("attitude", TaskConfig(max_steps=5))
    s, _ = core.reset(KEY)
    step = jax.jit(core.step)
    flags = []
    for _ in range(5):
        s, _, _, term, trunc, _ = step(s, jnp.zeros(3))
        flags.append((bool(term), bool(trunc)))
    assert flags == [(False, False)] * 4 + [(False, True)]


def test_reaching_the_last_waypoint_terminates_not_truncates():
    wp = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0]])
    core = make_core("fixed", TaskConfig(max_steps=1), waypoints=wp)
    s, _ = core.reset(KEY, jnp.array([0.0, 0.0, 1.0, 1.0]))
    s = s._replace(eta=s.eta.at[0].set(15.5))  # 4.5 m from the last waypoint after a step
    s, _, _, term, trunc, info = core.step(s, jnp.array([1.0, 0.0, 0.0]))
    assert bool(term) and not bool(trunc) and bool(info["is_success"])


def _p_controller(obs):
    """A proportional law on the observation's errors (test helper only)."""
    th_e, ps_e, u_e = obs[7] * np.pi, obs[8] * np.pi, obs[9] * 2.5
    q, r = obs[3] * 0.5, obs[4] * 0.5
    return jnp.clip(jnp.stack([0.3 + 2 * u_e, 4 * th_e - 4 * q, 2 * ps_e - 4 * r]), -1, 1)


def test_vehicle_descends_toward_a_deeper_waypoint():
    wp = np.array([[0.0, 0.0, 10.0], [150.0, 0.0, 40.0], [300.0, 0.0, 40.0]])
    core = make_core("fixed", TaskConfig(max_steps=4000), waypoints=wp)
    s, obs = core.reset(KEY, jnp.array([0.0, 0.0, 1.0, 1.2]))

    @jax.jit
    def run(s, obs):
        def body(c, _):
            s, obs = c
            s, obs, *_ = core.step(s, _p_controller(obs))
            return (s, obs), s.eta

        return jax.lax.scan(body, (s, obs), None, length=1500)[1]

    eta = np.asarray(run(s, obs))
    z = eta[:, 2]
    assert z[300] > 15.0  # it dives toward the deeper waypoint
    assert np.all(np.diff(z[:800]) > -0.05)  # without climbing back on the way down
    assert abs(z[-1] - 40.0) < 2.0 and eta[-1, 0] > 200


def test_core_steps_a_batch_with_vmap():
    core = make_core("path")
    s, obs = jax.vmap(core.reset)(jax.random.split(KEY, 16))
    s, obs, r, term, trunc, info = jax.jit(jax.vmap(core.step))(s, jnp.zeros((16, 3)))
    assert obs.shape == (16, 10) and r.shape == (16,) and info["eta"].shape == (16, 5)
    single = core.step(jax.tree_util.tree_map(lambda x: x[3], jax.vmap(core.reset)(
        jax.random.split(KEY, 16))[0]), jnp.zeros(3))  # fmt: skip
    np.testing.assert_allclose(np.asarray(obs[3]), np.asarray(single[1]), atol=1e-6)


def test_config_rejects_unknown_keys_and_bad_values():
    with pytest.raises(ConfigError, match="unknown key 'lookahed'"):
        from_mapping({"lookahed": 4.0})
    with pytest.raises(
        ConfigError, match=r"task config: unknown key 'reward\.k4' \(known keys: k_pf"
    ):
        from_mapping({"reward": {"k4": 1.0}})
    with pytest.raises(
        ConfigError, match=r"lookahead = -1\.0 is out of range: must be in \(0, 1000\] m"
    ):
        TaskConfig(lookahead=-1.0)
    cfg = from_mapping({"lookahead": 6.0, "reward": {"k3": 20.0}, "current": [0.1, 0, 0]})
    assert cfg.lookahead == 6.0 and cfg.reward.k3 == 20.0 and cfg.current == (0.1, 0, 0)
