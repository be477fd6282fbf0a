"""Plain-JAX networks for SAC and PPO, in the parameter layout the policy writer reads.

An MLP's parameters are ``{"params": {"Dense_0": {"kernel": (in, out), "bias": (out,)},
..., "Dense_<n-1>": ...}}``, the layout of the TD3 actor that
:func:`auvpf.training.logs.actor_layers` turns into a policy file's layers. The forward
pass is :func:`auvpf.mlp.forward`'s (ReLU hidden layers, a named output activation), so
a SAC or PPO actor written as a policy runs unchanged in ``evaluate``, ``ship``,
``export`` and ``compare``.

A critic ensemble stacks ``n`` such MLPs along a leading axis of every array
(``{"params": {"critics": {"Dense_i": {"kernel": (n, in, out), "bias": (n, out)}}}}``)
and runs them as one batched matmul per layer.

Initialisation (``weight_init``, as :mod:`auvpf.agents.networks`): ``"pytorch"`` draws
kernels and biases from U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (``torch.nn.Linear``);
``"flax"`` draws LeCun-normal kernels (variance 1/fan_in, truncated at 2 std) and zero biases.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.mlp import activation, layer_activations

__all__ = ["dense_init", "ensemble_apply", "ensemble_init", "layer_names", "mlp_apply",
           "mlp_hidden", "mlp_init"]  # fmt: skip


def dense_init(key: Array, fan_in: int, width: int, init: str) -> dict[str, Array]:
    """One layer's ``{"kernel": (fan_in, width), "bias": (width,)}`` (see the module docstring)."""
    k_w, k_b = jax.random.split(key)
    if init == "flax":
        std = (1.0 / fan_in) ** 0.5 / 0.87962566103423978  # truncated normal's std correction
        w = std * jax.random.truncated_normal(k_w, -2.0, 2.0, (fan_in, width), jnp.float32)
        return {"kernel": w, "bias": jnp.zeros((width,), jnp.float32)}
    if init != "pytorch":
        raise ValueError(f"unknown weight init '{init}' (expected 'pytorch' or 'flax')")
    bound = 1.0 / float(fan_in) ** 0.5
    return {
        "kernel": jax.random.uniform(k_w, (fan_in, width), jnp.float32, -bound, bound),
        "bias": jax.random.uniform(k_b, (width,), jnp.float32, -bound, bound),
    }


def mlp_init(key: Array, sizes: Sequence[int], init: str = "pytorch") -> dict[str, Any]:
    """An MLP of layer sizes ``(in, h_1, ..., out)`` in the actor's layout."""
    keys = jax.random.split(key, len(sizes) - 1)
    layers = {f"Dense_{i}": dense_init(k, sizes[i], sizes[i + 1], init) for i, k in enumerate(keys)}
    return {"params": layers}


def layer_names(params: dict[str, Any]) -> list[str]:
    """The layer names of an MLP's ``params``, in order (``Dense_0``, ``Dense_1``, ...)."""
    return sorted(params["params"], key=lambda n: int(n.split("_")[-1]))


def mlp_hidden(params: dict[str, Any], x: Array) -> tuple[Array, Array]:
    """``(h, z)``: the last hidden layer's features (after ReLU) and the output layer's
    pre-activation ``z = h W + b``."""
    names = layer_names(params)
    p = params["params"]
    for n in names[:-1]:
        x = jax.nn.relu(x @ p[n]["kernel"] + p[n]["bias"])
    last = p[names[-1]]
    return x, x @ last["kernel"] + last["bias"]


def mlp_apply(params: dict[str, Any], x: Array, output: str = "tanh") -> Array:
    """The MLP on ``x`` with ReLU hidden layers and ``output`` (as :func:`auvpf.mlp.forward`)."""
    names = layer_names(params)
    acts = layer_activations(len(names), "relu", output)
    for n, act in zip(names, acts, strict=True):
        layer = params["params"][n]
        x = activation(act, jnp)(x @ layer["kernel"] + layer["bias"])
    return x


def ensemble_init(
    key: Array, n: int, sizes: Sequence[int], init: str = "pytorch"
) -> dict[str, Any]:
    """``n`` MLPs of layer sizes ``sizes`` stacked along a leading axis of each array."""
    members = [mlp_init(k, sizes, init)["params"] for k in jax.random.split(key, n)]
    return {"params": {"critics": jax.tree.map(lambda *xs: jnp.stack(xs), *members)}}


def ensemble_apply(params: dict[str, Any], x: Array) -> Array:
    """Every member's scalar output on ``x`` (batch, in): shape (n, batch)."""
    p = params["params"]["critics"]
    names = sorted(p, key=lambda n: int(n.split("_")[-1]))
    h = jnp.einsum("bi,nio->nbo", x, p[names[0]]["kernel"]) + p[names[0]]["bias"][:, None, :]
    for n in names[1:]:
        h = jnp.einsum("nbi,nio->nbo", jax.nn.relu(h), p[n]["kernel"]) + p[n]["bias"][:, None, :]
    return h[..., 0]
