"""Figures 6-10 from synthetic trajectories and training logs."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.plotting import (
    draw_test_figures,
    load_training_run,
    moving_average,
    plot_errors,
    plot_inputs,
    plot_kinematic_errors,
    plot_path_3d,
    plot_training,
    read_episodes,
)
from auvpf.plotting.colors import (
    CONTROLLER_COLORS,
    FALLBACK,
    START_COLOR,
    controller_color,
    controller_colors,
)
from auvpf.plotting.figures import path_frame
from auvpf.trajectory import BASE_COLUMNS, Trajectory


def fake_run(offset: float) -> Trajectory:
    n = 300
    t = 0.1 * np.arange(1, n + 1)
    cols = {c: np.zeros(n) for c in BASE_COLUMNS}
    cols.update(time=t, x=t, y=np.full(n, offset), z=10 + 0.1 * t,
                waypoint_index=np.where(t < 15, 1, 2), tau_q=np.sin(t))  # fmt: skip
    wp = np.array([[0.0, 0.0, 10.0], [15.0, 0.0, 11.5], [30.0, 0.0, 13.0]])
    return Trajectory(cols, wp)


def lost_run(drift: float = 2000.0) -> Trajectory:
    """A run that follows the first 10 s of the path, then drifts ``drift`` m east."""
    tr = fake_run(0.0)
    t = tr["time"]
    cols = dict(tr.columns)
    cols["y"] = np.where(t > 10.0, (t - 10.0) / (t[-1] - 10.0) * drift, 0.0)
    cols["path_error"] = np.abs(cols["y"])
    cols["tau_u"] = np.where(np.arange(len(t)) % 2 == 0, 10.0, 0.0)  # bang-bang
    cols["waypoint_index"] = np.ones(len(t))
    return Trajectory(cols, tr.waypoints)


def _rgb(hex_color):
    return np.array([int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5)])


def _pixels(png, hex_color, tol=0.06):
    from matplotlib.image import imread

    img = imread(png)[..., :3]
    return np.all(np.abs(img - _rgb(hex_color)) < tol, axis=-1)


def test_test_figures_are_written_as_png_and_pdf_at_paper_width(tmp_path):
    from matplotlib.image import imread

    runs = {"td3": fake_run(0.5), "ddpg": fake_run(-1.0)}
    out = draw_test_figures(runs, tmp_path, ("png", "pdf"))
    assert list(out) == ["fig7_path_3d", "fig8_path_errors", "fig9_control_inputs",
                         "fig10_kinematic_errors"]  # fmt: skip
    # PNG alone by default
    only = draw_test_figures(runs, tmp_path / "png")
    assert [p.suffix for paths in only.values() for p in paths] == [".png"] * 4
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == sorted(
        f"{stem}.png" for stem in out
    )
    with pytest.raises(ValueError, match="figure format 'jpg' is not known"):
        draw_test_figures(runs, tmp_path / "x", ("png", "jpg"))
    for png, pdf in out.values():
        assert pdf.read_bytes()[:4] == b"%PDF"
        h, w = imread(png).shape[:2]
        assert 800 <= w <= 1100  # 6.5 in at 150 dpi, trimmed to the drawing
        # both controllers are drawn: pixels in their colours (td3 blue, ddpg red)
        for color in (CONTROLLER_COLORS["td3"], CONTROLLER_COLORS["ddpg"]):
            assert _pixels(png, color).sum() > 50, (png.name, color)


def test_path_figure_draws_each_controller_from_the_start_with_depth_down():
    fig = plot_path_3d({"a": fake_run(0.5), "b": fake_run(-1.0)})
    ax = fig.axes[0]
    lo, hi = ax.get_zlim()
    assert lo > hi  # z (depth) axis inverted: deeper is lower
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[:3] == ["a", "b", "desired path"]
    x, y, _ = ax.get_lines()[0].get_data_3d()
    assert (x[0], y[0]) == (0.0, 0.0)  # each trajectory starts at P0


def test_error_figure_marks_the_waypoint_switch():
    fig = plot_errors({"a": fake_run(0.5)})
    assert len(fig.axes) == 3
    switch_lines = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"]
    assert len(switch_lines) == 1
    assert switch_lines[0].get_xdata()[0] == pytest.approx(15.0)


def test_moving_average_is_trailing():
    assert moving_average([1, 2, 3, 4], 2) == pytest.approx([1.0, 1.5, 2.5, 3.5])
    assert moving_average([5.0], 10) == pytest.approx([5.0])
    with pytest.raises(ValueError):
        moving_average([1.0], 0)


def test_training_figure_shades_seeds_and_averages_them(tmp_path):
    seeds = []
    for s in range(2):
        f = tmp_path / f"e{s}.csv"
        rows = ["part,episode,reward"] + [f"1,{i},{i + 10 * s}" for i in range(10)]
        rows += [f"2,{i},{-i}" for i in range(5)]
        f.write_text("\n".join(rows) + "\n")
        seeds.append(read_episodes(f))
    fig = plot_training({"td3": seeds}, window=3)
    assert [ax.get_title() for ax in fig.axes] == ["Part I", "Part II"]
    line = fig.axes[0].get_lines()[0]
    expect = moving_average(np.arange(10) + 5.0, 3)  # mean of the two seeds' averages
    assert line.get_ydata() == pytest.approx(expect)
    assert len(fig.axes[0].collections) == 1  # the min-max band across seeds


def test_training_figure_pools_run_folders_and_keeps_the_longest_seed(tmp_path):
    # seed 0 trained 12 Part I episodes, seed 1 only 6 (a shorter budget), in separate folders
    for s, n in ((0, 12), (1, 6)):
        d = tmp_path / f"run{s}"
        d.mkdir()
        rows = ["part,episode,reward"] + [f"1,{i + 1},{10.0 * s + i}" for i in range(n)]
        (d / "episodes.csv").write_text("\n".join(rows) + "\n")
    seeds = load_training_run(f"{tmp_path / 'run0'},{tmp_path / 'run1'}")
    assert [len(t["1"]["reward"]) for t in seeds] == [12, 6]
    fig = plot_training({"td3": seeds}, window=1)
    y = fig.axes[0].get_lines()[0].get_ydata()
    assert len(y) == 12
    # mean over both seeds while both exist, then seed 0 alone
    np.testing.assert_allclose(y[:6], np.arange(6) + 5.0)
    np.testing.assert_allclose(y[6:], np.arange(6, 12, dtype=float))
    band = fig.axes[0].collections[0].get_paths()[0].vertices
    assert band[:, 0].max() <= 6.0  # the band spans only the episodes two seeds reached


def test_long_series_are_drawn_as_their_envelope():
    from auvpf.plotting.figures import MAX_POINTS, _envelope

    t = 0.1 * np.arange(1, 30_001)
    y = np.where(np.arange(30_000) % 2 == 0, 1.0, -1.0) * (1 + 0.001 * t)  # chattering
    y[12_345] = 7.0  # one spike
    tt, yy = _envelope(t, y)
    assert len(tt) <= MAX_POINTS + 2 and np.all(np.diff(tt) > 0)
    assert (tt[0], tt[-1]) == (t[0], t[-1])
    assert yy.max() == 7.0 and yy.min() == y.min()  # the extremes survive
    # every bin of the drawn line still spans the signal's band there: no aliasing
    assert np.mean(np.abs(yy) > 1.0) > 0.99
    short_t, short_y = _envelope(t[:100], y[:100])
    assert np.array_equal(short_y, y[:100])


def test_each_controller_has_one_colour_whatever_the_order():
    assert controller_color("pid") == CONTROLLER_COLORS["pid"] == "#ff7f0e"
    assert controller_color("td3") == "#1f77b4" and controller_color("ddpg") == "#d62728"
    # names that are not shipped: a colour of FALLBACK by a hash of the name, the same
    # in every process (pinned here: SHA-256 of the name)
    assert controller_color("my-controller") == "#bcbd22"
    assert controller_color("td3-s0") in FALLBACK
    assert START_COLOR not in {*CONTROLLER_COLORS.values(), *FALLBACK}
    assert not set(CONTROLLER_COLORS.values()) & set(FALLBACK)  # a fixed colour is never hashed
    assert len(set(CONTROLLER_COLORS.values())) == len(CONTROLLER_COLORS)
    a = controller_colors(["pid", "td3", "x"])
    b = controller_colors(["x", "td3", "pid"])
    assert a == {k: b[k] for k in a}
    # within one figure no two names share a colour (a hash collision takes the next one)
    many = controller_colors([f"c{i}" for i in range(len(FALLBACK))])
    assert len(set(many.values())) == len(FALLBACK)
    # the figures use them: pid's line is orange whether it comes first or last
    for trajs in ({"pid": fake_run(0.5), "td3": fake_run(-1.0)},
                  {"td3": fake_run(-1.0), "pid": fake_run(0.5)}):  # fmt: skip
        for fig in (plot_path_3d(trajs), plot_errors(trajs)):
            lines = {ln.get_label(): ln.get_color() for ln in fig.axes[0].get_lines()}
            assert lines["pid"] == "#ff7f0e" and lines["td3"] == "#1f77b4"


def test_path_figure_fits_the_path_and_cuts_a_lost_run_at_the_frame(tmp_path):
    from auvpf.plotting.figures import save_figure

    trajs = {"pid": fake_run(0.5), "td3-paper": lost_run()}
    fig = plot_path_3d(trajs)
    ax = fig.axes[0]
    lo, hi = path_frame(fake_run(0.0).waypoints)
    # the frame: the waypoints' box (x 0-30, y 0, z 10-13) and 15 % of 30 m, at least 10 m
    np.testing.assert_allclose(lo, [-10.0, -10.0, 0.0])
    np.testing.assert_allclose(hi, [40.0, 10.0, 23.0])
    assert ax.get_xlim() == pytest.approx((-10.0, 40.0))
    assert ax.get_ylim() == pytest.approx((-10.0, 10.0))
    assert ax.get_zlim() == pytest.approx((23.0, 0.0))  # inverted: depth down
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    # the lost run leaves the frame (y = 10 m) at t = 10 + 10 / 2000 * 20 s = 10.1 s
    lost = next(k for k in lines if k.startswith("td3-paper"))
    assert lost == "td3-paper (lost at t = 10 s)"
    x, y, z = lines[lost].get_data_3d()
    assert y.max() == pytest.approx(10.0) and y[-1] == pytest.approx(10.0)  # cut at the edge
    assert np.all(y <= 10.0 + 1e-9)
    # marked where it leaves: an x in its colour
    purple = _rgb(CONTROLLER_COLORS["td3-paper"])
    marks = [c for c in ax.collections
             if c.get_offsets().size and np.allclose(c.get_facecolor()[0][:3], purple)]  # fmt: skip
    assert len(marks) == 1
    # the follower is drawn whole: P0, then every recorded position, point for point
    x, y, z = lines["pid"].get_data_3d()
    pid = trajs["pid"]
    np.testing.assert_allclose(x, np.concatenate([[0.0], pid["x"]]))
    np.testing.assert_allclose(y, np.concatenate([[0.0], np.full(len(pid), 0.5)]))
    np.testing.assert_allclose(z, np.concatenate([[10.0], 10.0 + 0.1 * pid["time"]]))
    # the legend is the figure's, below the axes, not on the data
    assert ax.get_legend() is None and len(fig.legends) == 1
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts[:2] == ["pid", "td3-paper (lost at t = 10 s)"] and "start P0" in texts
    # the start marker's colour is no controller's
    start = next(c for c in ax.collections if c.get_label() == "start P0")
    assert np.allclose(start.get_facecolor()[0][:3], _rgb(START_COLOR))
    # pixels: the follower spans most of the drawing's width (with auto-scaled axes a
    # 2 km drift squashed it into a few pixels)
    png = save_figure(fig, tmp_path, "fig7")[0]
    mask = _pixels(png, CONTROLLER_COLORS["pid"])
    cols = np.flatnonzero(mask.any(axis=0))
    assert mask.sum() > 200
    assert cols.max() - cols.min() > 0.35 * mask.shape[1], (cols.min(), cols.max())


def test_lost_runs_have_their_own_column_of_errors():
    trajs = {"pid": fake_run(0.5), "td3-paper": lost_run(), "td3": fake_run(-1.0)}
    for fn in (plot_errors, plot_kinematic_errors):
        fig = fn(trajs)
        axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
        assert len(axes) == 6  # 3 rows x (following, lost)
        left = [ln.get_label() for ln in axes[0].get_lines() if ln.get_linestyle() == "-"]
        right = [ln.get_label() for ln in axes[1].get_lines() if ln.get_linestyle() == "-"]
        assert left == ["pid", "td3"] and right == ["td3-paper"]
        assert axes[0].get_title() == "following the path"
        assert axes[1].get_title().startswith("lost the path")
    # the followers' panel is scaled to them: the lost run's 2 km is in the other column
    fig = plot_errors(trajs)
    path_ax = fig.axes[4]
    assert path_ax.get_ylim()[1] < 5.0
    assert fig.axes[5].get_ylim()[1] > 1000.0


def test_error_figure_legend_is_outside_the_data_and_names_the_switch_lines():
    fig = plot_errors({"pid": fake_run(0.5), "td3": fake_run(-1.0)})
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts == ["pid", "td3", "switch to waypoint k (pid)"]
    # the switch line is numbered with the waypoint it switches to
    top = fig.axes[0]
    assert [t.get_text() for t in top.texts] == ["2"]
    assert top.texts[0].get_position()[0] == pytest.approx(15.0)
    fig.canvas.draw()
    legend_box = fig.legends[0].get_window_extent()
    for ax in fig.axes:  # the legend overlaps no panel
        assert not legend_box.overlaps(ax.get_window_extent())


def test_inputs_figure_has_one_row_per_controller_lost_ones_last():
    trajs = {"td3-paper": lost_run(), "pid": fake_run(0.5), "td3": fake_run(-1.0)}
    fig = plot_inputs(trajs)
    assert len(fig.axes) == 9  # 3 controllers x (τ_u, τ_q, τ_r)
    rows = [fig.axes[3 * i].get_ylabel() for i in range(3)]
    assert rows == ["pid", "td3", "td3-paper\nlost at t = 10 s"]
    for i, name in enumerate(["pid", "td3", "td3-paper"]):
        for ax in fig.axes[3 * i : 3 * i + 3]:
            (line,) = ax.get_lines()  # one controller per panel: no band hides another
            assert line.get_color() == controller_color(name)
    # the same axes in every row
    assert {fig.axes[3 * i].get_ylim() for i in range(3)} == {fig.axes[0].get_ylim()}
