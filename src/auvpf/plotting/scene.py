"""The obstacles of a run's scene and the sonar's cone, as drawable geometry
(docs/obstacles.md, *Pictures*).

A run recorded in a scenario with obstacles carries its scene in
``Trajectory.meta["obstacles"]`` (:func:`auvpf.tasks.obstacles.scene_dict`: spheres
[n, e, d, R], vertical cylinders [n, e, R, z0, z1], a seabed depth or None). Fig. 7
(:func:`auvpf.plotting.figures.plot_path_3d`) draws it with :func:`draw_scene`, and
``view.html`` (:mod:`auvpf.plotting.view`) with :func:`scene_meshes` plus the sonar's
field of view at the slider's time (:func:`sonar_cone`). Everything is NED, in metres.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "OBSTACLE_COLOR",
    "SEABED_COLOR",
    "draw_scene",
    "scene_meshes",
    "scene_of",
    "sonar_cone",
]

#: the colour of the spheres and cylinders, and of the seabed (nothing else uses them)
OBSTACLE_COLOR = "#8d6e63"
SEABED_COLOR = "#c2a878"
#: surface resolution: points around a circle and along a meridian
N_AROUND = 16
N_ALONG = 9


def scene_of(trajs: Mapping[str, Any]) -> dict[str, Any] | None:
    """The scene of the first trajectory that carries one (every controller of an evaluation
    ran the same scene), or None; a scene with nothing in it is None too."""
    for tr in trajs.values():
        scene = (getattr(tr, "meta", None) or {}).get("obstacles")
        if scene and (scene.get("spheres") or scene.get("cylinders")
                      or scene.get("seabed") is not None):  # fmt: skip
            return dict(scene)
    return None


def _sphere_grid(c: Any, r: float) -> tuple[np.ndarray, ...]:
    lat = np.linspace(0.0, np.pi, N_ALONG)[:, None]
    lon = np.linspace(0.0, 2 * np.pi, N_AROUND)[None, :]
    return (c[0] + r * np.sin(lat) * np.cos(lon), c[1] + r * np.sin(lat) * np.sin(lon),
            c[2] + r * np.cos(lat) * np.ones_like(lon))  # fmt: skip


def _cylinder_grid(n: float, e: float, r: float, z0: float, z1: float) -> tuple[np.ndarray, ...]:
    lon = np.linspace(0.0, 2 * np.pi, N_AROUND)[None, :]
    z = np.array([[z0], [z1]])
    return (n + r * np.cos(lon) * np.ones_like(z), e + r * np.sin(lon) * np.ones_like(z),
            z * np.ones_like(lon))  # fmt: skip


def _cylinders_in(scene: Mapping[str, Any], lo: Any, hi: Any) -> list[tuple[float, ...]]:
    """The cylinders with their depth span cut to the frame's depths ``[lo[2], hi[2]]`` (a
    pile from the surface to the bottom is drawn where the path is); those outside it left
    out."""
    out = []
    for n, e, r, z0, z1 in scene.get("cylinders") or []:
        a, b = max(z0, lo[2]), min(z1, hi[2])
        if a < b:
            out.append((n, e, r, a, b))
    return out


def draw_scene(ax: Any, scene: Mapping[str, Any], lo: Any, hi: Any) -> tuple[list, list]:
    """Draw the spheres, the cylinders (cut to the frame's depths) and the seabed (a plane
    over the frame, when within its depths) on the matplotlib 3D axes ``ax``: ``(artists,
    legend handles)``, the handles proxies labelled ``obstacles`` and ``seabed``."""
    from matplotlib.patches import Patch

    artists: list[Any] = []
    handles: list[Any] = []
    style = {"color": OBSTACLE_COLOR, "alpha": 0.35, "linewidth": 0, "shade": True}
    for sph in scene.get("spheres") or []:
        artists.append(ax.plot_surface(*_sphere_grid(np.asarray(sph[:3]), sph[3]), **style))
    for cyl in _cylinders_in(scene, lo, hi):
        artists.append(ax.plot_surface(*_cylinder_grid(*cyl), **style))
    if artists:
        handles.append(Patch(color=OBSTACLE_COLOR, alpha=0.5, label="obstacles"))
    depth = scene.get("seabed")
    if depth is not None and lo[2] <= depth <= hi[2]:
        x, y = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
        artists.append(ax.plot_surface(x, y, np.full_like(x, depth), color=SEABED_COLOR,
                                       alpha=0.25, linewidth=0, shade=False))  # fmt: skip
        handles.append(Patch(color=SEABED_COLOR, alpha=0.5, label=f"seabed ({depth:g} m)"))
    return artists, handles


def _grid_mesh(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A surface grid (rows, columns) as vertices (rows * columns, 3) and triangles."""
    rows, cols = x.shape
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    tri = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
            tri += [(a, b, d), (a, d, c)]
    return v, np.asarray(tri, np.int64).reshape(-1, 3)


def scene_meshes(scene: Mapping[str, Any], lo: Any, hi: Any) -> dict[str, tuple[np.ndarray, ...]]:
    """``{"obstacles": (vertices, triangles), "seabed": (...)}`` for a plotly ``Mesh3d``: the
    spheres and cylinders (cut to the frame's depths) as one mesh, the seabed as a quad
    over the frame (each key only when the scene has it within the frame)."""
    verts, tris, n = [], [], 0
    grids = [_sphere_grid(np.asarray(s[:3]), s[3]) for s in scene.get("spheres") or []]
    grids += [_cylinder_grid(*c) for c in _cylinders_in(scene, lo, hi)]
    for g in grids:
        v, t = _grid_mesh(*g)
        verts.append(v)
        tris.append(t + n)
        n += len(v)
    out: dict[str, tuple[np.ndarray, ...]] = {}
    if verts:
        out["obstacles"] = (np.vstack(verts), np.vstack(tris))
    depth = scene.get("seabed")
    if depth is not None and lo[2] <= depth <= hi[2]:
        v = np.array([[lo[0], lo[1], depth], [hi[0], lo[1], depth], [hi[0], hi[1], depth],
                      [lo[0], hi[1], depth]])  # fmt: skip
        out["seabed"] = (v, np.array([[0, 1, 2], [0, 2, 3]]))
    return out


def sonar_cone(pos: Any, theta: float, psi: float, fov_deg: Any, range_m: float,
               n_edge: int = 7) -> np.ndarray:  # fmt: skip
    """The outline of the sonar's field of view from ``pos`` at attitude (θ, ψ): the four
    corner rays from the vehicle to ``range_m`` and the rim through the ends of the edge
    rays (``n_edge`` per side), as (points, 3) with NaN rows between the pieces (one
    polyline for plotly or matplotlib). The rays are :func:`auvpf.tasks.sonar.ray_directions`'
    (column azimuth port to starboard, row elevation up to down) turned by R_z(ψ) R_y(θ)."""
    h, v = np.radians(fov_deg[0]) / 2, np.radians(fov_deg[1]) / 2
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    rot = np.array([[cp * ct, -sp, cp * st], [sp * ct, cp, sp * st], [-st, 0.0, ct]])

    def ray(alpha: Any, beta: Any) -> np.ndarray:
        alpha, beta = np.broadcast_arrays(np.atleast_1d(alpha), np.atleast_1d(beta))
        d = np.stack([np.cos(beta) * np.cos(alpha), np.cos(beta) * np.sin(alpha),
                      np.sin(beta)], axis=-1)  # fmt: skip
        return np.asarray(pos, float) + range_m * d @ rot.T

    s = np.linspace(-1.0, 1.0, n_edge)
    rim = np.vstack([ray(s * h, -v), ray(h, s * v), ray(-s * h, v), ray(-h, -s * v)])
    gap = np.full((1, 3), np.nan)
    pieces = [rim, gap]
    for a, b in ((-h, -v), (h, -v), (h, v), (-h, v)):
        pieces += [np.asarray(pos, float)[None, :], ray(a, b), gap]
    return np.vstack(pieces[:-1])


def _listed(points: np.ndarray) -> list[list[float | None]]:
    """x, y, z lists of a polyline with None where it breaks (NaN is not JSON)."""
    return [[None if not np.isfinite(v) else float(v) for v in points[:, k]] for k in range(3)]


def cone_xyz(traj: Any, i: int, sonar: Any) -> list[list[float | None]]:
    """The x, y, z lists of :func:`sonar_cone` of ``traj``'s row ``i`` with ``sonar``'s field
    of view and range (a :class:`~auvpf.tasks.sonar.SonarConfig`)."""
    pos = [float(traj[k][i]) for k in ("x", "y", "z")]
    pts = sonar_cone(pos, float(traj["theta"][i]), float(traj["psi"][i]), sonar.fov_deg,
                     sonar.range_m)  # fmt: skip
    return _listed(pts)


def add_view_scene(fig: Any, go: Any, scene: Mapping[str, Any], lo: Any, hi: Any) -> None:
    """Add the scene's meshes to the view's 3D scene (row 1, column 1 of ``fig``): the
    obstacles and the seabed, each one ``Mesh3d`` named for the legend."""
    colors = {"obstacles": (OBSTACLE_COLOR, 0.45), "seabed": (SEABED_COLOR, 0.3)}
    for name, (v, t) in scene_meshes(scene, lo, hi).items():
        color, opacity = colors[name]
        label = name if name == "obstacles" else f"seabed ({scene['seabed']:g} m)"
        fig.add_trace(go.Mesh3d(x=v[:, 0].astype(np.float32), y=v[:, 1].astype(np.float32),
                                z=v[:, 2].astype(np.float32), i=t[:, 0].astype(np.int32),
                                j=t[:, 1].astype(np.int32), k=t[:, 2].astype(np.int32),
                                color=color, opacity=opacity, name=label, showlegend=True,
                                meta={"role": name}, hoverinfo="name"),
                      row=1, col=1)  # fmt: skip
