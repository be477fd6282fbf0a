"""Random path generators of the ``path`` task: seeded, named, pure and jittable.

A generator maps a PRNG key and the task's :class:`~auvpf.tasks.config.PathConfig`
to a padded waypoint array of a fixed number of rows (P0 first) and the
number of valid rows; rows past the last valid one repeat it. The core picks
one by ``TaskConfig.paths.generator``; the evaluation suites draw from the
same generators with their own seeds (``suite:val`` / ``suite:test`` in
:mod:`auvpf.evaluation.scenarios`).

``part2``
    the paper's Algorithm 1 (Table 2): P0 = [0, U(0,250), U(0,50)],
    WP1 = [250, ...], WP2 = [500, ...]. Every leg runs within about ±45° of
    north.
``part2_rotated``
    the same layout rotated about P0 by a uniform random yaw, so the legs run
    in every direction.
``multileg``
    ``legs`` (uniform integer in ``PathConfig.legs``) legs of uniform length in
    ``leg_length``; the first leg's course is uniform in (-π, π], each next
    one turns by a uniform angle in ±``turn_max_deg``; each leg climbs or
    dives at a uniform angle in ±``climb_max_deg`` (what the vehicle's pitch
    can follow), reflected at the depth band ``depth`` so that every
    waypoint stays inside it.

A new generator is one :func:`register_path_generator` call (docs/extending.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

__all__ = ["PATH_GENERATORS", "PathGenerator", "get_path_generator", "register_path_generator"]

PART2_X = (0.0, 250.0, 500.0)  # [m] x of the start, WP1 and WP2 (Table 2)
PART2_Y_MAX = 250.0  # [m]
PART2_Z_MAX = 50.0  # [m]


@dataclass(frozen=True)
class PathGenerator:
    """One random-path distribution."""

    name: str
    rows: Callable[[Any], int]
    """``rows(path_config)``: rows of the padded waypoint array (P0 included)."""
    fn: Callable[[Array, Any], tuple[Array, Array]]
    """``fn(key, path_config) -> (waypoints (rows, 3) float32, n_valid int32)``."""
    doc: str = ""


PATH_GENERATORS: dict[str, PathGenerator] = {}


def register_path_generator(gen: PathGenerator) -> PathGenerator:
    """Add (or replace) a path generator under ``gen.name``."""
    PATH_GENERATORS[gen.name] = gen
    return gen


def get_path_generator(name: str) -> PathGenerator:
    """The registered generator ``name`` (ValueError naming the known ones)."""
    try:
        return PATH_GENERATORS[name]
    except KeyError:
        raise ValueError(
            f"unknown path generator {name!r} (known: {', '.join(sorted(PATH_GENERATORS))})"
        ) from None


def _part2(key: Array, pc: Any) -> tuple[Array, Array]:
    yz = jax.random.uniform(key, (3, 2)) * jnp.array([PART2_Y_MAX, PART2_Z_MAX])
    wp = jnp.concatenate([jnp.array(PART2_X)[:, None], yz], axis=1)
    return wp.astype(jnp.float32), jnp.int32(3)


def _part2_rotated(key: Array, pc: Any) -> tuple[Array, Array]:
    k_path, k_yaw = jax.random.split(key)
    wp, n = _part2(k_path, pc)
    yaw = jax.random.uniform(k_yaw, minval=-jnp.pi, maxval=jnp.pi)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rel = wp[:, :2] - wp[0, :2]
    xy = wp[0, :2] + jnp.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], 1)
    return jnp.concatenate([xy, wp[:, 2:]], axis=1).astype(jnp.float32), n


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


register_path_generator(
    PathGenerator("part2", lambda pc: 3, _part2, "Algorithm 1: P0, WP1, WP2 at x = 0, 250, 500 m")
)
register_path_generator(
    PathGenerator("part2_rotated", lambda pc: 3, _part2_rotated, "Algorithm 1 at a random yaw")
)
register_path_generator(
    PathGenerator("multileg", _multileg_rows, _multileg, "random multi-leg 3D paths")
)

# the path families (lawnmower, transect, helix, yoyo, loop) register themselves
from auvpf.tasks import families as _families  # noqa: E402, F401
