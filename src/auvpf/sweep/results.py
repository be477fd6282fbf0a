"""A sweep's outputs: ``results.csv``, ``results.md`` and ``sweep.png`` (atomic writes)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from auvpf.sweep.spec import SweepSpec

__all__ = ["COLUMNS", "trial_rows", "write_results"]

#: results.csv columns besides one per swept parameter (after ``state``)
COLUMNS = ("objective", "completion_rate", "path_error_rms_m", "chattering_index",
           "wall_time_s", "folder")  # fmt: skip


def _value(spec: SweepSpec, key: str, t: Any) -> Any:
    if key not in t.params:
        return None
    p = next(p for p in spec.params if p.key == key)
    return p.decode(t.params[key])


def trial_rows(spec: SweepSpec, study: Any) -> list[dict[str, Any]]:
    """One row per trial (in trial order), the trials that did not train left out."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.user_attrs.get("beyond_budget"):
            continue
        row: dict[str, Any] = {"number": t.number, "state": t.state.name}
        for p in spec.params:
            row[p.key] = _value(spec, p.key, t)
        row["objective"] = t.value if t.state.name == "COMPLETE" else None
        for key in COLUMNS[1:]:
            row[key] = t.user_attrs.get(key)
        retry = t.system_attrs.get("failed_trial")
        row["retry_of"] = retry
        rows.append(row)
    return rows


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list | dict):
        return json.dumps(v)
    return str(v)


def _csv(rows: list[dict[str, Any]], header: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_cell(r.get(k)) for k in header])
    return buf.getvalue()


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.6g}"
    if isinstance(v, list | dict):
        return json.dumps(v)
    return str(v)


def _markdown(spec: SweepSpec, rows: list[dict[str, Any]]) -> str:
    def order(r: dict[str, Any]) -> tuple[float, int]:
        return (r["objective"] if r["objective"] is not None else math.inf, r["number"])

    keys = [p.key for p in spec.params]
    head = ["rank", "trial", "state", *keys, "objective", "completion", "mean RMS [m]",
            "chattering [1/s]", "wall [s]"]  # fmt: skip
    lines = [
        f"# Sweep {spec.name}: {spec.mode}, {spec.algo}, seeds {list(spec.seeds)}",
        "",
        f"Objective (minimised): (1 − completion rate) × 1e6 + mean path-error RMS [m] on "
        f"{spec.scenario} (paths: {spec.paths or 'default'}, {spec.max_time_s:g} s), pooled "
        "over the seeds. Sorted best first; trials that did not complete last.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for i, r in enumerate(sorted(rows, key=order), 1):
        cells = [str(i), str(r["number"]), r["state"], *(_fmt(r[k]) for k in keys),
                 _fmt(r["objective"]), _fmt(r["completion_rate"]), _fmt(r["path_error_rms_m"]),
                 _fmt(r["chattering_index"]), _fmt(r["wall_time_s"])]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot(spec: SweepSpec, rows: list[dict[str, Any]]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    done = [r for r in rows if r["objective"] is not None]
    n = 1 + len(spec.params)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.4), squeeze=False)
    ax = axes[0][0]
    ax.plot([r["number"] for r in done], [r["objective"] for r in done], "o-")
    ax.set_xlabel("trial")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_ylabel("objective (lower is better)")
    ax.set_title(f"{spec.name}: objective per trial")
    for ax, p in zip(axes[0][1:], spec.params, strict=True):
        xs = [r[p.key] for r in done]
        if p.kind in ("grid", "categorical"):
            labels = [_fmt(c) for c in p.choices]
            pos = [labels.index(_fmt(x)) for x in xs]
            ax.set_xticks(range(len(labels)), labels, rotation=30)
            ax.plot(pos, [r["objective"] for r in done], "o")
        else:
            ax.plot(xs, [r["objective"] for r in done], "o")
            if p.log:
                ax.set_xscale("log")
        ax.set_xlabel(p.key)
        ax.set_title(f"objective per {p.key}")
    for ax in axes[0]:
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def write_results(spec: SweepSpec, study: Any, out: Path) -> list[dict[str, Any]]:
    """Write ``results.csv``, ``results.md`` and ``sweep.png`` into ``out``; returns the rows."""
    from auvpf.storage import atomic_write

    rows = trial_rows(spec, study)
    header = ["number", "state", *(p.key for p in spec.params), *COLUMNS, "retry_of"]
    atomic_write(out / "results.csv", _csv(rows, header))
    atomic_write(out / "results.md", _markdown(spec, rows))
    atomic_write(out / "sweep.png", _plot(spec, rows))
    return rows
