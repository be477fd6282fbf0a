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
``multileg`` and the path families (``lawnmower``, ``transect``, ``helix``, ``yoyo``,
``loop``)
    defined in :mod:`auvpf.tasks.families`, each the mission it stands for.

A new generator is one :func:`register_path_generator` call (docs/extending.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from auvpf.tasks.families import FAMILY_GENERATORS, MIXTURE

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


register_path_generator(
    PathGenerator("part2", lambda pc: 3, _part2, "Algorithm 1: P0, WP1, WP2 at x = 0, 250, 500 m")
)
register_path_generator(
    PathGenerator("part2_rotated", lambda pc: 3, _part2_rotated, "Algorithm 1 at a random yaw")
)
for _name, _rows, _fn, _doc in (*FAMILY_GENERATORS, MIXTURE):  # auvpf.tasks.families
    register_path_generator(PathGenerator(_name, _rows, _fn, _doc))
