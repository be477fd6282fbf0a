"""Observation functions of the task core: each declares its entries and computes them.

An observation is a pure, jittable function of the episode state and the
guidance errors, plus the names, units and divisors of its entries. The core
selects one by ``TaskConfig.observation``; its size, the Gymnasium spaces, the
agent's input size and the policy metadata all come from here.

``paper``
    eq. (8) normalised by eq. (11): ``[u, v, w, q, r, θ, ψ, θ_e, ψ_e, u_e]``.
``invariant``
    heading-invariant: absolute ψ dropped, so heading enters only through
    ψ_e, given as ``sin ψ_e, cos ψ_e`` (ψ_e wraps at ±π, where a policy of
    the raw angle would see a jump). Rotating the whole scenario about the
    vertical axis leaves it unchanged.
``invariant_tau``
    ``invariant`` plus the applied (filtered) ``τ_u, τ_q, τ_r`` divided by
    their limits: the filter state of eq. (13) and the smoothing reward of
    eq. (15) depend on them, so with them the task is Markov.
``invariant_tau_uqr``
    ``invariant_tau`` without the sway and heave speeds v, w: the body
    velocities that a current shifts (the vehicle crabs into it) and that a
    policy trained without currents reads as a turn in progress.
``invariant_tau_uqr_next``
    ``invariant_tau_uqr`` plus a preview of the next leg (docs/model.md,
    *Next-leg preview*): the along-track distance left on the active leg,
    divided by :data:`PREVIEW_HORIZON` and clipped to [0, 1], and the next
    leg's unit direction in the active leg's path frame (along, to starboard,
    below). On the last leg the preview is the active leg itself, (1, 0, 0): a
    turn that will not come. The LOS guidance sees only the active leg; with
    the preview a controller can anticipate a switch.

Each variant declares where each entry's divisor comes from (``Observation.scale``): a
field of ``TaskConfig.obs_max`` (eq. 11's maxima), a torque's name (its limit,
``vehicle.tau_scale``) or a number. Its function returns the *raw* entries in their
units, and the core divides them by :func:`obs_divisors` in float32: the env, the
PID (which reads the paper variant's divisors back) and the ONNX export (whose
graph takes the raw entries) all read that one declaration.

Each variant may declare its mirror signs: the reflection about the vertical
plane through the path maps the vehicle onto a mirror image (v, r, ψ_e and τ_r
change sign), and ``mirror[i]`` is the sign entry i takes; with
:data:`ACTION_MIRROR` on the action the reflected transition is as valid as the
original (the reward is even in each of them). The trainer's ``train.mirror``
uses it to enforce the symmetry.

A new variant is one :func:`register_observation` call (docs/extending.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
from jax import Array

from auvpf.guidance.los import track_errors

__all__ = [
    "ACTION_MIRROR",
    "OBSERVATIONS",
    "PREVIEW_HORIZON",
    "TAU_NAMES",
    "Observation",
    "get_observation",
    "next_leg_preview",
    "obs_divisors",
    "register_observation",
]

#: sign of each action [τ_u, τ_q, τ_r] under the reflection about the path's vertical plane
ACTION_MIRROR = (1.0, 1.0, -1.0)

#: the torques, in action order: as a scale source, each names its limit (tau_scale)
TAU_NAMES = ("tau_u", "tau_q", "tau_r")

#: the distance over which the next-leg preview's ``next_dist`` runs from 0 to 1 [m]
PREVIEW_HORIZON = 40.0


@dataclass(frozen=True)
class Observation:
    """One observation variant."""

    name: str
    names: tuple[str, ...]
    """Entry names, in order."""
    units: tuple[str, ...]
    """Unit of each raw entry before normalisation ("1" for sin/cos or a ratio)."""
    fn: Callable[..., Array]
    """``fn(core, state, theta_e, psi_e, u_e) -> (size,) float32``: the raw entries (in
    ``units``) when ``scale`` is given, else the observation itself."""
    doc: str = ""
    mirror: tuple[float, ...] | None = None
    """Sign of each entry under the reflection about the path's vertical plane (module
    docstring); None = the variant is not mirror-symmetric (absolute ψ)."""
    scale: tuple[str | float, ...] | None = None
    """Divisor of each entry: the name of a ``TaskConfig.obs_max`` field, a name of
    :data:`TAU_NAMES` (that torque's limit) or a positive number (1.0: none). None = ``fn``
    returns the normalised observation itself; such a variant cannot be exported to ONNX,
    whose graph takes the raw entries."""

    @property
    def size(self) -> int:
        return len(self.names)


OBSERVATIONS: dict[str, Observation] = {}


def register_observation(obs: Observation) -> Observation:
    """Add (or replace) an observation variant under ``obs.name``."""
    if len(obs.units) != len(obs.names):
        raise ValueError(
            f"observation {obs.name!r}: {len(obs.names)} names, {len(obs.units)} units"
        )
    if obs.mirror is not None and (
        len(obs.mirror) != len(obs.names) or any(m not in (1.0, -1.0) for m in obs.mirror)
    ):
        raise ValueError(f"observation {obs.name!r}: mirror needs one sign (+1 or -1) per entry")
    if obs.scale is not None:
        if len(obs.scale) != len(obs.names):
            raise ValueError(
                f"observation {obs.name!r}: {len(obs.names)} names, {len(obs.scale)} scales"
            )
        for name, src in zip(obs.names, obs.scale, strict=True):
            if not isinstance(src, str) and not (float(src) > 0 and math.isfinite(float(src))):
                raise ValueError(
                    f"observation {obs.name!r}: entry {name!r} has scale {src!r}; a divisor "
                    "is an obs_max field's name, a torque's name or a positive number"
                )
    OBSERVATIONS[obs.name] = obs
    return obs


def get_observation(name: str) -> Observation:
    """The registered observation variant ``name`` (ValueError naming the known ones)."""
    try:
        return OBSERVATIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown observation {name!r} (known: {', '.join(sorted(OBSERVATIONS))})"
        ) from None


def obs_divisors(obs: Observation, obs_max: Any, tau_scale: Any) -> tuple[float, ...]:
    """The divisor of each entry of ``obs`` (``Observation.scale``) under the maxima
    ``obs_max`` (an ``ObservationScale``) and the torque limits ``tau_scale`` (None: the
    variant has no torque entries).

    Raises ValueError for a variant that declares none, or a name that is neither an
    ``obs_max`` field nor a torque."""
    if obs.scale is None:
        raise ValueError(
            f"observation {obs.name!r} declares no divisors (Observation.scale): its function "
            "returns the normalised observation, not the raw entries"
        )
    out = []
    for name, src in zip(obs.names, obs.scale, strict=True):
        if not isinstance(src, str):
            out.append(float(src))
        elif src in TAU_NAMES:
            if tau_scale is None:
                raise ValueError(f"observation {obs.name!r}: entry {name!r} needs tau_scale")
            out.append(float(tau_scale[TAU_NAMES.index(src)]))
        elif src in {f.name for f in dataclasses.fields(obs_max)}:
            out.append(float(getattr(obs_max, src)))
        else:
            raise ValueError(
                f"observation {obs.name!r}: entry {name!r} is divided by {src!r}, which is "
                f"neither an obs_max field nor one of {list(TAU_NAMES)}"
            )
    return tuple(out)


def _paper(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    return jnp.concatenate([s.nu, s.eta[3:5], jnp.stack([theta_e, psi_e, u_e])])


def _invariant(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    extra = jnp.stack([theta_e, jnp.sin(psi_e), jnp.cos(psi_e), u_e])
    return jnp.concatenate([s.nu, s.eta[3:4], extra])


def _invariant_tau(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    return jnp.concatenate([_invariant(core, s, theta_e, psi_e, u_e), s.tau])


def _invariant_tau_uqr(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    full = _invariant_tau(core, s, theta_e, psi_e, u_e)
    return jnp.concatenate([full[0:1], full[3:]])


def next_leg_preview(s: Any, horizon: float = PREVIEW_HORIZON) -> Array:
    """(4,): ``[d / horizon clipped to [0, 1], n_s, n_e, n_h]`` for the state's active leg
    P_i -> P_{i+1}: d is the along-track distance left to P_{i+1}, n the unit direction of
    P_{i+1} -> P_{i+2} in the active leg's path frame (the rotation of eqs. 6-7: along
    the leg, to starboard of it, below it); ``(1, 0, 0)`` on the last leg."""
    wp, i = s.waypoints, s.segment
    p0 = jnp.take(wp, i, axis=0)
    p1 = jnp.take(wp, i + 1, axis=0)
    last = wp.shape[0] - 1
    has_next = i + 2 < s.n_waypoints
    p2 = jnp.take(wp, jnp.minimum(i + 2, last), axis=0)
    step = jnp.where(has_next, p2 - p1, p1 - p0)
    norm = jnp.linalg.norm(step)
    unit = step / jnp.where(norm > 0, norm, 1.0)
    along, _, _, length = track_errors(s.eta[:3], p0, p1)
    n_s, n_e, n_h, _ = track_errors(p0 + unit, p0, p1)
    left = jnp.clip((length - along) / horizon, 0.0, 1.0)
    return jnp.stack([left, n_s, n_e, n_h])


def _invariant_tau_uqr_next(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    base = _invariant_tau_uqr(core, s, theta_e, psi_e, u_e)
    if core.kind == "attitude":  # no path: the preview of a leg that never ends
        preview = jnp.asarray([1.0, 1.0, 0.0, 0.0], jnp.float32)
    else:
        preview = next_leg_preview(s)
    return jnp.concatenate([base, preview.astype(base.dtype)])


_KIN = ("u", "v", "w", "q", "r")
_KIN_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s")
_INV = (*_KIN, "theta", "theta_e", "sin_psi_e", "cos_psi_e", "u_e")
_INV_UNITS = (*_KIN_UNITS, "rad", "rad", "1", "1", "m/s")
_INV_MIRROR = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0)
_PAPER_SCALE = (*_KIN, "theta", "psi", "theta_e", "psi_e", "u_e")  # obs_max's fields
_INV_SCALE = (*_KIN, "theta", "theta_e", 1.0, 1.0, "u_e")

register_observation(
    Observation(
        "paper",
        (*_KIN, "theta", "psi", "theta_e", "psi_e", "u_e"),
        (*_KIN_UNITS, "rad", "rad", "rad", "rad", "m/s"),
        _paper,
        "eq. (8), each entry divided by obs_max (eq. 11)",
        scale=_PAPER_SCALE,
    )
)
register_observation(
    Observation(
        "invariant",
        _INV,
        _INV_UNITS,
        _invariant,
        "eq. (8) without ψ; ψ_e as sin/cos; the rest divided by obs_max",
        mirror=_INV_MIRROR,
        scale=_INV_SCALE,
    )
)
register_observation(
    Observation(
        "invariant_tau",
        (*_INV, "tau_u", "tau_q", "tau_r"),
        (*_INV_UNITS, "N", "N m", "N m"),
        _invariant_tau,
        "invariant plus the applied (filtered) torques divided by their limits",
        mirror=(*_INV_MIRROR, *ACTION_MIRROR),
        scale=(*_INV_SCALE, *TAU_NAMES),
    )
)
register_observation(
    Observation(
        "invariant_tau_uqr",
        ("u", "q", "r", *_INV[5:], "tau_u", "tau_q", "tau_r"),
        ("m/s", "rad/s", "rad/s", *_INV_UNITS[5:], "N", "N m", "N m"),
        _invariant_tau_uqr,
        "invariant_tau without the sway and heave speeds v, w",
        mirror=(1.0, 1.0, -1.0, *_INV_MIRROR[5:], *ACTION_MIRROR),
        scale=("u", "q", "r", *_INV_SCALE[5:], *TAU_NAMES),
    )
)
register_observation(
    Observation(
        "invariant_tau_uqr_next",
        (*OBSERVATIONS["invariant_tau_uqr"].names, "next_dist", "next_s", "next_e", "next_h"),
        (*OBSERVATIONS["invariant_tau_uqr"].units, "1", "1", "1", "1"),
        _invariant_tau_uqr_next,
        "invariant_tau_uqr plus the next leg's preview: distance left on the active leg "
        f"/ {PREVIEW_HORIZON:g} m, and the next leg's direction in the active leg's frame",
        mirror=(*OBSERVATIONS["invariant_tau_uqr"].mirror, 1.0, 1.0, -1.0, 1.0),
        scale=(*OBSERVATIONS["invariant_tau_uqr"].scale, 1.0, 1.0, 1.0, 1.0),
    )
)
