"""Actor and critic networks (paper Fig. 5) in flax.

- Actor: FC 200 - ReLU - FC 100 - ReLU - FC 3 - tanh, so actions lie in [-1, 1]^3.
- Critic: [obs, action] concatenated at the input, FC 100 - ReLU - FC 100 - ReLU -
  FC 200 - ReLU - FC 1.

TD3's two critics are one module, :class:`CriticEnsemble`, made with
``nn.vmap`` over a stacked parameter axis: both critics run as one batched
matmul per layer instead of two separate networks, which is both simpler to
update (one optimizer state) and faster on a CPU core. DDPG uses the same
module with ``n_critics = 1``.

Initialisation (``weight_init``): ``"pytorch"`` (the default) draws kernels and biases
from U(-1/sqrt(fan_in), 1/sqrt(fan_in)), as ``torch.nn.Linear`` does and so the
Stable-Baselines3 reference; ``"flax"`` uses flax's LeCun-normal kernels and zero
biases.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from jax import Array

from auvpf.mlp import activation, layer_activations

__all__ = ["INITS", "Actor", "Critic", "CriticEnsemble", "dense"]

INITS = ("pytorch", "flax")


def dense(width: int, fan_in: int, init: str) -> nn.Dense:
    """A Dense layer with the named initialisation (see the module docstring)."""
    if init == "flax":
        return nn.Dense(width)
    if init != "pytorch":
        raise ValueError(f"unknown weight init '{init}' (expected one of {INITS})")
    bound = 1.0 / float(fan_in) ** 0.5

    def bias_init(key: Array, shape: tuple[int, ...], dtype: object = jnp.float32) -> Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return nn.Dense(
        width,
        kernel_init=nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform"),
        bias_init=bias_init,
    )


class Actor(nn.Module):
    """Deterministic policy mu(s) in [-1, 1]^action_size."""

    hidden: Sequence[int]
    """Hidden layer widths."""
    action_size: int
    """Number of actions (3: tau_u, tau_q, tau_r normalised)."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

    @nn.compact
    def __call__(self, obs: Array) -> Array:
        # the layers and activations of auvpf.mlp.forward, which the exported policy runs
        widths = (*self.hidden, self.action_size)
        x = obs
        for width, act in zip(widths, layer_activations(len(widths)), strict=True):
            x = activation(act, jnp)(dense(width, x.shape[-1], self.weight_init)(x))
        return x


class Critic(nn.Module):
    """One action-value network Q(s, a) with [s, a] at the input."""

    hidden: Sequence[int]
    """Hidden layer widths."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

    @nn.compact
    def __call__(self, obs: Array, action: Array) -> Array:
        x = jnp.concatenate([obs, action], axis=-1)
        for width in self.hidden:
            x = nn.relu(dense(width, x.shape[-1], self.weight_init)(x))
        return dense(1, x.shape[-1], self.weight_init)(x)[..., 0]


class CriticEnsemble(nn.Module):
    """``n_critics`` independent critics with stacked parameters; returns (n_critics, ...)."""

    hidden: Sequence[int]
    """Hidden layer widths of each critic."""
    n_critics: int = 2
    """Number of critics (2 for TD3, 1 for DDPG)."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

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
        return stacked(self.hidden, self.weight_init, name="critics")(obs, action)
