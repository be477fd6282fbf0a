"""CAPS (Mysore et al., ICRA 2021) in the TD3 actor loss, against hand computations."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.replay import Batch
from auvpf.agents.td3 import TD3, caps_terms
from auvpf.training.config import ConfigError, load_config

B = 32


def _batch(seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    return Batch(
        obs=jnp.asarray(rng.normal(size=(B, 13)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, (B, 3)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=B), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(B, 13)), jnp.float32),
        terminated=jnp.zeros(B, jnp.float32),
    )


def test_temporal_and_spatial_terms_match_a_hand_computation():
    rng = np.random.default_rng(1)
    w = rng.normal(size=(13, 3)).astype(np.float32)
    obs = rng.normal(size=(B, 13)).astype(np.float32)
    nxt = rng.normal(size=(B, 13)).astype(np.float32)
    act = lambda o: jnp.tanh(o @ w)  # noqa: E731
    key = jax.random.key(7)
    l_t, l_s = caps_terms(act, jnp.asarray(obs), jnp.asarray(nxt), key, 0.05)
    # L_T: mean over the batch of the Euclidean distance between consecutive actions
    want_t = np.mean(np.linalg.norm(np.tanh(obs @ w) - np.tanh(nxt @ w), axis=1))
    np.testing.assert_allclose(float(l_t), want_t, rtol=1e-5)
    # L_S: the same against s + 0.05 * N(0, I) drawn from the key
    noise = np.asarray(jax.random.normal(key, obs.shape, jnp.float32))
    want_s = np.mean(np.linalg.norm(np.tanh(obs @ w) - np.tanh((obs + 0.05 * noise) @ w), axis=1))
    np.testing.assert_allclose(float(l_s), want_s, rtol=1e-5)
    # a constant policy has no temporal or spatial variation; no key, no spatial term
    l_t0, l_s0 = caps_terms(lambda o: jnp.zeros((o.shape[0], 3)), obs, nxt, key, 0.05)
    assert float(l_t0) < 1e-5 and float(l_s0) < 1e-5  # sqrt(0 + 1e-12): the safe norm
    assert float(caps_terms(act, obs, nxt, None, 0.05)[1]) == 0.0


def test_equal_actions_give_a_finite_gradient():
    """Saturated actors give μ(s) = μ(s') exactly; the norm's gradient must stay finite."""
    obs = jnp.ones((B, 13))
    w = jnp.full((13, 3), 50.0)  # tanh saturates to exactly 1.0 in float32

    def loss(w):
        act = lambda o: jnp.tanh(o @ w)  # noqa: E731
        l_t, l_s = caps_terms(act, obs, obs * 1.01, jax.random.key(0), 0.05)
        return l_t + l_s

    g = jax.grad(loss)(w)
    assert np.all(np.isfinite(np.asarray(g)))
    assert float(loss(w)) < 1e-5


def _agent(**caps) -> TD3:
    cfg = dataclasses.replace(
        load_config("td3").agent, actor_hidden=(16, 16), critic_hidden=(16, 16), policy_delay=1,
        **caps,
    )  # fmt: skip
    return TD3(cfg, 13, 3)


def test_zero_weights_are_the_papers_update_bit_for_bit():
    base, off = _agent(), _agent(caps_temporal=0.0, caps_spatial=0.0, caps_sigma=0.3)
    st = base.init(jax.random.key(0))
    b = _batch()
    a, _ = base.update(st, b, jax.random.key(3))
    c, _ = off.update(st, b, jax.random.key(3))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(c), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_temporal_weight_makes_the_actor_smoother_between_consecutive_states():
    """Repeated actor updates with a large λ_T shrink ||μ(s) − μ(s')|| against λ_T = 0."""
    b = _batch(2)
    results = {}
    for lam in (0.0, 50.0):
        agent = _agent(caps_temporal=lam)
        st = agent.init(jax.random.key(0))
        upd = jax.jit(agent.update)
        for i in range(60):
            st, info = upd(st, b, jax.random.key(i))
        act = lambda o, st=st, agent=agent: agent.act(st.actor, o)  # noqa: E731
        results[lam] = float(caps_terms(act, b.obs, b.next_obs, None, 0.0)[0])
        assert np.isfinite(float(info.actor_loss))
    assert results[50.0] < 0.5 * results[0.0], results


def test_spatial_weight_changes_the_update_and_uses_its_own_key():
    b = _batch(3)
    st = _agent().init(jax.random.key(0))
    plain, _ = _agent().update(st, b, jax.random.key(5))
    spatial, _ = _agent(caps_spatial=1.0).update(st, b, jax.random.key(5))
    diff = [
        float(np.abs(np.asarray(x) - np.asarray(y)).max())
        for x, y in zip(jax.tree.leaves(plain.actor), jax.tree.leaves(spatial.actor), strict=True)
    ]
    assert max(diff) > 0


@pytest.mark.parametrize("field", ["caps_temporal", "caps_spatial", "caps_sigma"])
def test_negative_or_nan_caps_weights_are_refused_by_name(field):
    for bad in (-1.0, float("nan")):
        with pytest.raises(ConfigError, match=field):
            load_config("td3", overrides={"agent": {field: bad}})
