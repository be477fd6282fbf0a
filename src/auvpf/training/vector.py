"""One environment or a vector of them: the operations of a training step that differ.

:func:`vector_ops` gives the step of :mod:`auvpf.training.loop` its environment step,
buffer insert, reset and non-finite check for one environment (``train.num_envs = 1``:
the unbatched program) or for N (``vmap`` of the task core, N buffer rows, a reset of
the environments that ended).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.agents.replay import ReplayBuffer, buffer_add, buffer_add_many

__all__ = ["VectorOps", "nonfinite_code", "reset_envs", "vector_ops"]


def nonfinite_code(a_pol: Array, reward: Array, obs: Array, critic_loss: Array) -> Array:
    """The :data:`auvpf.training.loop.NONFINITE` bits of one step (int32)."""
    bits = (
        jnp.where(jnp.all(jnp.isfinite(a_pol)), 0, 1)
        | jnp.where(jnp.isfinite(reward), 0, 2)
        | jnp.where(jnp.all(jnp.isfinite(obs)), 0, 4)
        | jnp.where(jnp.isfinite(critic_loss), 0, 8)
    )
    return bits.astype(jnp.int32)


def reset_envs(core: Any, key: Array, num_envs: int) -> tuple[Any, Array]:
    """``core.reset`` of one environment (``num_envs = 1``: unbatched, from ``key`` itself)
    or of ``num_envs`` (a leading axis; environment e from the e-th of ``split(key, N)``)."""
    if num_envs == 1:
        return core.reset(key)
    return jax.vmap(core.reset)(jax.random.split(key, num_envs))


class VectorOps(NamedTuple):
    """What differs between one environment and a vector of them (:func:`_vector_ops`)."""

    sigma: Any
    step: Callable[..., tuple]
    add: Callable[..., ReplayBuffer]
    reset: Callable[..., tuple[Any, Array]]
    nonfinite: Callable[..., Array]
    per_env: Callable[[Array], Array]


def vector_ops(core: Any, n: int, sigma: float, sigma_max: float) -> VectorOps:
    """The operations of a step of one environment (``n = 1``: the unbatched program) or of
    ``n`` environments: ``vmap`` of the core's step, N buffer rows, a reset of the
    environments that ended (when any did), per-environment non-finite codes and
    exploration noise stds (``agent.exploration_noise`` .. ``exploration_noise_max``)."""
    if n == 1:
        return VectorOps(sigma, core.step, buffer_add, _reset_one(core), nonfinite_code,
                          lambda x: x)  # fmt: skip
    if sigma_max > 0:
        stds = jnp.linspace(sigma, sigma_max, n, dtype=jnp.float32)[:, None]
    else:
        stds = jnp.float32(sigma)

    def reset(done: Array, key: Array, es: Any, next_obs: Array) -> tuple[Any, Array]:
        def fresh(es: Any, o: Array) -> tuple[Any, Array]:
            new = reset_envs(core, key, n)
            pick = lambda a, b: jnp.where(done.reshape((n,) + (1,) * (b.ndim - 1)), a, b)  # noqa: E731
            return jax.tree.map(pick, new, (es, o))

        return jax.lax.cond(jnp.any(done), fresh, lambda es, o: (es, o), es, next_obs)

    def nonfinite(a_pol: Array, reward: Array, obs: Array, critic_loss: Array) -> Array:
        return jax.vmap(nonfinite_code, in_axes=(0, 0, 0, None))(a_pol, reward, obs, critic_loss)

    return VectorOps(stds, jax.vmap(core.step), buffer_add_many, reset, nonfinite,
                      lambda x: jnp.full((n,), x))  # fmt: skip


def _reset_one(core: Any) -> Callable[..., tuple[Any, Array]]:
    def reset(done: Array, key: Array, es: Any, next_obs: Array) -> tuple[Any, Array]:
        return jax.lax.cond(done, lambda: core.reset(key), lambda: (es, next_obs))

    return reset
