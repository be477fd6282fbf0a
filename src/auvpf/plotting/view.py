"""``view.html``: an interactive, self-contained 3D view of an evaluation (plotly, offline).

:func:`write_view` writes one HTML page (docs/viewer.md) with

* a 3D scene: the desired path, the waypoints, the switching spheres of radius
  R_T (eq. 7), the scene's obstacles (if any), one trajectory per controller (hover:
  time, path error and the applied torques) and, at the slider's time, each vehicle's
  position and heading (and, among obstacles, its sonar's field of view);
* linked time-series panels (one shared time axis) of the path error, the
  heading and pitch errors and the torques; hovering a panel moves the vehicles
  and the time cursors to that time;
* a time slider (and play button), and a metrics table from ``metrics.json``.

plotly.js is embedded (about 4.8 MB), so the page opens from the output folder
with no network. The figure is stored as JSON in ``<script type="application/json"
id="auvpf-figure">`` and the shown runs, metrics and decimation in
``id="auvpf-view"``; :func:`read_view` parses both back (the tests use it).

Long runs are decimated to at most ``max_points`` rows per controller: in each
of ``max_points / 6`` consecutive blocks of rows the first row and the rows of the
largest path error and of the smallest and largest τ_q and τ_r are kept, so the
spikes and the chattering envelope survive (the largest path error and the
torque extremes of the run are always shown). Arrays are float32 (base64 in
the page).

plotly is the optional extra ``viewer``; :data:`SKIPPED` is the line printed
when it is missing.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.plotting.colors import START_COLOR, controller_colors
from auvpf.plotting.figures import LABEL_GAP, lost_times, path_frame, spaced
from auvpf.plotting.scene import add_view_scene, cone_xyz, scene_of
from auvpf.trajectory import Trajectory

__all__ = [
    "SKIPPED",
    "bang_bang",
    "build_view",
    "decimate",
    "plotly_available",
    "read_view",
    "scale_runs",
    "view_title",
    "write_view",
]

#: printed by evaluate / compare / paper when plotly is missing
SKIPPED = 'view.html skipped: plotly is not installed (pip install "auvpf[viewer]")'
MAX_POINTS = 3000
SLIDER_STEPS = 150
#: the page's plot height [px]: with the title above it, the plot, its slider and play button
#: fit a 1,000 px high window (the metrics table is below the plot)
HEIGHT = 860
#: the part of the left column that the 3D scene takes (the legend is above it)
SCENE_TOP = 0.76
#: the border of the slider and the play / pause buttons (a colour nothing else on the page has)
CONTROL_COLOR = "#00897b"
#: time-series panels: (title, [(column, label, scale)])
PANELS: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    ("path error [m]", (("path_error", "path error"),)),
    ("ψ_e, θ_e [rad]", (("psi_e", "ψ_e"), ("theta_e", "θ_e"))),
    ("τ_u [N]", (("tau_u", "τ_u"),)),
    ("τ_q, τ_r [N m]", (("tau_q", "τ_q"), ("tau_r", "τ_r"))),
)
#: metrics shown in the page's table: (key, label, format)
TABLE = (
    ("completed", "completed", "{}"),
    ("completion_time_s", "completion time [s]", "{:.1f}"),
    ("path_error_rms_m", "path error RMS [m]", "{:.3f}"),
    ("path_error_max_m", "path error max [m]", "{:.3f}"),
    ("chattering_index", "chattering index [1/s]", "{:.4f}"),
)


#: a torque series that jumps across half its range on this share of its steps or more is
#: bang-bang (saturated, switching between its limits: td3-paper, ddpg-paper)
BANG_BANG_SHARE = 0.02


def bang_bang(values: Any) -> bool:
    """Whether a torque series switches between the ends of its range (a jump of more
    than half its range) on at least :data:`BANG_BANG_SHARE` of its steps. A smooth
    controller's torque, even one held at a limit, does so at a few waypoint switches."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or float(np.ptp(v)) == 0.0:
        return False
    jumps = np.abs(np.diff(v)) > 0.5 * float(np.ptp(v))
    return float(jumps.mean()) >= BANG_BANG_SHARE


def scale_runs(trajs: Mapping[str, Trajectory], columns: Any,
               lost: Mapping[str, float | None]) -> list[str]:  # fmt: skip
    """The runs whose values set a time-series panel's scale: those that did not lose the
    path and, on a torque panel, whose torques are not bang-bang (:func:`bang_bang`); all
    runs when that leaves none."""
    torque = any(str(c).startswith("tau_") for c in columns)
    keep = [n for n, tr in trajs.items() if lost.get(n) is None
            and not (torque and any(bang_bang(tr[c]) for c in columns))]  # fmt: skip
    return keep or list(trajs)


def view_title(names: Any, scenario: str | None, runs: set[Any]) -> str:
    """The page's title: the controllers and the scenario, and the run when there is one
    run and it is not named as the scenario (``paper`` runs ``paper``)."""
    title = f"auvpf: {', '.join(names)} on {scenario or 'a path'}"
    if len(runs) == 1:
        (run,) = runs
        if str(run) != str(scenario):
            title += f" (run {run})"
    return title


def plotly_available() -> bool:
    """Whether plotly can be imported."""
    try:
        import plotly  # noqa: F401
    except ImportError:
        return False
    return True


def decimate(traj: Trajectory, max_points: int = MAX_POINTS) -> np.ndarray:
    """Row indices to show (sorted): every row, or block extremes (module docstring)."""
    n = len(traj)
    if n <= max_points:
        return np.arange(n)
    blocks = max(1, max_points // 6)
    k = -(-n // blocks)
    idx = [np.arange(0, n, k), [n - 1]]
    for col, pick in (("path_error", "max"), ("tau_q", "both"), ("tau_r", "both")):
        y = np.asarray(traj[col], dtype=float)
        pad = np.concatenate([y, np.full(blocks * k - n, y[-1])]).reshape(blocks, k)
        base = np.arange(blocks) * k
        idx.append(base + np.argmax(pad, axis=1))
        if pick == "both":
            idx.append(base + np.argmin(pad, axis=1))
    return np.unique(np.minimum(np.concatenate(idx), n - 1))


def _sphere(center: np.ndarray, radius: float, n_lat: int = 7, n_lon: int = 12) -> tuple:
    lat = np.linspace(0, np.pi, n_lat)
    lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    pts = [(0.0, 0.0, 1.0)]
    for a in lat[1:-1]:
        pts += [(np.sin(a) * np.cos(b), np.sin(a) * np.sin(b), np.cos(a)) for b in lon]
    pts.append((0.0, 0.0, -1.0))
    v = center + radius * np.asarray(pts)
    tri = [(0, 1 + j, 1 + (j + 1) % n_lon) for j in range(n_lon)]
    for r in range(n_lat - 3):
        a0, a1 = 1 + r * n_lon, 1 + (r + 1) * n_lon
        for j in range(n_lon):
            j1 = (j + 1) % n_lon
            tri += [(a0 + j, a1 + j, a1 + j1), (a0 + j, a1 + j1, a0 + j1)]
    last = len(pts) - 1
    a0 = 1 + (n_lat - 3) * n_lon
    tri += [(a0 + j, last, a0 + (j + 1) % n_lon) for j in range(n_lon)]
    return v, np.asarray(tri)


def _extent(wp: np.ndarray) -> float:
    """The largest side of the path frame (:func:`~auvpf.plotting.figures.path_frame`) [m]."""
    lo, hi = path_frame(wp)
    return float((hi - lo).max())


def _f32(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


def _heading(traj: Trajectory, i: int, length: float) -> tuple[list[float], ...]:
    x, y, z = (float(traj[k][i]) for k in ("x", "y", "z"))
    th, psi = float(traj["theta"][i]), float(traj["psi"][i])
    d = np.array([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), -np.sin(th)])  # NED
    return [x, x + length * d[0]], [y, y + length * d[1]], [z, z + length * d[2]]


def _run_entry(metrics: Mapping[str, Any] | None, name: str, run: Any) -> Mapping[str, Any]:
    """The metrics of the shown run (its ``runs`` entry), else the controller's entry."""
    entry = ((metrics or {}).get("controllers") or {}).get(name, {})
    return (entry.get("runs") or {}).get(run, entry)


def _summary(entry: Mapping[str, Any]) -> dict[str, Any]:
    return {key: entry.get(key) for key, _, _ in TABLE}


def build_view(
    trajs: Mapping[str, Trajectory],
    metrics: Mapping[str, Any] | None = None,
    *,
    max_points: int = MAX_POINTS,
    slider_steps: int = SLIDER_STEPS,
    sonar: Any = None,
) -> tuple[Any, dict[str, Any]]:
    """The plotly figure (as plotly JSON data: ``data``, ``layout``, ``frames``) and the
    page's data block for ``{controller: Trajectory}``.

    The first trajectory's path and switching radius are drawn (every
    controller ran the same path), and the obstacles of its scene when it has any
    (:mod:`auvpf.plotting.scene`), with each vehicle's sonar field of view
    (``sonar``, a :class:`~auvpf.tasks.sonar.SonarConfig`: the default's when omitted)
    at the slider's time.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from auvpf.tasks.config import TaskConfig
    from auvpf.tasks.sonar import SonarConfig

    sonar = SonarConfig() if sonar is None else sonar
    if not trajs:
        raise ValueError("view.html: no trajectories to show")
    first = next(iter(trajs.values()))
    wp = np.asarray(first.waypoints, dtype=float)
    radius = float(first.meta.get("switch_radius", TaskConfig.switch_radius))
    n_panels = len(PANELS)
    fig = make_subplots(
        rows=n_panels, cols=2, column_widths=[0.56, 0.44], horizontal_spacing=0.06,
        vertical_spacing=0.05, shared_xaxes=True,
        specs=[[{"type": "scene", "rowspan": n_panels}, {"type": "xy"}],
               *[[None, {"type": "xy"}] for _ in range(n_panels - 1)]],
        subplot_titles=("", *(p[0] for p in PANELS)),
    )  # fmt: skip
    # the path, the waypoints and the switching spheres
    fig.add_trace(go.Scatter3d(x=wp[:, 0], y=wp[:, 1], z=wp[:, 2], mode="lines",
                               line={"color": "black", "dash": "dash", "width": 3},
                               name="desired path", hoverinfo="skip"), row=1, col=1)  # fmt: skip
    fig.add_trace(go.Scatter3d(
        x=wp[1:, 0], y=wp[1:, 1], z=wp[1:, 2], mode="markers+text",
        text=[f"WP{j}" if show else "" for j, show in
              enumerate(spaced(wp[1:], LABEL_GAP * _extent(wp)), start=1)],
        textposition="top center", customdata=np.arange(1, len(wp)),
        marker={"size": 4, "color": "black"}, name="waypoints",
        hovertemplate="WP%{customdata}<br>x %{x:.1f} m, y %{y:.1f} m, z %{z:.1f} m"
                      "<extra></extra>",
    ), row=1, col=1)  # fmt: skip
    fig.add_trace(go.Scatter3d(x=wp[:1, 0], y=wp[:1, 1], z=wp[:1, 2], mode="markers",
                               marker={"size": 6, "color": START_COLOR, "symbol": "diamond"},
                               name="start P0"), row=1, col=1)  # fmt: skip
    verts, tris = [], []
    for j, p in enumerate(wp[1:]):
        v, t = _sphere(p, radius)
        tris.append(t + j * len(v))
        verts.append(v)
    if verts:
        v, t = np.vstack(verts), np.vstack(tris)
        fig.add_trace(go.Mesh3d(x=_f32(v[:, 0]), y=_f32(v[:, 1]), z=_f32(v[:, 2]),
                                i=t[:, 0].astype(np.int32), j=t[:, 1].astype(np.int32),
                                k=t[:, 2].astype(np.int32), color="gray", opacity=0.18,
                                name=f"switching spheres (R_T = {radius:g} m)",
                                showlegend=True, hoverinfo="name"), row=1, col=1)  # fmt: skip
    scene = scene_of(trajs)
    if scene is not None:  # the obstacles, and the sonar's cone of each vehicle below
        add_view_scene(fig, go, scene, *path_frame(wp))
    extent = float(np.ptp(wp, axis=0).max()) if len(wp) > 1 else 50.0
    arrow = max(3.0, 0.03 * extent)
    ctrl_meta: dict[str, Any] = {}
    moving: list[int] = []  # traces the frames update: vehicles, then the cursors
    colors = controller_colors(trajs)
    lost = lost_times(trajs)
    for name, tr in trajs.items():
        color = colors[name]
        shown = name if lost[name] is None else f"{name} (lost at t = {lost[name]:.0f} s)"
        rows = decimate(tr, max_points)
        t = _f32(tr["time"][rows])
        custom = np.column_stack([tr[k][rows] for k in
                                  ("time", "path_error", "tau_u", "tau_q", "tau_r")])  # fmt: skip
        fig.add_trace(go.Scatter3d(
            x=_f32(tr["x"][rows]), y=_f32(tr["y"][rows]), z=_f32(tr["z"][rows]), mode="lines",
            line={"color": color, "width": 4}, name=shown, legendgroup=name,
            customdata=_f32(custom), meta={"controller": name, "role": "trajectory"},
            hovertemplate=(f"<b>{name}</b><br>t %{{customdata[0]:.1f}} s<br>"
                           "path error %{customdata[1]:.3f} m<br>τ_u %{customdata[2]:.2f} N<br>"
                           "τ_q %{customdata[3]:.3f} N m<br>τ_r %{customdata[4]:.3f} N m"
                           "<extra></extra>"),
        ), row=1, col=1)  # fmt: skip
        for p, (_, series) in enumerate(PANELS):
            for s, (col, label) in enumerate(series):
                fig.add_trace(go.Scatter(
                    x=t, y=_f32(tr[col][rows]), mode="lines", name=f"{name} {label}",
                    legendgroup=name, showlegend=False,
                    line={"color": color, "width": 1.2, "dash": "dot" if s else "solid"},
                    meta={"controller": name, "role": "series", "column": col},
                    hovertemplate=f"{name} {label} %{{y:.4g}} at t %{{x:.1f}} s<extra></extra>",
                ), row=p + 1, col=2)  # fmt: skip
        hx, hy, hz = _heading(tr, 0, arrow)
        fig.add_trace(go.Scatter3d(x=hx, y=hy, z=hz, mode="lines+markers",
                                   line={"color": color, "width": 8},
                                   marker={"size": [6, 2], "color": color},
                                   name=f"{name} vehicle", legendgroup=name, showlegend=False,
                                   hoverinfo="name"), row=1, col=1)  # fmt: skip
        moving.append(len(fig.data) - 1)
        if scene is not None:
            cx, cy, cz = cone_xyz(tr, 0, sonar)
            fig.add_trace(go.Scatter3d(x=cx, y=cy, z=cz, mode="lines",
                                       line={"color": color, "width": 2}, opacity=0.6,
                                       name=f"{name} sonar", legendgroup=name,
                                       showlegend=False, meta={"controller": name,
                                                               "role": "sonar"},
                                       hoverinfo="name"), row=1, col=1)  # fmt: skip
            moving.append(len(fig.data) - 1)
        ctrl_meta[name] = {
            "run": tr.meta.get("run"),
            "rows": len(tr),
            "shown_rows": rows.tolist(),
            "color": color,
            "lost_at_s": lost[name],
            "metrics": _summary(_run_entry(metrics, name, tr.meta.get("run"))),
        }
    t_end = max(float(tr["time"][-1]) for tr in trajs.values())
    times = np.linspace(0.0, t_end, max(2, slider_steps))
    lims = []
    for p, (_, series) in enumerate(PANELS):
        vals = np.concatenate([np.asarray(tr[col], float) for tr in trajs.values()
                               for col, _ in series])  # fmt: skip
        lo, hi = float(np.nanmin(vals)), float(np.nanmax(vals))
        lims.append((lo, hi if hi > lo else lo + 1.0))
        fig.add_trace(go.Scatter(x=[0.0, 0.0], y=list(lims[-1]), mode="lines",
                                 line={"color": "gray", "width": 1}, showlegend=False,
                                 hoverinfo="skip", name="time"), row=p + 1, col=2)  # fmt: skip
        setters = scale_runs(trajs, [col for col, _ in series], lost)
        if len(setters) < len(trajs):  # the lost runs' metres, the bang-bang torques go off it
            kept = np.concatenate([np.asarray(trajs[n][col], float) for n in setters
                                   for col, _ in series])  # fmt: skip
            a, b = float(np.nanmin(kept)), float(np.nanmax(kept))
            pad = 0.08 * (b - a) if b > a else 1.0
            fig.update_yaxes(range=[a - pad, b + pad], row=p + 1, col=2)
        moving.append(len(fig.data) - 1)
    # the frames as plain plotly JSON: built as graph objects, their validation took ~7 of
    # the page's ~9 s for seven controllers, for traces of two points each
    frames, steps = [], []
    for k, tk in enumerate(times):
        data = []
        for tr in trajs.values():
            i = min(int(np.searchsorted(tr["time"], tk)), len(tr) - 1)
            hx, hy, hz = _heading(tr, i, arrow)
            data.append({"type": "scatter3d", "x": hx, "y": hy, "z": hz})
            if scene is not None:
                cx, cy, cz = cone_xyz(tr, i, sonar)
                data.append({"type": "scatter3d", "x": cx, "y": cy, "z": cz})
        data += [{"type": "scatter", "x": [float(tk)] * 2, "y": list(lim)} for lim in lims]
        frames.append({"data": data, "traces": list(moving), "name": f"f{k}"})
        steps.append({"label": f"{tk:.0f} s", "method": "animate",
                      "args": [[f"f{k}"], {"mode": "immediate", "transition": {"duration": 0},
                                           "frame": {"duration": 0, "redraw": True}}]})  # fmt: skip
    play = {"frame": {"duration": 80, "redraw": True}, "transition": {"duration": 0},
            "fromcurrent": True, "mode": "immediate"}  # fmt: skip
    # the camera fits the path's frame (a lost run leaves it and is cut at its edge)
    lo, hi = path_frame(wp)
    side = hi - lo
    ratio = np.maximum(side / side.max(), 0.3)
    fig.update_layout(
        height=HEIGHT, margin={"l": 10, "r": 10, "t": 30, "b": 10},
        legend={"x": 0.0, "y": 1.0, "yanchor": "top", "bgcolor": "rgba(255,255,255,0.6)",
                "font": {"size": 11}, "tracegroupgap": 0},
        hovermode="closest",
        scene={"xaxis": {"title": {"text": "x north [m]"}, "range": [lo[0], hi[0]]},
               "yaxis": {"title": {"text": "y east [m]"}, "range": [lo[1], hi[1]]},
               "zaxis": {"title": {"text": "z depth [m]"}, "range": [hi[2], lo[2]]},
               "aspectmode": "manual",
               "aspectratio": {"x": ratio[0], "y": ratio[1], "z": ratio[2]},
               "camera": {"eye": {"x": 1.1, "y": 1.1, "z": 0.75}},
               "domain": {"x": [0.0, 0.56], "y": [0.07, SCENE_TOP]}},
        sliders=[{"active": 0, "currentvalue": {"prefix": "t = "}, "pad": {"t": 0},
                  "bordercolor": CONTROL_COLOR, "borderwidth": 2,
                  "x": 0.12, "y": 0.0, "yanchor": "bottom", "len": 0.44, "steps": steps}],
        updatemenus=[{"type": "buttons", "showactive": False, "x": 0.0, "y": 0.0,
                      "xanchor": "left", "yanchor": "bottom", "direction": "left",
                      "bordercolor": CONTROL_COLOR, "borderwidth": 2,
                      "buttons": [
                          {"label": "▶ play", "method": "animate", "args": [None, play]},
                          {"label": "❚❚ pause", "method": "animate",
                           "args": [[None], {"frame": {"duration": 0, "redraw": False},
                                             "mode": "immediate"}]},
                      ]}],
    )  # fmt: skip
    fig.update_xaxes(title_text="time [s]", row=n_panels, col=2)
    figure = {**fig.to_plotly_json(), "frames": frames}
    data_block = {
        "format": "auvpf-view",
        "version": 1,
        "scenario": (metrics or {}).get("scenario"),
        "switch_radius_m": radius,
        "waypoints": wp.tolist(),
        "frame_times_s": times.tolist(),
        "controllers": ctrl_meta,
    }
    if scene is not None:
        data_block["obstacles"] = scene
        data_block["sonar"] = {"fov_deg": list(sonar.fov_deg), "range_m": sonar.range_m}
    return figure, data_block


def _json_for_script(obj: Any) -> str:
    text = obj if isinstance(obj, str) else json.dumps(obj)
    return text.replace("</", "<\\/")


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{title}</title>
<style>body{{font-family:sans-serif;margin:12px}} table{{border-collapse:collapse;font-size:13px}}
td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}} th{{background:#f3f3f3}}
td:first-child,th:first-child{{text-align:left}} .note{{color:#555;font-size:12px}}</style>
<script type="text/javascript">{plotlyjs}</script>
</head><body>
<h2 style="margin:0 0 6px 0">{title}</h2>
<div id="auvpf-plot" style="width:100%;height:{height}px"></div>
{table}
<p class="note">Drag to rotate, scroll to zoom; hover a trajectory for time, path error and
torques; hover a time panel or move the slider to place the vehicles (heading arrows).
A run that leaves the path's frame has lost the path; it is drawn up to the frame's edge.
Decimated for display: {decimation}. Definitions: docs/evaluation.md of auvpf.</p>
<script type="application/json" id="auvpf-figure">{figure}</script>
<script type="application/json" id="auvpf-view">{data}</script>
<script type="text/javascript">
(function () {{
  var fig = JSON.parse(document.getElementById("auvpf-figure").textContent);
  var view = JSON.parse(document.getElementById("auvpf-view").textContent);
  var el = document.getElementById("auvpf-plot");
  Plotly.newPlot(el, fig.data, fig.layout, {{responsive: true}}).then(function () {{
    return Plotly.addFrames(el, fig.frames);
  }}).then(function () {{
    var times = view.frame_times_s;
    el.on("plotly_hover", function (ev) {{
      var pt = ev.points && ev.points[0];
      if (!pt || pt.data.type !== "scatter") return;
      var t = pt.x, best = 0;
      for (var k = 1; k < times.length; k++) {{
        if (Math.abs(times[k] - t) < Math.abs(times[best] - t)) best = k;
      }}
      Plotly.animate(el, ["f" + best], {{mode: "immediate", transition: {{duration: 0}},
                                         frame: {{duration: 0, redraw: true}}}});
    }});
    document.body.setAttribute("data-auvpf-ready", "1");
  }});
}})();
</script>
</body></html>
"""


def _table(trajs: Mapping[str, Trajectory], data: Mapping[str, Any]) -> str:
    head = "<tr><th>metric</th>" + "".join(f"<th>{html.escape(n)}</th>" for n in trajs) + "</tr>"
    rows = []
    for key, label, fmt in TABLE:
        cells = []
        for name in trajs:
            v = data["controllers"][name]["metrics"].get(key)
            if v is None:
                text = "–"
            elif isinstance(v, bool):
                text = "yes" if v else "no"
            else:
                text = fmt.format(v)
            cells.append(f"<td>{html.escape(text)}</td>")
        rows.append(f"<tr><td>{html.escape(label)}</td>{''.join(cells)}</tr>")
    return f"<table id='auvpf-metrics'>{head}{''.join(rows)}</table>"


def render_view(
    trajs: Mapping[str, Trajectory],
    metrics: Mapping[str, Any] | None = None,
    *,
    max_points: int = MAX_POINTS,
    slider_steps: int = SLIDER_STEPS,
) -> str:
    """The whole page as text (see :func:`write_view`)."""
    import plotly.io as pio
    from plotly.offline import get_plotlyjs

    fig, data = build_view(trajs, metrics, max_points=max_points, slider_steps=slider_steps)
    sc = (metrics or {}).get("scenario") or {}
    runs = {d["run"] for d in data["controllers"].values() if d["run"]}
    title = view_title(trajs, sc.get("name"), runs)
    dec = ", ".join(f"{n} {len(d['shown_rows'])} of {d['rows']} steps"
                    for n, d in data["controllers"].items())  # fmt: skip
    return _PAGE.format(
        title=html.escape(title),
        height=HEIGHT,
        plotlyjs=get_plotlyjs(),
        table=_table(trajs, data),
        decimation=html.escape(dec),
        figure=_json_for_script(pio.to_json(fig, validate=False)),
        data=_json_for_script(data),
    )


def write_view(
    path: str | Path,
    trajs: Mapping[str, Trajectory],
    metrics: Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> Path | None:
    """Write ``view.html`` atomically; None (nothing written) when plotly is missing."""
    if not plotly_available():
        return None
    from auvpf.storage import atomic_write

    return atomic_write(Path(path), render_view(trajs, metrics, **kwargs))


def _decode(value: Any) -> Any:
    """A plotly array (a list, or ``{dtype, bdata[, shape]}``) as a NumPy array."""
    if isinstance(value, dict) and "bdata" in value:
        arr = np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
        if "shape" in value:
            arr = arr.reshape([int(s) for s in str(value["shape"]).split(",")])
        return arr
    return np.asarray(value)


def read_view(path_or_text: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(figure, view data)`` embedded in a view.html (arrays decoded to NumPy)."""
    text = str(path_or_text)
    if not text.lstrip().startswith("<!DOCTYPE"):
        text = Path(path_or_text).read_text(encoding="utf-8")
    blocks = {}
    for key in ("auvpf-figure", "auvpf-view"):
        m = re.search(rf'<script type="application/json" id="{key}">(.*?)</script>', text, re.S)
        if m is None:
            raise ValueError(f"{path_or_text}: no {key} block (not an auvpf view.html)")
        blocks[key] = json.loads(m.group(1))
    fig = blocks["auvpf-figure"]
    for trace in fig.get("data", []):
        for k in ("x", "y", "z", "customdata"):
            if k in trace:
                trace[k] = _decode(trace[k])
    return fig, blocks["auvpf-view"]
