"""Path families: the missions an AUV really flies, each a registered path generator.

The multi-leg generator (:mod:`auvpf.tasks.paths`) draws sharp random turns from a
random start; a choice made on it alone fits that generator (docs/evaluation.md,
*Path families*). Each family below stands for one kind of mission, with its own
parameters drawn uniformly inside the family's ranges (the module constants), and its
waypoints inside the task's depth band (``PathConfig.depth``). Every family is a
:class:`~auvpf.tasks.paths.PathGenerator`, so ``task.paths.generator = "lawnmower"``
trains on it and the suites ``suite:families-val`` / ``suite:families-test``
(:mod:`auvpf.evaluation.scenarios`) evaluate on all of them.

``lawnmower``
    a seabed survey (side-scan sonar, multibeam): ``LAWNMOWER_LINES`` parallel survey
    lines of ``LAWNMOWER_LENGTH`` m at one depth, ``LAWNMOWER_SPACING`` m apart, joined
    by short cross legs, so every line ends in a 180° turnaround (two 90° corners).
``transect``
    a transit or a pipeline / cable route: ``TRANSECT_LEGS`` long legs of
    ``TRANSECT_LENGTH`` m with gentle course changes (up to ``TRANSECT_TURN_DEG``) and
    shallow climbs (up to ``TRANSECT_CLIMB_DEG``).
``helix``
    a spiral descent to (or ascent from) a worksite: ``HELIX_TURNS`` turns of radius
    ``HELIX_RADIUS`` m, drawn as chords of ``HELIX_STEP_DEG`` of arc, climbing or diving
    at ``HELIX_CLIMB_DEG`` (less where the band is too shallow for the whole spiral).
``yoyo``
    a depth sawtooth for water-column sampling along a transect: ``YOYO_LEGS`` legs that
    dive and climb in turn at ``YOYO_CLIMB_DEG``, each spanning ``YOYO_DEPTH`` m of depth
    (less at the band's edge), with course changes up to ``YOYO_TURN_DEG``.
``loop``
    a closed inspection loop around a structure (a pier, a platform's legs, a wreck):
    ``LOOP_VERTICES`` corners about a centre, at a radius of ``LOOP_RADIUS`` m (each
    corner within ``LOOP_ROUNDNESS`` of it) and one depth (each corner within
    ``LOOP_DEPTH`` m of it), flown once around and closed at the start.
``multileg``
    random multi-leg paths (the ``suite:val`` / ``suite:test`` generator, and the recipe's
    training paths): ``legs`` (uniform integer in ``PathConfig.legs``) legs of uniform length
    in ``leg_length``; the first leg's course is uniform in (-π, π], each next one turns by
    a uniform angle in ±``turn_max_deg``; each leg climbs or dives at a uniform angle in
    ±``climb_max_deg`` (what the vehicle's pitch can follow), reflected at the depth band
    ``depth`` so that every waypoint stays inside it. It reads ``PathConfig``'s fields;
    the other families keep their ranges here and read only the depth band.

``families`` (:data:`MIXTURE`, for training) draws one of the six uniformly per path.

The vehicle starts at P0; with ``PathConfig.start_heading = "path"`` it points along the
first leg (the start a path file gets), otherwise its attitude is drawn as in Table 2.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

__all__ = ["FAMILIES", "FAMILY_GENERATORS", "MIXTURE", "family_doc"]

LAWNMOWER_LINES = (3, 5)  # survey lines
LAWNMOWER_LENGTH = (150.0, 300.0)  # [m] a survey line
LAWNMOWER_SPACING = (20.0, 40.0)  # [m] between two lines (the cross leg)
TRANSECT_LEGS = (3, 5)
TRANSECT_LENGTH = (200.0, 400.0)  # [m]
TRANSECT_TURN_DEG = 30.0  # [deg] largest course change
TRANSECT_CLIMB_DEG = 5.0  # [deg]
HELIX_RADIUS = (25.0, 60.0)  # [m]
HELIX_TURNS = (1.25, 2.5)
HELIX_STEP_DEG = 30.0  # [deg] of arc between two waypoints
HELIX_CLIMB_DEG = (4.0, 10.0)  # [deg] path angle of the spiral
YOYO_LEGS = (4, 8)
YOYO_CLIMB_DEG = (15.0, 30.0)  # [deg]
YOYO_DEPTH = (15.0, 40.0)  # [m] depth span of one dive or climb
YOYO_TURN_DEG = 10.0  # [deg]
LOOP_VERTICES = (5, 8)
LOOP_RADIUS = (30.0, 80.0)  # [m] the loop's radius
LOOP_ROUNDNESS = 0.2  # each corner within ±20 % of it
LOOP_DEPTH = 3.0  # [m]
_MARGIN = 2.0  # [m] kept from the depth band's edges

_HELIX_ROWS = 1 + math.ceil(HELIX_TURNS[1] * 360.0 / HELIX_STEP_DEG)


def _u(key: Array, lo: float, hi: float, shape: tuple[int, ...] = ()) -> Array:
    return jax.random.uniform(key, shape, minval=lo, maxval=hi)


def _band(pc: Any) -> tuple[float, float]:
    lo, hi = float(pc.depth[0]), float(pc.depth[1])
    if hi - lo > 2 * _MARGIN:
        return lo + _MARGIN, hi - _MARGIN
    return lo, hi


def _rotate(xy: Array, yaw: Array) -> Array:
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]], axis=1)


def _pad(xyz: Array, n_valid: Array) -> tuple[Array, Array]:
    """Rows past the last valid one repeat it (the generators' padding rule)."""
    rows = jnp.arange(xyz.shape[0])
    last = jnp.take(xyz, n_valid - 1, axis=0)
    wp = jnp.where((rows < n_valid)[:, None], xyz, last[None, :])
    return wp.astype(jnp.float32), n_valid.astype(jnp.int32)


def _multileg_rows(pc: Any) -> int:
    return int(pc.legs[1]) + 1


def _multileg(key: Array, pc: Any) -> tuple[Array, Array]:
    max_legs = int(pc.legs[1])
    k_n, k_z, k_chi, k_turn, k_len, k_climb = jax.random.split(key, 6)
    n_legs = jax.random.randint(k_n, (), int(pc.legs[0]), max_legs + 1)
    lo, hi = float(pc.depth[0]), float(pc.depth[1])
    z0 = jax.random.uniform(k_z, minval=lo, maxval=hi)
    chi0 = jax.random.uniform(k_chi, minval=-jnp.pi, maxval=jnp.pi)
    turn_max = math.radians(pc.turn_max_deg)
    turns = jax.random.uniform(k_turn, (max_legs,), minval=-turn_max, maxval=turn_max)
    chi = chi0 + jnp.cumsum(turns.at[0].set(0.0))
    length = jax.random.uniform(
        k_len, (max_legs,), minval=pc.leg_length[0], maxval=pc.leg_length[1]
    )
    climb_max = math.radians(pc.climb_max_deg)
    gamma = jax.random.uniform(k_climb, (max_legs,), minval=-climb_max, maxval=climb_max)
    horiz = length * jnp.cos(gamma)
    dz = -length * jnp.sin(gamma)  # z is depth: a climb (gamma > 0) decreases it

    def leg(z: Array, step: tuple[Array, Array]) -> tuple[Array, Array]:
        dzi, valid = step
        z_new = z + dzi
        z_new = jnp.where(z_new < lo, 2 * lo - z_new, z_new)  # reflect at the band's edges
        z_new = jnp.where(z_new > hi, 2 * hi - z_new, z_new)
        z_new = jnp.clip(z_new, lo, hi)
        z_new = jnp.where(valid, z_new, z)
        return z_new, z_new

    valid = jnp.arange(max_legs) < n_legs
    _, zs = jax.lax.scan(leg, z0, (dz, valid))
    dx = jnp.where(valid, horiz * jnp.cos(chi), 0.0)
    dy = jnp.where(valid, horiz * jnp.sin(chi), 0.0)
    xs = jnp.concatenate([jnp.zeros(1), jnp.cumsum(dx)])
    ys = jnp.concatenate([jnp.zeros(1), jnp.cumsum(dy)])
    zz = jnp.concatenate([z0[None], zs])
    wp = jnp.stack([xs, ys, zz], axis=1).astype(jnp.float32)
    return wp, (n_legs + 1).astype(jnp.int32)


def _lawnmower(key: Array, pc: Any) -> tuple[Array, Array]:
    k_n, k_len, k_sp, k_z, k_yaw, k_side = jax.random.split(key, 6)
    max_lines = LAWNMOWER_LINES[1]
    n_lines = jax.random.randint(k_n, (), LAWNMOWER_LINES[0], max_lines + 1)
    length = _u(k_len, *LAWNMOWER_LENGTH)
    spacing = _u(k_sp, *LAWNMOWER_SPACING)
    side = jnp.where(jax.random.bernoulli(k_side), 1.0, -1.0)  # turn to port or starboard
    line = jnp.arange(max_lines)
    # line j runs from x = 0 to x = L (j even) or back; its start is the previous line's
    # end moved one spacing across: P0, end 0, start 1, end 1, start 2, ...
    start_x = jnp.where(line % 2 == 0, 0.0, length)
    end_x = length - start_x
    y = side * spacing * line
    pts = jnp.stack([jnp.stack([start_x, y], 1), jnp.stack([end_x, y], 1)], 1).reshape(-1, 2)
    xy = _rotate(pts, _u(k_yaw, -math.pi, math.pi))
    lo, hi = _band(pc)
    z = jnp.full((xy.shape[0], 1), _u(k_z, lo, hi))
    return _pad(jnp.concatenate([xy, z], 1), 2 * n_lines)


def _transect(key: Array, pc: Any) -> tuple[Array, Array]:
    from dataclasses import replace

    sub = replace(pc, legs=TRANSECT_LEGS, leg_length=TRANSECT_LENGTH,
                  turn_max_deg=TRANSECT_TURN_DEG, climb_max_deg=TRANSECT_CLIMB_DEG,
                  depth=_band(pc))  # fmt: skip
    return _multileg(key, sub)


def _helix(key: Array, pc: Any) -> tuple[Array, Array]:
    k_r, k_t, k_g, k_z, k_dir, k_up, k_yaw = jax.random.split(key, 7)
    radius = _u(k_r, *HELIX_RADIUS)
    turns = _u(k_t, *HELIX_TURNS)
    step = math.radians(HELIX_STEP_DEG)
    n_arcs = jnp.maximum(jnp.round(turns * 2 * math.pi / step), 1).astype(jnp.int32)
    lo, hi = _band(pc)
    arc_len = 2 * radius * math.sin(step / 2)  # a chord
    gamma = jnp.radians(_u(k_g, *HELIX_CLIMB_DEG))
    dz_step = arc_len * jnp.tan(gamma)
    dz_step = jnp.minimum(dz_step, (hi - lo) / n_arcs)  # the whole spiral fits the band
    span = dz_step * n_arcs
    down = jax.random.bernoulli(k_up)
    z_top = _u(k_z, lo, jnp.maximum(hi - span, lo))
    j = jnp.arange(_HELIX_ROWS)
    k = jnp.minimum(j, n_arcs)
    turn_dir = jnp.where(jax.random.bernoulli(k_dir), 1.0, -1.0)
    ang = step * k
    # start on the circle, the centre abeam: P0 = 0, the first chord heads along +x rotated
    xy = radius * jnp.stack([jnp.sin(ang), turn_dir * (1 - jnp.cos(ang))], 1)
    xy = _rotate(xy, _u(k_yaw, -math.pi, math.pi))
    z = jnp.where(down, z_top + dz_step * k, z_top + span - dz_step * k)
    return _pad(jnp.concatenate([xy, z[:, None]], 1), n_arcs + 1)


def _yoyo(key: Array, pc: Any) -> tuple[Array, Array]:
    k_n, k_g, k_d, k_z, k_yaw, k_turn, k_first = jax.random.split(key, 7)
    max_legs = YOYO_LEGS[1]
    n_legs = jax.random.randint(k_n, (), YOYO_LEGS[0], max_legs + 1)
    gamma = jnp.radians(_u(k_g, *YOYO_CLIMB_DEG, (max_legs,)))
    span = _u(k_d, *YOYO_DEPTH, (max_legs,))
    lo, hi = _band(pc)
    z0 = _u(k_z, lo, hi)
    dive_first = jax.random.bernoulli(k_first)

    def leg(carry: tuple[Array, Array], x: tuple[Array, Array]) -> tuple[Any, Array]:
        z, down = carry
        dz = x[0]
        # the leg goes the way it should unless the band ends first; then it turns back
        down = jnp.where(down & (z + 0.5 * dz > hi), False, down)
        down = jnp.where(~down & (z - 0.5 * dz < lo), True, down)
        z_new = jnp.clip(jnp.where(down, z + dz, z - dz), lo, hi)
        return (z_new, ~down), z_new

    _, zs = jax.lax.scan(leg, (z0, dive_first), (span, gamma))
    dz_real = jnp.abs(jnp.diff(jnp.concatenate([z0[None], zs])))
    horiz = jnp.maximum(dz_real / jnp.tan(gamma), 10.0)  # no zero-length leg at a narrow band
    chi = _u(k_yaw, -math.pi, math.pi) + jnp.cumsum(
        _u(k_turn, -1.0, 1.0, (max_legs,)).at[0].set(0.0) * math.radians(YOYO_TURN_DEG)
    )
    xs = jnp.concatenate([jnp.zeros(1), jnp.cumsum(horiz * jnp.cos(chi))])
    ys = jnp.concatenate([jnp.zeros(1), jnp.cumsum(horiz * jnp.sin(chi))])
    xyz = jnp.stack([xs, ys, jnp.concatenate([z0[None], zs])], 1)
    return _pad(xyz, n_legs + 1)


def _loop(key: Array, pc: Any) -> tuple[Array, Array]:
    k_n, k_r, k_a, k_z, k_dz, k_yaw, k_dir = jax.random.split(key, 7)
    max_v = LOOP_VERTICES[1]
    n_v = jax.random.randint(k_n, (), LOOP_VERTICES[0], max_v + 1)
    k_r, k_rr = jax.random.split(k_r)
    radii = _u(k_r, *LOOP_RADIUS) * _u(k_rr, 1 - LOOP_ROUNDNESS, 1 + LOOP_ROUNDNESS, (max_v,))
    j = jnp.arange(max_v)
    jitter = _u(k_a, -0.25, 0.25, (max_v,))  # of the corner spacing
    turn_dir = jnp.where(jax.random.bernoulli(k_dir), 1.0, -1.0)
    ang = turn_dir * 2 * math.pi * (j + jitter.at[0].set(0.0)) / n_v
    ang = jnp.where(j < n_v, ang, 0.0)
    corners = jnp.stack([radii * jnp.cos(ang), radii * jnp.sin(ang)], 1)
    corners = jnp.where((j < n_v)[:, None], corners, corners[0][None, :])
    lo, hi = _band(pc)
    zc = _u(k_z, lo + LOOP_DEPTH, hi - LOOP_DEPTH) if hi - lo > 2 * LOOP_DEPTH else (lo + hi) / 2
    z = jnp.clip(zc + _u(k_dz, -LOOP_DEPTH, LOOP_DEPTH, (max_v,)), lo, hi)
    z = jnp.where(j < n_v, z, z[0])
    xyz = jnp.concatenate([corners, z[:, None]], 1)
    xyz = jnp.concatenate([xyz, xyz[:1]], 0)  # room to close the loop
    # P0 = corner 0, the corners in turn, then back to corner 0
    closed = jnp.where((jnp.arange(max_v + 1) == n_v)[:, None], xyz[0][None, :], xyz)
    closed = closed - closed[0] * jnp.array([1.0, 1.0, 0.0])
    xy = _rotate(closed[:, :2], _u(k_yaw, -math.pi, math.pi))
    return _pad(jnp.concatenate([xy, closed[:, 2:]], 1), n_v + 1)


_DOCS = {
    "lawnmower": "seabed survey: parallel lines joined by short cross legs (180° turnarounds)",
    "transect": "transit / pipeline route: long legs with gentle course changes",
    "helix": "spiral descent or ascent to a worksite",
    "yoyo": "depth sawtooth (dives and climbs of 15-30°) along a transect",
    "loop": "closed inspection loop around a structure",
    "multileg": "random multi-leg 3D paths, turns up to ±150° (suite:val / suite:test)",
}

#: (name, rows(path_config), fn(key, path_config), doc) of every family; registered as
#: path generators by :mod:`auvpf.tasks.paths`
FAMILY_GENERATORS: tuple[tuple[str, Any, Any, str], ...] = (
    ("lawnmower", lambda pc: 2 * LAWNMOWER_LINES[1], _lawnmower, _DOCS["lawnmower"]),
    ("transect", lambda pc: TRANSECT_LEGS[1] + 1, _transect, _DOCS["transect"]),
    ("helix", lambda pc: _HELIX_ROWS, _helix, _DOCS["helix"]),
    ("yoyo", lambda pc: YOYO_LEGS[1] + 1, _yoyo, _DOCS["yoyo"]),
    ("loop", lambda pc: LOOP_VERTICES[1] + 1, _loop, _DOCS["loop"]),
    ("multileg", _multileg_rows, _multileg, _DOCS["multileg"]),
)

#: the families of the family suites, in their order (each a registered path generator)
FAMILIES: tuple[str, ...] = ("lawnmower", "transect", "helix", "yoyo", "loop", "multileg")


def _mixture_rows(pc: Any) -> int:
    return max(rows(pc) for _, rows, _, _ in FAMILY_GENERATORS)


def _mixture(key: Array, pc: Any) -> tuple[Array, Array]:
    """A family drawn uniformly per path, then its path (padded to the largest family's rows)."""
    k_f, k_p = jax.random.split(key)
    rows = _mixture_rows(pc)

    def branch(fn: Any) -> Any:
        def run(k: Array) -> tuple[Array, Array]:
            wp, n = fn(k, pc)
            extra = rows - wp.shape[0]
            return jnp.concatenate([wp, jnp.repeat(wp[-1:], extra, axis=0)]), n

        return run

    which = jax.random.randint(k_f, (), 0, len(FAMILY_GENERATORS))
    return jax.lax.switch(which, [branch(fn) for _, _, fn, _ in FAMILY_GENERATORS], k_p)


#: the mixture of every family, for training on all of them (``generator = "families"``)
MIXTURE = ("families", _mixture_rows, _mixture,
           "a path family drawn uniformly per path, then its path")  # fmt: skip


def family_doc(name: str) -> str:
    """The mission a family stands for (one line)."""
    return _DOCS[name]
