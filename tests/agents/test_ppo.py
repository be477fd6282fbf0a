"""PPO: GAE, the clipped objective, the running normaliser and the folded actor against
hand and NumPy computations."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.ppo import (
    PPO,
    RunningStats,
    clipped_surrogate,
    fold_normaliser,
    gae,
    standardise,
    stats_merge,
)
from auvpf.mlp import forward
from auvpf.training.config import ConfigError, load_config
from auvpf.training.logs import actor_layers


def test_gae_of_a_three_step_rollout_with_a_terminal_by_hand():
    # gamma 0.9, lambda 0.8; the episode ends at step 1, step 2 starts a new one
    reward = jnp.array([[1.0], [2.0], [3.0]])
    value = jnp.array([[0.5], [1.0], [1.5]])
    done = jnp.array([[0.0], [1.0], [0.0]])
    adv, ret = gae(reward, value, done, jnp.array([2.0]), 0.9, 0.8)
    # d2 = 3 + 0.9 * 2.0 - 1.5 = 3.3;  d1 = 2 - 1.0 = 1.0 (no bootstrap past the end)
    # d0 = 1 + 0.9 * 1.0 - 0.5 = 1.4;  A0 = 1.4 + 0.9 * 0.8 * A1 = 2.12
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [2.12, 1.0, 3.3], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret)[:, 0], [2.62, 2.0, 4.8], rtol=1e-6)


def test_gae_with_lambda_one_and_no_end_is_the_discounted_return_minus_value():
    rng = np.random.default_rng(0)
    r, v = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    last = rng.normal(size=2)
    adv, _ = gae(jnp.asarray(r), jnp.asarray(v), jnp.zeros((5, 2)), jnp.asarray(last), 0.9, 1.0)
    g = last.copy()
    want = np.zeros_like(r)
    for t in range(4, -1, -1):
        g = r[t] + 0.9 * g
        want[t] = g - v[t]
    np.testing.assert_allclose(np.asarray(adv), want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    ("ratio", "adv", "value", "grad"),
    [
        (1.1, 2.0, 1.1 * 2.0, 1.1 * 2.0),  # inside the clip: rho A, d/dlog rho = rho A
        (1.5, 2.0, 1.2 * 2.0, 0.0),  # above 1 + eps with A > 0: clipped, no gradient
        (0.5, 2.0, 0.5 * 2.0, 0.5 * 2.0),  # below 1 - eps with A > 0: the min keeps rho A
        (0.5, -2.0, 0.8 * -2.0, 0.0),  # below 1 - eps with A < 0: clipped, no gradient
        (1.5, -2.0, 1.5 * -2.0, 1.5 * -2.0),  # above 1 + eps with A < 0: rho A kept
    ],
)
def test_clipped_surrogate_value_and_gradient(ratio, adv, value, grad):
    f = lambda lr: clipped_surrogate(lr, jnp.array([adv]), 0.2)  # noqa: E731
    lr = jnp.log(jnp.array([ratio]))
    assert float(f(lr)) == pytest.approx(value, rel=1e-5)
    assert float(jax.grad(f)(lr)[0]) == pytest.approx(grad, abs=1e-5)


def test_running_stats_merge_batches_as_numpy_over_all_rows():
    rng = np.random.default_rng(3)
    batches = [rng.normal(2.0, 3.0, (n, 4)) for n in (1, 7, 50, 3)]
    s = RunningStats(jnp.zeros(4), jnp.ones(4), jnp.float32(0.0))
    for b in batches:
        s = stats_merge(s, jnp.asarray(b, jnp.float32))
    rows = np.concatenate(batches)
    np.testing.assert_allclose(np.asarray(s.mean), rows.mean(axis=0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(s.var), rows.var(axis=0), rtol=1e-4)
    assert float(s.count) == len(rows)


def test_folded_actor_equals_standardise_then_forward():
    cfg = dataclasses.replace(load_config("ppo").agent, actor_hidden=(8, 6))
    agent = PPO(cfg, 10, 3)
    state = agent.init(jax.random.PRNGKey(0), 4)
    rng = np.random.default_rng(1)
    data = jnp.asarray(rng.normal(0.5, 2.0, (200, 10)), jnp.float32)
    state = state._replace(obs_norm=stats_merge(state.obs_norm, data))
    obs = rng.normal(0.5, 2.0, (9, 10)).astype(np.float32)
    want = np.asarray(agent.mean(state.actor, standardise(state.obs_norm, jnp.asarray(obs))))
    folded = state.policy_layers()
    np.testing.assert_allclose(forward(folded, obs), want, rtol=1e-5, atol=1e-5)
    # before any data the normaliser is the identity and the actor ships as it is
    fresh = agent.init(jax.random.PRNGKey(0), 4)
    for (w, b), (w0, b0) in zip(fresh.policy_layers(), actor_layers(fresh.actor), strict=True):
        np.testing.assert_array_equal(w, w0)
        np.testing.assert_array_equal(b, b0)
    # fold_normaliser is the same affine change of the first layer
    layers = [(np.eye(2), np.zeros(2))]
    ((w, b),) = fold_normaliser(layers, np.array([1.0, -2.0]), np.array([4.0, 0.25]))
    np.testing.assert_allclose(np.array([3.0, -1.0]) @ w + b, [1.0, 2.0], rtol=1e-6)


def test_update_lowers_the_value_loss_on_a_fixed_rollout():
    from auvpf.agents.ppo import Minibatch

    cfg = dataclasses.replace(load_config("ppo").agent, actor_hidden=(8,), critic_hidden=(8,),
                              critic_lr=1e-2, n_epochs=20, n_minibatches=2)  # fmt: skip
    agent = PPO(cfg, 4, 3)
    state = agent.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(64, 4)), jnp.float32)
    data = Minibatch(obs=obs, next_obs=obs, action=jnp.zeros((64, 3)),
                     log_prob=jnp.zeros(64), adv=jnp.asarray(rng.normal(size=64), jnp.float32),
                     ret=obs[:, 0] * 2.0)  # fmt: skip
    v0 = float(jnp.mean((agent.value(state.critic, obs) - data.ret) ** 2))
    state, _, _ = jax.jit(agent.update)(state, data, jax.random.PRNGKey(1))
    v1 = float(jnp.mean((agent.value(state.critic, obs) - data.ret) ** 2))
    assert v1 < 0.5 * v0
    assert int(state.n_updates) == 1


def test_ppo_config_refuses_partial_minibatches_and_replay_options():
    with pytest.raises(ConfigError, match="n_minibatches = 3 must divide"):
        load_config("ppo", overrides={"agent": {"n_minibatches": 3, "rollout_steps": 64}})
    with pytest.raises(ConfigError, match=r"agent\.n_step = 3: PPO"):
        load_config("ppo", overrides={"agent": {"n_step": 3}})
    with pytest.raises(ConfigError, match=r"agent\.gae_lambda = 1\.5 is out of range"):
        load_config("ppo", overrides={"agent": {"gae_lambda": 1.5}})
