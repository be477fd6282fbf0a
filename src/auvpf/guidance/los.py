"""3D line-of-sight guidance with waypoint switching (paper eqs. 4-7; docs/model.md).

The path is a padded array of waypoints ``wp`` of shape (W, 3) with ``n``
valid rows; segment i runs from wp[i] to wp[i+1] (0 <= i <= n - 2). All
functions are pure :mod:`jax.numpy` with no branching on array values, so
they run under ``jit`` and ``vmap``.

Track errors are those of Breivik & Fossen (2005): the position relative to
P_i expressed in the path-tangential frame R = Rz(chi_p) Ry(upsilon_p), with
chi_p = atan2(dy, dx) and upsilon_p = atan2(-dz, sqrt(dx^2 + dy^2)):

* along-track s: distance along the segment from P_i;
* horizontal cross-track e: positive to the right (starboard) of the segment;
* vertical-track h: positive below (deeper than) the segment.

Integral and adaptive LOS (docs/model.md, *Integral and adaptive LOS*) keep a
two-entry guidance state g = [g_e, g_h] per segment, integrated by
:func:`guidance_rates` and reset to zero at each waypoint switch:

* ``ilos`` (Børhaug, Pavlov and Pettersen 2008): the LOS point is moved so that
  the vehicle aims at the errors e + σ g_e and h + σ g_h, with
  ġ_e = Δ e / (Δ² + (e + σ g_e)²) (the same for h); |σ g| is bounded by Δ (a crab
  angle of at most 45°), against wind-up.
* ``alos`` (Fossen 2023): estimated crab angles β̂ = g_e and α̂ = g_h shift the
  LOS angles, ψ_d = ψ_LOS − β̂ and θ_d = θ_LOS + α̂, with
  β̂' = γ Δ e / sqrt(Δ² + e²) (the same for α̂ with h); |β̂|, |α̂| ≤ π/4.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from auvpf.vehicle.dynamics import wrap_angle

__all__ = [
    "GUIDANCE_BOUND",
    "Guidance",
    "distance_to_path",
    "guidance_advance",
    "guidance_rates",
    "heading_error",
    "los_guidance",
    "switch_waypoint",
    "track_errors",
]


class Guidance(NamedTuple):
    """Output of :func:`los_guidance`."""

    psi_d: Array  # desired heading, eq. (4) [rad]
    theta_d: Array  # desired pitch, eq. (5) in NED [rad]
    los_point: Array  # (3,) the LOS point [m]
    along_track: Array  # s [m]
    cross_track: Array  # e, horizontal, positive to starboard [m]
    vertical_track: Array  # h, positive below the path [m]
    segment_length: Array  # |P_{i+1} - P_i| [m]


def _segment(wp: Array, i: Array) -> tuple[Array, Array]:
    p0 = jnp.take(wp, i, axis=-2)
    p1 = jnp.take(wp, i + 1, axis=-2)
    return p0, p1


def _direction_cosines(p0: Array, p1: Array) -> tuple[Array, Array, Array, Array, Array]:
    """cos χ_p, sin χ_p, cos υ_p, sin υ_p and the length of segment p0 -> p1."""
    d = p1 - p0
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    horiz = jnp.sqrt(dx * dx + dy * dy)
    length = jnp.sqrt(horiz * horiz + dz * dz)
    flat = horiz > 1e-9
    safe_h = jnp.where(flat, horiz, 1.0)
    cc = jnp.where(flat, dx / safe_h, 1.0)  # cos chi_p
    sc = jnp.where(flat, dy / safe_h, 0.0)  # sin chi_p
    cu = horiz / length  # cos upsilon_p
    su = -dz / length  # sin upsilon_p (positive when the segment climbs)
    return cc, sc, cu, su, length


def track_errors(pos: Array, p0: Array, p1: Array) -> tuple[Array, Array, Array, Array]:
    """Along-track s, cross-track e, vertical-track h of ``pos`` for segment p0 -> p1.

    Returns (s, e, h, segment_length); see the module docstring for the signs.
    The rotation is built from the segment's direction cosines (cos chi_p =
    dx / horizontal length, ...), which equals Rz(chi_p) Ry(upsilon_p) without
    evaluating any trigonometric function; a vertical segment takes chi_p = 0.
    """
    cc, sc, cu, su, length = _direction_cosines(p0, p1)
    r = pos - p0
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    s = cc * cu * rx + sc * cu * ry - su * rz  # R e_x = [cχ cυ, sχ cυ, −sυ]
    e = -sc * rx + cc * ry  # R e_y = [−sχ, cχ, 0]
    h = cc * su * rx + sc * su * ry + cu * rz  # R e_z = [cχ sυ, sχ sυ, cυ]
    return s, e, h, length


#: bound of the ALOS crab-angle estimates [rad]; ILOS bounds |σ g| by the lookahead Δ
GUIDANCE_BOUND = float(jnp.pi / 4)


def _path_axes(p0: Array, p1: Array) -> tuple[Array, Array]:
    """Unit vectors R e_y (to starboard of the path) and R e_z (below it), earth frame."""
    cc, sc, cu, su, _ = _direction_cosines(p0, p1)
    e_y = jnp.stack([-sc, cc, jnp.zeros_like(cc)], axis=-1)
    e_z = jnp.stack([cc * su, sc * su, cu], axis=-1)
    return e_y, e_z


def los_guidance(
    pos: Array,
    wp: Array,
    i: Array,
    lookahead: float,
    law: str = "los",
    state: Array | None = None,
    gain: float = 0.0,
    hold_end: Array | None = None,
) -> Guidance:
    """Desired heading and pitch toward the LOS point on segment i (eqs. 4-5).

    The LOS point is the projection of ``pos`` onto the segment's line moved
    ``lookahead`` metres further along it; where ``hold_end`` is true (the last leg
    under ``waypoint_switching="passing"``) it moves no further than the segment's end,
    so that a vehicle past the last waypoint aims back at it. In NED (z down) eq. (5) becomes
    theta_d = atan2(-(z_LOS - z), horizontal distance): a deeper LOS point
    commands nose-down (docs/model.md). With ``law="ilos"`` the LOS point is
    moved by -σ g_e across and -σ g_h below the path (the vehicle aims at the
    errors e + σ g_e, h + σ g_h); with ``"alos"`` the angles are shifted by the
    crab estimates (module docstring). ``state`` is the (2,) guidance state g.
    """
    p0, p1 = _segment(wp, i)
    s, e, h, length = track_errors(pos, p0, p1)
    t_hat = (p1 - p0) / length[..., None]
    ahead = s + lookahead
    if hold_end is not None:
        ahead = jnp.where(hold_end, jnp.minimum(ahead, length), ahead)
    los = p0 + ahead[..., None] * t_hat
    if law == "ilos":
        e_y, e_z = _path_axes(p0, p1)
        los = los - gain * (state[..., 0:1] * e_y + state[..., 1:2] * e_z)
    d = los - pos
    psi_d = jnp.arctan2(d[..., 1], d[..., 0])
    theta_d = jnp.arctan2(-d[..., 2], jnp.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2))
    if law == "alos":
        psi_d = wrap_angle(psi_d - state[..., 0])
        theta_d = theta_d + state[..., 1]
    return Guidance(psi_d, theta_d, los, s, e, h, length)


def guidance_rates(law: str, e: Array, h: Array, state: Array, lookahead: float, gain: float):
    """Time derivative of the guidance state g = [g_e, g_h] (module docstring)."""
    err = jnp.stack([e, h], axis=-1)
    lk = lookahead
    if law == "ilos":
        return lk * err / (lk * lk + (err + gain * state) ** 2)
    if law == "alos":
        return gain * lk * err / jnp.sqrt(lk * lk + err * err)
    return jnp.zeros_like(state)


def guidance_advance(
    law: str, e: Array, h: Array, state: Array, lookahead: float, gain: float, dt: float
) -> Array:
    """One explicit Euler step of the guidance state, bounded against wind-up."""
    g = state + dt * guidance_rates(law, e, h, state, lookahead, gain)
    bound = lookahead / gain if law == "ilos" else GUIDANCE_BOUND
    return jnp.clip(g, -bound, bound)


def switch_waypoint(
    pos: Array,
    wp: Array,
    i: Array,
    n: Array,
    radius: float,
    along_track_switching: bool = False,
    passing: bool | Array = False,
) -> tuple[Array, Array]:
    """Waypoint switching (eqs. 6-7).

    Returns ``(i_new, reached_last)``. Segment i advances to i + 1 when the
    distance to P_{i+1} is below ``radius`` (and, with
    ``along_track_switching``, also when the along-track position passes the
    segment's end). On the last segment, the same condition means the last
    waypoint is reached (eq. 17) and i stays. With ``passing``
    (``waypoint_switching="passing"``) an intermediate segment also advances when the
    along-track position passes its end, and the last waypoint is reached within
    ``radius`` only. ``passing`` may be a boolean array (each episode's own rule, a
    lane-guidance core's).
    """
    p0, p1 = _segment(wp, i)
    dist = jnp.linalg.norm(p1 - pos, axis=-1)
    hit = dist < radius  # within the sphere: what reaches the last waypoint
    advance = hit  # what takes the next segment
    if along_track_switching or passing is not False:
        s, _, _, length = track_errors(pos, p0, p1)
        past = s >= length
        if not (along_track_switching or isinstance(passing, bool)):
            past = past & passing
        advance = hit | past
        if along_track_switching:  # passing the last segment's end also reaches it
            hit = advance
    last = i >= n - 2
    i_new = jnp.where(advance & ~last, i + 1, i)
    return i_new, hit & last


def distance_to_path(pos: Array, wp: Array, n: Array) -> Array:
    """Shortest 3D distance from ``pos`` to the polyline's valid segments [m]."""
    p0, p1 = wp[..., :-1, :], wp[..., 1:, :]
    d = p1 - p0
    r = pos[..., None, :] - p0
    dd = jnp.sum(d * d, axis=-1)
    t = jnp.clip(jnp.sum(r * d, axis=-1) / jnp.where(dd > 0, dd, 1.0), 0.0, 1.0)
    closest = p0 + t[..., None] * d
    dist = jnp.linalg.norm(pos[..., None, :] - closest, axis=-1)
    valid = jnp.arange(wp.shape[-2] - 1) < (n[..., None] - 1)
    return jnp.min(jnp.where(valid, dist, jnp.inf), axis=-1)


def heading_error(psi_d: Array, psi: Array) -> Array:
    """psi_e = psi_d - psi wrapped to (-pi, pi] (eq. 10)."""
    return wrap_angle(psi_d - psi)
