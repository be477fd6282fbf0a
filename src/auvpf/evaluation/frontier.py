"""The accuracy–time frontier: the PID's path error against its completion time, per
path family, as its desired speed is swept (docs/evaluation.md, *Path families*).

A slower vehicle follows a path more closely, so a controller that is more accurate
than ``pid`` only because it is slower has not beaten the PID: ``pid`` given that
speed would be as good. :func:`run_frontier` runs the base controllers (``pid`` and
``pid-slow`` by default) at each desired speed of a sweep on a scenario (a family
suite: each run's start sets ``u_d``), and :func:`frontier_verdicts` holds another
controller's runs against it, family by family:

    the **matched PID** of a controller on a family is the most accurate base
    configuration (base × speed) whose mean completion time there is at most the
    controller's and which completes at least as many of the family's runs; the
    controller **beats the frontier** on the family where its paired RMS difference
    against the matched PID (same paths, each path's mean over a group's members) has
    a 95 % bootstrap interval wholly below zero, and **loses** where it lies wholly above.

Where no base configuration is as fast, the fastest one is the match (marked
``faster_than_frontier``). The sweep's rows go into ``frontier.csv.gz`` (one row per run),
its per-family means into ``frontier.json`` with the verdicts, and ``frontier.png``
draws one panel per family: each base's curve, and every other controller as a point.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.evaluation.families import path_of
from auvpf.evaluation.stats import bootstrap_ci

__all__ = ["DEFAULT_SPEEDS", "frontier_verdicts", "run_frontier", "with_desired_speed"]

#: desired speeds of the default sweep [m/s] (the REMUS 100 cruises at 1-1.5 m/s)
DEFAULT_SPEEDS = (0.5, 0.7, 0.85, 1.0, 1.2, 1.5)
_COLUMNS = ("base", "u_d", "family", "run", "seed", "completed", "path_error_rms_m",
            "completion_time_s", "chattering_index")  # fmt: skip


def with_desired_speed(scenario: Any, u_d: float) -> Any:
    """``scenario`` with every run started at desired speed ``u_d`` [m/s] (its other start
    values kept; the parts of a family suite each so)."""
    from auvpf.tasks.config import DESIRED_SPEED_RANGE

    lo, hi = DESIRED_SPEED_RANGE
    if not (math.isfinite(u_d) and lo < u_d <= hi):
        raise ValueError(f"desired speed {u_d!r} m/s must be in ({lo:g}, {hi:g}] m/s")
    runs = tuple((r, s, {**(opt or {}), "u_d": float(u_d)}) for r, s, opt in scenario.runs)
    parts = tuple(with_desired_speed(p, u_d) for p in scenario.parts)
    return dataclasses.replace(scenario, runs=runs, parts=parts)


def _family_means(rows: list[dict[str, Any]]) -> dict[str, Any]:
    rms = [r["path_error_rms_m"] for r in rows if _finite(r["path_error_rms_m"])]
    times = [r["completion_time_s"] for r in rows if r["completed"]]
    return {
        "runs": len(rows),
        "completed": sum(1 for r in rows if r["completed"]),
        "rms_m": float(np.mean(rms)) if rms else None,
        "completion_time_s": float(np.mean(times)) if times else None,
    }


def _finite(v: Any) -> bool:
    return v is not None and isinstance(v, int | float) and math.isfinite(v)


def run_frontier(
    bases: Mapping[str, Any],
    scenario: Any,
    speeds: Sequence[float] = DEFAULT_SPEEDS,
    *,
    log: Any = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every base controller at every desired speed on every run of ``scenario``.

    Returns ``(rows, curves)``: one row per run (:data:`_COLUMNS`), and
    ``curves[family][base]`` = the list of ``{u_d, runs, completed, rms_m,
    completion_time_s}`` in the order of ``speeds``.
    """
    from auvpf.evaluation.engine import run_policies

    if not bases:
        raise ValueError("the frontier needs at least one base controller")
    say = log or (lambda _msg: None)
    names = list(bases)
    rows: list[dict[str, Any]] = []
    families = scenario.run_families()
    for u_d in speeds:
        sc = with_desired_speed(scenario, float(u_d))
        results = run_policies(sc, [bases[n] for n in names], spectral=False, log=log)
        for name, lanes in zip(names, results, strict=True):
            for (run, seed, _), fam, lane in zip(sc.runs, families, lanes, strict=True):
                m = lane.metrics
                rows.append({"base": name, "u_d": float(u_d), "family": fam or sc.name,
                             "run": run, "seed": seed, "completed": bool(m["completed"]),
                             "path_error_rms_m": m["path_error_rms_m"],
                             "completion_time_s": m["completion_time_s"],
                             "chattering_index": m["chattering_index"]})  # fmt: skip
        say(f"frontier: u_d = {u_d:g} m/s done")
    curves: dict[str, Any] = {}
    for fam in dict.fromkeys(r["family"] for r in rows):
        curves[fam] = {}
        for name in names:
            curves[fam][name] = [
                {"u_d": float(u_d), **_family_means([r for r in rows if r["family"] == fam
                                                     and r["base"] == name
                                                     and r["u_d"] == float(u_d)])}
                for u_d in speeds
            ]  # fmt: skip
    return rows, curves


def frontier_verdicts(
    rows: Sequence[Mapping[str, Any]],
    controllers: Mapping[str, Mapping[str, Mapping[str, Any]]],
    family_of: Mapping[str, str],
) -> dict[str, Any]:
    """``verdicts[family][controller]``: the matched PID (module docstring), the paired RMS
    difference against it and whether the controller beats or loses to the frontier.

    ``controllers`` maps a name to its runs (``metrics.json``'s ``controllers[name]
    ["runs"]``); ``family_of`` maps a path (:func:`~auvpf.evaluation.families.path_of`)
    to its family.
    """
    configs: dict[tuple[str, str, float], dict[str, float]] = {}
    for r in rows:
        if _finite(r["path_error_rms_m"]):
            configs.setdefault((r["family"], r["base"], r["u_d"]), {})[r["run"]] = float(
                r["path_error_rms_m"]
            )
    out: dict[str, Any] = {}
    for fam in dict.fromkeys(r["family"] for r in rows):
        out[fam] = {}
        means = {}
        for f, base, u_d in configs:
            if f != fam:
                continue
            rr = [r for r in rows if r["family"] == fam and r["base"] == base and r["u_d"] == u_d]
            means[(base, u_d)] = _family_means(rr)
        for name, runs in controllers.items():
            mine: dict[str, list[float]] = {}
            times, done = [], 0
            for run_id, m in runs.items():
                p = path_of(run_id)
                if family_of.get(p) != fam:
                    continue
                if _finite(m.get("path_error_rms_m")):
                    mine.setdefault(p, []).append(float(m["path_error_rms_m"]))
                if m.get("completed"):
                    done += 1
                    times.append(float(m["completion_time_s"]))
            if not mine:
                continue
            total = sum(1 for r in runs if family_of.get(path_of(r)) == fam)
            t_ctrl = float(np.mean(times)) if times else math.inf
            ok = [(k, v) for k, v in means.items() if v["rms_m"] is not None
                  and v["completion_time_s"] is not None and v["completion_time_s"] <= t_ctrl
                  and v["completed"] * total >= done * v["runs"]]  # fmt: skip
            faster = not ok
            if faster:  # nothing in the sweep is as fast: the fastest configuration
                ok = sorted(((k, v) for k, v in means.items() if v["completion_time_s"]),
                            key=lambda kv: kv[1]["completion_time_s"])[:1]  # fmt: skip
            if not ok:
                continue
            (base, u_d), v = min(ok, key=lambda kv: kv[1]["rms_m"])
            ref = configs[(fam, base, u_d)]
            common = sorted(set(mine) & set(ref))
            diff = np.array([np.mean(mine[p]) - ref[p] for p in common])
            lo, hi = bootstrap_ci(diff, np.mean) if diff.size else (math.nan, math.nan)
            out[fam][name] = {
                "matched": {"base": base, "u_d": u_d, **v},
                "faster_than_frontier": faster,
                "rms_m": float(np.mean([np.mean(x) for x in mine.values()])),
                "completion_time_s": t_ctrl if math.isfinite(t_ctrl) else None,
                "rms_minus_matched_m": {"mean": float(diff.mean()) if diff.size else None,
                                        "ci95": [lo, hi], "n": int(diff.size)},
                "beats_frontier": bool(diff.size and hi < 0),
                "loses_to_frontier": bool(diff.size and lo > 0),
            }  # fmt: skip
    return out


def write_rows(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """The sweep's rows as a gzip-compressed CSV (the same rows, the same bytes)."""
    from auvpf.storage import write_csv_gz

    write_csv_gz(path, _COLUMNS, rows)


def draw_frontier(curves: Mapping[str, Any], verdicts: Mapping[str, Any], path: Path) -> Path:
    """One panel per family: each base's RMS against its completion time over the sweep,
    and every other controller as a point (filled where it beats the frontier)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fams = list(curves)
    cols = min(3, len(fams))
    nrows = math.ceil(len(fams) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.4 * nrows), squeeze=False)
    for ax, fam in zip(axes.flat, fams, strict=False):
        for base, pts in curves[fam].items():
            good = [p for p in pts if p["rms_m"] is not None and p["completion_time_s"]]
            ax.plot([p["completion_time_s"] for p in good], [p["rms_m"] for p in good],
                    "o-", ms=3, label=base)  # fmt: skip
            for p in good:
                ax.annotate(f"{p['u_d']:g}", (p["completion_time_s"], p["rms_m"]), fontsize=6)
        for name, v in (verdicts.get(fam) or {}).items():
            if v["completion_time_s"] is None:
                continue
            ax.plot(v["completion_time_s"], v["rms_m"], "D" if v["beats_frontier"] else "x",
                    ms=5, label=name)  # fmt: skip
        ax.set_yscale("log")
        ax.set_title(fam)
        ax.set_xlabel("completion time [s]")
        ax.set_ylabel("3D RMS [m]")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(fams) :]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=7)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_frontier(
    out: Path,
    rows: Sequence[Mapping[str, Any]],
    curves: Mapping[str, Any],
    verdicts: Mapping[str, Any],
    meta: Mapping[str, Any],
) -> None:
    """``frontier.csv.gz``, ``frontier.json`` and ``frontier.png`` into the folder ``out``."""
    from auvpf.evaluation.comparison import _json_safe

    write_rows(rows, out / "frontier.csv.gz")
    doc = _json_safe({**meta, "curves": curves, "verdicts": verdicts})
    (out / "frontier.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    draw_frontier(curves, verdicts, out / "frontier.png")
