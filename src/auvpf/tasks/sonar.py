"""A forward-looking sonar: a grid of rays intersected analytically with the obstacles
(docs/obstacles.md, *Sonar*).

The rays fan out from the vehicle's position over ``fov_deg`` = (horizontal,
vertical) in a ``rays`` = (rows, columns) grid: column j at azimuth α_j from
port (-h/2) to starboard (+h/2), row i at elevation β_i from up (-v/2) to down
(+v/2), both evenly spaced (an odd count has a ray straight ahead). In the body
frame a ray is ``(cos β cos α, cos β sin α, sin β)`` (x forward, y starboard,
z down), and it is turned into the earth frame by the vehicle's attitude,
``R = R_z(ψ) R_y(θ)`` (5 DOF: no roll). Each ray returns the distance to its
first hit on a sphere, a capped vertical cylinder or the seabed, capped at
``range_m`` (a miss, or nothing within range, reads ``range_m``; a ray that
starts inside an obstacle reads 0). With ``noise_m`` > 0 Gaussian noise of that
standard deviation is added to the hits (not to the misses: no echo, no
noise), drawn per step from the episode's own key.

The observation variant ``invariant_tau_uqr_sonar`` is ``invariant_tau_uqr``
plus the ranges divided by ``range_m`` (1 = nothing within range), pooled from
the ray grid onto 8 × 8 cells by taking the smallest range of each cell (the
max-pooling of closeness of gym-auv-3D, Havenstrøm, Rasheed and San 2021),
cell (r, c) at entry ``sonar_r{r}c{c}``, rows up to down, columns port to
starboard. :func:`register_sonar_observation` registers a variant with another
pooled grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from auvpf.mapping import ConfigError, check_ranges, ranged
from auvpf.tasks.obstacles import ObstacleState

__all__ = [
    "SONAR_VARIANTS",
    "SonarConfig",
    "pool_matrix",
    "ray_directions",
    "register_sonar_observation",
    "sonar_ranges",
]

#: ranges of the sonar's fields: full field of view [deg], range [m], rays per side,
#: range noise [m]
FOV_RANGE = (1.0, 180.0)
RANGE_RANGE = (1.0, 500.0)
RAYS_RANGE = (1, 64)
NOISE_RANGE = (0.0, 10.0)

#: a variant's name -> its pooled grid (rows, columns)
SONAR_VARIANTS: dict[str, tuple[int, int]] = {}


@dataclass(frozen=True)
class SonarConfig:
    """The forward-looking sonar of the sonar observation variants (a controller field)."""

    fov_deg: tuple[float, float] = ranged((140.0, 140.0), *FOV_RANGE, unit="deg")
    """Full (horizontal, vertical) field of view [deg], each in [1, 180]."""
    range_m: float = ranged(25.0, *RANGE_RANGE, unit="m")
    """Largest range [m], in [1, 500]; a miss reads this."""
    rays: tuple[int, int] = ranged((15, 15), *RAYS_RANGE)
    """Rays (rows, columns) of the grid, each in [1, 64], at least the pooled grid's."""
    noise_m: float = ranged(0.0, *NOISE_RANGE, unit="m")
    """Standard deviation of the Gaussian noise of a hit's range [m], in [0, 10]."""

    def check(self, pooled: tuple[int, int] | None = None, where: str = "task config") -> None:
        """Refuse a field out of its range, or fewer rays than the ``pooled`` grid's cells."""
        for name in ("fov_deg", "rays"):
            if len(getattr(self, name)) != 2:
                raise ConfigError(f"{where}: sonar.{name} = {getattr(self, name)!r} must be "
                                  "two values (horizontal, vertical)")  # fmt: skip
        check_ranges(self, where, "sonar")
        if pooled is not None and any(n < p for n, p in zip(self.rays, pooled, strict=True)):
            raise ConfigError(f"{where}: sonar.rays = {self.rays!r} has fewer rays than the "
                              f"observation's pooled grid {pooled!r}")  # fmt: skip


def _in(v: Any, bounds: tuple[float, float]) -> bool:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    return ok and bounds[0] <= v <= bounds[1]


def _angles(n: int, fov_deg: float) -> np.ndarray:
    half = math.radians(fov_deg) / 2
    return np.zeros(1) if n == 1 else np.linspace(-half, half, n)


def ray_directions(sc: SonarConfig) -> np.ndarray:
    """(rows * columns, 3) unit rays in the body frame, row-major (module docstring)."""
    beta = _angles(sc.rays[0], sc.fov_deg[1])[:, None]
    alpha = _angles(sc.rays[1], sc.fov_deg[0])[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(beta) * np.cos(alpha), np.cos(beta) * np.sin(alpha),
                                     np.sin(beta)), axis=-1)  # fmt: skip
    return d.reshape(-1, 3).astype(np.float32)


def pool_matrix(rays: tuple[int, int], pooled: tuple[int, int]) -> np.ndarray:
    """(cells, rays) bool: which rays of the grid fall into each pooled cell (the rows and
    the columns split as evenly as they go, the first parts one longer)."""
    rows = np.array_split(np.arange(rays[0]), pooled[0])
    cols = np.array_split(np.arange(rays[1]), pooled[1])
    out = np.zeros((pooled[0] * pooled[1], rays[0] * rays[1]), bool)
    for a, rr in enumerate(rows):
        for b, cc in enumerate(cols):
            for r in rr:
                out[a * pooled[1] + b, r * rays[1] + cc] = True
    return out


def _sphere_hits(o: Array, d: Array, spheres: Array) -> Array:
    """(rays, K): the distance along each unit ray to each sphere (inf: no hit ahead)."""
    oc = o[None, :] - spheres[:, :3]  # (K, 3)
    b = d @ oc.T  # (R, K)
    c = jnp.sum(oc * oc, axis=-1) - spheres[:, 3] ** 2  # (K,)
    disc = b * b - c[None, :]
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    return jnp.where((disc >= 0) & (far >= 0), jnp.maximum(near, 0.0), jnp.inf)


def _cylinder_hits(o: Array, d: Array, cyl: Array) -> Array:
    """(rays, K): the distance along each ray to each capped vertical cylinder."""
    inf = jnp.inf
    ox = o[None, :2] - cyl[:, :2]  # (K, 2)
    dx = d[:, :2]  # (R, 2)
    a = jnp.sum(dx * dx, axis=-1)[:, None]  # (R, 1)
    b = dx @ ox.T  # (R, K)
    c = jnp.sum(ox * ox, axis=-1)[None, :] - cyl[None, :, 2] ** 2  # (1, K)
    disc = b * b - a * c
    flat = a < 1e-12  # a vertical ray: inside the circle for every t, or never
    sa = jnp.where(flat, 1.0, a)
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    r_in = jnp.where(flat, jnp.where(c <= 0, -inf, inf), (-b - root) / sa)
    r_out = jnp.where(flat, jnp.where(c <= 0, inf, -inf), (-b + root) / sa)
    r_in = jnp.where(~flat & (disc < 0), inf, r_in)
    r_out = jnp.where(~flat & (disc < 0), -inf, r_out)
    dz = d[:, 2:3]  # (R, 1)
    level = jnp.abs(dz) < 1e-12
    sz = jnp.where(level, 1.0, dz)
    t0, t1 = (cyl[None, :, 3] - o[2]) / sz, (cyl[None, :, 4] - o[2]) / sz
    inside_span = (cyl[None, :, 3] <= o[2]) & (o[2] <= cyl[None, :, 4])
    z_in = jnp.where(level, jnp.where(inside_span, -inf, inf), jnp.minimum(t0, t1))
    z_out = jnp.where(level, jnp.where(inside_span, inf, -inf), jnp.maximum(t0, t1))
    t_in, t_out = jnp.maximum(r_in, z_in), jnp.minimum(r_out, z_out)
    return jnp.where((t_in <= t_out) & (t_out >= 0), jnp.maximum(t_in, 0.0), inf)


def _seabed_hits(o: Array, d: Array, depth: Array) -> Array:
    """(rays,): the distance along each ray down to the plane z = depth."""
    down = d[:, 2] > 1e-12
    t = (depth - o[2]) / jnp.where(down, d[:, 2], 1.0)
    return jnp.where(o[2] >= depth, 0.0, jnp.where(down, t, jnp.inf))


def attitude_matrix(theta: Array, psi: Array) -> Array:
    """R_z(ψ) R_y(θ): body to earth (NED) with no roll."""
    ct, st, cp, sp = jnp.cos(theta), jnp.sin(theta), jnp.cos(psi), jnp.sin(psi)
    return jnp.stack([
        jnp.stack([cp * ct, -sp, cp * st]),
        jnp.stack([sp * ct, cp, sp * st]),
        jnp.stack([-st, 0.0 * st, ct]),
    ])  # fmt: skip


def sonar_ranges(sc: SonarConfig, eta: Array, obst: ObstacleState | None,
                 key: Array | None = None) -> Array:  # fmt: skip
    """(rows * columns,) range of each ray [m], in [0, ``range_m``] (module docstring);
    ``key`` draws the noise (needed when ``noise_m`` > 0)."""
    n = sc.rays[0] * sc.rays[1]
    far = jnp.full((n,), sc.range_m, jnp.float32)
    if obst is None:
        return far
    d = jnp.asarray(ray_directions(sc)) @ attitude_matrix(eta[3], eta[4]).T  # (R, 3) NED
    o = eta[:3]
    t = jnp.full((n,), jnp.inf, jnp.float32)
    if obst.spheres.shape[0]:
        hs = jnp.where(obst.sphere_ok[None, :], _sphere_hits(o, d, obst.spheres), jnp.inf)
        t = jnp.minimum(t, jnp.min(hs, axis=1))
    if obst.cylinders.shape[0]:
        hc = jnp.where(obst.cylinder_ok[None, :], _cylinder_hits(o, d, obst.cylinders), jnp.inf)
        t = jnp.minimum(t, jnp.min(hc, axis=1))
    t = jnp.minimum(t, jnp.where(obst.seabed_ok, _seabed_hits(o, d, obst.seabed), jnp.inf))
    hit = t <= sc.range_m
    if sc.noise_m > 0:
        assert key is not None, "sonar noise needs a key"
        t = t + sc.noise_m * jax.random.normal(key, t.shape)
    return jnp.where(hit, jnp.clip(t, 0.0, sc.range_m), far).astype(jnp.float32)


def pooled_ranges(sc: SonarConfig, ranges: Array, pooled: tuple[int, int]) -> Array:
    """(cells,) the smallest range in each pooled cell divided by ``range_m``."""
    member = jnp.asarray(pool_matrix(sc.rays, pooled))
    cells = jnp.min(jnp.where(member, ranges[None, :], jnp.inf), axis=1)
    return cells / jnp.float32(sc.range_m)


def register_sonar_observation(name: str, base: str, pooled: tuple[int, int]) -> Any:
    """Register ``name``: the variant ``base`` plus the sonar's pooled normalised ranges on a
    ``pooled`` = (rows, columns) grid (module docstring); returns the variant."""
    from auvpf.tasks.observations import OBSERVATIONS, Observation, register_observation

    b = OBSERVATIONS[base]
    if b.scale is None:
        raise ValueError(f"sonar observation {name!r}: its base {base!r} declares no divisors")
    cells = tuple(f"sonar_r{r}c{c}" for r in range(pooled[0]) for c in range(pooled[1]))

    def fn(core: Any, s: Any, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
        head = b.fn(core, s, theta_e, psi_e, u_e)
        sc = core.config.sonar
        key = None
        if sc.noise_m > 0 and s.obst is not None:
            key = jax.random.fold_in(sonar_key(s.obst), s.steps)
        ranges = sonar_ranges(sc, s.eta, s.obst, key)
        return jnp.concatenate([head, pooled_ranges(sc, ranges, pooled).astype(head.dtype)])

    SONAR_VARIANTS[name] = tuple(pooled)  # type: ignore[assignment]
    return register_observation(Observation(
        name, (*b.names, *cells), (*b.units, *("1",) * len(cells)), fn,
        f"{base} plus the forward-looking sonar's ranges / range_m, min-pooled onto "
        f"{pooled[0]} x {pooled[1]} cells (rows up to down, columns port to starboard)",
        scale=(*b.scale, *(1.0,) * len(cells)),
    ))  # fmt: skip


def sonar_key(obst: ObstacleState) -> Array:
    """The episode's sonar-noise key (``ObstacleState.key``)."""
    from auvpf.tasks.disturbances import _unpack_key

    return _unpack_key(obst.key)


#: gym-auv-3D's sonar input beside the invariant observation: 8 x 8 pooled cells
register_sonar_observation("invariant_tau_uqr_sonar", "invariant_tau_uqr", (8, 8))
#: the same cells beside the paper's eq. (8): what the classical avoider ``pid-avoid`` reads
#: (:mod:`auvpf.control.avoid`)
register_sonar_observation("paper_sonar", "paper", (8, 8))
