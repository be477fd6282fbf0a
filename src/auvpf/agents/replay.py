"""A ring replay buffer that lives on the device as a pytree of arrays.

Inserting writes one row in place (``.at[i].set``); under ``lax.scan`` with the
buffer in the carry, and with the carry donated to the jitted chunk, XLA
updates the arrays in place instead of copying the 100,000-row buffer.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

__all__ = ["Batch", "ReplayBuffer", "buffer_add", "buffer_init", "buffer_sample"]


class Batch(NamedTuple):
    """A minibatch of transitions (s, a, r, s', terminated)."""

    obs: Array
    action: Array
    reward: Array
    next_obs: Array
    terminated: Array
    """1.0 where s' is terminal (no bootstrap); truncation is stored as 0.0 (bootstrap)."""


class ReplayBuffer(NamedTuple):
    """Fixed-capacity ring buffer; ``size`` grows to capacity, ``ptr`` is the next row."""

    data: Batch
    ptr: Array
    size: Array

    @property
    def capacity(self) -> int:
        return self.data.reward.shape[-1]


def buffer_init(capacity: int, obs_size: int, action_size: int) -> ReplayBuffer:
    """An empty buffer of ``capacity`` float32 transitions."""
    z = jnp.zeros
    data = Batch(
        obs=z((capacity, obs_size), jnp.float32),
        action=z((capacity, action_size), jnp.float32),
        reward=z((capacity,), jnp.float32),
        next_obs=z((capacity, obs_size), jnp.float32),
        terminated=z((capacity,), jnp.float32),
    )
    return ReplayBuffer(data=data, ptr=jnp.int32(0), size=jnp.int32(0))


def buffer_add(buf: ReplayBuffer, tr: Batch, active: Array | None = None) -> ReplayBuffer:
    """Insert one transition (unbatched fields) at ``ptr``, overwriting the oldest when full.

    With ``active`` (a boolean scalar) given, an inactive insert rewrites the row it would
    overwrite with its old contents and leaves ``ptr`` and ``size``: a row-sized select,
    for ``vmap`` (where a select over the whole buffer would copy it every step).
    """
    i = buf.ptr
    cap = buf.capacity
    if active is None:
        data = jax.tree.map(lambda store, x: store.at[i].set(x.astype(store.dtype)), buf.data, tr)
        return ReplayBuffer(data=data, ptr=(i + 1) % cap, size=jnp.minimum(buf.size + 1, cap))
    data = jax.tree.map(
        lambda store, x: store.at[i].set(jnp.where(active, x.astype(store.dtype), store[i])),
        buf.data,
        tr,
    )
    n = active.astype(jnp.int32)
    return ReplayBuffer(data=data, ptr=(i + n) % cap, size=jnp.minimum(buf.size + n, cap))


def buffer_sample(buf: ReplayBuffer, key: Array, batch_size: int) -> Batch:
    """Uniform sample with replacement from the filled rows."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return jax.tree.map(lambda store: store[idx], buf.data)
