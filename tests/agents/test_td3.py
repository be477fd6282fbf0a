"""TD3/DDPG update rules checked against hand computations in NumPy."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.config import AgentConfig
from auvpf.agents.replay import Batch, buffer_add, buffer_init
from auvpf.agents.td3 import TD3
from auvpf.training.config import load_config

B = 16


def small(algo: str = "td3", **changes) -> TD3:
    cfg = dataclasses.replace(
        load_config(algo).agent, actor_hidden=(8, 6), critic_hidden=(7, 5, 9), **changes
    )
    return TD3(cfg, 10, 3)


def batch(seed: int = 0, terminated=None) -> Batch:
    rng = np.random.default_rng(seed)
    term = rng.integers(0, 2, B)
    term = term if terminated is None else terminated
    return Batch(
        obs=jnp.asarray(rng.normal(size=(B, 10)), jnp.float32),
        action=jnp.asarray(rng.uniform(-1, 1, (B, 3)), jnp.float32),
        reward=jnp.asarray(rng.normal(size=B), jnp.float32),
        next_obs=jnp.asarray(rng.normal(size=(B, 10)), jnp.float32),
        terminated=jnp.asarray(term, jnp.float32),
    )


def np_mlp(params: dict, x: np.ndarray, out: str) -> np.ndarray:
    names = sorted(params, key=lambda n: int(n.split("_")[-1]))
    for i, n in enumerate(names):
        x = x @ np.asarray(params[n]["kernel"]) + np.asarray(params[n]["bias"])
        if i < len(names) - 1:
            x = np.maximum(x, 0.0)
    return np.tanh(x) if out == "tanh" else x[..., 0]


def np_critics(critic: dict, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    stacked = critic["params"]["critics"]
    n = next(iter(stacked.values()))["kernel"].shape[0]
    x = np.concatenate([obs, act], -1)
    return np.stack(
        [np_mlp(jax.tree.map(lambda p, i=i: np.asarray(p)[i], stacked), x, "id") for i in range(n)]
    )


def test_critic_target_is_clipped_double_q_with_clipped_smoothing_noise_by_hand():
    agent = small(target_noise=1.0, target_noise_clip=0.5, gamma=0.9)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    # make the targets differ from the online networks
    state = state._replace(
        actor_target=jax.tree.map(lambda p: p * 3.0, state.actor_target),
        critic_target=jax.tree.map(lambda p: p + 0.1, state.critic_target),
    )
    b, key = batch(1), jax.random.PRNGKey(7)
    raw = np.asarray(jax.random.normal(key, (B, 3)))
    eps = np.clip(1.0 * raw, -0.5, 0.5)
    assert (np.abs(raw) > 0.5).any(), "the test must exercise the noise clip"
    next_a = np.clip(
        np_mlp(state.actor_target["params"], np.asarray(b.next_obs), "tanh") + eps, -1, 1
    )
    assert (np.abs(next_a) == 1).any(), "the test must exercise the action clip"
    q_next = np_critics(state.critic_target, np.asarray(b.next_obs), next_a)
    assert not np.allclose(q_next[0], q_next[1])
    y = np.asarray(b.reward) + 0.9 * (1 - np.asarray(b.terminated)) * q_next.min(0)
    np.testing.assert_allclose(agent.smoothing_noise(key, (B, 3)), eps, rtol=1e-6)
    np.testing.assert_allclose(
        jax.jit(agent.critic_target)(state, b, jnp.asarray(eps)), y, rtol=1e-5, atol=1e-5
    )
    # and the update's critic loss uses exactly that target: sum_i mean((Q_i - y)^2)
    q = np_critics(state.critic, np.asarray(b.obs), np.asarray(b.action))
    expected = ((q - y[None]) ** 2).mean(-1).sum()
    _, info = jax.jit(agent.update)(state, b, key)
    assert float(info.critic_loss) == pytest.approx(expected, rel=1e-5)


def test_terminated_does_not_bootstrap_and_truncated_does():
    agent = small()
    state = jax.jit(agent.init)(jax.random.PRNGKey(1))
    zero = jnp.zeros((B, 3))
    stop = jax.jit(agent.critic_target)(state, batch(2, terminated=np.ones(B)), zero)
    go = jax.jit(agent.critic_target)(state, batch(2, terminated=np.zeros(B)), zero)
    np.testing.assert_allclose(stop, batch(2).reward)  # y = r
    assert np.all(np.abs(np.asarray(go) - np.asarray(batch(2).reward)) > 1e-6)


def moved(a, c) -> bool:
    """Whether any leaf of pytree ``a`` differs from ``c``."""
    return not all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(c), strict=True)
    )


@pytest.mark.parametrize(("algo", "delay"), [("td3", 2), ("td3", 3), ("ddpg", 1)])
def test_actor_and_targets_update_every_policy_delay_critic_updates(algo, delay):
    agent = small(algo, policy_delay=delay)
    state = jax.jit(agent.init)(jax.random.PRNGKey(2))
    b = batch(3)
    upd = jax.jit(agent.update)
    for k in range(1, 2 * delay + 2):
        new, info = upd(state, b, jax.random.PRNGKey(k))
        assert moved(new.critic, state.critic)
        expect = k % delay == 0
        assert moved(new.actor, state.actor) == expect
        assert moved(new.actor_target, state.actor_target) == expect
        assert moved(new.critic_target, state.critic_target) == expect
        assert np.isnan(info.actor_loss) != expect
        state = new
    assert int(state.n_updates) == 2 * delay + 1


def test_soft_update_moves_targets_by_tau():
    tau = 0.25
    agent = small(policy_delay=1, tau=tau)
    state = jax.jit(agent.init)(jax.random.PRNGKey(3))
    state = state._replace(
        actor_target=jax.tree.map(lambda p: p - 0.3, state.actor_target),
        critic_target=jax.tree.map(lambda p: p + 0.2, state.critic_target),
    )
    new, _ = jax.jit(agent.update)(state, batch(4), jax.random.PRNGKey(4))
    for online, old, target in (
        (new.actor, state.actor_target, new.actor_target),
        (new.critic, state.critic_target, new.critic_target),
    ):
        for o, t0, t1 in zip(
            jax.tree.leaves(online), jax.tree.leaves(old), jax.tree.leaves(target), strict=True
        ):
            np.testing.assert_allclose(
                t1, tau * np.asarray(o) + (1 - tau) * np.asarray(t0), rtol=1e-6, atol=1e-7
            )


def test_ddpg_config_has_one_critic_no_smoothing_noise_and_delay_one():
    cfg = load_config("ddpg").agent
    assert (cfg.n_critics, cfg.policy_delay, cfg.target_noise) == (1, 1, 0.0)
    agent = TD3(cfg, 10, 3)
    state = jax.jit(agent.init)(jax.random.PRNGKey(5))
    kernels = [k for k in jax.tree.leaves(state.critic) if k.ndim == 3]
    assert kernels and all(k.shape[0] == 1 for k in kernels)
    assert agent.q_values(state.critic, batch().obs, batch().action).shape == (1, B)
    assert np.all(np.asarray(agent.smoothing_noise(jax.random.PRNGKey(0), (B, 3))) == 0.0)
    td3 = load_config("td3").agent
    assert (td3.n_critics, td3.policy_delay, td3.target_noise, td3.target_noise_clip) == (
        2,
        2,
        0.2,
        0.5,
    )


def test_paper_networks_have_the_figure_5_shapes():
    agent = TD3(AgentConfig(), 10, 3)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    actor = [p["kernel"].shape for p in state.actor["params"].values()]
    assert actor == [(10, 200), (200, 100), (100, 3)]
    critic = [p["kernel"].shape for p in state.critic["params"]["critics"].values()]
    assert critic == [(2, 13, 100), (2, 100, 100), (2, 100, 200), (2, 200, 1)]
    a = agent.act(state.actor, jnp.full((4, 10), 50.0))
    assert a.shape == (4, 3) and float(jnp.max(jnp.abs(a))) <= 1.0


def test_replay_buffer_wraps_around_and_counts():
    buf = buffer_init(3, 10, 3)
    for i in range(5):
        tr = Batch(jnp.full(10, i), jnp.full(3, i), jnp.float32(i), jnp.full(10, i), jnp.float32(0))
        buf = buffer_add(buf, tr)
    assert int(buf.size) == 3 and int(buf.ptr) == 2
    np.testing.assert_array_equal(buf.data.reward, [3.0, 4.0, 2.0])


def test_the_seed_axis_update_is_each_seeds_own_even_out_of_step():
    """Under vmap with ``seed_axis`` the actor update runs when any seed's is due and each
    seed keeps it only where its own is: two seeds one update apart (one due, one not)
    get what each gets from its own unvmapped update."""
    agent = small("td3")
    states = [agent.init(jax.random.PRNGKey(s)) for s in (0, 1)]
    states[1] = states[1]._replace(n_updates=jnp.int32(1))  # seed 0 due at its 2nd update
    b, key = batch(3), jax.random.PRNGKey(9)
    # one update each: seed 0 goes 0 -> 1 (not due: delay 2), seed 1 goes 1 -> 2 (due)
    alone = [jax.jit(agent.update)(s, b, key) for s in states]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *states)
    vmapped = jax.jit(jax.vmap(lambda s: agent.update(s, b, key, "seeds"), axis_name="seeds"))(
        stacked
    )
    for i, (s_one, info_one) in enumerate(alone):
        got = jax.tree.map(lambda x, i=i: x[i], vmapped)
        for a, e in zip(jax.tree.leaves(got[0]), jax.tree.leaves(s_one), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(e), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(float(got[1].critic_loss), float(info_one.critic_loss),
                                   rtol=1e-5)  # fmt: skip
    # seed 0 was not due: its actor is the one it had, bit for bit, and no actor loss
    np.testing.assert_array_equal(
        np.asarray(vmapped[0].actor["params"]["Dense_0"]["kernel"][0]),
        np.asarray(states[0].actor["params"]["Dense_0"]["kernel"]),
    )
    assert np.isnan(float(vmapped[1].actor_loss[0])) and np.isfinite(
        float(vmapped[1].actor_loss[1])
    )
    assert not np.array_equal(
        np.asarray(vmapped[0].actor["params"]["Dense_0"]["kernel"][1]),
        np.asarray(states[1].actor["params"]["Dense_0"]["kernel"]),
    )
