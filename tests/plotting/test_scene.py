"""Obstacles in Fig. 7 and view.html (auvpf.plotting.scene): the drawn coordinates against
the scene's geometry, the sonar cone against the sonar's rays, and a run folder's scene."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvpf.plotting.figures import path_frame, plot_path_3d
from auvpf.plotting.scene import scene_meshes, scene_of, sonar_cone
from auvpf.tasks.sonar import SonarConfig
from auvpf.trajectory import BASE_COLUMNS, Trajectory, load_run, save_run

WP = np.array([[0.0, 0.0, 30.0], [200.0, 0.0, 30.0]])
SCENE = {"spheres": [[100.0, 0.0, 30.0, 8.0]], "cylinders": [[150.0, 5.0, 4.0, 0.0, 500.0]],
         "seabed": 40.0}  # fmt: skip


def _run(scene=SCENE, n: int = 400) -> Trajectory:
    t = 0.5 * np.arange(1, n + 1)
    cols = {c: np.zeros(n) for c in BASE_COLUMNS}
    cols.update(time=t, x=t * 200.0 / t[-1], z=np.full(n, 30.0), path_error=np.zeros(n),
                waypoint_index=np.ones(n))  # fmt: skip
    cols["psi"] = np.where(t > 100, 0.5, 0.0)
    cols["theta"] = np.where(t > 100, 0.2, 0.0)
    meta = {"run": "scene"} if scene is None else {"run": "scene", "obstacles": scene}
    return Trajectory(cols, WP, meta)


def test_the_meshes_lie_on_the_sphere_the_cylinder_cut_to_the_frame_and_the_seabed():
    lo, hi = path_frame(WP)
    meshes = scene_meshes(SCENE, lo, hi)
    v, tri = meshes["obstacles"]
    assert tri.max() < len(v) and tri.min() == 0
    sph = np.linalg.norm(v - [100.0, 0.0, 30.0], axis=1)
    cyl = np.hypot(v[:, 0] - 150.0, v[:, 1] - 5.0)
    on_sphere, on_cyl = np.isclose(sph, 8.0), np.isclose(cyl, 4.0)
    assert on_sphere.sum() > 50 and on_cyl.sum() > 20 and np.all(on_sphere | on_cyl)
    # the cylinder (depths 0 to 500 m) is drawn over the frame's depths only
    zc = v[on_cyl & ~on_sphere, 2]
    assert zc.min() == pytest.approx(lo[2]) and zc.max() == pytest.approx(hi[2])
    bed, _ = meshes["seabed"]
    assert np.all(bed[:, 2] == 40.0)
    assert bed[:, 0].min() == lo[0] and bed[:, 1].max() == hi[1]
    # a seabed below the frame and a cylinder above it are not drawn
    away = {"spheres": [], "cylinders": [[150.0, 5.0, 4.0, 0.0, lo[2] - 1.0]], "seabed": 900.0}
    assert scene_meshes(away, lo, hi) == {}


def test_the_sonar_cone_ends_on_the_corner_rays_at_its_range():
    """Heading east (ψ = π/2), level: the four corner rays end range_m from the vehicle at
    ±70° azimuth and ±70° elevation about east; the rim stays at range_m."""
    sc = SonarConfig()
    pos = np.array([10.0, 20.0, 30.0])
    pts = sonar_cone(pos, 0.0, math.pi / 2, sc.fov_deg, sc.range_m)
    ok = pts[np.all(np.isfinite(pts), axis=1)]
    far = ok[~np.all(np.isclose(ok, pos), axis=1)]
    np.testing.assert_allclose(np.linalg.norm(far - pos, axis=1), sc.range_m, rtol=1e-9)
    h = math.radians(70.0)
    # the up-starboard corner: azimuth +70° to starboard of east (towards south), up
    corner = pos + sc.range_m * np.array([-math.cos(h) * math.sin(h), math.cos(h) * math.cos(h),
                                          -math.sin(h)])  # fmt: skip
    assert np.min(np.linalg.norm(far - corner, axis=1)) < 1e-9
    assert np.isnan(pts).any(axis=1).sum() == 4  # the rim, then four rays: four breaks


def test_fig7_draws_the_obstacles_and_labels_them():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plot_path_3d({"pid": _run()})
    ax = fig.axes[0]
    polys = [c for c in ax.collections if type(c).__name__ == "Poly3DCollection"]
    assert len(polys) == 3  # the sphere, the cylinder, the seabed
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "obstacles" in labels and "seabed (40 m)" in labels
    plain = plot_path_3d({"pid": _run(scene=None)})
    assert not [c for c in plain.axes[0].collections if type(c).__name__ == "Poly3DCollection"]
    assert not {"obstacles"} & {t.get_text() for t in plain.legends[0].get_texts()}
    plt.close("all")


def test_view_draws_the_obstacles_and_moves_the_sonar_cone_with_the_vehicle():
    pytest.importorskip("plotly")
    from auvpf.plotting.view import build_view

    fig, data = build_view({"pid": _run()}, slider_steps=5)
    fig = json.loads(json.dumps(fig, default=lambda a: np.asarray(a).tolist()))
    by_role = {(t.get("meta") or {}).get("role"): t for t in fig["data"]}
    mesh = by_role["obstacles"]
    v = np.column_stack([np.asarray(mesh[k], float) if not isinstance(mesh[k], dict) else
                         _decoded(mesh[k]) for k in "xyz"])  # fmt: skip
    assert np.isclose(np.linalg.norm(v - [100.0, 0.0, 30.0], axis=1), 8.0, atol=1e-4).sum() > 50
    assert by_role["seabed"]["name"] == "seabed (40 m)"
    assert data["obstacles"] == SCENE and data["sonar"]["range_m"] == 25.0
    cone = fig["data"].index(by_role["sonar"])
    # in each frame the cone starts from the vehicle's position at the frame's time
    tr = _run()
    for frame, t in zip(fig["frames"], data["frame_times_s"], strict=True):
        d = frame["data"][frame["traces"].index(cone)]
        i = min(int(np.searchsorted(tr["time"], t)), len(tr) - 1)
        xs = [x for x in d["x"] if x is not None]
        assert float(tr["x"][i]) in xs
        pts = np.array([[a, b, c] for a, b, c in zip(d["x"], d["y"], d["z"], strict=True)
                        if a is not None], float)  # fmt: skip
        dist = np.linalg.norm(pts - [tr["x"][i], 0.0, 30.0], axis=1)
        assert np.all(np.isclose(dist, 0.0) | np.isclose(dist, 25.0))
    plain, pdata = build_view({"pid": _run(scene=None)}, slider_steps=5)
    assert "obstacles" not in pdata
    assert not [t for t in plain["data"] if (t.get("meta") or {}).get("role") == "sonar"]


def _decoded(value):
    from auvpf.plotting.view import _decode

    return np.asarray(_decode(value), float)


def test_a_run_folder_keeps_its_scene(tmp_path):
    save_run(_run(), tmp_path / "r")
    assert json.loads((tmp_path / "r" / "obstacles.json").read_text()) == SCENE
    assert scene_of({"pid": load_run(tmp_path / "r")}) == SCENE
    save_run(_run(scene=None), tmp_path / "free")
    assert not (tmp_path / "free" / "obstacles.json").exists()
    (tmp_path / "r" / "obstacles.json").write_text('{"spheres": []}')
    with pytest.raises(ValueError, match=r"obstacles.json: a scene needs exactly the keys"):
        load_run(tmp_path / "r")
