"""Per-family results of an evaluation: ``metrics.json``'s ``families`` section, its table
and its figure (docs/evaluation.md, *Path families*).

A controller is judged per path family (:mod:`auvpf.tasks.families`), not on a pool of
them: a pool lets one family's few large errors stand for every mission. For each family
and controller the section holds the runs, the completions, and the mean with its 95 %
bootstrap interval (:func:`auvpf.evaluation.stats.bootstrap_ci`) of the 3D RMS path
error, the completion time (completed runs) and the chattering index. Where the
comparison has a reference controller (``pid`` by default) it also holds, per family and
controller, the **paired** difference of the RMS against the reference on the same paths
(each path's mean over a group's members first), with its interval: a controller is
better than the reference on a family where that whole interval lies below zero.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.evaluation.stats import bootstrap_ci

__all__ = ["REFERENCE", "families_figure", "families_section", "families_table", "path_of"]

#: the controller every other one is paired against, where the comparison has one
REFERENCE = "pid"
#: the per-family quantities: metric key -> the section's key
_KEYS = {"path_error_rms_m": "rms_m", "completion_time_s": "completion_time_s",
         "chattering_index": "chattering"}  # fmt: skip


def path_of(run_id: str) -> str:
    """The path of a run id: a group member's ``s0-lawnmower-seed_4000`` →
    ``lawnmower-seed_4000`` (the runs of one path, paired across controllers)."""
    head, _, rest = run_id.partition("-")
    return rest if head[:1] == "s" and head[1:].isdigit() and rest else run_id


def _stat(values: Sequence[float | None]) -> dict[str, Any]:
    x = np.array([v for v in values if v is not None and np.isfinite(v)], float)
    if x.size == 0:
        return {"mean": None, "ci95": None, "n": 0}
    lo, hi = bootstrap_ci(x, np.mean)
    return {"mean": float(x.mean()), "ci95": [lo, hi], "n": int(x.size)}


def families_section(
    runs: Mapping[str, Mapping[str, Mapping[str, Any]]],
    family_of: Mapping[str, str],
    reference: str | None = REFERENCE,
) -> dict[str, Any]:
    """``families[family][controller]`` from every controller's runs.

    Parameters
    ----------
    runs : mapping
        Controller -> run id -> the run's metrics (``metrics.json``'s ``runs``).
    family_of : mapping
        Path (:func:`path_of` of a run id) -> its family.
    reference : str, optional
        The controller the others are paired against (skipped when absent).
    """
    fams: list[str] = list(dict.fromkeys(family_of.values()))
    out: dict[str, Any] = {}
    for fam in fams:
        entry: dict[str, Any] = {}
        per_path: dict[str, dict[str, list[float]]] = {}
        for name, by_run in runs.items():
            mine = {r: m for r, m in by_run.items() if family_of.get(path_of(r)) == fam}
            if not mine:
                continue
            row: dict[str, Any] = {
                "runs": len(mine),
                "completed": sum(1 for m in mine.values() if m.get("completed")),
            }
            for key, short in _KEYS.items():
                row[short] = _stat([m.get(key) for m in mine.values()])
            entry[name] = row
            paths: dict[str, list[float]] = {}
            for r, m in mine.items():
                v = m.get("path_error_rms_m")
                if v is not None and np.isfinite(v):
                    paths.setdefault(path_of(r), []).append(float(v))
            per_path[name] = paths
        if reference is not None and reference in per_path:
            ref = {p: float(np.mean(v)) for p, v in per_path[reference].items()}
            for name, paths in per_path.items():
                if name == reference:
                    continue
                common = sorted(set(paths) & set(ref))
                diff = [float(np.mean(paths[p])) - ref[p] for p in common]
                entry[name]["rms_minus_reference_m"] = _stat(diff) | {"reference": reference}
        out[fam] = entry
    return out


def _fmt(stat: Mapping[str, Any] | None, fmt: str) -> str:
    if not stat or stat.get("mean") is None:
        return "–"
    lo, hi = stat["ci95"]
    return f"{fmt.format(stat['mean'])} [{fmt.format(lo)}, {fmt.format(hi)}]"


def families_table(section: Mapping[str, Mapping[str, Any]]) -> str:
    """Markdown: one row per family, one column per controller; a cell holds the mean RMS
    [95 % interval], the completions, the mean completion time and, against the reference,
    the paired RMS difference (bold where its interval lies wholly below zero)."""
    names = list(dict.fromkeys(n for fam in section.values() for n in fam))
    lines = ["| family | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|" + "---|" * len(names)]  # fmt: skip
    for fam, entry in section.items():
        cells = []
        for n in names:
            row = entry.get(n)
            if row is None:
                cells.append("–")
                continue
            t = row["completion_time_s"]
            text = (f"{_fmt(row['rms_m'], '{:.3f}')} m; {row['completed']}/{row['runs']}"
                    + (f"; {t['mean']:.0f} s" if t.get("mean") is not None else ""))  # fmt: skip
            d = row.get("rms_minus_reference_m")
            if d and d.get("mean") is not None:
                delta = f"Δ {_fmt(d, '{:+.3f}')}"
                text += f"; **{delta}**" if d["ci95"][1] < 0 else f"; {delta}"
            cells.append(text)
        lines.append(f"| {fam} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def families_figure(section: Mapping[str, Mapping[str, Any]], path: str | Path) -> Path:
    """Grouped bars of the mean RMS per family and controller, with the 95 % intervals
    (log scale), saved to ``path`` (its suffix names the format)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fams = list(section)
    names = list(dict.fromkeys(n for fam in section.values() for n in fam))
    width = 0.8 / max(len(names), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(fams) * max(1, len(names)) ** 0.5), 3.8))
    for j, n in enumerate(names):
        x, y, lo, hi = [], [], [], []
        for i, fam in enumerate(fams):
            s = (section[fam].get(n) or {}).get("rms_m") or {}
            if s.get("mean") is None:
                continue
            x.append(i - 0.4 + width * (j + 0.5))
            y.append(s["mean"])
            lo.append(s["mean"] - s["ci95"][0])
            hi.append(s["ci95"][1] - s["mean"])
        ax.bar(x, y, width, yerr=[lo, hi], capsize=2, label=n)
    ax.set_xticks(range(len(fams)), fams)
    ax.set_yscale("log")
    ax.set_ylabel("3D RMS path error [m]")
    ax.set_title("per path family: mean and 95 % interval")
    ax.legend(fontsize=8, ncol=min(4, len(names)))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
