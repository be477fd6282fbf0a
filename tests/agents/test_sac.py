"""SAC: the squashed Gaussian's log-probability, the temperature's gradient and the soft
critic target against NumPy computations; the written policy is the mean action."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.replay import Batch
from auvpf.agents.sac import LOG_STD_MAX, LOG_STD_MIN, SAC, squashed_log_prob
from auvpf.mlp import forward
from auvpf.training.config import load_config
from auvpf.training.logs import actor_layers

B = 16


def small(**changes) -> SAC:
    cfg = dataclasses.replace(
        load_config("sac").agent, actor_hidden=(8, 6), critic_hidden=(7, 5), **changes
    )
    return SAC(cfg, 10, 3)


def batch(seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    return Batch(
        obs=jnp.asarray(rng.normal(size=(B, 10)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, (B, 3)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=B), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(B, 10)), jnp.float32),
        terminated=jnp.asarray(rng.integers(0, 2, B), jnp.float32),
    )


def np_hidden(actor: dict, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = actor["params"]
    names = sorted(p, key=lambda n: int(n.split("_")[-1]))
    x = np.asarray(x, np.float64)
    for n in names[:-1]:
        x = np.maximum(x @ np.asarray(p[n]["kernel"]) + np.asarray(p[n]["bias"]), 0.0)
    last = p[names[-1]]
    return x, x @ np.asarray(last["kernel"]) + np.asarray(last["bias"])


def np_critics(critic: dict, x: np.ndarray) -> np.ndarray:
    p = critic["params"]["critics"]
    names = sorted(p, key=lambda n: int(n.split("_")[-1]))
    out = []
    for i in range(np.asarray(p[names[0]]["kernel"]).shape[0]):
        h = np.asarray(x, np.float64)
        for j, n in enumerate(names):
            h = h @ np.asarray(p[n]["kernel"][i]) + np.asarray(p[n]["bias"][i])
            if j < len(names) - 1:
                h = np.maximum(h, 0.0)
        out.append(h[:, 0])
    return np.stack(out)


def np_log_prob(u: np.ndarray, mu: np.ndarray, log_std: np.ndarray) -> np.ndarray:
    std = np.exp(log_std)
    gauss = -0.5 * ((u - mu) / std) ** 2 - np.log(std * np.sqrt(2 * np.pi))
    return np.sum(gauss - np.log(1.0 - np.tanh(u) ** 2), axis=-1)


def test_squashed_log_prob_is_the_change_of_variables_of_the_gaussian():
    rng = np.random.default_rng(1)
    mu = rng.normal(size=(64, 3))
    log_std = rng.uniform(-2, 0.5, (64, 3))
    u = mu + np.exp(log_std) * rng.normal(size=(64, 3))
    got = squashed_log_prob(jnp.asarray(u), jnp.asarray(mu), jnp.asarray(log_std))
    np.testing.assert_allclose(np.asarray(got), np_log_prob(u, mu, log_std), rtol=1e-4, atol=1e-4)
    # one dimension by the density of a = tanh(u): p_a(a) = p_u(u) / (1 - a^2)
    a = np.tanh(0.7)
    p_u = np.exp(-0.5 * (0.7 - 0.2) ** 2 / 0.5**2) / (0.5 * math.sqrt(2 * math.pi))
    one = squashed_log_prob(jnp.array([0.7]), jnp.array([0.2]), jnp.log(jnp.array([0.5])))
    assert float(one) == pytest.approx(math.log(p_u / (1 - a * a)), abs=1e-5)


def test_squashed_log_prob_stays_finite_where_tanh_saturates():
    got = squashed_log_prob(jnp.array([[30.0, -30.0]]), jnp.zeros((1, 2)), jnp.zeros((1, 2)))
    assert np.isfinite(float(got[0]))


def test_temperature_gradient_raises_alpha_when_entropy_is_below_target():
    agent = small()
    target = agent.target_entropy
    assert target == -3.0
    log_alpha = jnp.float32(0.0)
    # entropy -mean(log pi) = -1.0 below the target -3? no: -1 > -3, above it; alpha falls
    above = jnp.full((B,), 1.0)  # entropy -1 > -3
    below = jnp.full((B,), 5.0)  # entropy -5 < -3
    g_above = float(jax.grad(agent.alpha_loss)(log_alpha, above))
    g_below = float(jax.grad(agent.alpha_loss)(log_alpha, below))
    assert g_above == pytest.approx(-(1.0 - 3.0))  # -mean(log pi + H) = 2: descent lowers alpha
    assert g_below == pytest.approx(-(5.0 - 3.0))  # -2: descent raises alpha
    assert g_above > 0 > g_below


def test_soft_critic_target_by_hand():
    agent = small(gamma=0.9)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    state = state._replace(log_alpha=jnp.float32(math.log(0.3)))
    b = batch(2)
    key = jax.random.PRNGKey(5)
    y = np.asarray(agent.critic_target(state, b, key))

    eps = np.asarray(jax.random.normal(key, (B, 3), jnp.float32), np.float64)
    h, mu = np_hidden(state.actor, np.asarray(b.next_obs))
    ls = h @ np.asarray(state.log_std["kernel"]) + np.asarray(state.log_std["bias"])
    ls = np.clip(ls, LOG_STD_MIN, LOG_STD_MAX)
    u = mu + np.exp(ls) * eps
    a2 = np.tanh(u)
    q = np_critics(state.critic_target, np.concatenate([np.asarray(b.next_obs), a2], -1))
    soft = q.min(axis=0) - 0.3 * np_log_prob(u, mu, ls)
    want = np.asarray(b.reward) + 0.9 * (1 - np.asarray(b.terminated)) * soft
    np.testing.assert_allclose(y, want, rtol=1e-4, atol=1e-4)
    # an n-step batch bootstraps with its own gamma^m
    disc = jnp.full((B,), 0.5)
    y2 = np.asarray(agent.critic_target(state, b._replace(discount=disc), key))
    np.testing.assert_allclose(
        y2, np.asarray(b.reward) + 0.5 * (1 - np.asarray(b.terminated)) * soft, rtol=1e-4,
        atol=1e-4,
    )  # fmt: skip


def test_the_written_policy_is_the_mean_action():
    agent = small()
    state = agent.init(jax.random.PRNGKey(3))
    obs = np.random.default_rng(0).normal(size=(5, 10)).astype(np.float32)
    layers = actor_layers(jax.device_get(state.actor))
    assert [w.shape for w, _ in layers] == [(10, 8), (8, 6), (6, 3)]
    mu = np_hidden(state.actor, obs)[1]
    np.testing.assert_allclose(forward(layers, obs), np.tanh(mu), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(agent.act(state.actor, obs)), np.tanh(mu), atol=1e-6)


def test_update_lowers_the_critic_loss_and_moves_alpha():
    agent = small(critic_lr=1e-2, alpha_lr=1e-1)
    state = agent.init(jax.random.PRNGKey(0))
    b = batch(4)
    upd = jax.jit(agent.update)
    losses = []
    for i in range(60):
        state, info = upd(state, b, jax.random.PRNGKey(i))
        losses.append(float(info.critic_loss))
        assert np.isfinite(float(info.actor_loss))
    assert losses[-1] < 0.5 * losses[0]
    assert int(state.n_updates) == 60
    assert float(state.log_alpha) != 0.0
