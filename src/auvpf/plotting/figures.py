"""The paper's test figures (Figs. 7-10) from recorded trajectories.

Every function takes a mapping ``{controller name: Trajectory}`` (one run of
each controller on the same path) and returns a :class:`matplotlib.figure.Figure`
drawn without pyplot (no display is needed); :func:`save_figure` writes it as
PNG and PDF. Sizes fit a page column pair (6.5 in wide) with 8-9 pt text.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.plotting.colors import START_COLOR, controller_colors
from auvpf.plotting.scene import draw_scene, scene_of
from auvpf.trajectory import Trajectory

__all__ = [
    "STYLE",
    "TEST_FIGURES",
    "draw_test_figures",
    "frame_exit",
    "lost_times",
    "path_frame",
    "plot_errors",
    "plot_inputs",
    "plot_kinematic_errors",
    "plot_path_3d",
    "save_figure",
    "spaced",
    "zoom_window",
]

#: rcParams for every auvpf figure
STYLE: dict[str, Any] = {
    "font.size": 8.5,
    "axes.titlesize": 9,
    "axes.labelsize": 8.5,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "lines.linewidth": 1.1,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "savefig.bbox": "tight",
}

WIDTH = 6.5  # [in]
#: the frame of the figures and of view.html: the path's bounding box widened on every side by
#: this fraction of its largest side, and by at least MIN_MARGIN metres
FRAME_MARGIN = 0.15
MIN_MARGIN = 10.0  # [m]


def _figure(height: float, layout: str | None = "constrained") -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(WIDTH, height), layout=layout)


#: most points drawn per line (6.5 in at 150 dpi is about 1,000 pixels wide)
MAX_POINTS = 4000


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[Any, Any]:
    """A long series thinned to its minimum and maximum in each of ``max_points / 2`` bins.

    The drawn envelope, a chattering signal's included, is the same at the
    figures' resolution; drawing 30,000-step runs point by point took seconds.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(y)
    if n <= max_points:
        return t, y
    bins = max_points // 2
    k = -(-n // bins)
    pad = np.concatenate([y, np.full(bins * k - n, y[-1])]).reshape(bins, k)
    base = np.arange(bins) * k
    idx = np.concatenate([base + np.argmin(pad, axis=1), base + np.argmax(pad, axis=1), [0, n - 1]])
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _thin(pos: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Every k-th row of a (smooth) 3D path, the first and the last kept."""
    if len(pos) <= max_points:
        return pos
    return pos[np.unique(np.linspace(0, len(pos) - 1, max_points).astype(int))]


def _switches(traj: Trajectory) -> list[tuple[float, int]]:
    """``(time, waypoint switched to)`` of each waypoint switch of a run."""
    wi = np.asarray(traj["waypoint_index"])
    at = np.flatnonzero(np.diff(wi) != 0) + 1
    return [(float(traj["time"][i]), int(wi[i])) for i in at]


def _switch_times(traj: Trajectory) -> np.ndarray:
    return np.array([t for t, _ in _switches(traj)])


def path_frame(waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` corners of the frame drawn around a path (NED, m).

    The waypoints' bounding box widened by ``FRAME_MARGIN`` of its largest
    side (at least ``MIN_MARGIN``): a controller that follows the path stays
    inside; one that leaves it has lost the path.
    """
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 3)
    lo, hi = wp.min(axis=0), wp.max(axis=0)
    margin = max(FRAME_MARGIN * float((hi - lo).max()), MIN_MARGIN)
    return lo - margin, hi + margin


def frame_exit(pos: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> int | None:
    """Index of the first row of ``pos`` (T, 3) outside ``[lo, hi]``; None if none is."""
    outside = np.any((pos < lo) | (pos > hi), axis=1)
    return int(np.argmax(outside)) if outside.any() else None


def _clip_at_exit(pos: np.ndarray, i: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``pos[:i]`` and the point where the segment to ``pos[i]`` crosses the frame."""
    if i == 0:
        return pos[:1]
    p0, p1 = pos[i - 1], pos[i]
    d = p1 - p0
    s = 1.0
    for k in range(3):
        if p1[k] > hi[k] and d[k] > 0:
            s = min(s, (hi[k] - p0[k]) / d[k])
        elif p1[k] < lo[k] and d[k] < 0:
            s = min(s, (lo[k] - p0[k]) / d[k])
    return np.vstack([pos[:i], p0 + s * d])


def lost_times(trajs: Mapping[str, Trajectory]) -> dict[str, float | None]:
    """``{name: time [s] at which the run left the frame of its path}`` (None: it stayed)."""
    out: dict[str, float | None] = {}
    for name, tr in trajs.items():
        lo, hi = path_frame(tr.waypoints)
        i = frame_exit(tr.positions, lo, hi)
        out[name] = None if i is None else float(tr["time"][i])
    return out


def _lost_text(t: float | None) -> str:
    return "" if t is None else f"lost at t = {t:.0f} s"


def _label(name: str, t: float | None) -> str:
    return name if t is None else f"{name} ({_lost_text(t)})"


#: labels closer than this share of the drawing's extent are left out (the line or point
#: is still drawn): waypoint numbers in Figs. 7-8 and view.html
LABEL_GAP = 0.03


def spaced(points: Any, min_gap: float) -> list[bool]:
    """Which of ``points`` ((n,) or (n, d)) to label: each in turn, if it lies at least
    ``min_gap`` from every point labelled before it (the first always is)."""
    if len(points) == 0:
        return []
    pts = np.asarray(points, dtype=float).reshape(len(points), -1)
    keep: list[bool] = []
    kept: list[np.ndarray] = []
    for p in pts:
        ok = all(float(np.linalg.norm(p - q)) >= min_gap for q in kept)
        keep.append(ok)
        if ok:
            kept.append(p)
    return keep


#: the zoom of Fig. 7 is at least this wide on each side of its centre [m], and is drawn
#: only while it shows at most this share of the frame's largest side
MIN_ZOOM_M = 5.0
MAX_ZOOM_SHARE = 0.5


def zoom_window(trajs: Mapping[str, Trajectory]) -> tuple[np.ndarray, float] | None:
    """``(centre (x, y), half-width)`` [m] of Fig. 7's top-view zoom, or None for none.

    Where the runs that follow the path lie on top of one another at the figure's scale,
    the zoom separates them: it is centred where one of them strays farthest from the
    path (its largest path error) and is twice that error wide on each side (at least
    :data:`MIN_ZOOM_M`). None with fewer than two such runs, or where the window would
    show more than :data:`MAX_ZOOM_SHARE` of the frame (nothing to zoom).
    """
    lost = lost_times(trajs)
    followers = [n for n in trajs if lost[n] is None]
    if len(followers) < 2:
        return None
    worst = max(followers, key=lambda n: float(np.nanmax(trajs[n]["path_error"])))
    err = np.asarray(trajs[worst]["path_error"], dtype=float)
    i = int(np.nanargmax(err))
    half = max(MIN_ZOOM_M, 2.0 * float(err[i]))
    lo, hi = path_frame(trajs[worst].waypoints)
    if 2.0 * half > MAX_ZOOM_SHARE * float((hi - lo)[:2].max()):
        return None
    return trajs[worst].positions[i, :2].astype(float), half


def _draw_zoom(fig: Any, trajs: Mapping[str, Trajectory], wp: np.ndarray,
               colors: Mapping[str, str]) -> None:  # fmt: skip
    """The top-view zoom of :func:`zoom_window` in the figure's upper right corner."""
    window = zoom_window(trajs)
    if window is None:
        return
    (cx, cy), half = window
    lost = lost_times(trajs)
    ax = fig.add_axes((0.74, 0.62, 0.24, 0.3))
    for name, tr in trajs.items():
        if lost[name] is None:
            pos = _thin(tr.positions)
            ax.plot(pos[:, 1], pos[:, 0], color=colors[name], lw=1.2)
    ax.plot(wp[:, 1], wp[:, 0], "k--", lw=0.8)
    ax.set_xlim(cy - half, cy + half)
    ax.set_ylim(cx - half, cx + half)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    ax.set_title(f"top view, {2 * half:.0f} m wide", fontsize=7)
    ax.set_xlabel("y (east) [m]", fontsize=6)
    ax.set_ylabel("x (north) [m]", fontsize=6)


def plot_path_3d(trajs: Mapping[str, Trajectory], waypoints: np.ndarray | None = None) -> Any:
    """Fig. 7: waypoints, the desired path and each controller's 3D trajectory, and the
    obstacles of the runs' scene (:func:`auvpf.plotting.scene.draw_scene`) when it has any.

    The axes hold the path's frame (:func:`path_frame`): the path and the
    controllers that follow it fill the picture; a top-view zoom (:func:`zoom_window`)
    separates the followers where they lie on top of one another. A run that leaves the frame
    is drawn to where it leaves, marked with an x there, and its legend entry
    says when ("lost at t = ... s"). The depth axis points down (NED z), so
    the picture shows the vehicle going deeper as it goes lower.
    """
    import matplotlib as mpl

    first = next(iter(trajs.values()))
    wp = np.asarray(first.waypoints if waypoints is None else waypoints, dtype=float)
    lo, hi = path_frame(wp)
    colors = controller_colors(trajs)
    with mpl.rc_context(STYLE):
        fig = _figure(5.6)
        ax = fig.add_subplot(projection="3d")
        for name, tr in trajs.items():
            pos = np.vstack([wp[:1], tr.positions])
            i = frame_exit(pos, lo, hi)
            t_lost = None if i is None else float(tr["time"][max(i - 1, 0)])
            if i is not None:
                pos = _clip_at_exit(pos, i, lo, hi)
            pos = _thin(pos)
            ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=colors[name], lw=1.4,
                    label=_label(name, t_lost))  # fmt: skip
            if i is not None:
                ax.scatter(*pos[-1], color=colors[name], marker="x", s=60, linewidths=2,
                           depthshade=False)  # fmt: skip
        scene = scene_of(trajs)
        extra = draw_scene(ax, scene, lo, hi)[1] if scene is not None else []
        ax.plot(wp[:, 0], wp[:, 1], wp[:, 2], "k--", lw=0.8, label="desired path")
        ax.scatter(wp[1:, 0], wp[1:, 1], wp[1:, 2], c="k", s=14, marker="o", label="waypoints")
        ax.scatter(*wp[0], c=START_COLOR, s=40, marker="^", label="start P0", depthshade=False)
        gap = LABEL_GAP * float((hi - lo).max())
        for j, (p, show) in enumerate(zip(wp[1:], spaced(wp[1:], gap), strict=True), start=1):
            if show:
                ax.text(p[0], p[1], p[2], f" {j}", fontsize=7)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        side = hi - lo
        ax.set_box_aspect(tuple(np.maximum(side / side.max(), 0.3)))
        ax.view_init(elev=28, azim=-130)
        ax.set_xlabel("x (north) [m]")
        ax.set_ylabel("y (east) [m]")
        ax.set_zlabel("z (depth) [m]")
        ax.invert_zaxis()
        handles, labels = ax.get_legend_handles_labels()
        handles += extra
        labels += [h.get_label() for h in extra]
        fig.legend(handles, labels, loc="outside lower center", ncols=3)
        fig.suptitle("Path following in 3D")
        _draw_zoom(fig, trajs, wp, colors)
    return fig


def _legend_handles(names: list[str], colors: Mapping[str, str],
                    lost: Mapping[str, float | None]) -> list[Any]:  # fmt: skip
    from matplotlib.lines import Line2D

    return [Line2D([], [], color=colors[n], label=_label(n, lost[n])) for n in names]


def _panels(
    trajs: Mapping[str, Trajectory],
    rows: list[tuple[str, str, float]],
    title: str,
    height: float,
    switches: bool = True,
) -> Any:
    """Rows of time series; the runs that stay in their path's frame in one column and the
    lost ones (:func:`lost_times`) in another, so a lost run's metres do not flatten the
    others' centimetres. The legend is below the panels, outside the data."""
    import matplotlib as mpl
    from matplotlib.lines import Line2D

    lost = lost_times(trajs)
    colors = controller_colors(trajs)
    groups = [("following the path", [n for n in trajs if lost[n] is None]),
              ("lost the path (left the frame of Fig. 7)",
               [n for n in trajs if lost[n] is not None])]  # fmt: skip
    groups = [g for g in groups if g[1]]
    with mpl.rc_context(STYLE):
        fig = _figure(height)
        axes = fig.subplots(len(rows), len(groups), sharex="col", squeeze=False)
        handles = _legend_handles(list(trajs), colors, lost)
        refs: list[str] = []  # the run whose switches each column marks
        for c, (head, names) in enumerate(groups):
            for r, (col, label, scale) in enumerate(rows):
                ax = axes[r, c]
                for name in names:
                    tr = trajs[name]
                    tt, yy = _envelope(tr["time"], np.asarray(tr[col]) * scale)
                    ax.plot(tt, yy, color=colors[name], label=name)
                if c == 0:
                    ax.set_ylabel(label)
            if switches:
                ref = names[0]
                refs.append(ref)
                marks = _switches(trajs[ref])
                span = max(float(trajs[n]["time"][-1]) for n in names)
                shown = spaced([t for t, _ in marks], LABEL_GAP * span)
                for (t, k), show in zip(marks, shown, strict=True):
                    for ax in axes[:, c]:
                        ax.axvline(t, color="0.5", lw=0.6, ls=":")
                    if show:  # a number too close to the last one would overlap it
                        top = axes[0, c]
                        top.text(t, 1.01, str(k), transform=top.get_xaxis_transform(),
                                 ha="center", va="bottom", fontsize=6, color="0.35")  # fmt: skip
            if len(groups) > 1:
                axes[0, c].set_title(head, pad=12 if switches else 4)
            axes[-1, c].set_xlabel("time [s]")
        if refs:  # one entry: the columns' lines look alike
            which = refs[0] if len(refs) == 1 else ", ".join(
                f"{r} ({'left' if i == 0 else 'right'})" for i, r in enumerate(refs))  # fmt: skip
            handles.append(Line2D([], [], color="0.5", lw=0.6, ls=":",
                                  label=f"switch to waypoint k ({which})"))  # fmt: skip
        fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 3))
        fig.suptitle(title)
    return fig


def plot_errors(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 8: horizontal cross-track, vertical-track and 3D path error over time.

    Dotted vertical lines mark the waypoint switches of the first controller
    of each column, numbered with the waypoint switched to.
    """
    rows = [
        ("horizontal_cross_track_error", "cross-track e [m]", 1.0),
        ("vertical_track_error", "vertical-track h [m]", 1.0),
        ("path_error", "3D path error [m]", 1.0),
    ]
    return _panels(trajs, rows, "Path-following errors", 5.4)


def plot_inputs(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 9: the applied surge force τ_u and torques τ_q, τ_r over time.

    One row per controller (a bang-bang controller's band would hide the
    others), those that follow the path first, then the lost ones; one column
    per input, the same axes in every row.
    """
    import matplotlib as mpl

    cols = [("tau_u", "τ_u [N]"), ("tau_q", "τ_q [N m]"), ("tau_r", "τ_r [N m]")]
    lost = lost_times(trajs)
    names = [n for n in trajs if lost[n] is None] + [n for n in trajs if lost[n] is not None]
    colors = controller_colors(trajs)
    height = max(2.4, 0.7 + 0.95 * len(names))
    with mpl.rc_context(STYLE):
        # a fixed grid, margins in inches: the constrained-layout solver took most of this
        # figure's time (≈ 6 of 10 s for seven rows) for a grid whose sizes never change
        fig = _figure(height, layout=None)
        fig.subplots_adjust(left=0.9 / WIDTH, right=1 - 0.1 / WIDTH, bottom=0.42 / height,
                            top=1 - 0.5 / height, wspace=0.3, hspace=0.3)  # fmt: skip
        axes = fig.subplots(len(names), len(cols), sharex=True, sharey="col", squeeze=False)
        for i, name in enumerate(names):
            tr = trajs[name]
            for j, (col, label) in enumerate(cols):
                ax = axes[i, j]
                tt, yy = _envelope(tr["time"], np.asarray(tr[col]))
                ax.plot(tt, yy, color=colors[name], lw=0.8, label=name)
                if i == 0:
                    ax.set_title(label)
            text = name if lost[name] is None else f"{name}\n{_lost_text(lost[name])}"
            axes[i, 0].set_ylabel(text, color=colors[name], fontsize=7.5)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        fig.suptitle("Control inputs, one row per controller")
    return fig


def plot_kinematic_errors(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 10: (a) surge error u_e, (b) heading error ψ_e, (c) pitch error θ_e over time."""
    deg = 180.0 / np.pi
    rows = [
        ("u_e", "(a) u_e [m/s]", 1.0),
        ("psi_e", "(b) ψ_e [deg]", deg),
        ("theta_e", "(c) θ_e [deg]", deg),
    ]
    return _panels(trajs, rows, "Kinematic errors", 5.4, switches=False)


#: the formats a figure may be written in; PNG alone by default (a PDF costs as much again)
FIGURE_FORMATS = ("png", "pdf", "svg")


def save_figure(fig: Any, folder: str | Path, stem: str, dpi: int = 150,
                formats: Sequence[str] = ("png",)) -> list[Path]:  # fmt: skip
    """Write ``stem.<format>`` into ``folder`` for each of ``formats`` (PNG at ``dpi``);
    returns the paths, in that order. The layout is solved once, for the first."""
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise ValueError(f"figure format {bad[0] if bad else None!r} is not known "
                         f"(known: {', '.join(FIGURE_FORMATS)})")  # fmt: skip
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.{f}" for f in formats]
    for i, path in enumerate(paths):
        fig.savefig(path, dpi=dpi if path.suffix == ".png" else "figure")
        if i == 0 and len(paths) > 1:
            fig.set_layout_engine("none")  # keep the solved layout for the other formats
    return paths


#: figure stem -> drawing function, in the paper's order
TEST_FIGURES = {
    "fig7_path_3d": plot_path_3d,
    "fig8_path_errors": plot_errors,
    "fig9_control_inputs": plot_inputs,
    "fig10_kinematic_errors": plot_kinematic_errors,
}


def draw_test_figures(trajs: Mapping[str, Trajectory], folder: str | Path,
                      formats: Sequence[str] = ("png",)) -> dict[str, list[Path]]:  # fmt: skip
    """Draw and save Figs. 7-10 for ``trajs``; returns ``{stem: [paths, one per format]}``."""
    if not trajs:
        raise ValueError("no trajectories to plot")
    return {stem: save_figure(fn(trajs), folder, stem, formats=formats)
            for stem, fn in TEST_FIGURES.items()}  # fmt: skip
