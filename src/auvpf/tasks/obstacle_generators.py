"""Random obstacle scenes drawn per episode around its path: seeded, pure and jittable
(docs/obstacles.md, *Generated scenes*).

A generator maps a PRNG key, the episode's padded waypoints (P0 first) and
their number of valid rows to the generated part of the scene: a fixed number
of sphere and cylinder rows with their masks and an optional seabed. The core
draws it at reset (``ObstacleConfig.generator``) after the path, from its own
``fold_in`` of the reset key, so a scenario's paths are those of the same seeds
without obstacles. Each obstacle is placed on a leg drawn uniformly among the
path's legs, between 30 % and 70 % of its length; a sphere or cylinder that
comes within :data:`KEEP_CLEAR` of any waypoint (a turning path can bring a
later waypoint near an earlier leg) is left out, so that every waypoint can be
reached (the seabed lies below every waypoint by construction).

``sphere``  one sphere of radius U(4, 10) m centred on the path (gym-auv-3D's).
``wall``    five touching vertical cylinders of radius 3 m across the leg
            (a 30 m wide wall, its middle shifted sideways by U(-8, 8) m), from
            U(8, 15) m above the path's depth there to U(8, 15) m below it:
            the vehicle goes round, over or under it.
``piles``   eight piles (cylinders of radius U(0.5, 2) m from the surface to
            50 m below the path) scattered over the leg's middle 50 % and
            ±15 m about it.
``seabed``  a flat seabed U(2, 6) m below the path's deepest waypoint: a
            near-bottom path.
``mixed``   one of the four, drawn uniformly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.tasks.obstacles import (
    GENERATOR_SLOTS,
    GENERATORS,
    ObstacleState,
    cylinder_clearance,
    sphere_clearance,
)

__all__ = ["OBSTACLE_GENERATORS", "generate"]

#: a generated sphere or cylinder at least this far from every waypoint [m]: the
#: acceptance radius R_T (5 m) plus a margin
KEEP_CLEAR = 8.0
WALL_PILES = 5
WALL_RADIUS = 3.0  # [m]
FIELD_PILES = 8


@dataclass(frozen=True)
class _Placed:
    point: Array  # (3,) the point on the leg [m]
    along: Array  # (2,) horizontal unit along the leg
    side: Array  # (2,) horizontal unit to starboard of it


def _place(key: Array, wp: Array, n: Array, lo: float = 0.3, hi: float = 0.7) -> _Placed:
    """A point on a leg drawn uniformly among the valid legs, at U(lo, hi) of its length."""
    k1, k2 = jax.random.split(key)
    legs = jnp.maximum(n - 1, 1)
    i = jnp.minimum(jnp.floor(jax.random.uniform(k1) * legs).astype(jnp.int32), legs - 1)
    p0, p1 = jnp.take(wp, i, axis=0), jnp.take(wp, i + 1, axis=0)
    f = jax.random.uniform(k2, minval=lo, maxval=hi)
    d = p1[:2] - p0[:2]
    norm = jnp.linalg.norm(d)
    along = jnp.where(norm > 1e-6, d / jnp.where(norm > 1e-6, norm, 1.0), jnp.asarray([1.0, 0.0]))
    side = jnp.stack([-along[1], along[0]])
    return _Placed(p0 + f * (p1 - p0), along, side)


def _empty() -> ObstacleState:
    ks, kc = GENERATOR_SLOTS
    f32 = jnp.float32
    return ObstacleState(
        spheres=jnp.zeros((ks, 4), f32).at[:, 3].set(1.0), sphere_ok=jnp.zeros(ks, bool),
        cylinders=jnp.zeros((kc, 5), f32).at[:, 2].set(1.0).at[:, 4].set(1.0),
        cylinder_ok=jnp.zeros(kc, bool), seabed=jnp.zeros((), f32), seabed_ok=jnp.asarray(False),
    )  # fmt: skip


def _sphere(key: Array, wp: Array, n: Array) -> ObstacleState:
    k1, k2 = jax.random.split(key)
    p = _place(k1, wp, n)
    r = jax.random.uniform(k2, minval=4.0, maxval=10.0)
    e = _empty()
    return e._replace(spheres=e.spheres.at[0].set(jnp.concatenate([p.point, r[None]])),
                      sphere_ok=e.sphere_ok.at[0].set(True))  # fmt: skip


def _wall(key: Array, wp: Array, n: Array) -> ObstacleState:
    k1, k2, k3, k4 = jax.random.split(key, 4)
    p = _place(k1, wp, n)
    shift = jax.random.uniform(k2, minval=-8.0, maxval=8.0)
    top = jnp.maximum(p.point[2] - jax.random.uniform(k3, minval=8.0, maxval=15.0), 0.0)
    bottom = p.point[2] + jax.random.uniform(k4, minval=8.0, maxval=15.0)
    k = jnp.arange(WALL_PILES, dtype=jnp.float32) - (WALL_PILES - 1) / 2
    xy = p.point[:2] + p.side[None, :] * (shift + 2 * WALL_RADIUS * k)[:, None]
    rows = jnp.concatenate([xy, jnp.full((WALL_PILES, 1), WALL_RADIUS),
                            jnp.full((WALL_PILES, 1), top), jnp.full((WALL_PILES, 1), bottom)],
                           axis=1)  # fmt: skip
    e = _empty()
    return e._replace(cylinders=e.cylinders.at[:WALL_PILES].set(rows),
                      cylinder_ok=e.cylinder_ok.at[:WALL_PILES].set(True))  # fmt: skip


def _piles(key: Array, wp: Array, n: Array) -> ObstacleState:
    keys = jax.random.split(key, FIELD_PILES)

    def one(k: Array) -> Array:
        k1, k2, k3 = jax.random.split(k, 3)
        p = _place(k1, wp, n, 0.25, 0.75)
        xy = p.point[:2] + p.side * jax.random.uniform(k2, minval=-15.0, maxval=15.0)
        r = jax.random.uniform(k3, minval=0.5, maxval=2.0)
        return jnp.stack([xy[0], xy[1], r, 0.0 * r, p.point[2] + 50.0])

    e = _empty()
    return e._replace(cylinders=jax.vmap(one)(keys).astype(jnp.float32),
                      cylinder_ok=jnp.ones(FIELD_PILES, bool))  # fmt: skip


def _seabed(key: Array, wp: Array, n: Array) -> ObstacleState:
    valid = jnp.arange(wp.shape[0]) < n
    deepest = jnp.max(jnp.where(valid, wp[:, 2], -jnp.inf))
    e = _empty()
    return e._replace(seabed=(deepest + jax.random.uniform(key, minval=2.0, maxval=6.0)).astype(
        jnp.float32), seabed_ok=jnp.asarray(True))  # fmt: skip


_KINDS = (_sphere, _wall, _piles, _seabed)


def _mixed(key: Array, wp: Array, n: Array) -> ObstacleState:
    k1, k2 = jax.random.split(key)
    which = jax.random.randint(k1, (), 0, len(_KINDS))
    return jax.lax.switch(which, [lambda k, f=f: f(k, wp, n) for f in _KINDS], k2)


#: name -> fn(key, waypoints, n_valid) -> the generated scene (GENERATOR_SLOTS rows)
OBSTACLE_GENERATORS: dict[str, Callable[[Array, Array, Array], ObstacleState]] = {
    "sphere": _sphere, "wall": _wall, "piles": _piles, "seabed": _seabed, "mixed": _mixed,
}  # fmt: skip
assert tuple(OBSTACLE_GENERATORS) == GENERATORS  # every declared name has its generator


def generate(name: str, key: Array, wp: Array, n: Array, fixed: ObstacleState) -> ObstacleState:
    """The scene ``fixed`` (the configured obstacles, whose last :data:`GENERATOR_SLOTS` rows
    are free) with the generator ``name``'s draw in those rows; of two seabeds the
    shallower."""
    g = OBSTACLE_GENERATORS[name](key, wp, n)
    valid = (jnp.arange(wp.shape[0]) < n)[:, None]
    to_s = jnp.where(valid, jax.vmap(lambda p: sphere_clearance(p, g.spheres))(wp), jnp.inf)
    to_c = jnp.where(valid, jax.vmap(lambda p: cylinder_clearance(p, g.cylinders))(wp), jnp.inf)
    g = g._replace(sphere_ok=g.sphere_ok & (jnp.min(to_s, axis=0) >= KEEP_CLEAR),
                   cylinder_ok=g.cylinder_ok & (jnp.min(to_c, axis=0) >= KEEP_CLEAR))  # fmt: skip
    ks, kc = GENERATOR_SLOTS
    seabed = jnp.where(fixed.seabed_ok & g.seabed_ok, jnp.minimum(fixed.seabed, g.seabed),
                       jnp.where(g.seabed_ok, g.seabed, fixed.seabed))  # fmt: skip
    return fixed._replace(
        spheres=fixed.spheres.at[-ks:].set(g.spheres),
        sphere_ok=fixed.sphere_ok.at[-ks:].set(g.sphere_ok),
        cylinders=fixed.cylinders.at[-kc:].set(g.cylinders),
        cylinder_ok=fixed.cylinder_ok.at[-kc:].set(g.cylinder_ok),
        seabed=seabed.astype(jnp.float32),
        seabed_ok=fixed.seabed_ok | g.seabed_ok,
    )
