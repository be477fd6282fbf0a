"""The paper's test figures (Figs. 7-10) from recorded trajectories.

Every function takes a mapping ``{controller name: Trajectory}`` (one run of
each controller on the same path) and returns a :class:`matplotlib.figure.Figure`
drawn without pyplot (no display is needed); :func:`save_figure` writes it as
PNG and PDF. Sizes fit a page column pair (6.5 in wide) with 8-9 pt text.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.trajectory import Trajectory

__all__ = [
    "STYLE",
    "TEST_FIGURES",
    "draw_test_figures",
    "plot_errors",
    "plot_inputs",
    "plot_kinematic_errors",
    "plot_path_3d",
    "save_figure",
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
_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _figure(height: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(WIDTH, height), layout="constrained")


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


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


def _switch_times(traj: Trajectory) -> np.ndarray:
    wi = np.asarray(traj["waypoint_index"])
    return np.asarray(traj["time"])[1:][np.diff(wi) != 0]


def plot_path_3d(trajs: Mapping[str, Trajectory], waypoints: np.ndarray | None = None) -> Any:
    """Fig. 7: waypoints, the desired path and each controller's 3D trajectory.

    The depth axis points down (NED z), so the picture shows the vehicle
    going deeper as it goes lower.
    """
    import matplotlib as mpl

    first = next(iter(trajs.values()))
    wp = np.asarray(first.waypoints if waypoints is None else waypoints, dtype=float)
    with mpl.rc_context(STYLE):
        fig = _figure(5.2)
        ax = fig.add_subplot(projection="3d")
        for i, (name, tr) in enumerate(trajs.items()):
            pos = _thin(np.vstack([wp[:1], tr.positions]))
            ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=_color(i), lw=1.4, label=name)
        ax.plot(wp[:, 0], wp[:, 1], wp[:, 2], "k--", lw=0.8, label="desired path")
        ax.scatter(wp[1:, 0], wp[1:, 1], wp[1:, 2], c="k", s=14, marker="o", label="waypoints")
        ax.scatter(*wp[0], c="tab:green", s=40, marker="^", label="start", depthshade=False)
        for j, p in enumerate(wp[1:], start=1):
            ax.text(p[0], p[1], p[2], f" {j}", fontsize=7)
        ax.view_init(elev=28, azim=-130)
        ax.set_xlabel("x (north) [m]")
        ax.set_ylabel("y (east) [m]")
        ax.set_zlabel("z (depth) [m]")
        ax.invert_zaxis()
        ax.legend(loc="upper left")
        ax.set_title("Path following in 3D")
    return fig


def _panels(
    trajs: Mapping[str, Trajectory],
    rows: list[tuple[str, str, float]],
    title: str,
    height: float,
    switches: bool = True,
) -> Any:
    import matplotlib as mpl

    with mpl.rc_context(STYLE):
        fig = _figure(height)
        axes = fig.subplots(len(rows), 1, sharex=True)
        for ax, (col, label, scale) in zip(axes, rows, strict=True):
            for i, (name, tr) in enumerate(trajs.items()):
                tt, yy = _envelope(tr["time"], np.asarray(tr[col]) * scale)
                ax.plot(tt, yy, color=_color(i), label=name)
            ax.set_ylabel(label)
        if switches:
            for t in _switch_times(next(iter(trajs.values()))):
                for ax in axes:
                    ax.axvline(t, color="0.5", lw=0.6, ls=":")
        axes[0].legend(loc="upper right", ncols=max(1, len(trajs)))
        axes[0].set_title(title)
        axes[-1].set_xlabel("time [s]")
    return fig


def plot_errors(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 8: horizontal cross-track, vertical-track and 3D path error over time.

    Dotted vertical lines mark the waypoint switches of the first controller.
    """
    rows = [
        ("horizontal_cross_track_error", "cross-track e [m]", 1.0),
        ("vertical_track_error", "vertical-track h [m]", 1.0),
        ("path_error", "3D path error [m]", 1.0),
    ]
    return _panels(trajs, rows, "Path-following errors", 5.0)


def plot_inputs(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 9: the applied surge force τ_u and torques τ_q, τ_r over time."""
    rows = [("tau_u", "τ_u [N]", 1.0), ("tau_q", "τ_q [N m]", 1.0), ("tau_r", "τ_r [N m]", 1.0)]
    return _panels(trajs, rows, "Control inputs", 5.0, switches=False)


def plot_kinematic_errors(trajs: Mapping[str, Trajectory]) -> Any:
    """Fig. 10: (a) surge error u_e, (b) heading error ψ_e, (c) pitch error θ_e over time."""
    deg = 180.0 / np.pi
    rows = [
        ("u_e", "(a) u_e [m/s]", 1.0),
        ("psi_e", "(b) ψ_e [deg]", deg),
        ("theta_e", "(c) θ_e [deg]", deg),
    ]
    return _panels(trajs, rows, "Kinematic errors", 5.0, switches=False)


def save_figure(fig: Any, folder: str | Path, stem: str, dpi: int = 150) -> list[Path]:
    """Write ``stem.png`` and ``stem.pdf`` into ``folder``; returns the paths."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.pdf"]
    fig.savefig(paths[0], dpi=dpi)
    fig.savefig(paths[1])
    return paths


#: figure stem -> drawing function, in the paper's order
TEST_FIGURES = {
    "fig7_path_3d": plot_path_3d,
    "fig8_path_errors": plot_errors,
    "fig9_control_inputs": plot_inputs,
    "fig10_kinematic_errors": plot_kinematic_errors,
}


def draw_test_figures(trajs: Mapping[str, Trajectory], folder: str | Path) -> dict[str, list[Path]]:
    """Draw and save Figs. 7-10 for ``trajs``; returns ``{stem: [png, pdf]}``."""
    if not trajs:
        raise ValueError("no trajectories to plot")
    return {stem: save_figure(fn(trajs), folder, stem) for stem, fn in TEST_FIGURES.items()}
