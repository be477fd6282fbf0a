"""Fast deterministic evaluation of an exported policy on a task core (jitted, vmapped).

Used to compare a trained policy with the untrained one (tests) and our trainer
with Stable-Baselines3 (benchmarks) on the same episodes: the episodes' initial
conditions come from ``jax.random.PRNGKey(seed)``, so every policy is scored
on the same draws. The paper-figure evaluation lives in :mod:`auvpf.evaluation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.mlp import forward

__all__ = ["episode_returns", "mlp_apply"]


def mlp_apply(layers: Sequence[tuple[Any, Any]], obs: jax.Array) -> jax.Array:
    """The policy MLP (:func:`auvpf.mlp.forward`: ReLU hidden, tanh output) in JAX."""
    return forward(layers, obs, "relu", "tanh", jnp)


def episode_returns(
    layers: Sequence[tuple[Any, Any]], core: Any, n_episodes: int = 16, seed: int = 12345
) -> np.ndarray:
    """Undiscounted return of each of ``n_episodes`` deterministic episodes.

    Each episode runs to ``core.max_steps`` steps or to termination (rewards after a
    termination are not counted).
    """
    params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in layers]

    def one(key: jax.Array) -> jax.Array:
        state, obs = core.reset(key)

        def body(carry: tuple, _: Any) -> tuple:
            s, o, ret, alive = carry
            s, o, r, term, _trunc, _ = core.step(s, mlp_apply(params, o))
            ret = ret + jnp.where(alive, r, 0.0)
            return (s, o, ret, alive & ~term), None

        init = (state, obs, jnp.float32(0.0), jnp.asarray(True))
        (_, _, ret, _), _ = jax.lax.scan(body, init, None, length=core.max_steps)
        return ret

    keys = jax.random.split(jax.random.PRNGKey(seed), n_episodes)
    return np.asarray(jax.jit(jax.vmap(one))(keys))
