"""view.html of evaluate / compare / paper: its embedded data against the written results."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import auvpf
from auvpf.cli import main
from auvpf.plotting import view as view_mod
from auvpf.plotting.view import SKIPPED, decimate, read_view, write_view
from auvpf.trajectory import load_run

DATA = Path(auvpf.__file__).parent / "data"
SHORT_PATH = "x,y,z\n0,0,20\n60,0,26\n60,40,26\n"
SHOWN = ("time", "path_error", "tau_u", "tau_q", "tau_r")


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """``auvpf compare`` of two PIDs on a short path file (about 1,200 steps each)."""
    pytest.importorskip("plotly")
    root = tmp_path_factory.mktemp("view")
    path = root / "short.csv"
    path.write_text(SHORT_PATH)
    gains = root / "soft.json"
    gains.write_text(json.dumps({"heading_kp": 2.0, "heading_kd": 2.0}))
    out = root / "cmp"
    rc = main(["compare", "pid=pid", f"soft=pid:{gains}", "--scenario", str(path),
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    return out


def _traces(fig, name, role):
    return [t for t in fig["data"] if (t.get("meta") or {}).get("controller") == name
            and t["meta"]["role"] == role]  # fmt: skip


def test_view_data_match_metrics_and_trajectories(compared):
    out = compared
    metrics = json.loads((out / "metrics.json").read_text())
    fig, data = read_view(out / "view.html")
    assert list(data["controllers"]) == ["pid", "soft"]
    wp = np.loadtxt(out / "runs" / "pid" / "short" / "waypoints.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data["waypoints"], wp)
    assert data["switch_radius_m"] == 5.0
    for name, entry in data["controllers"].items():
        run = entry["run"]
        want = metrics["controllers"][name]["runs"][run]
        for key, value in entry["metrics"].items():
            assert value == want[key], (name, key)
        tr = load_run(out / "runs" / name / run)
        assert entry["rows"] == len(tr) > 500
        rows = np.asarray(entry["shown_rows"])
        (traj,) = _traces(fig, name, "trajectory")
        for k, axis in (("x", "x"), ("y", "y"), ("z", "z")):
            np.testing.assert_allclose(traj[axis], tr[k][rows], rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(
            traj["customdata"], np.column_stack([tr[c][rows] for c in SHOWN]), rtol=1e-6, atol=1e-5
        )
        series = {t["meta"]["column"]: t for t in _traces(fig, name, "series")}
        assert set(series) == {"path_error", "psi_e", "theta_e", "tau_u", "tau_q", "tau_r"}
        for col, t in series.items():
            np.testing.assert_allclose(t["x"], tr["time"][rows], rtol=1e-6)
            np.testing.assert_allclose(t["y"], tr[col][rows], rtol=1e-6, atol=1e-5)
    page = (out / "view.html").read_text()  # the page's table shows the same numbers
    rms = metrics["controllers"]["soft"]["runs"]["short"]["path_error_rms_m"]
    assert f"<td>{rms:.3f}</td>" in page
    # offline: plotly.js is inline, nothing is loaded from elsewhere
    assert not re.search(r"<script[^>]*\ssrc=", page) and "<link" not in page
    assert "Plotly.newPlot" in page and len(page) > 4_000_000
    assert len(fig["frames"]) == view_mod.SLIDER_STEPS
    assert len(data["frame_times_s"]) == view_mod.SLIDER_STEPS
    assert "[view.html](view.html)" in (out / "report.md").read_text()
    manifest = json.loads((out / ".auvpf-output.json").read_text())
    assert "view.html" in json.dumps(manifest)


def test_decimation_keeps_the_extremes(compared, tmp_path):
    tr = load_run(compared / "runs" / "pid" / "short")
    rows = decimate(tr, max_points=300)
    assert len(rows) <= 300 + 2 and rows[0] == 0 and rows[-1] == len(tr) - 1
    assert np.all(np.diff(rows) > 0)
    for col in ("path_error", "tau_q", "tau_r"):
        assert tr[col][rows].max() == tr[col].max()
    for col in ("tau_q", "tau_r"):
        assert tr[col][rows].min() == tr[col].min()
    tr.meta["run"] = "short"
    page = write_view(tmp_path / "view.html", {"pid": tr}, max_points=300)
    fig, data = read_view(page)
    (traj,) = _traces(fig, "pid", "trajectory")
    assert len(traj["x"]) == len(rows) == len(data["controllers"]["pid"]["shown_rows"])
    assert np.max(traj["customdata"][:, 1]) == pytest.approx(tr["path_error"].max(), rel=1e-6)


def test_without_plotly_the_command_works_and_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(view_mod, "plotly_available", lambda: False)
    path = tmp_path / "short.csv"
    path.write_text(SHORT_PATH)
    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", "pid", "--scenario", str(path), "--out", str(out)])
    assert rc == 0
    assert (out / "metrics.json").is_file() and (out / "figures").is_dir()
    assert not (out / "view.html").exists()
    assert "view.html" not in (out / "report.md").read_text()
    err = capsys.readouterr().err
    assert err.count(SKIPPED) == 1
    assert 'pip install "auvpf[viewer]"' in SKIPPED


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _screenshot(page, shot):
    browser = _chromium()
    if browser is None:
        if os.environ.get("CI"):  # .ci/run installs Debian's chromium: never skipped there
            pytest.fail("no chromium binary found (.ci/run installs it)")
        pytest.skip("no chromium binary found (apt-get install chromium)")
    subprocess.run(
        [browser, "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars",
         "--window-size=1400,1000", "--virtual-time-budget=15000",
         f"--screenshot={shot}", page.as_uri()],
        check=True, timeout=900, capture_output=True,
    )  # fmt: skip
    from matplotlib.image import imread

    return (imread(shot)[..., :3] * 255).round().astype(int)


def _near(img, hex_color, tol=60):
    rgb = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return np.abs(img - rgb).sum(axis=-1) < tol


def _along(wp, n=2000, offset=0.5):
    """A run that follows the polyline ``wp`` (``offset`` m east of it), n rows."""
    from auvpf.trajectory import BASE_COLUMNS, Trajectory

    seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    s = np.linspace(0.0, seg.sum(), n)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    cols = {c: np.zeros(n) for c in BASE_COLUMNS}
    cols["time"] = 0.1 * np.arange(1, n + 1)
    for k, c in enumerate("xyz"):
        cols[c] = np.interp(s, cum, wp[:, k])
    cols["y"] = cols["y"] + offset
    cols["waypoint_index"] = np.minimum(np.searchsorted(cum, s, side="right"), len(wp) - 1)
    cols["path_error"] = np.full(n, offset)
    return Trajectory(cols, wp, {"run": "survey"})


@pytest.mark.slow
def test_view_renders_in_headless_chromium_with_the_path_filling_the_scene(tmp_path):
    """A user's own path (the shipped example) and a run that loses it and drifts 2 km: the
    camera fits the path, whose pixels fill the scene's box; slider and play are in view."""
    pytest.importorskip("plotly")
    from auvpf.guidance.path import load_waypoints
    from auvpf.plotting.colors import CONTROLLER_COLORS
    from auvpf.trajectory import Trajectory

    wp = np.asarray(load_waypoints(DATA / "paths" / "survey.csv"), dtype=float)
    pid = _along(wp)
    cols = dict(pid.columns)
    t = cols["time"]
    cols["y"] = np.where(t > 40.0, cols["y"] + (t - 40.0) * 2000.0 / (t[-1] - 40.0), cols["y"])
    lost = Trajectory(cols, wp, dict(pid.meta))
    page = write_view(tmp_path / "view.html", {"td3-paper": lost, "pid": pid})
    img = _screenshot(page, tmp_path / "shot.png")
    assert img.shape[:2] == (1000, 1400)
    flat = img.reshape(-1, 3)  # not blank: many distinct colours
    assert len({tuple(c) for c in flat[:: max(1, len(flat) // 200_000)]}) > 50
    # the 3D scene is the left 56 % of the page, under the legend (rows 250 on); its box is
    # plotly's axis planes (#e5ecf6)
    scene = img[250:, : int(0.56 * 1400)]
    box = _near(scene, "#e5ecf6", tol=20)
    rows = np.flatnonzero(box.sum(axis=1) >= 10)
    cols_ = np.flatnonzero(box.sum(axis=0) >= 10)
    box_w, box_h = cols_.max() - cols_.min(), rows.max() - rows.min()
    assert box_w > 0.6 * scene.shape[1]  # the box fills the scene's width
    # the PID follows the path: its pixels' bounding box is the path's, and it fills the
    # box (with the axes fitted to every trajectory the 2 km drift shrank it to a few pixels)
    ys, xs = np.nonzero(_near(scene, CONTROLLER_COLORS["pid"]))
    assert len(xs) > 300
    width, height = xs.max() - xs.min(), ys.max() - ys.min()
    print(f"path {width} x {height} px in a box of {box_w} x {box_h} px")
    assert width > 0.5 * box_w and height > 0.4 * box_h, (width, height, box_w, box_h)
    # the lost run is drawn (in its colour) until it leaves the frame, not beyond the box
    ys, xs = np.nonzero(_near(scene, CONTROLLER_COLORS["td3-paper"], tol=40))
    assert len(xs) > 50
    assert xs.min() >= cols_.min() - 5 and xs.max() <= cols_.max() + 5
    # the slider and the play / pause buttons are above the fold of a 1,000 px window: the
    # screenshot is that window, and their border colour is in it
    controls = _near(img, view_mod.CONTROL_COLOR, tol=40)
    assert controls.sum() > 400, controls.sum()


def test_view_camera_fits_the_path_frame(compared):
    from auvpf.plotting.figures import path_frame

    fig, data = read_view(compared / "view.html")
    lo, hi = path_frame(np.asarray(data["waypoints"]))
    scene = fig["layout"]["scene"]
    assert scene["xaxis"]["range"] == pytest.approx([lo[0], hi[0]])
    assert scene["yaxis"]["range"] == pytest.approx([lo[1], hi[1]])
    assert scene["zaxis"]["range"] == pytest.approx([hi[2], lo[2]])  # depth down
    assert scene["aspectmode"] == "manual"
    page = (compared / "view.html").read_text()
    # the plot comes before the metrics table, so its controls are near the top
    assert page.index('id="auvpf-plot"') < page.index("id='auvpf-metrics'")
    assert fig["layout"]["height"] == view_mod.HEIGHT <= 900
    colors = {n: d["color"] for n, d in data["controllers"].items()}
    assert colors["pid"] == "#ff7f0e"


@pytest.mark.slow
def test_paper_writes_a_view_of_every_controller_of_bounded_size(tmp_path):
    pytest.importorskip("plotly")
    out = tmp_path / "paper"
    assert main(["paper", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    fig, data = read_view(out / "view.html")
    assert list(data["controllers"]) == list(metrics["controllers"])
    for name, entry in data["controllers"].items():
        assert entry["metrics"]["path_error_rms_m"] == pytest.approx(
            metrics["controllers"][name]["path_error_rms_m"]
        )
        assert len(entry["shown_rows"]) <= view_mod.MAX_POINTS + 2
    size = (out / "view.html").stat().st_size
    print(f"paper view.html: {size / 1e6:.2f} MB")
    assert size < 9e6
