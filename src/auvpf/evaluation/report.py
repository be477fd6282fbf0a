"""``report.md``: the metrics table and the figures of an evaluation."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from auvpf.evaluation.accumulators import METRIC_KEYS

__all__ = ["format_value", "metrics_table", "render_report"]


def format_value(value: Any, fmt: str) -> str:
    """One table cell: ``-`` for None, yes/no for booleans, else ``fmt``."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    try:
        return fmt.format(value)
    except (TypeError, ValueError):
        return str(value)


def _cell(entry: Mapping[str, Any], key: str, fmt: str) -> str:
    agg = entry.get("aggregate")
    if not agg or agg.get("runs", 1) <= 1:
        return format_value(entry.get(key), fmt)
    if key == "completed":
        n = sum(1 for r in entry["runs"].values() if r.get("completed"))
        return f"{n}/{len(entry['runs'])}"
    a = agg.get(key)
    if not a or not a.get("n"):
        return "–"
    lo, hi = a["ci95"]
    f = fmt if fmt != "{}" else "{:.3g}"
    text = f"{f.format(a['mean'])} [{f.format(lo)}, {f.format(hi)}]"
    if a["n"] < agg["runs"]:
        text += f" (n={a['n']})"
    return text


def metrics_table(controllers: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown table: one row per metric, one column per controller.

    With several runs a cell reads ``mean [95 % bootstrap interval]``; the
    completion row counts the completed runs.
    """
    from auvpf.evaluation.obstacle_metrics import OBSTACLE_METRIC_KEYS

    names = list(controllers)
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label, fmt in METRIC_KEYS:
        cells = [_cell(controllers[n], key, fmt) for n in names]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if any("collisions" in controllers[n] for n in names):  # a scenario with obstacles
        for key, label, fmt in OBSTACLE_METRIC_KEYS:
            if key in ("collisions", "min_clearance_m"):  # the count; the smallest of the runs
                runs = [len(controllers[n].get("runs") or {}) for n in names]
                cells = [format_value(controllers[n].get(key), fmt) for n in names]
                if key == "collisions":
                    cells = [f"{c}/{k}" for c, k in zip(cells, runs, strict=True)]
            else:
                cells = [_cell(controllers[n], key, fmt) for n in names]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if any(isinstance(controllers[n].get("ended"), Mapping) for n in names):
        from auvpf.evaluation.engine import ended_text

        cells = [ended_text(controllers[n].get("ended") or {}) or "–" for n in names]
        lines.append("| how runs ended | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_report(
    metrics: Mapping[str, Any], figures: Mapping[str, str], figure_run: str | None
) -> str:
    """The whole ``report.md`` text.

    Parameters
    ----------
    metrics : mapping
        The content of ``metrics.json``.
    figures : mapping of str to str
        Figure stem -> relative PNG path.
    figure_run : str, optional
        The run the figures show.
    """
    sc = metrics["scenario"]
    ctrl = metrics["controllers"]
    runs = len(sc["runs"])
    lines = [
        f"# Evaluation: {', '.join(ctrl)} on scenario `{sc['name']}`",
        "",
        f"- environment: `{sc['env_id']}`"
        + (f", path file `{sc['path_file']}`" if "path_file" in sc else ""),
        f"- runs: {runs} ({', '.join(sc['runs'])})" if runs <= 12 else f"- runs: {runs}",
        f"- time limit: {sc['max_time_s']:g} s; current: {sc['current']} m/s",
    ]
    if metrics.get("command"):
        lines.append(f"- command: `{metrics['command']}`")
    lines += ["", "## Metrics", ""]
    if runs > 1:
        lines += ["Mean over the runs with its 95 % bootstrap interval; "
                  "per-run values and the IQM are in `metrics.json`.", ""]  # fmt: skip
    lines += [metrics_table(ctrl), "",
              "Metric definitions: docs/evaluation.md in the auvpf repository.", ""]  # fmt: skip
    if metrics.get("families"):
        from auvpf.evaluation.families import REFERENCE, families_table

        lines += ["## Per path family", "",
                  "Mean 3D RMS path error [95 % bootstrap interval]; completed runs; mean "
                  f"completion time; Δ: the paired RMS difference against `{REFERENCE}` on the "
                  "same paths (bold where its interval lies below zero).", "",
                  families_table(metrics["families"]), ""]  # fmt: skip
    if figures:
        lines += ["## Figures", ""]
        if figure_run and runs > 1:
            lines += [f"The figures show run `{figure_run}`.", ""]
        titles = {
            "fig7_path_3d": "Fig. 7 - path following in 3D",
            "fig8_path_errors": "Fig. 8 - path-following errors",
            "fig9_control_inputs": "Fig. 9 - control inputs",
            "fig10_kinematic_errors": "Fig. 10 - kinematic errors",
            "families_rms": "Path error per family",
        }
        for stem, rel in figures.items():
            lines += [f"### {titles.get(stem, stem)}", "", f"![{stem}]({rel})", ""]
    return "\n".join(lines)
