"""Many environments per learner (``train.num_envs``): what a vector step stores and
counts, updates per vector step, the per-environment exploration noise and the n-step
returns (``agent.n_step``), each against values worked out by hand."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.replay import Batch, buffer_add_many, buffer_init, buffer_sample_nstep
from auvpf.agents.td3 import TD3
from auvpf.training.config import ConfigError, load_config
from auvpf.training.loop import init_carry, make_chunk, next_part_carry

N = 4


class ToyState(NamedTuple):
    x: jax.Array
    steps: jax.Array
    terminal_at: jax.Array


class ToyCore:
    """3 integrators; an episode terminates at a random step in [3, 10) or is truncated at
    ``max_steps``; observation [x (3), steps / 10, terminal_at / 10 (6)]."""

    obs_size, action_size, max_steps = 10, 3, 7

    def observe(self, s: ToyState) -> jax.Array:
        return jnp.concatenate(
            [s.x, jnp.full(1, s.steps / 10.0), jnp.full(6, s.terminal_at / 10.0)]
        ).astype(jnp.float32)

    def reset(self, key):
        k1, k2 = jax.random.split(key)
        s = ToyState(
            jax.random.uniform(k1, (3,), minval=-1, maxval=1),
            jnp.int32(0),
            jax.random.randint(k2, (), 3, 10),
        )
        return s, self.observe(s)

    def step(self, s, action):
        ns = ToyState(s.x + 0.1 * action, s.steps + 1, s.terminal_at)
        terminated = ns.steps == ns.terminal_at
        truncated = (ns.steps >= self.max_steps) & ~terminated
        reward = -jnp.sum(ns.x**2)
        return ns, self.observe(ns), reward, terminated, truncated, {"is_success": terminated}


CORE = ToyCore()


def setup(num_envs=N, chunk=30, learning_starts=10, batch_size=8, agent=None, **train):
    cfg = load_config(
        "td3",
        overrides={
            "train": {
                "learning_starts": learning_starts,
                "chunk_steps": chunk,
                "num_envs": num_envs,
                **train,
            }
        },
    )
    a = dataclasses.replace(
        cfg.agent, actor_hidden=(8,), critic_hidden=(8,), batch_size=batch_size,
        buffer_size=500, **(agent or {}),
    )  # fmt: skip
    return cfg, TD3(a, 10, 3)


def test_n_envs_store_n_distinct_transitions_per_vector_step_and_count_each_episode():
    cfg, agent = setup()
    carry = init_carry(agent, CORE, jax.random.PRNGKey(0), num_envs=N)
    assert carry.obs.shape == (N, 10) and carry.ep_length.shape == (N,)
    carry, out = make_chunk(agent, CORE, cfg.train, episodes=1000)(carry)
    t = 30
    assert int(carry.step) == int(carry.global_step) == N * t
    assert int(carry.buffer.size) == N * t and int(carry.buffer.ptr) == N * t
    d = jax.tree.map(lambda x: np.asarray(x)[: N * t].reshape(t, N, *x.shape[1:]),
                     carry.buffer.data)  # fmt: skip
    done = np.asarray(out.done)
    assert done.shape == (t, N) and np.asarray(out.global_step).shape == (t, N)
    np.testing.assert_array_equal(np.asarray(out.global_step)[:, 0], N * np.arange(1, t + 1))
    # the N transitions of a vector step are N environments' own: distinct states
    for row in d.obs:
        assert len({tuple(o) for o in row}) == N
    # row ptr + e is environment e: its s' is its next row's s unless it was reset
    cont = ~done[:-1]
    np.testing.assert_array_equal(d.next_obs[:-1][cont], d.obs[1:][cont])
    assert np.all(d.obs[1:][done[:-1]][:, 3] == 0.0)  # a reset environment starts at step 0
    steps = np.round(d.next_obs[..., 3] * 10).astype(int)
    terminal_at = np.round(d.next_obs[..., 4] * 10).astype(int)
    np.testing.assert_array_equal(d.terminated == 1.0, steps == terminal_at)
    # every environment's episodes are counted, each with its own length
    assert int(carry.episode) == done.sum() and done.sum() > N
    lengths = np.asarray(out.ep_length)
    for e in range(N):
        ends = np.nonzero(done[:, e])[0]
        np.testing.assert_array_equal(lengths[ends, e], np.diff(np.concatenate([[-1], ends])))
        np.testing.assert_array_equal(steps[ends, e], lengths[ends, e])
    # unfinished episodes carry on: their length so far is in the carry
    for e in range(N):
        ends = np.nonzero(done[:, e])[0]
        assert int(carry.ep_length[e]) == t - 1 - (ends[-1] if ends.size else -1)


def test_train_freq_and_gradient_steps_count_vector_steps():
    # updates wait for max(learning_starts, batch) = 10 rows: after the 3rd vector step
    # (12 rows, vector step index k = 2); then one update at every even k < 30: 14
    cfg, agent = setup(train_freq=2, gradient_steps=1)
    carry = init_carry(agent, CORE, jax.random.PRNGKey(1), num_envs=N)
    carry, _ = make_chunk(agent, CORE, cfg.train, episodes=1000)(carry)
    assert int(carry.agent.n_updates) == 14
    cfg, agent = setup(gradient_steps=3)  # 3 updates at each of k = 2 .. 29
    carry, _ = make_chunk(agent, CORE, cfg.train, episodes=1000)(
        init_carry(agent, CORE, jax.random.PRNGKey(1), num_envs=N)
    )
    assert int(carry.agent.n_updates) == 3 * 28


def test_per_env_exploration_noise_spreads_from_the_smallest_to_the_largest_std():
    # no update ever runs (a batch of 500 rows > the 400 collected), so the actor is the
    # initial one and action - mu(s) is the noise wherever the action is not clipped
    sig = (0.02, 0.2)
    noise = {"exploration_noise": sig[0], "exploration_noise_max": sig[1]}
    cfg, agent = setup(chunk=100, learning_starts=0, batch_size=500, agent=noise)
    carry = init_carry(agent, CORE, jax.random.PRNGKey(2), num_envs=N)
    a0 = jax.tree.map(np.copy, carry.agent.actor)  # the chunk donates the carry
    carry, _ = make_chunk(agent, CORE, cfg.train, episodes=10_000)(carry)
    assert int(carry.agent.n_updates) == 0
    obs = np.asarray(carry.buffer.data.obs)[:400].reshape(100, N, 10)
    act = np.asarray(carry.buffer.data.action)[:400].reshape(100, N, 3)
    mu = np.asarray(agent.act(a0, jnp.asarray(obs)))
    want = np.linspace(*sig, N)
    for e in range(N):
        free = np.abs(act[:, e]) < 1.0
        resid = (act[:, e] - mu[:, e])[free]
        assert resid.size > 250
        assert abs(resid.std() / want[e] - 1.0) < 0.15, (e, resid.std(), want[e])


def _nstep_buffer():
    """8 rows of 2 environments (env 0: rows 0, 2, 4, 6; env 1: 1, 3, 5, 7), reward of
    row i = i + 1, obs = next_obs - 100 = i; env 0's episode ends (terminated) at row 4,
    env 1's is truncated at row 3."""
    buf = buffer_init(8, 1, 1, ends=True)
    for t in range(4):
        rows = np.array([2 * t, 2 * t + 1], np.float32)
        term = np.array([t == 2, False], np.float32)
        ends = np.array([t == 2, t == 1])
        tr = Batch(jnp.asarray(rows[:, None]), jnp.zeros((2, 1)), jnp.asarray(rows + 1),
                   jnp.asarray(rows[:, None] + 100), jnp.asarray(term))  # fmt: skip
        buf = buffer_add_many(buf, tr, ends=jnp.asarray(ends))
    return buf


#: row -> (reward sum, bootstrap row, discount) for n = 3, gamma = 0.5, worked by hand
NSTEP = {
    0: (1 + 0.5 * 3 + 0.25 * 5, 4, 0.125),  # rows 0, 2, 4: ends at 4
    2: (3 + 0.5 * 5, 4, 0.25),  # rows 2, 4: ends at 4
    4: (5, 4, 0.5),  # its own end
    6: (7, 6, 0.5),  # the newest row of env 0
    1: (2 + 0.5 * 4, 3, 0.25),  # rows 1, 3: truncated at 3
    3: (4, 3, 0.5),
    5: (6 + 0.5 * 8, 7, 0.25),  # rows 5, 7: 7 is env 1's newest
    7: (8, 7, 0.5),
}


def test_n_step_returns_follow_each_environment_and_stop_at_ends_and_the_newest_row():
    buf = _nstep_buffer()
    assert int(buf.size) == 8 and int(buf.ptr) == 0
    b = buffer_sample_nstep(buf, jax.random.PRNGKey(0), 400, n_step=3, stride=2, gamma=0.5)
    rows = np.asarray(b.obs)[:, 0].astype(int)
    assert set(rows) == set(NSTEP)
    for i, (r, last, disc) in NSTEP.items():
        at = rows == i
        np.testing.assert_allclose(np.asarray(b.reward)[at], r, rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(b.next_obs)[at, 0], last + 100)
        np.testing.assert_allclose(np.asarray(b.discount)[at], disc, rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(b.terminated)[at], 1.0 if last == 4 else 0.0)


def test_n_step_returns_do_not_run_past_a_wrap_into_older_rows():
    # two more vector steps overwrite rows 0-3 (rows 4-7 are now the oldest): row 6's
    # successor (row 0, new) is valid, row 2's is the newest: nothing after it
    buf = _nstep_buffer()
    for t in range(2):
        tr = Batch(jnp.full((2, 1), 10.0 + t), jnp.zeros((2, 1)), jnp.full((2,), 10.0 + t),
                   jnp.zeros((2, 1)), jnp.zeros(2))  # fmt: skip
        buf = buffer_add_many(buf, tr, ends=jnp.zeros(2, bool))
    b = buffer_sample_nstep(buf, jax.random.PRNGKey(1), 400, n_step=3, stride=2, gamma=0.5)
    r = np.asarray(b.reward)
    obs = np.asarray(b.obs)[:, 0]
    np.testing.assert_allclose(r[obs == 6], 7 + 0.5 * 10 + 0.25 * 11)  # rows 6, 0, 2
    np.testing.assert_allclose(r[obs == 11], 11)  # the newest: no successor


def test_the_critic_target_uses_the_batch_discount():
    _, agent = setup(num_envs=1)
    st = agent.init(jax.random.PRNGKey(0))
    o = jnp.ones((5, 10))
    b = Batch(o, jnp.zeros((5, 3)), jnp.arange(5.0), o, jnp.array([0, 0, 1, 0, 0.0]))
    noise = jnp.zeros((5, 3))
    y1 = agent.critic_target(st, b, noise)
    q = (y1 - b.reward) / 0.99  # min Q'(s', mu'(s')) where not terminated
    disc = jnp.array([0.5, 0.25, 0.5, 1.0, 0.0])
    y = agent.critic_target(st, b._replace(discount=disc), noise)
    np.testing.assert_allclose(y, b.reward + disc * (1 - b.terminated) * q, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(agent.critic_target(st, b._replace(discount=None), noise), y1)


def test_n_step_chunk_stores_episode_ends_and_a_new_part_cuts_the_returns():
    cfg, agent = setup(agent={"n_step": 3})
    carry = init_carry(agent, CORE, jax.random.PRNGKey(3), num_envs=N)
    carry, out = make_chunk(agent, CORE, cfg.train, episodes=1000)(carry)
    ends = np.asarray(carry.buffer.ends)[: 30 * N].reshape(30, N)
    np.testing.assert_array_equal(ends == 1.0, np.asarray(out.done))
    nxt = next_part_carry(carry, CORE, keep_buffer=True)
    np.testing.assert_array_equal(np.asarray(nxt.buffer.ends)[29 * N : 30 * N], 1.0)
    assert nxt.obs.shape == (N, 10) and int(nxt.global_step) == 30 * N


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"train": {"num_envs": 0}}, "train.num_envs = 0 is out of range: must be in [1, 65536]"),
        ({"agent": {"n_step": 0}}, "agent.n_step = 0 is out of range"),
        ({"agent": {"exploration_noise_max": 0.3}}, "needs train.num_envs > 1"),
        (
            {"agent": {"exploration_noise_max": 0.05}, "train": {"num_envs": 4}},
            "agent.exploration_noise_max = 0.05 must be 0 (off) or >= agent.exploration_noise",
        ),
        (
            {"agent": {"buffer_size": 200, "n_step": 3, "batch_size": 8},
             "train": {"num_envs": 100}},
            "agent.buffer_size = 200 must be >= agent.n_step * train.num_envs = 300",
        ),
    ],
)  # fmt: skip
def test_bad_many_env_options_are_one_line_errors(overrides, message):
    with pytest.raises(ConfigError) as err:
        load_config("td3", overrides=overrides)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow  # a vmapped and a single-seed compilation
def test_vmapped_seeds_of_vector_envs_match_single_seed_runs():
    cfg, agent = setup(num_envs=2, agent={"n_step": 2})
    keys = jax.random.split(jax.random.PRNGKey(5), 2)
    batched = jax.vmap(lambda k: init_carry(agent, CORE, k, num_envs=2))(keys)
    batched, out = make_chunk(agent, CORE, cfg.train, episodes=8, n_seeds=2)(batched)
    single_chunk = make_chunk(agent, CORE, cfg.train, episodes=8)
    ends = []
    for i in range(2):
        single, sout = single_chunk(init_carry(agent, CORE, keys[i], num_envs=2))
        # other batch shapes: the last float32 bits may differ (the tolerance of test_loop)
        np.testing.assert_allclose(
            single.agent.actor["params"]["Dense_0"]["kernel"],
            batched.agent.actor["params"]["Dense_0"]["kernel"][i],
            rtol=1e-5,
            atol=1e-6,
        )
        for name in ("episode", "step", "global_step"):
            assert int(getattr(single, name)) == int(getattr(batched, name)[i])
        np.testing.assert_array_equal(np.asarray(sout.done), np.asarray(out.done)[i])
        np.testing.assert_array_equal(single.buffer.ends, batched.buffer.ends[i])
        ends.append(int(single.step))
    assert int(single.episode) >= 8 and max(ends) < 2 * 30  # both finished inside the chunk
    assert ends[0] != ends[1], "the seeds should finish at different steps"


def test_the_shipped_fast_config_is_the_recipe_task_with_16_envs_and_fasttd3_options():
    from auvpf.training.config import shipped_config

    fast = load_config("td3", shipped_config("fast"))
    recipe = load_config("td3", shipped_config("recipe"))
    assert fast.task == recipe.task and fast.part2.max_steps == recipe.part2.max_steps
    assert (fast.agent.caps_temporal, fast.agent.caps_spatial) == (2.0, 1.0)
    assert (fast.train.num_envs, fast.train.gradient_steps, fast.train.train_freq) == (16, 4, 1)
    assert (fast.agent.n_step, fast.agent.exploration_noise_max) == (3, 0.4)
    # 100 k gradient updates in all: 1/4 per transition of the 400 k
    assert (fast.part1.total_steps + fast.part2.total_steps) // 16 * 4 == 100_000
