"""view.html of evaluate / compare / paper: its embedded data against the written results."""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.plotting import view as view_mod
from auvpf.plotting.view import SKIPPED, decimate, read_view, write_view
from auvpf.trajectory import load_run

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
    rc = main(["compare", "tuned=pid", f"soft=pid:{gains}", "--scenario", str(path),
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
    assert list(data["controllers"]) == ["tuned", "soft"]
    wp = np.loadtxt(out / "runs" / "tuned" / "short" / "waypoints.csv", delimiter=",", skiprows=1)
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
    tr = load_run(compared / "runs" / "tuned" / "short")
    rows = decimate(tr, max_points=300)
    assert len(rows) <= 300 + 2 and rows[0] == 0 and rows[-1] == len(tr) - 1
    assert np.all(np.diff(rows) > 0)
    for col in ("path_error", "tau_q", "tau_r"):
        assert tr[col][rows].max() == tr[col].max()
    for col in ("tau_q", "tau_r"):
        assert tr[col][rows].min() == tr[col].min()
    tr.meta["run"] = "short"
    page = write_view(tmp_path / "view.html", {"tuned": tr}, max_points=300)
    fig, data = read_view(page)
    (traj,) = _traces(fig, "tuned", "trajectory")
    assert len(traj["x"]) == len(rows) == len(data["controllers"]["tuned"]["shown_rows"])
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


@pytest.mark.slow
def test_view_renders_in_headless_chromium(compared, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium binary found")
    shot = tmp_path / "shot.png"
    subprocess.run(
        [browser, "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars",
         "--window-size=1400,1000", "--virtual-time-budget=15000",
         f"--screenshot={shot}", (compared / "view.html").as_uri()],
        check=True, timeout=180, capture_output=True,
    )  # fmt: skip
    from matplotlib.image import imread

    img = imread(shot)[..., :3]
    assert img.shape[0] >= 900 and img.shape[1] >= 1300
    # not blank: many distinct colours, and the controllers' line colours are drawn
    flat = (img.reshape(-1, 3) * 255).round().astype(int)
    colours = {tuple(c) for c in flat[:: max(1, len(flat) // 200_000)]}
    assert len(colours) > 50
    blue = np.array([0x1F, 0x77, 0xB4])
    near_blue = np.abs(flat - blue).sum(axis=1) < 60
    assert near_blue.sum() > 200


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
