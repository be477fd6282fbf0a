"""Figs. 7-8 and view.html stay readable: Fig. 7 zooms where the followers overlap,
waypoint numbers that would overlap are left out, Fig. 8 has one legend entry for the
switch lines, lost and bang-bang runs do not set the view's panel scales, and the view's
title names a run only where it says more."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.plotting import plot_errors, plot_path_3d
from auvpf.plotting.figures import MIN_ZOOM_M, spaced, zoom_window
from auvpf.plotting.view import bang_bang, scale_runs, view_title
from auvpf.trajectory import BASE_COLUMNS, Trajectory

WP = np.array([[0.0, 0.0, 10.0], [15.0, 0.0, 11.5], [15.3, 0.0, 11.5], [30.0, 0.0, 13.0]])


def run(offset: float = 0.0, tau_u=None, drift: float = 0.0) -> Trajectory:
    """300 steps along WP; switches to WP2 at 15 s, to WP3 at 15.3 s."""
    n = 300
    t = 0.1 * np.arange(1, n + 1)
    cols = {c: np.zeros(n) for c in BASE_COLUMNS}
    cols.update(time=t, x=t, y=offset + np.where(t > 10, (t - 10) * drift, 0.0),
                z=10 + 0.1 * t, tau_q=np.sin(t), tau_u=np.full(n, 20.0) if tau_u is None
                else tau_u, waypoint_index=np.select([t < 15, t < 15.3], [1, 2], 3))  # fmt: skip
    cols["path_error"] = np.abs(cols["y"])
    return Trajectory(cols, WP)


def test_spaced_labels_each_point_far_enough_from_those_labelled_before():
    assert spaced([0.0, 1.0, 5.0, 5.5, 10.0], 2.0) == [True, False, True, False, True]
    assert spaced([[0, 0], [1, 1], [3, 0]], 2.0) == [True, False, True]
    assert spaced([], 1.0) == []


def test_fig8_numbers_only_the_switches_that_do_not_overlap():
    fig = plot_errors({"pid": run(0.5), "td3": run(-1.0)})
    top = fig.axes[0]
    assert [t.get_text() for t in top.texts] == ["2"]  # 3 is 0.3 s later: not numbered
    assert len([ln for ln in top.get_lines() if ln.get_linestyle() == ":"]) == 2  # both lines


def test_fig8_has_one_switch_entry_whatever_the_columns():
    fig = plot_errors({"pid": run(0.5), "lost": run(0.0, drift=400.0)})
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    switch = [t for t in texts if t.startswith("switch to waypoint k")]
    assert switch == ["switch to waypoint k (pid (left), lost (right))"]


def test_fig7_leaves_out_the_waypoint_number_that_would_overlap():
    fig = plot_path_3d({"pid": run(0.5)})
    ax = fig.axes[0]
    assert [t.get_text().strip() for t in ax.texts] == ["1", "3"]


def test_bang_bang_is_switching_between_the_ends_not_holding_one():
    steps = np.arange(1000)
    assert bang_bang(np.where(steps % 2 == 0, 10.0, -10.0))
    assert bang_bang(np.where(steps % 40 < 20, 10.0, -10.0))  # 50 switches in 1000 steps
    assert not bang_bang(np.full(1000, 10.0))  # held at a limit
    assert not bang_bang(np.where(steps < 500, 10.0, -10.0))  # one switch
    assert not bang_bang(10 * np.sin(steps / 50))  # smooth
    assert not bang_bang([np.nan, 1.0])


def test_lost_and_bang_bang_runs_do_not_set_the_panel_scale():
    chatter = np.where(np.arange(300) % 2 == 0, 86.0, -86.0)
    trajs = {"pid": run(0.5), "td3-paper": run(0.0, tau_u=chatter),
             "lost": run(0.0, drift=400.0)}  # fmt: skip
    lost = {"pid": None, "td3-paper": None, "lost": 20.0}
    assert scale_runs(trajs, ["tau_u"], lost) == ["pid"]
    assert scale_runs(trajs, ["path_error"], lost) == ["pid", "td3-paper"]
    assert scale_runs({"td3-paper": trajs["td3-paper"]}, ["tau_u"], {}) == ["td3-paper"]


def test_the_view_scales_its_torque_panel_to_the_smooth_runs():
    pytest.importorskip("plotly")
    from auvpf.plotting.view import build_view

    chatter = np.where(np.arange(300) % 2 == 0, 86.0, -86.0)
    fig, _ = build_view({"pid": run(0.5), "td3-paper": run(0.0, tau_u=chatter)})
    tau_u = fig["layout"]["yaxis3"]  # the panels: path error, angles, τ_u, τ_q and τ_r
    lo, hi = tau_u["range"]
    assert lo < 20.0 < hi and hi - lo <= 2.0 + 1e-9  # pid's constant 20 N, not ±86 N
    waypoints = next(t for t in fig["data"] if t.get("name") == "waypoints")
    assert list(waypoints["text"]) == ["WP1", "", "WP3"]


def test_the_title_names_the_run_only_where_it_is_not_the_scenario():
    assert view_title(["pid", "td3"], "paper", {"paper"}) == "auvpf: pid, td3 on paper"
    assert view_title(["pid"], "part2", {"seed_1000"}) == "auvpf: pid on part2 (run seed_1000)"
    assert view_title(["pid"], None, {"a", "b"}) == "auvpf: pid on a path"


def test_fig7_zooms_where_a_follower_strays_farthest():
    a, b = run(0.5), run(-1.0)
    b.columns["path_error"][120] = 2.0  # b strays 2 m at t = 12.1 s
    centre, half = zoom_window({"a": a, "b": b})
    np.testing.assert_allclose(centre, b.positions[120, :2])
    assert half == max(MIN_ZOOM_M, 4.0)
    fig = plot_path_3d({"a": a, "b": b, "lost": run(0.0, drift=400.0)})
    inset = fig.axes[1]
    assert inset.get_xlim() == pytest.approx((-1.0 - half, -1.0 + half))  # east, around b
    assert inset.get_ylim() == pytest.approx((b["x"][120] - half, b["x"][120] + half))
    assert len(inset.get_lines()) == 3  # a, b and the desired path; not the lost run


def test_fig7_has_no_zoom_for_one_follower_or_a_wide_stray():
    assert zoom_window({"a": run(0.5), "lost": run(0.0, drift=400.0)}) is None
    wide = run(-1.0)
    wide.columns["path_error"][100] = 30.0  # a 120 m window on a 30 m path
    assert zoom_window({"a": run(0.5), "b": wide}) is None
    assert len(plot_path_3d({"a": run(0.5)}).axes) == 1
