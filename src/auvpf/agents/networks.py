"""Actor and critic networks (paper Fig. 5) in flax.

- Actor: FC 200 - ReLU - FC 100 - ReLU - FC 3 - tanh, so actions lie in [-1, 1]^3.
- Critic: [obs, action] concatenated at the input, FC 100 - ReLU - FC 100 - ReLU -
  FC 200 - ReLU - FC 1.

TD3's two critics are one module, :class:`CriticEnsemble`, made with
``nn.vmap`` over a stacked parameter axis: both critics run as one batched
matmul per layer instead of two separate networks, which is both simpler to
update (one optimizer state) and faster on a CPU core. DDPG uses the same
module with ``n_critics = 1``.

Weights use flax's defaults (LeCun-normal kernels, zero biases).
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp
from jax import Array

__all__ = ["Actor", "Critic", "CriticEnsemble"]


class Actor(nn.Module):
    """Deterministic policy mu(s) in [-1, 1]^action_size."""

    hidden: Sequence[int]
    """Hidden layer widths."""
    action_size: int
    """Number of actions (3: tau_u, tau_q, tau_r normalised)."""

    @nn.compact
    def __call__(self, obs: Array) -> Array:
        x = obs
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return jnp.tanh(nn.Dense(self.action_size)(x))


class Critic(nn.Module):
    """One action-value network Q(s, a) with [s, a] at the input."""

    hidden: Sequence[int]
    """Hidden layer widths."""

    @nn.compact
    def __call__(self, obs: Array, action: Array) -> Array:
        x = jnp.concatenate([obs, action], axis=-1)
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


class CriticEnsemble(nn.Module):
    """``n_critics`` independent critics with stacked parameters; returns (n_critics, ...)."""

    hidden: Sequence[int]
    """Hidden layer widths of each critic."""
    n_critics: int = 2
    """Number of critics (2 for TD3, 1 for DDPG)."""

    @nn.compact
    def __call__(self, obs: Array, action: Array) -> Array:
        stacked = nn.vmap(
            Critic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.n_critics,
        )
        return stacked(self.hidden, name="critics")(obs, action)
