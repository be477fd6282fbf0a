"""A ring replay buffer that lives on the device as a pytree of arrays.

Inserting writes one row in place (``.at[i].set``); under ``lax.scan`` with the
buffer in the carry, and with the carry donated to the jitted chunk, XLA
updates the arrays in place instead of copying the 100,000-row buffer.

With N environments (``train.num_envs``) a vector step writes N consecutive rows,
environment e at ``ptr + e`` (mod capacity): environment e's next transition is
always N rows on. The n-step sampler (:func:`buffer_sample_nstep`) follows that
stride, and stops at an episode's end (the ``ends`` rows, kept only for it).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

__all__ = [
    "Batch",
    "ReplayBuffer",
    "buffer_add",
    "buffer_add_many",
    "buffer_init",
    "buffer_sample",
    "buffer_sample_nstep",
]


class Batch(NamedTuple):
    """A minibatch of transitions (s, a, r, s', terminated)."""

    obs: Array
    action: Array
    reward: Array
    next_obs: Array
    terminated: Array
    """1.0 where s' is terminal (no bootstrap); truncation is stored as 0.0 (bootstrap)."""
    discount: Array | None = None
    """Per transition, the factor of the bootstrap ``gamma^m`` of an m-step return
    (:func:`buffer_sample_nstep`); None = ``gamma`` (one step). Never stored."""


class ReplayBuffer(NamedTuple):
    """Fixed-capacity ring buffer; ``size`` grows to capacity, ``ptr`` is the next row."""

    data: Batch
    ptr: Array
    size: Array
    ends: Array | None = None
    """1.0 where the row's episode ended (terminated or truncated); only kept for n-step
    returns (``buffer_init(..., ends=True)``), None otherwise (no leaves: a one-step
    buffer's checkpoint is unchanged)."""

    @property
    def capacity(self) -> int:
        return self.data.reward.shape[-1]


def buffer_init(capacity: int, obs_size: int, action_size: int, ends: bool = False) -> ReplayBuffer:
    """An empty buffer of ``capacity`` float32 transitions (with ``ends`` rows for n-step
    returns)."""
    z = jnp.zeros
    data = Batch(
        obs=z((capacity, obs_size), jnp.float32),
        action=z((capacity, action_size), jnp.float32),
        reward=z((capacity,), jnp.float32),
        next_obs=z((capacity, obs_size), jnp.float32),
        terminated=z((capacity,), jnp.float32),
    )
    e = z((capacity,), jnp.float32) if ends else None
    return ReplayBuffer(data=data, ptr=jnp.int32(0), size=jnp.int32(0), ends=e)


def buffer_add(
    buf: ReplayBuffer, tr: Batch, active: Array | None = None, ends: Array | None = None
) -> ReplayBuffer:
    """Insert one transition (unbatched fields) at ``ptr``, overwriting the oldest when full.

    With ``active`` (a boolean scalar) given, an inactive insert rewrites the row it would
    overwrite with its old contents and leaves ``ptr`` and ``size``: a row-sized select,
    for ``vmap`` (where a select over the whole buffer would copy it every step).
    ``ends`` (whether the episode ended) is stored where the buffer keeps episode ends.
    """
    i = buf.ptr
    cap = buf.capacity
    e = buf.ends
    if active is None:
        data = jax.tree.map(lambda store, x: store.at[i].set(x.astype(store.dtype)), buf.data, tr)
        if e is not None and ends is not None:
            e = e.at[i].set(ends.astype(e.dtype))
        return ReplayBuffer(data=data, ptr=(i + 1) % cap, size=jnp.minimum(buf.size + 1, cap),
                            ends=e)  # fmt: skip
    data = jax.tree.map(
        lambda store, x: store.at[i].set(jnp.where(active, x.astype(store.dtype), store[i])),
        buf.data,
        tr,
    )
    if e is not None and ends is not None:
        e = e.at[i].set(jnp.where(active, ends.astype(e.dtype), e[i]))
    n = active.astype(jnp.int32)
    return ReplayBuffer(data=data, ptr=(i + n) % cap, size=jnp.minimum(buf.size + n, cap),
                        ends=e)  # fmt: skip


def buffer_add_many(
    buf: ReplayBuffer, tr: Batch, active: Array | None = None, ends: Array | None = None
) -> ReplayBuffer:
    """Insert N transitions (fields with a leading axis of N) at rows ``ptr .. ptr + N - 1``
    (mod capacity), overwriting the oldest; ``active`` and ``ends`` as :func:`buffer_add`
    and the episode-end flags of the rows (stored where the buffer keeps them)."""
    n = tr.reward.shape[0]
    cap = buf.capacity
    idx = (buf.ptr + jnp.arange(n, dtype=jnp.int32)) % cap

    def put(store: Array, x: Array) -> Array:
        x = x.astype(store.dtype)
        return store.at[idx].set(x if active is None else jnp.where(active, x, store[idx]))

    data = jax.tree.map(put, buf.data, tr)
    e = buf.ends if buf.ends is None or ends is None else put(buf.ends, ends)
    k = n if active is None else n * active.astype(jnp.int32)
    return ReplayBuffer(data=data, ptr=(buf.ptr + k) % cap, size=jnp.minimum(buf.size + k, cap),
                        ends=e)  # fmt: skip


def buffer_sample_nstep(
    buf: ReplayBuffer, key: Array, batch_size: int, n_step: int, stride: int, gamma: float
) -> Batch:
    """A uniform sample of n-step transitions: each sampled row i, followed through its
    environment's next rows ``i + k stride`` (k < ``n_step``; ``stride`` = the number of
    environments), as ``(s_i, a_i, sum_{k<m} gamma^k r_{i+k stride}, s'_{last},
    terminated_{last}, discount = gamma^m)``. The sum stops (m < n_step) after a row whose
    episode ended, or at the newest row of the environment. Needs the ``ends`` rows."""
    if buf.ends is None:
        raise ValueError("n-step sampling needs a buffer with episode ends (ends=True)")
    cap = buf.capacity
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    newer = (buf.ptr - 1 - idx) % cap  # rows written after row i (the ring's order)
    d = buf.data
    reward, last = d.reward[idx], idx
    disc = jnp.full((batch_size,), gamma, jnp.float32)
    alive = buf.ends[idx] == 0.0
    for k in range(1, n_step):
        j = (idx + k * stride) % cap
        ok = alive & (k * stride <= newer)
        reward = reward + jnp.where(ok, gamma**k * d.reward[j], 0.0)
        last = jnp.where(ok, j, last)
        disc = jnp.where(ok, jnp.float32(gamma ** (k + 1)), disc)
        alive = ok & (buf.ends[j] == 0.0)
    return Batch(obs=d.obs[idx], action=d.action[idx], reward=reward, next_obs=d.next_obs[last],
                 terminated=d.terminated[last], discount=disc)  # fmt: skip


def buffer_sample(buf: ReplayBuffer, key: Array, batch_size: int) -> Batch:
    """Uniform sample with replacement from the filled rows."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return jax.tree.map(lambda store: store[idx], buf.data)
