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

Each variant may declare its mirror signs: the reflection about the vertical
plane through the path maps the vehicle onto a mirror image (v, r, ψ_e and τ_r
change sign), and ``mirror[i]`` is the sign entry i takes; with
:data:`ACTION_MIRROR` on the action the reflected transition is as valid as the
original (the reward is even in each of them). The trainer's ``train.mirror``
uses it to enforce the symmetry.

A new variant is one :func:`register_observation` call (docs/extending.md).
"""

from __future__ import annotations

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
    "Observation",
    "get_observation",
    "next_leg_preview",
    "register_observation",
]

#: sign of each action [τ_u, τ_q, τ_r] under the reflection about the path's vertical plane
ACTION_MIRROR = (1.0, 1.0, -1.0)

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
    """``fn(core, state, theta_e, psi_e, u_e) -> (size,) float32``."""
    doc: str = ""
    mirror: tuple[float, ...] | None = None
    """Sign of each entry under the reflection about the path's vertical plane (module
    docstring); None = the variant is not mirror-symmetric (absolute ψ)."""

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


def _scale(core: Any, *names: str) -> Array:
    m = core.config.obs_max
    return jnp.asarray([getattr(m, n) for n in names], jnp.float32)


def _paper(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    raw = jnp.concatenate([s.nu, s.eta[3:5], jnp.stack([theta_e, psi_e, u_e])])
    return (raw / jnp.asarray(core.config.obs_max.as_tuple())).astype(jnp.float32)


def _invariant(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    scaled = jnp.concatenate([s.nu, s.eta[3:4], jnp.stack([theta_e])]) / _scale(
        core, "u", "v", "w", "q", "r", "theta", "theta_e"
    )
    extra = jnp.stack([jnp.sin(psi_e), jnp.cos(psi_e), u_e / core.config.obs_max.u_e])
    return jnp.concatenate([scaled, extra]).astype(jnp.float32)


def _invariant_tau(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    tau_n = s.tau / jnp.asarray(core.vehicle.tau_scale, jnp.float32)
    return jnp.concatenate([_invariant(core, s, theta_e, psi_e, u_e), tau_n]).astype(jnp.float32)


def _invariant_tau_uqr(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
    full = _invariant_tau(core, s, theta_e, psi_e, u_e)
    return jnp.concatenate([full[0:1], full[3:]]).astype(jnp.float32)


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
    return jnp.concatenate([base, preview]).astype(jnp.float32)


_KIN = ("u", "v", "w", "q", "r")
_KIN_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s")
_INV = (*_KIN, "theta", "theta_e", "sin_psi_e", "cos_psi_e", "u_e")
_INV_UNITS = (*_KIN_UNITS, "rad", "rad", "1", "1", "m/s")
_INV_MIRROR = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0)

register_observation(
    Observation(
        "paper",
        (*_KIN, "theta", "psi", "theta_e", "psi_e", "u_e"),
        (*_KIN_UNITS, "rad", "rad", "rad", "rad", "m/s"),
        _paper,
        "eq. (8), each entry divided by obs_max (eq. 11)",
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
    )
)
