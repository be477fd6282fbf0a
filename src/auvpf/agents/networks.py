"""Actor and critic networks (paper Fig. 5) in plain JAX.

- Actor: FC 200 - ReLU - FC 100 - ReLU - FC 3 - tanh, so actions lie in [-1, 1]^3.
- Critic: [obs, action] concatenated at the input, FC 100 - ReLU - FC 100 - ReLU -
  FC 200 - ReLU - FC 1.

A network's parameters are a plain pytree of arrays::

    {"params": {"Dense_0": {"kernel": (in, out), "bias": (out,)}, "Dense_1": ..., ...}}

and its forward pass is :func:`auvpf.mlp.forward` with ``xp=jax.numpy``, the same
function that ``Policy.predict`` (NumPy) and the ONNX export run, so the trainer, the
shipped policy and the exported graph compute one network. The layout is the one
the trainer has always written (checkpoints, run folders) and :func:`actor_layers`
reads the ``(kernel, bias)`` list of the policy files from it.

TD3's two critics are one :class:`CriticEnsemble`: every leaf of
``{"params": {"critics": {"Dense_0": ...}}}`` has a leading axis of length
``n_critics`` and the critics run under ``jax.vmap``, one batched matmul per layer,
which is both simpler to update (one optimizer state) and faster on a CPU core. DDPG
uses the same network with ``n_critics = 1``.

Initialisation (``weight_init``): ``"pytorch"`` (the default) draws kernels and biases
from U(-1/sqrt(fan_in), 1/sqrt(fan_in)), as ``torch.nn.Linear`` does and so the
Stable-Baselines3 reference; ``"flax"`` draws LeCun-normal kernels (a truncated normal
of variance 1/fan_in, ``jax.nn.initializers.lecun_normal``) and zero biases, the
defaults of the flax library with which the shipped ``td3-paper``/``ddpg-paper`` were
trained. The random keys are derived from the network's key as flax derived them
(:func:`layer_key`), so a seed gives the same parameters, bit for bit, as it did when
the networks were flax modules.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from auvpf.mlp import forward

__all__ = [
    "INITS",
    "Actor",
    "Critic",
    "CriticEnsemble",
    "actor_layers",
    "dense",
    "init_mlp",
    "layer_key",
    "mlp_layers",
]

#: the known ``weight_init`` values (see the module docstring)
INITS = ("pytorch", "flax")

Params = dict[str, Any]
"""``{"params": {"Dense_<i>": {"kernel": ..., "bias": ...}}}`` (see the module docstring)."""


def layer_key(key: Array, *path: str | int) -> Array:
    """The key of a parameter at ``path`` (layer name, then draw number 1, 2, ...).

    ``fold_in(key, h)`` with ``h`` the first four bytes (big-endian) of the SHA-1 of the
    path's parts (strings as UTF-8, integers as their shortest big-endian bytes): the
    derivation of flax's ``Module.init``, kept so that a seed's parameters are those
    that its earlier runs were trained from.
    """
    digest = hashlib.sha1(usedforsecurity=False)  # a key derivation, not a security hash
    for part in path:
        if isinstance(part, str):
            digest.update(part.encode("utf-8"))
        else:
            digest.update(int(part).to_bytes((int(part).bit_length() + 7) // 8, "big"))
    return jax.random.fold_in(key, jnp.uint32(int.from_bytes(digest.digest()[:4], "big")))


def dense(
    key: Array, fan_in: int, width: int, init: str, path: tuple[str, ...]
) -> dict[str, Array]:
    """``{"kernel": (fan_in, width), "bias": (width,)}`` of the layer at ``path`` (its
    name, after that of the network in an ensemble), drawn by ``init``.

    Raises
    ------
    ValueError
        ``init`` is not one of :data:`INITS`.
    """
    shape = (fan_in, width)
    k_kernel, k_bias = layer_key(key, *path, 1), layer_key(key, *path, 2)
    if init == "flax":
        kernel = jax.nn.initializers.lecun_normal()(k_kernel, shape, jnp.float32)
        return {"kernel": kernel, "bias": jnp.zeros((width,), jnp.float32)}
    if init != "pytorch":
        raise ValueError(f"unknown weight init '{init}' (expected one of {INITS})")
    bound = 1.0 / float(fan_in) ** 0.5
    uniform = jax.nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform")
    return {
        "kernel": uniform(k_kernel, shape, jnp.float32),
        "bias": jax.random.uniform(k_bias, (width,), jnp.float32, -bound, bound),
    }


def init_mlp(
    key: Array, sizes: Sequence[int], init: str = "pytorch", prefix: tuple[str, ...] = ()
) -> Params:
    """Parameters of an MLP with layer sizes ``sizes`` = (in, hidden..., out); ``prefix``
    is the path of the network in an ensemble (its layers' keys fold it in)."""
    return {
        "params": {
            f"Dense_{i}": dense(key, int(fan_in), int(width), init, (*prefix, f"Dense_{i}"))
            for i, (fan_in, width) in enumerate(itertools.pairwise(sizes))
        }
    }


def mlp_layers(layers: dict[str, Any]) -> list[tuple[Any, Any]]:
    """The ``(kernel, bias)`` list of ``{"Dense_<i>": {...}}`` in layer order."""
    names = sorted(layers, key=lambda n: int(n.split("_")[-1]))
    return [(layers[n]["kernel"], layers[n]["bias"]) for n in names]


def actor_layers(params: Params) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(kernel, bias)`` of each layer of :class:`Actor` parameters, as NumPy arrays."""
    return [(np.asarray(w), np.asarray(b)) for w, b in mlp_layers(params["params"])]


def _size(x: Any) -> int:
    return int(x.shape[-1])


@dataclass(frozen=True)
class Actor:
    """Deterministic policy mu(s) in [-1, 1]^action_size."""

    hidden: Sequence[int]
    """Hidden layer widths."""
    action_size: int
    """Number of actions (3: tau_u, tau_q, tau_r normalised)."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

    def init(self, key: Array, obs: Array) -> Params:
        """Fresh parameters for observations shaped like ``obs`` (``(..., obs_size)``)."""
        return init_mlp(key, (_size(obs), *self.hidden, self.action_size), self.weight_init)

    def apply(self, params: Params, obs: Array) -> Array:
        """mu(obs): ReLU hidden layers, tanh output (:func:`auvpf.mlp.forward`)."""
        return forward(mlp_layers(params["params"]), obs, "relu", "tanh", xp=jnp)


@dataclass(frozen=True)
class Critic:
    """One action-value network Q(s, a) with [s, a] at the input."""

    hidden: Sequence[int]
    """Hidden layer widths."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

    def init(self, key: Array, obs: Array, action: Array, prefix: tuple[str, ...] = ()) -> Params:
        """Fresh parameters for inputs shaped like ``obs`` and ``action`` (``prefix``: see
        :func:`init_mlp`)."""
        sizes = (_size(obs) + _size(action), *self.hidden, 1)
        return init_mlp(key, sizes, self.weight_init, prefix)

    def apply(self, params: Params, obs: Array, action: Array) -> Array:
        """Q(obs, action), shape ``obs.shape[:-1]``: ReLU hidden layers, linear output."""
        x = jnp.concatenate([obs, action], axis=-1)
        return forward(mlp_layers(params["params"]), x, "relu", "identity", xp=jnp)[..., 0]


@dataclass(frozen=True)
class CriticEnsemble:
    """``n_critics`` independent critics with stacked parameters; returns (n_critics, ...)."""

    hidden: Sequence[int]
    """Hidden layer widths of each critic."""
    n_critics: int = 2
    """Number of critics (2 for TD3, 1 for DDPG)."""
    weight_init: str = "pytorch"
    """Weight initialisation, one of INITS."""

    @property
    def member(self) -> Critic:
        """One critic of the ensemble (its parameters are one slice of the stacked ones)."""
        return Critic(self.hidden, self.weight_init)

    def init(self, key: Array, obs: Array, action: Array) -> Params:
        """Fresh stacked parameters: critic i is drawn from the i-th of ``n_critics`` keys
        split from ``key``, its layers' keys folding in the path ``("critics", "Dense_<j>")``."""
        keys = jax.random.split(key, self.n_critics)
        one = jax.vmap(lambda k: self.member.init(k, obs, action, ("critics",))["params"])(keys)
        return {"params": {"critics": one}}

    def apply(self, params: Params, obs: Array, action: Array) -> Array:
        """Q_i(obs, action) of every critic, shape ``(n_critics, *obs.shape[:-1])``."""
        return jax.vmap(lambda p: self.member.apply({"params": p}, obs, action))(
            params["params"]["critics"]
        )
