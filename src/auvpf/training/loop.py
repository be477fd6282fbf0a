"""The jitted training chunk: K environment steps, each with its gradient update(s).

Everything one seed's training changes lives in one pytree, :class:`Carry`:
agent (networks, targets, optimizer states), replay buffer, environment state,
RNG key and counters. A chunk is ``lax.scan`` of :func:`make_step` over K steps,
jitted with the carry donated, so the buffer is updated in place and nothing
leaves the device until the chunk ends. Several seeds run as ``vmap`` of the
same chunk over a leading seed axis of the carry.

One step (collection, then learning):

1. action = uniform random while the buffer holds fewer than ``learning_starts``
   transitions, else ``clip(mu(s) + N(0, exploration_noise), -1, 1)``;
2. env step; the transition ``(s, a, r, s', terminated)`` goes into the buffer with
   ``s'`` the true next observation (before any reset). Only termination stops the
   bootstrap: a time-limit truncation is stored as not terminated;
3. on termination or truncation the env is reset (the next step starts fresh);
4. every ``train_freq`` steps, ``gradient_steps`` TD3/DDPG updates on minibatches.

A step does nothing once the part's episode count or step budget is reached, so
every chunk has the same length (and the same compiled code) to the end.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.agents.replay import Batch, ReplayBuffer, buffer_add, buffer_init, buffer_sample
from auvpf.agents.td3 import TD3, AgentState
from auvpf.training.config import TrainConfig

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


def nonfinite_code(a_pol: Array, reward: Array, obs: Array, critic_loss: Array) -> Array:
    """The :data:`NONFINITE` bits of one step (int32)."""
    bits = (
        jnp.where(jnp.all(jnp.isfinite(a_pol)), 0, 1)
        | jnp.where(jnp.isfinite(reward), 0, 2)
        | jnp.where(jnp.all(jnp.isfinite(obs)), 0, 4)
        | jnp.where(jnp.isfinite(critic_loss), 0, 8)
    )
    return bits.astype(jnp.int32)


def init_carry(agent: TD3, core: Any, key: Array, buffer_size: int | None = None) -> Carry:
    """A fresh carry: new networks, an empty buffer and a reset environment."""
    k_agent, k_env, key = jax.random.split(key, 3)
    buf = buffer_init(buffer_size or agent.config.buffer_size, agent.obs_size, agent.action_size)
    env_state, obs = core.reset(k_env)
    return _fresh_counters(agent.init(k_agent), buf, env_state, obs, key, jnp.int32(0))


def _fresh_counters(
    ag: AgentState, buf: ReplayBuffer, es: Any, obs: Array, key: Array, global_step: Array
) -> Carry:
    z32, zf = jnp.int32(0), jnp.float32(0.0)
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
        ep_length=z32,
        ep_critic_loss=zf,
        ep_actor_loss=zf,
        ep_n_critic=z32,
        ep_n_actor=z32,
    )
    # distinct buffers for every leaf: the chunk donates its argument
    return jax.tree.map(lambda x: jnp.array(x, copy=True), carry)


def next_part_carry(prev: Carry, core: Any, keep_buffer: bool) -> Carry:
    """Carry that starts a new part from ``prev``: same agent, new env, counters at zero.

    The replay buffer is kept (``keep_buffer``) or emptied; the global step continues.
    """
    key, k_env = jax.random.split(prev.key)
    env_state, obs = core.reset(k_env)
    buf = prev.buffer
    if not keep_buffer:
        buf = buffer_init(buf.capacity, buf.data.obs.shape[-1], buf.data.action.shape[-1])
    return _fresh_counters(prev.agent, buf, env_state, obs, key, prev.global_step)


def mirror_batch(batch: Batch, flip: Array, obs_signs: Array, action_signs: Array) -> Batch:
    """``batch`` with the transitions where ``flip`` is true replaced by their mirror images
    (each observation and action entry times its sign; reward and termination unchanged)."""
    f = flip[:, None]
    return batch._replace(
        obs=jnp.where(f, batch.obs * obs_signs, batch.obs),
        action=jnp.where(f, batch.action * action_signs, batch.action),
        next_obs=jnp.where(f, batch.next_obs * obs_signs, batch.next_obs),
    )


def _mirrored_sampler(core: Any, prob: float, batch_size: int) -> Callable[..., Batch]:
    """``sample(buffer, key)``: a uniform minibatch, each transition mirrored with ``prob``
    (``train.mirror``); with 0 the plain sample, with the same keys as before."""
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
    sample = _mirrored_sampler(core, tcfg.mirror, agent.config.batch_size)
    axis = SEED_AXIS if masked else None
    live = _live_step(agent, core, tcfg, _updates(agent, tcfg, sample, axis))

    def step(c: Carry) -> tuple[Carry, StepOut]:
        active = (c.episode < episodes) & (c.step < limit)
        if masked:
            return live(c, active)
        return jax.lax.cond(active, live, _idle, c)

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
    learning); with ``gate`` (under ``vmap``) each effect is gated on it."""
    cfg = agent.config
    start_updates = max(tcfg.learning_starts, cfg.batch_size)
    n_act = agent.action_size

    def live(c: Carry, gate: Array | None = None) -> tuple[Carry, StepOut]:
        key, k_rand, k_noise, k_reset, k_upd = jax.random.split(c.key, 5)
        warm = c.buffer.size < tcfg.learning_starts
        a_rand = jax.random.uniform(k_rand, (n_act,), jnp.float32, -1.0, 1.0)
        noise = cfg.exploration_noise * jax.random.normal(k_noise, (n_act,), jnp.float32)
        a_pol = jnp.clip(agent.act(c.agent.actor, c.obs) + noise, -1.0, 1.0)
        action = jnp.where(warm, a_rand, a_pol)

        es, next_obs, reward, terminated, truncated, info = core.step(c.env_state, action)
        # bootstrap through truncation: only a true terminal state has terminated = 1
        buf = buffer_add(
            c.buffer, Batch(c.obs, action, reward, next_obs, terminated.astype(jnp.float32)), gate
        )
        done = terminated | truncated if gate is None else (terminated | truncated) & gate
        es, obs = jax.lax.cond(done, lambda: core.reset(k_reset), lambda: (es, next_obs))

        do_upd = (buf.size >= start_updates) & (c.step % tcfg.train_freq == 0)
        if gate is not None:
            do_upd = do_upd & gate
        ag, cl, al, nc, na = jax.lax.cond(do_upd, updates, _no_updates, c.agent, buf, k_upd)

        ep_return = c.ep_return + reward
        ep_length = c.ep_length + 1
        ep_cl, ep_al = c.ep_critic_loss + cl, c.ep_actor_loss + al
        ep_nc, ep_na = c.ep_n_critic + nc, c.ep_n_actor + na
        nan = jnp.float32(jnp.nan)
        bad = nonfinite_code(a_pol, reward, next_obs, cl)
        out = StepOut(
            done=done,
            ep_return=ep_return,
            ep_length=ep_length,
            success=jnp.asarray(info["is_success"], bool),
            critic_loss=jnp.where(ep_nc > 0, ep_cl / jnp.maximum(ep_nc, 1), nan),
            actor_loss=jnp.where(ep_na > 0, ep_al / jnp.maximum(ep_na, 1), nan),
            global_step=c.global_step + 1,
            nonfinite=bad if gate is None else jnp.where(gate, bad, 0),
        )
        keep = lambda x: jnp.where(done, jnp.zeros_like(x), x)  # noqa: E731
        nxt = Carry(
            agent=ag, buffer=buf, env_state=es, obs=obs, key=key, step=c.step + 1,
            global_step=c.global_step + 1, episode=c.episode + done.astype(jnp.int32),
            ep_return=keep(ep_return), ep_length=keep(ep_length), ep_critic_loss=keep(ep_cl),
            ep_actor_loss=keep(ep_al), ep_n_critic=keep(ep_nc), ep_n_actor=keep(ep_na),
        )  # fmt: skip
        if gate is not None:
            nxt, out = _gated(nxt, out, c, gate)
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


def _idle(c: Carry) -> tuple[Carry, StepOut]:
    """The step of a finished part: the carry unchanged, an output of no episode."""
    zf = jnp.float32(0.0)
    return c, StepOut(
        done=jnp.asarray(False),
        ep_return=zf,
        ep_length=jnp.int32(0),
        success=jnp.asarray(False),
        critic_loss=zf,
        actor_loss=zf,
        global_step=c.global_step,
        nonfinite=jnp.int32(0),
    )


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
