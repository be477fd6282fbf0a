"""Figures 6-10 from synthetic trajectories and training logs."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.plotting import (
    draw_test_figures,
    load_training_run,
    moving_average,
    plot_errors,
    plot_path_3d,
    plot_training,
    read_episodes,
)
from auvpf.trajectory import BASE_COLUMNS, Trajectory


def fake_run(offset: float) -> Trajectory:
    n = 300
    t = 0.1 * np.arange(1, n + 1)
    cols = {c: np.zeros(n) for c in BASE_COLUMNS}
    cols.update(time=t, x=t, y=np.full(n, offset), z=10 + 0.1 * t,
                waypoint_index=np.where(t < 15, 1, 2), tau_q=np.sin(t))  # fmt: skip
    wp = np.array([[0.0, 0.0, 10.0], [15.0, 0.0, 11.5], [30.0, 0.0, 13.0]])
    return Trajectory(cols, wp)


def test_test_figures_are_written_as_png_and_pdf_at_paper_width(tmp_path):
    from matplotlib.image import imread

    out = draw_test_figures({"a": fake_run(0.5), "b": fake_run(-1.0)}, tmp_path)
    assert list(out) == ["fig7_path_3d", "fig8_path_errors", "fig9_control_inputs",
                         "fig10_kinematic_errors"]  # fmt: skip
    for png, pdf in out.values():
        assert pdf.read_bytes()[:4] == b"%PDF"
        h, w = imread(png).shape[:2]
        assert 800 <= w <= 1100  # 6.5 in at 150 dpi, trimmed to the drawing
        img = imread(png)[..., :3]
        # both controllers are drawn: pixels in their line colours (tab:blue, tab:red)
        for rgb in ((0.122, 0.467, 0.706), (0.839, 0.153, 0.157)):
            near = np.all(np.abs(img - np.array(rgb)) < 0.06, axis=-1)
            assert near.sum() > 50, (png.name, rgb)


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
