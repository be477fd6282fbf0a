"""PPO's jitted training chunk (PureJaxRL style): rollouts of N environments and updates.

A PPO iteration is one ``lax.scan`` of ``agent.rollout_steps`` vector steps of the
``train.num_envs`` environments (``vmap`` of the task core), then GAE and
``n_epochs`` x ``n_minibatches`` updates (:class:`auvpf.agents.ppo.PPO`). A chunk is
``lax.scan`` of ``max(1, train.chunk_steps // rollout_steps)`` iterations, jitted with
the carry donated; several seeds run as ``vmap`` of the chunk, as the off-policy trainer.

The carry is :class:`auvpf.training.loop.Carry` with the agent a
:class:`~auvpf.agents.ppo.PPOState` and no replay buffer, so the run machinery of
:mod:`auvpf.training.run` (episode log, checkpoints and exact resume, validation, policy
files) takes it unchanged. The per-step output is :class:`~auvpf.training.loop.StepOut`
over the iteration's steps and environments; an episode's losses are those of the
update that followed its end.

One vector step: standardise s with the running statistics fixed for the rollout, draw
a ~ N(m(s), σ^2), step the environments with clip(a, -1, 1), reset those that ended. A
time-limit truncation is bootstrapped: its (scaled) reward gains γ V(s') of the true
next observation, and GAE treats it as the episode's end. After the rollout the
observation statistics absorb its observations and the return statistics its discounted
returns. A part ends at the first iteration that finds its episode count or step
budget reached (an iteration in progress completes).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.agents.ppo import (
    NORM_EPS,
    PPO,
    REWARD_CLIP,
    Minibatch,
    PPOState,
    gae,
    gaussian_log_prob,
    standardise,
    stats_merge,
)
from auvpf.training.config import TrainConfig
from auvpf.training.loop import SEED_AXIS, Carry, StepOut
from auvpf.training.vector import nonfinite_code, reset_envs

__all__ = ["init_carry", "make_chunk", "next_part_carry"]

_NO_LIMIT = 2**31 - 1


def init_carry(agent: PPO, core: Any, key: Array, num_envs: int = 1) -> Carry:
    """A fresh carry: new networks and normalisers, ``num_envs`` reset environments."""
    k_agent, k_env, key = jax.random.split(key, 3)
    es, obs = jax.vmap(core.reset)(jax.random.split(k_env, num_envs))
    return _counters(agent.init(k_agent, num_envs), es, obs, key, jnp.int32(0), num_envs)


def next_part_carry(prev: Carry, core: Any, keep_buffer: bool = True) -> Carry:
    """The carry that starts a new part from ``prev``: the same agent and normalisers,
    new environments, counters at zero (``keep_buffer`` has no meaning for PPO)."""
    n = int(prev.ep_length.shape[-1])
    key, k_env = jax.random.split(prev.key)
    es, obs = jax.vmap(core.reset)(jax.random.split(k_env, n))
    ag = prev.agent._replace(ret=jnp.zeros_like(prev.agent.ret))
    return _counters(ag, es, obs, key, prev.global_step, n)


def _counters(ag: PPOState, es: Any, obs: Array, key: Array, global_step: Array,
              n: int) -> Carry:  # fmt: skip
    zi, zf = jnp.zeros((n,), jnp.int32), jnp.zeros((n,), jnp.float32)
    carry = Carry(agent=ag, buffer=None, env_state=es, obs=obs, key=key, step=jnp.int32(0),
                  global_step=jnp.asarray(global_step, jnp.int32), episode=jnp.int32(0),
                  ep_return=zf, ep_length=zi, ep_critic_loss=zf, ep_actor_loss=zf,
                  ep_n_critic=zi, ep_n_actor=zi)  # fmt: skip
    return jax.tree.map(lambda x: jnp.array(x, copy=True), carry)


def _reset_where(core: Any, n: int, done: Array, key: Array, es: Any, obs: Array) -> tuple:
    """The environments that ended (``done``) reset, the others as they are."""

    def fresh(es: Any, o: Array) -> tuple[Any, Array]:
        new = reset_envs(core, key, n) if n > 1 else jax.vmap(core.reset)(key[None])
        pick = lambda a, b: jnp.where(done.reshape((n,) + (1,) * (b.ndim - 1)), a, b)  # noqa: E731
        return jax.tree.map(pick, new, (es, o))

    return jax.lax.cond(jnp.any(done), fresh, lambda es, o: (es, o), es, obs)


def make_iteration(agent: PPO, core: Any, tcfg: TrainConfig) -> Callable[[Carry], tuple]:
    """One PPO iteration (rollout, statistics, update) as a pure function of the carry."""
    c = agent.config
    n, t_len = tcfg.num_envs, c.rollout_steps
    step_env = jax.vmap(core.step)

    def iteration(cr: Carry) -> tuple[Carry, StepOut]:
        ag = cr.agent
        std = jnp.exp(ag.log_std)

        def vstep(x: tuple, _: None) -> tuple[tuple, tuple]:
            es, obs, key, ep_ret, ep_len, ret, gstep, n_ep = x
            key, k_a, k_r = jax.random.split(key, 3)
            obs_n = standardise(ag.obs_norm, obs)
            m = agent.mean(ag.actor, obs_n)
            a = m + std * jax.random.normal(k_a, m.shape, m.dtype)
            logp = gaussian_log_prob(a, m, ag.log_std)
            v = agent.value(ag.critic, obs_n)
            es2, nobs, r, term, trunc, info = step_env(es, jnp.clip(a, -1.0, 1.0))
            nobs_n = standardise(ag.obs_norm, nobs)
            boot = jnp.where(trunc & ~term, c.gamma * agent.value(ag.critic, nobs_n), 0.0)
            done = term | trunc
            ep_ret, ep_len = ep_ret + r, ep_len + 1
            ret = ret * c.gamma + r
            gstep = gstep + n
            out = (done, ep_ret, ep_len, jnp.asarray(info["is_success"], bool),
                   jnp.full((n,), gstep), nonfinite_code_n(m, r, nobs))  # fmt: skip
            roll = (obs, nobs, a, logp, v, r, boot, done.astype(jnp.float32), ret)
            es2, obs2 = _reset_where(core, n, done, k_r, es2, nobs)
            z = lambda x: jnp.where(done, jnp.zeros_like(x), x)  # noqa: E731
            nxt = (es2, obs2, key, z(ep_ret), z(ep_len), z(ret), gstep,
                   n_ep + jnp.sum(done, dtype=jnp.int32))  # fmt: skip
            return nxt, (out, roll)

        key, k_upd = jax.random.split(cr.key)
        x0 = (cr.env_state, cr.obs, key, cr.ep_return, cr.ep_length, ag.ret, cr.global_step,
              cr.episode)  # fmt: skip
        (es, obs, key, ep_ret, ep_len, ret, gstep, n_ep), (out, roll) = jax.lax.scan(
            vstep, x0, None, length=t_len
        )
        r_obs, r_nobs, r_a, r_logp, r_v, r_r, r_boot, r_done, r_ret = roll
        ret_norm, scale = ag.ret_norm, jnp.float32(1.0)
        if c.normalize_reward:
            ret_norm = stats_merge(ag.ret_norm, r_ret.reshape(-1))
            scale = jnp.sqrt(ret_norm.var + NORM_EPS)
        reward = jnp.clip(r_r / scale, -REWARD_CLIP, REWARD_CLIP) + r_boot
        last_v = agent.value(ag.critic, standardise(ag.obs_norm, obs))
        adv, target = gae(reward, r_v, r_done, last_v, c.gamma, c.gae_lambda)
        flat = lambda x: x.reshape((t_len * n, *x.shape[2:]))  # noqa: E731
        data = Minibatch(obs=flat(standardise(ag.obs_norm, r_obs)),
                         next_obs=flat(standardise(ag.obs_norm, r_nobs)), action=flat(r_a),
                         log_prob=flat(r_logp), adv=flat(adv), ret=flat(target))  # fmt: skip
        ag, pg, vl = agent.update(ag, data, k_upd)
        obs_norm = stats_merge(ag.obs_norm, flat(r_obs)) if c.normalize_obs else ag.obs_norm
        ag = ag._replace(obs_norm=obs_norm, ret_norm=ret_norm, ret=ret)
        done, o_ret, o_len, succ, o_gstep, bad = out
        bad = bad | jnp.where(jnp.isfinite(vl), 0, 8).astype(jnp.int32)
        full = lambda v: jnp.full(done.shape, v, jnp.float32)  # noqa: E731
        so = StepOut(done=done, ep_return=o_ret, ep_length=o_len, success=succ,
                     critic_loss=full(vl), actor_loss=full(pg), global_step=o_gstep,
                     nonfinite=bad)  # fmt: skip
        nxt = cr._replace(agent=ag, env_state=es, obs=obs, key=key, step=cr.step + t_len * n,
                          global_step=gstep, episode=n_ep, ep_return=ep_ret,
                          ep_length=ep_len)  # fmt: skip
        return nxt, so

    return iteration


def nonfinite_code_n(a: Array, reward: Array, obs: Array) -> Array:
    """Per environment, the non-finite bits of a step (no loss yet: bit 8 comes later)."""
    return jax.vmap(nonfinite_code, in_axes=(0, 0, 0, None))(a, reward, obs, jnp.float32(0.0))


def make_chunk(
    agent: PPO, core: Any, tcfg: TrainConfig, episodes: int, total_steps: int = 0, n_seeds: int = 0
) -> Callable[[Carry], tuple[Carry, StepOut]]:
    """Jitted ``lax.scan`` of PPO iterations (``chunk_steps // rollout_steps``, at least
    one); the carry argument is donated; ``n_seeds > 0`` maps it over a seed axis."""
    limit = total_steps if total_steps > 0 else _NO_LIMIT
    iteration = make_iteration(agent, core, tcfg)
    n, t_len = tcfg.num_envs, agent.config.rollout_steps

    def idle(cr: Carry) -> tuple[Carry, StepOut]:
        z = lambda dt: jnp.zeros((t_len, n), dt)  # noqa: E731
        f = z(jnp.float32)
        return cr, StepOut(done=z(bool), ep_return=f, ep_length=z(jnp.int32), success=z(bool),
                           critic_loss=f, actor_loss=f, nonfinite=z(jnp.int32),
                           global_step=jnp.full((t_len, n), cr.global_step))  # fmt: skip

    def one(cr: Carry, _: None) -> tuple[Carry, StepOut]:
        active = (cr.episode < episodes) & (cr.step < limit)
        return jax.lax.cond(active, iteration, idle, cr)

    iters = max(1, tcfg.chunk_steps // t_len)

    def chunk(cr: Carry) -> tuple[Carry, StepOut]:
        return jax.lax.scan(one, cr, None, length=iters)

    fn = jax.vmap(chunk, axis_name=SEED_AXIS) if n_seeds > 0 else chunk
    return jax.jit(fn, donate_argnums=0)
