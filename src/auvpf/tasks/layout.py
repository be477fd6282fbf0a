"""The packed step: every per-step output of the core in one float32 vector.

The Gymnasium wrappers (:mod:`auvpf.envs`) fetch one array per step from the
device, and the evaluation engine (:mod:`auvpf.evaluation.engine`) keeps the
same layout for the trajectories it records. :data:`STEP_LAYOUT` lists the
entries and widths; the reward terms (:data:`TERM_NAMES`, derived from the
reward registry :mod:`auvpf.tasks.rewards`) and then the observation follow.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from auvpf.tasks.core import FAILURE_REASONS
from auvpf.tasks.rewards import TERM_NAMES

__all__ = [
    "SCALAR",
    "SLICES",
    "STEP_LAYOUT",
    "TERM_NAMES",
    "pack_reset",
    "pack_step",
    "unpack_info",
    "unpack_reset",
]


#: layout of the packed step output (name, width); the observation, whose width is the
#: core's ``obs_size``, follows the reward terms at the end
STEP_LAYOUT: tuple[tuple[str, int], ...] = (
    ("reward", 1), ("terminated", 1), ("time", 1), ("eta", 5), ("nu", 5),
    ("tau", 3), ("action", 3), ("waypoint_index", 1), ("theta_d", 1), ("psi_d", 1),
    ("u_d", 1), ("theta_e", 1), ("psi_e", 1), ("u_e", 1), ("along_track_error", 1),
    ("horizontal_cross_track_error", 1), ("vertical_track_error", 1),
    ("path_error", 1), ("failure", 1),
)  # fmt: skip


def _slices() -> dict[str, slice]:
    out, i = {}, 0
    for name, width in STEP_LAYOUT:
        out[name] = slice(i, i + width)
        i += width
    out["reward_terms"] = slice(i, i + len(TERM_NAMES))
    out["obs"] = slice(i + len(TERM_NAMES), None)
    return out


SLICES = _slices()
SCALAR = {name for name, width in STEP_LAYOUT if width == 1}


def pack_step(obs: Any, reward: Any, term: Any, info: dict[str, Any]) -> Any:
    import jax.numpy as jnp

    parts = []
    for name, _ in STEP_LAYOUT:
        if name == "reward":
            v = reward
        elif name == "terminated":
            v = term
        else:
            v = info[name]
        parts.append(jnp.atleast_1d(jnp.asarray(v, jnp.float32)))
    parts.append(jnp.stack([info["reward_terms"][k] for k in TERM_NAMES]).astype(jnp.float32))
    parts.append(jnp.asarray(obs, jnp.float32))
    return jnp.concatenate(parts)


def pack_reset(s: Any, obs: Any) -> Any:
    """[eta (5), nu (5), u_d (1), obs (obs_size)] of a fresh episode; see :func:`unpack_reset`."""
    import jax.numpy as jnp

    return jnp.concatenate([s.eta, s.nu, s.u_d[None], obs]).astype(jnp.float32)


_VECTOR_SLICES = tuple((n, SLICES[n]) for n, w in STEP_LAYOUT if w > 1)
_SCALAR_INDEX = tuple(
    (n, SLICES[n].start) for n, w in STEP_LAYOUT if w == 1 and n not in ("reward", "terminated")
)
_TERMS_START = SLICES["reward_terms"].start


def unpack_reset(out: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    """``(obs, info)`` of a reset from the packed output of :func:`pack_reset` (NumPy)."""
    info = {"eta": out[0:5].astype(np.float64), "nu": out[5:10].astype(np.float64),
            "u_d": float(out[10]), "waypoint_index": 1}  # fmt: skip
    return out[11:].copy(), info


def unpack_info(out: np.ndarray) -> dict[str, Any]:
    """The Gymnasium ``info`` dict from a packed step output (NumPy)."""
    values = out.tolist()
    info: dict[str, Any] = {n: values[i] for n, i in _SCALAR_INDEX}
    wide = out.astype(np.float64)
    for n, sl in _VECTOR_SLICES:
        info[n] = wide[sl]
    info["waypoint_index"] = round(info["waypoint_index"])
    info["reward_terms"] = dict(
        zip(TERM_NAMES, values[_TERMS_START : _TERMS_START + len(TERM_NAMES)], strict=True)
    )
    info["failure"] = round(info["failure"])
    info["failure_reason"] = FAILURE_REASONS.get(info["failure"], "unknown")
    info["is_success"] = values[SLICES["terminated"].start] > 0.5 and info["failure"] == 0
    return info
