"""The jitted training chunk: K environment steps, each with its gradient update(s).

Everything one seed's training changes lives in one pytree, :class:`Carry`:
agent (networks, targets, optimizer states), replay buffer, environment state,
RNG key and counters. A chunk is ``lax.scan`` of :func:`make_step` over K steps,
jitted with the carry donated, so the buffer is updated in place and nothing
leaves the device until the chunk ends. Several seeds run as ``vmap`` of the
same chunk over a leading seed axis of the carry.

One step (collection, then learning):

1. action = uniform random while the buffer holds fewer than ``learning_starts``
   transitions, else ``clip(mu(s) + N(0, exploration_noise), -1, 1)`` (SAC: a draw of
   its stochastic policy, :meth:`auvpf.agents.sac.SAC.sample_action`);
2. env step; the transition ``(s, a, r, s', terminated)`` goes into the buffer with
   ``s'`` the true next observation (before any reset). Only termination stops the
   bootstrap: a time-limit truncation is stored as not terminated;
3. on termination or truncation the env is reset (the next step starts fresh);
4. every ``train_freq`` steps, ``gradient_steps`` TD3/DDPG updates on minibatches.

A step does nothing once the part's episode count or step budget is reached, so
every chunk has the same length (and the same compiled code) to the end.

With ``train.num_envs`` = N > 1 (:func:`make_step`), a step is a vector step: N
environments (``vmap`` of the core) act, step and reset together, their N transitions
go into the one buffer (:func:`~auvpf.agents.replay.buffer_add_many`) and the updates
of step 4 follow, ``gradient_steps`` every ``train_freq`` vector steps. The per-episode
fields of the carry and of :class:`StepOut` then have a trailing axis of N; ``step`` and
``global_step`` count transitions (N a vector step). N = 1 is the single-environment
program, unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.agents.replay import (
    Batch,
    ReplayBuffer,
    buffer_init,
    buffer_sample_nstep,
)
from auvpf.agents.replay import buffer_sample as _uniform
from auvpf.agents.td3 import TD3, AgentState
from auvpf.training.config import TrainConfig
from auvpf.training.vector import reset_envs, vector_ops

__all__ = [
    "NONFINITE",
    "Carry",
    "StepOut",
    "init_carry",
    "make_chunk",
    "make_step",
    "mirror_batch",
    "next_part_carry",
]

_NO_LIMIT = 2**31 - 1
#: the name of the seed axis of a vmapped chunk (``TD3.update``'s ``seed_axis``)
SEED_AXIS = "seeds"


class Carry(NamedTuple):
    """The whole state of one seed's training in one part."""

    agent: AgentState
    buffer: ReplayBuffer
    env_state: Any
    obs: Array
    key: Array
    step: Array
    """Environment steps taken in this part (int32)."""
    global_step: Array
    """Environment steps taken in all parts so far (int32)."""
    episode: Array
    """Episodes completed in this part (int32)."""
    ep_return: Array
    ep_length: Array
    ep_critic_loss: Array
    """Sum of the critic losses of the current episode's updates."""
    ep_actor_loss: Array
    """Sum of the actor losses of the current episode's actor updates."""
    ep_n_critic: Array
    ep_n_actor: Array


class StepOut(NamedTuple):
    """Per-step output of a chunk; episode fields are meaningful where ``done``."""

    done: Array
    ep_return: Array
    ep_length: Array
    success: Array
    critic_loss: Array
    actor_loss: Array
    global_step: Array
    nonfinite: Array
    """0, or which value of this step was not finite (bits of :data:`NONFINITE`)."""


#: bits of ``StepOut.nonfinite``, in the order they arise within a step
NONFINITE: dict[int, str] = {
    1: "the actor's output (its parameters)",
    2: "the reward",
    4: "the observation",
    8: "the critic loss",
}


def init_carry(
    agent: TD3, core: Any, key: Array, buffer_size: int | None = None, num_envs: int = 1
) -> Carry:
    """A fresh carry: new networks, an empty buffer and ``num_envs`` reset environments."""
    k_agent, k_env, key = jax.random.split(key, 3)
    buf = buffer_init(buffer_size or agent.config.buffer_size, agent.obs_size, agent.action_size,
                      ends=agent.config.n_step > 1)  # fmt: skip
    env_state, obs = reset_envs(core, k_env, num_envs)
    return _fresh_counters(agent.init(k_agent), buf, env_state, obs, key, jnp.int32(0), num_envs)


def carry_num_envs(c: Carry) -> int:
    """The number of environments of an unbatched carry (its per-episode fields' axis)."""
    return 1 if c.ep_length.ndim == 0 else int(c.ep_length.shape[-1])


def _fresh_counters(
    ag: AgentState, buf: ReplayBuffer, es: Any, obs: Array, key: Array, global_step: Array,
    num_envs: int = 1,
) -> Carry:  # fmt: skip
    z32 = jnp.int32(0)
    per_env = (lambda x: x) if num_envs == 1 else (lambda x: jnp.full((num_envs,), x))
    zi, zf = per_env(jnp.int32(0)), per_env(jnp.float32(0.0))
    carry = Carry(
        agent=ag,
        buffer=buf,
        env_state=es,
        obs=obs,
        key=key,
        step=z32,
        global_step=jnp.asarray(global_step, jnp.int32),
        episode=z32,
        ep_return=zf,
        ep_length=zi,
        ep_critic_loss=zf,
        ep_actor_loss=zf,
        ep_n_critic=zi,
        ep_n_actor=zi,
    )
    # distinct buffers for every leaf: the chunk donates its argument
    return jax.tree.map(lambda x: jnp.array(x, copy=True), carry)


def next_part_carry(prev: Carry, core: Any, keep_buffer: bool) -> Carry:
    """Carry that starts a new part from ``prev``: same agent, new env, counters at zero.

    The replay buffer is kept (``keep_buffer``) or emptied; the global step continues. A
    kept buffer's newest rows (the episodes the part's end cut) are marked as episode ends
    where it keeps them, so that no n-step return runs on into the new part.
    """
    n = carry_num_envs(prev)
    key, k_env = jax.random.split(prev.key)
    env_state, obs = reset_envs(core, k_env, n)
    buf = prev.buffer
    if not keep_buffer:
        buf = buffer_init(buf.capacity, buf.data.obs.shape[-1], buf.data.action.shape[-1],
                          ends=buf.ends is not None)  # fmt: skip
    elif buf.ends is not None:
        last = (buf.ptr - 1 - jnp.arange(n)) % buf.capacity
        buf = buf._replace(ends=buf.ends.at[last].set(jnp.where(buf.size > 0, 1.0, 0.0)))
    return _fresh_counters(prev.agent, buf, env_state, obs, key, prev.global_step, n)


def mirror_batch(batch: Batch, flip: Array, obs_signs: Array, action_signs: Array) -> Batch:
    """``batch`` with the transitions where ``flip`` is true replaced by their mirror images
    (each observation and action entry times its sign; reward and termination unchanged)."""
    f = flip[:, None]
    return batch._replace(
        obs=jnp.where(f, batch.obs * obs_signs, batch.obs),
        action=jnp.where(f, batch.action * action_signs, batch.action),
        next_obs=jnp.where(f, batch.next_obs * obs_signs, batch.next_obs),
    )


def _mirrored_sampler(
    core: Any, prob: float, batch_size: int, n_step: int = 1, stride: int = 1,
    gamma: float = 0.99,
) -> Callable[..., Batch]:  # fmt: skip
    """``sample(buffer, key)``: a uniform minibatch, each transition mirrored with ``prob``
    (``train.mirror``); with 0 the plain sample, with the same keys as before. With
    ``n_step > 1`` the transitions are n-step ones (``stride`` = the environments)."""

    def buffer_sample(buf: ReplayBuffer, key: Array, b: int) -> Batch:
        if n_step > 1:
            return buffer_sample_nstep(buf, key, b, n_step, stride, gamma)
        return _uniform(buf, key, b)

    if prob <= 0:
        return lambda buf, key: buffer_sample(buf, key, batch_size)
    from auvpf.tasks.observations import ACTION_MIRROR

    signs = core.observation.mirror
    if signs is None:
        raise ValueError(
            f"train.mirror: observation {core.config.observation!r} is not mirror-symmetric"
        )
    obs_signs = jnp.asarray(signs, jnp.float32)
    action_signs = jnp.asarray(ACTION_MIRROR, jnp.float32)

    def sample(buf: ReplayBuffer, key: Array) -> Batch:
        k_s, k_m = jax.random.split(key)
        flip = jax.random.uniform(k_m, (batch_size,)) < prob
        return mirror_batch(buffer_sample(buf, k_s, batch_size), flip, obs_signs, action_signs)

    return sample


def make_step(
    agent: TD3,
    core: Any,
    tcfg: TrainConfig,
    episodes: int,
    total_steps: int = 0,
    masked: bool = False,
) -> Callable[[Carry], tuple[Carry, StepOut]]:
    """One environment step with its updates, as a pure function of the carry.

    A finished part idles through ``lax.cond``. With ``masked`` (used under ``vmap``,
    where a cond turns into a select over the whole carry, replay buffer included)
    the step instead always runs and gates each effect on ``active``: a row-sized
    buffer write, no update, unchanged env, key and counters. Both give the same values.
    A masked step runs under ``vmap(..., axis_name=SEED_AXIS)`` (:func:`make_chunk`): its
    update takes the delayed actor step's cond over the seeds (``TD3.update``'s
    ``seed_axis``).
    """
    limit = total_steps if total_steps > 0 else _NO_LIMIT
    a = agent.config
    sample = _mirrored_sampler(core, tcfg.mirror, a.batch_size, a.n_step, tcfg.num_envs, a.gamma)
    axis = SEED_AXIS if masked else None
    live = _live_step(agent, core, tcfg, _updates(agent, tcfg, sample, axis))
    idle = _idle_step(tcfg.num_envs)

    def step(c: Carry) -> tuple[Carry, StepOut]:
        active = (c.episode < episodes) & (c.step < limit)
        if masked:
            return live(c, active)
        return jax.lax.cond(active, live, idle, c)

    return step


def _updates(
    agent: TD3, tcfg: TrainConfig, sample: Callable[..., Batch], seed_axis: str | None = None
) -> Callable[..., tuple]:
    """``updates(agent_state, buffer, key)``: ``train.gradient_steps`` TD3/DDPG updates on
    sampled minibatches; returns the new state, the summed critic and actor losses and
    the counts of critic and actor updates."""

    def updates(ag: AgentState, buf: ReplayBuffer, key: Array) -> tuple[AgentState, Array, ...]:
        def one(carry: tuple, k: Array) -> tuple:
            a, cl, al, na = carry
            k_s, k_u = jax.random.split(k)
            a, info = agent.update(a, sample(buf, k_s), k_u, seed_axis)
            did = ~jnp.isnan(info.actor_loss)
            return (
                a,
                cl + info.critic_loss,
                al + jnp.where(did, info.actor_loss, 0.0),
                na + did.astype(jnp.int32),
            ), None

        init = (ag, jnp.float32(0.0), jnp.float32(0.0), jnp.int32(0))
        (ag, cl, al, na), _ = jax.lax.scan(one, init, jax.random.split(key, tcfg.gradient_steps))
        return ag, cl, al, jnp.int32(tcfg.gradient_steps), na

    return updates


def _no_updates(ag: AgentState, buf: ReplayBuffer, key: Array) -> tuple:
    """What :func:`_updates` returns when no update is due (the same shapes)."""
    return ag, jnp.float32(0.0), jnp.float32(0.0), jnp.int32(0), jnp.int32(0)


def _live_step(
    agent: TD3, core: Any, tcfg: TrainConfig, updates: Callable[..., tuple]
) -> Callable[..., tuple[Carry, StepOut]]:
    """``live(carry, gate=None)``: the step of a part still running (collection, then
    learning); with ``gate`` (under ``vmap``) each effect is gated on it. With
    ``train.num_envs`` > 1 it is a vector step (:func:`~auvpf.training.vector.vector_ops`)."""
    cfg = agent.config
    start_updates = max(tcfg.learning_starts, cfg.batch_size)
    n_act, n = agent.action_size, tcfg.num_envs
    ops = vector_ops(core, n, cfg.exploration_noise, cfg.exploration_noise_max)
    keep_ends = cfg.n_step > 1

    def live(c: Carry, gate: Array | None = None) -> tuple[Carry, StepOut]:
        key, k_rand, k_noise, k_reset, k_upd = jax.random.split(c.key, 5)
        warm = c.buffer.size < tcfg.learning_starts
        shape = (n_act,) if n == 1 else (n, n_act)
        a_rand = jax.random.uniform(k_rand, shape, jnp.float32, -1.0, 1.0)
        noise = ops.sigma * jax.random.normal(k_noise, shape, jnp.float32)
        if hasattr(agent, "sample_action"):  # SAC: a draw of its own stochastic policy
            a_pol = agent.sample_action(c.agent, c.obs, k_noise)
        else:
            a_pol = jnp.clip(agent.act(c.agent.actor, c.obs) + noise, -1.0, 1.0)
        action = jnp.where(warm, a_rand, a_pol)

        es, next_obs, reward, terminated, truncated, info = ops.step(c.env_state, action)
        ended = terminated | truncated
        # bootstrap through truncation: only a true terminal state has terminated = 1
        tr = Batch(c.obs, action, reward, next_obs, terminated.astype(jnp.float32))
        buf = ops.add(c.buffer, tr, gate, ended if keep_ends else None)
        done = ended if gate is None else ended & gate
        es, obs = ops.reset(done, k_reset, es, next_obs)

        vstep = c.step if n == 1 else c.step // n  # train_freq counts vector steps
        do_upd = (buf.size >= start_updates) & (vstep % tcfg.train_freq == 0)
        if gate is not None:
            do_upd = do_upd & gate
        ag, cl, al, nc, na = jax.lax.cond(do_upd, updates, _no_updates, c.agent, buf, k_upd)

        ep_return = c.ep_return + reward
        ep_length = c.ep_length + 1
        ep_cl, ep_al = c.ep_critic_loss + cl, c.ep_actor_loss + al
        ep_nc, ep_na = c.ep_n_critic + nc, c.ep_n_actor + na
        nan = jnp.float32(jnp.nan)
        bad = ops.nonfinite(a_pol, reward, next_obs, cl)
        out = StepOut(
            done=done,
            ep_return=ep_return,
            ep_length=ep_length,
            success=jnp.asarray(info["is_success"], bool),
            critic_loss=jnp.where(ep_nc > 0, ep_cl / jnp.maximum(ep_nc, 1), nan),
            actor_loss=jnp.where(ep_na > 0, ep_al / jnp.maximum(ep_na, 1), nan),
            global_step=ops.per_env(c.global_step + n),
            nonfinite=bad if gate is None else jnp.where(gate, bad, 0),
        )
        keep = lambda x: jnp.where(done, jnp.zeros_like(x), x)  # noqa: E731
        n_done = done.astype(jnp.int32) if n == 1 else jnp.sum(done, dtype=jnp.int32)
        nxt = Carry(
            agent=ag, buffer=buf, env_state=es, obs=obs, key=key, step=c.step + n,
            global_step=c.global_step + n, episode=c.episode + n_done,
            ep_return=keep(ep_return), ep_length=keep(ep_length), ep_critic_loss=keep(ep_cl),
            ep_actor_loss=keep(ep_al), ep_n_critic=keep(ep_nc), ep_n_actor=keep(ep_na),
        )  # fmt: skip
        if gate is not None:
            nxt, out = _gated(nxt, out, c, gate)
            out = out._replace(global_step=ops.per_env(nxt.global_step))
        return nxt, out

    return live


def _gated(nxt: Carry, out: StepOut, c: Carry, gate: Array) -> tuple[Carry, StepOut]:
    """``nxt`` with the env, key and counters of ``c`` where ``gate`` is false (agent and
    buffer are gated where they change), and ``out`` with its global step."""
    small = lambda new, old: jnp.where(gate, new, old)  # noqa: E731
    nxt = nxt._replace(
        **{
            f: jax.tree.map(small, getattr(nxt, f), getattr(c, f))
            for f in Carry._fields
            if f not in ("agent", "buffer")
        }
    )
    return nxt, out._replace(global_step=nxt.global_step)


def _idle_step(n: int) -> Callable[[Carry], tuple[Carry, StepOut]]:
    """The step of a finished part: the carry unchanged, an output of no episode (with a
    trailing axis of ``n`` environments where ``n > 1``)."""
    per_env = (lambda x: x) if n == 1 else (lambda x: jnp.full((n,), x))

    def idle(c: Carry) -> tuple[Carry, StepOut]:
        zf = jnp.float32(0.0)
        return c, StepOut(
            done=per_env(jnp.asarray(False)),
            ep_return=per_env(zf),
            ep_length=per_env(jnp.int32(0)),
            success=per_env(jnp.asarray(False)),
            critic_loss=per_env(zf),
            actor_loss=per_env(zf),
            global_step=per_env(c.global_step),
            nonfinite=per_env(jnp.int32(0)),
        )

    return idle


def make_chunk(
    agent: TD3, core: Any, tcfg: TrainConfig, episodes: int, total_steps: int = 0, n_seeds: int = 0
) -> Callable[[Carry], tuple[Carry, StepOut]]:
    """Jitted ``lax.scan`` of ``tcfg.chunk_steps`` steps; the carry argument is donated.

    ``n_seeds > 0`` maps the chunk over a leading seed axis of the carry (``vmap``).
    """
    step = make_step(agent, core, tcfg, episodes, total_steps, masked=n_seeds > 0)

    def chunk(c: Carry) -> tuple[Carry, StepOut]:
        return jax.lax.scan(lambda cc, _: step(cc), c, None, length=tcfg.chunk_steps)

    fn = jax.vmap(chunk, axis_name=SEED_AXIS) if n_seeds > 0 else chunk
    return jax.jit(fn, donate_argnums=0)


def part_finished(c: Carry, episodes: int, total_steps: int = 0) -> Array:
    """Whether a carry (or each seed of a batched carry) has finished its part."""
    limit = total_steps if total_steps > 0 else _NO_LIMIT
    return (c.episode >= episodes) | (c.step >= limit)
