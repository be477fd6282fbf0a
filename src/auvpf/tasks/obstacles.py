"""Obstacles of the task core: spheres, vertical cylinders and a flat seabed (docs/obstacles.md).

The scene is static configuration (:class:`ObstacleConfig`, a field of
``TaskConfig``); a reset copies it into fixed-size padded arrays
(:class:`ObstacleState`, ``EnvState.obst``) with a validity mask per slot, so
that episodes with different scenes share one compiled program and a batch of
them is one ``vmap``. A task without obstacles has no ``EnvState.obst`` leaves
and computes nothing here: its runs are those of a core without this module.

Geometry (NED: z is depth, positive down):

sphere
    centre c = (n, e, d), radius R; clearance ``|p - c| - R``.
cylinder
    vertical axis through (n, e), radius R, from depth z0 to z1 (z0 < z1); the
    clearance is the distance to the capped cylinder's surface: with the radial
    excess ``ρ = |p_xy - c| - R`` and the vertical excess ``ζ = max(z0 - z, z - z1)``,
    ``|(max(ρ, 0), max(ζ, 0))| + min(max(ρ, ζ), 0)`` (negative inside).
seabed
    the plane z = D; clearance ``D - z``.

The clearance of a position is the smallest over the valid obstacles
(:data:`FAR` when there is none); a step that ends with the clearance below
``safety_radius`` ends the episode as the failure ``collision``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from auvpf.mapping import ConfigError, check_ranges, ranged

__all__ = [
    "FAR",
    "SAFETY_RADIUS_RANGE",
    "ObstacleConfig",
    "ObstacleState",
    "clearance",
    "cylinder_clearance",
    "init_obstacles",
    "scene_dict",
    "sphere_clearance",
]

#: the clearance of a scene with no valid obstacle [m] (finite, so that sums stay finite;
#: the metrics report a clearance this large as none)
FAR = 1.0e6
#: range of ``ObstacleConfig.safety_radius`` [m]: from touching the surface to several
#: vehicle lengths (the REMUS 100 is 1.6 m long)
SAFETY_RADIUS_RANGE = (0.0, 20.0)
#: largest radius of a sphere or cylinder and largest |coordinate| of a scene [m]
MAX_RADIUS = 1000.0
MAX_COORDINATE = 1.0e5
#: most slots of each kind (a padded array's rows)
MAX_SLOTS = 256
#: the scene generators of :mod:`auvpf.tasks.obstacle_generators` and the rows (spheres,
#: cylinders) a generated scene takes, after the configured obstacles
GENERATORS = ("sphere", "wall", "piles", "seabed", "mixed")
GENERATOR_SLOTS = (1, 8)


@dataclass(frozen=True)
class ObstacleConfig:
    """The obstacles of a scenario (scenario, not controller, fields: docs/obstacles.md)."""

    spheres: tuple[tuple[float, float, float, float], ...] = ranged(
        (), -MAX_COORDINATE, MAX_COORDINATE, unit="m"
    )
    """Spheres as (n, e, d, R) [m]: centre north, east, depth, and radius > 0."""
    cylinders: tuple[tuple[float, float, float, float, float], ...] = ranged(
        (), -MAX_COORDINATE, MAX_COORDINATE, unit="m"
    )
    """Vertical cylinders as (n, e, R, z0, z1) [m]: the axis's north and east, the
    radius > 0, and the depth span z0 < z1."""
    seabed: float | None = ranged(None, 0.0, MAX_COORDINATE, unit="m", lo_open=True)
    """Depth of a flat seabed [m] (> 0), or None for none."""
    safety_radius: float = ranged(1.0, *SAFETY_RADIUS_RANGE, unit="m")
    """An episode ends as a ``collision`` when the vehicle's clearance to an obstacle's
    surface falls below this [m], in :data:`SAFETY_RADIUS_RANGE`."""
    slots: tuple[int, int] = ranged((0, 0), 0, MAX_SLOTS)
    """Rows of the padded (spheres, cylinders) arrays: 0 = as many as needed; more gives
    room for a scene drawn per episode (each at most :data:`MAX_SLOTS`)."""
    generator: str | None = None
    """A scene drawn per episode around its path and added to the configured obstacles
    (:mod:`auvpf.tasks.obstacle_generators`: one of :data:`GENERATORS`), or None."""

    @property
    def active(self) -> bool:
        """Whether the task has obstacles (else the core skips this module)."""
        given = self.spheres or self.cylinders or self.seabed is not None
        return bool(given or any(self.slots) or self.generator is not None)

    @property
    def shape(self) -> tuple[int, int]:
        """(sphere rows, cylinder rows) of the padded arrays (the generated rows last)."""
        gs, gc = GENERATOR_SLOTS if self.generator is not None else (0, 0)
        return (max(self.slots[0], len(self.spheres) + gs),
                max(self.slots[1], len(self.cylinders) + gc))  # fmt: skip

    def check(self, where: str = "task config") -> None:
        """Refuse a value out of range (ConfigError naming the entry, its index and field):
        each entry's shape and radius here, then the fields' declared ranges."""
        for i, sph in enumerate(self.spheres):
            if len(sph) != 4 or not all(_number(v) for v in sph):
                raise ConfigError(f"{where}: obstacles.spheres[{i}] = {sph!r} must be 4 numbers "
                                  "(n, e, d, radius)")  # fmt: skip
            check_centre(sph[:3], f"{where}: obstacles.spheres[{i}]")
            check_radius(sph[3], f"{where}: obstacles.spheres[{i}]")
        for i, cyl in enumerate(self.cylinders):
            if len(cyl) != 5 or not all(_number(v) for v in cyl):
                raise ConfigError(f"{where}: obstacles.cylinders[{i}] = {cyl!r} must be 5 "
                                  "numbers (n, e, radius, z0, z1)")  # fmt: skip
            check_centre(cyl[:2], f"{where}: obstacles.cylinders[{i}]")
            check_radius(cyl[2], f"{where}: obstacles.cylinders[{i}]")
            check_span(cyl[3:], f"{where}: obstacles.cylinders[{i}]")
        if self.seabed is not None:
            check_seabed(self.seabed, f"{where}: obstacles")
        if self.generator is not None and self.generator not in GENERATORS:
            raise ConfigError(f"{where}: obstacles.generator = {self.generator!r} (known: "
                              f"{', '.join(GENERATORS)})")  # fmt: skip
        if len(self.slots) != 2:
            raise ConfigError(f"{where}: obstacles.slots = {self.slots!r} must be two integers "
                              f"in [0, {MAX_SLOTS}]")  # fmt: skip
        check_ranges(self, where, "obstacles")


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_centre(values: Any, where: str, error: type = ConfigError) -> None:
    """Refuse (``error``) a centre whose coordinates are not finite numbers within ±1e5 m."""
    if not all(_number(v) and abs(v) <= MAX_COORDINATE for v in values):
        raise error(f"{where}: center = {list(values)!r} must be finite numbers within "
                          f"±{MAX_COORDINATE:g} m")  # fmt: skip


def check_radius(r: Any, where: str, error: type = ConfigError) -> None:
    """Refuse (``error``) a radius that is not in (0, 1000] m."""
    if not _number(r) or not 0 < r <= MAX_RADIUS:
        raise error(f"{where}: radius = {r!r} must be in (0, {MAX_RADIUS:g}] m")


def check_span(span: Any, where: str, error: type = ConfigError) -> None:
    """Refuse (``error``) a cylinder's depth span that is not z0 < z1 (finite)."""
    if len(span) != 2 or not all(_number(v) for v in span) or not span[0] < span[1]:
        raise error(f"{where}: z = {list(span)!r} must be two depths z0 < z1 [m]")


def check_seabed(d: Any, where: str, error: type = ConfigError) -> None:
    """Refuse (``error``) a seabed depth that is not in (0, 1e5] m."""
    if not _number(d) or not 0 < d <= MAX_COORDINATE:
        raise error(f"{where}: seabed = {d!r} must be a depth in (0, {MAX_COORDINATE:g}] m")


class ObstacleState(NamedTuple):
    """One episode's scene as padded arrays (``EnvState.obst``)."""

    spheres: Array  # (Ks, 4) [n, e, d, R] [m]
    sphere_ok: Array  # (Ks,) bool: the slot holds a sphere
    cylinders: Array  # (Kc, 5) [n, e, R, z0, z1] [m]
    cylinder_ok: Array  # (Kc,) bool
    seabed: Array  # () depth of the seabed [m] (unused when not seabed_ok)
    seabed_ok: Array  # () bool
    key: Any = None  # the sonar noise's key (packed, tasks.sonar) when it has noise, else None


def init_obstacles(oc: ObstacleConfig) -> ObstacleState:
    """The padded arrays of the configured scene (the rows past the given ones empty)."""
    ks, kc = oc.shape
    f32 = jnp.float32
    sph = jnp.zeros((ks, 4), f32).at[:, 3].set(1.0)
    cyl = jnp.zeros((kc, 5), f32).at[:, 2].set(1.0).at[:, 4].set(1.0)
    if oc.spheres:
        sph = sph.at[: len(oc.spheres)].set(jnp.asarray(oc.spheres, f32))
    if oc.cylinders:
        cyl = cyl.at[: len(oc.cylinders)].set(jnp.asarray(oc.cylinders, f32))
    return ObstacleState(
        spheres=sph,
        sphere_ok=jnp.arange(ks) < len(oc.spheres),
        cylinders=cyl,
        cylinder_ok=jnp.arange(kc) < len(oc.cylinders),
        seabed=jnp.asarray(0.0 if oc.seabed is None else oc.seabed, f32),
        seabed_ok=jnp.asarray(oc.seabed is not None),
    )


def scene_dict(o: ObstacleState) -> dict[str, Any]:
    """The valid rows of one episode's scene as plain data (a recorded run's
    ``meta["obstacles"]``): ``spheres`` [[n, e, d, R], ...], ``cylinders``
    [[n, e, R, z0, z1], ...] and ``seabed`` (a depth or None) [m]."""
    import numpy as np

    sph = np.asarray(o.spheres, float)[np.asarray(o.sphere_ok, bool)]
    cyl = np.asarray(o.cylinders, float)[np.asarray(o.cylinder_ok, bool)]
    return {
        "spheres": sph.tolist(),
        "cylinders": cyl.tolist(),
        "seabed": float(o.seabed) if bool(o.seabed_ok) else None,
    }


def sphere_clearance(p: Array, spheres: Array) -> Array:
    """(K,): ``|p - c| - R`` of each sphere row (n, e, d, R) [m]."""
    return jnp.linalg.norm(p[None, :] - spheres[:, :3], axis=-1) - spheres[:, 3]


def cylinder_clearance(p: Array, cylinders: Array) -> Array:
    """(K,): the signed distance from ``p`` to each capped vertical cylinder (n, e, R, z0, z1)
    (module docstring) [m]."""
    rho = jnp.linalg.norm(p[None, :2] - cylinders[:, :2], axis=-1) - cylinders[:, 2]
    zeta = jnp.maximum(cylinders[:, 3] - p[2], p[2] - cylinders[:, 4])
    outside = jnp.hypot(jnp.maximum(rho, 0.0), jnp.maximum(zeta, 0.0))
    return outside + jnp.minimum(jnp.maximum(rho, zeta), 0.0)


def clearance(p: Array, o: ObstacleState) -> Array:
    """The distance from the position ``p`` (3,) to the nearest obstacle surface [m]
    (negative inside one; :data:`FAR` with none)."""
    far = jnp.float32(FAR)
    d = far
    if o.spheres.shape[0]:
        d = jnp.minimum(d, jnp.min(jnp.where(o.sphere_ok, sphere_clearance(p, o.spheres), far)))
    if o.cylinders.shape[0]:
        cyl = cylinder_clearance(p, o.cylinders)
        d = jnp.minimum(d, jnp.min(jnp.where(o.cylinder_ok, cyl, far)))
    return jnp.minimum(d, jnp.where(o.seabed_ok, o.seabed - p[2], far)).astype(jnp.float32)
