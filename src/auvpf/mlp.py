"""The policy network's forward pass, written once for every array library.

A policy MLP is a list of layers ``(kernel (in, out), bias (out,))``, a hidden
activation and an output activation (the paper's Fig. 5: ReLU hidden, tanh out)::

    x_{k+1} = act_k(x_k W_k + b_k),    act_k = hidden for k < n - 1, output for the last

:func:`forward` computes it with NumPy (``xp=numpy``: ``Policy.predict``) or
``jax.numpy`` (the trainer's networks in :mod:`auvpf.agents.networks`, the evaluation
engine's MLP controller and the trainer's quick evaluation); :func:`layer_activations`
is the per-layer plan that the ONNX graph is built from. Activations are named, and
:data:`ACTIVATIONS` lists the known names (a policy file's ``network`` entry
records them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["ACTIVATIONS", "activation", "check_activation", "forward", "layer_activations"]

#: the activations a policy network may use
ACTIVATIONS = ("relu", "tanh", "identity")


def check_activation(name: Any) -> str:
    """``name`` itself, or a ValueError naming the known activations."""
    if not isinstance(name, str) or name not in ACTIVATIONS:
        raise ValueError(f"activation {name!r} is not known (known: {', '.join(ACTIVATIONS)})")
    return name


def activation(name: str, xp: Any = np) -> Callable[[Any], Any]:
    """The activation ``name`` for the array library ``xp`` (``numpy`` or ``jax.numpy``)."""
    check_activation(name)
    if name == "identity":
        return lambda x: x
    if name == "tanh":
        return xp.tanh
    if xp is np:
        return lambda x: np.maximum(x, 0.0)
    import jax

    return jax.nn.relu


def layer_activations(n_layers: int, hidden: str = "relu", output: str = "tanh") -> list[str]:
    """The activation of each of ``n_layers`` layers: ``hidden``, ..., ``hidden``, ``output``."""
    check_activation(hidden)
    check_activation(output)
    return [hidden] * (n_layers - 1) + [output]


def forward(
    layers: Sequence[tuple[Any, Any]],
    x: Any,
    hidden: str = "relu",
    output: str = "tanh",
    xp: Any = np,
) -> Any:
    """The MLP of ``layers`` on ``x`` (``(in,)`` or ``(N, in)``), in the arrays' own dtype."""
    acts = [activation(a, xp) for a in layer_activations(len(layers), hidden, output)]
    for (w, b), act in zip(layers, acts, strict=True):
        x = act(x @ w + b)
    return x
