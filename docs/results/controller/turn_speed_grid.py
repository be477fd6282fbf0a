"""Choose the LOS + PID's speed schedule for turns on validation data (``pid-slow``).

::

    python docs/results/controller/turn_speed_grid.py [--paths 50] [--out grid.md]

Runs the PID (the tuned gains) on the first ``--paths`` ``suite:val`` paths with every
schedule of the grid (``TaskConfig.turn_speed`` f, ``turn_angle`` χ_0 and ``turn_preview``
D; docs/model.md, *Slowing for turns*) and without one, and prints one row each: the
completion, the mean 3D RMS with its 95 % bootstrap interval over the paths, and the mean
completion time.

The rule, fixed before the grid was run: among the schedules that complete every path
and whose mean completion time is at most 1.10 × the unscheduled PID's on the same
paths, the one with the lowest mean RMS is chosen (ties: the larger f, then the smaller
D, then the larger χ_0, i.e. the gentler schedule). No test scenario is read.
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

#: the grid: fraction of u_d in a full turn, the angle of a full turn [rad], the preview [m]
GRID_F = (0.5, 0.6, 0.7, 0.8)
GRID_ANGLE = (0.5, 1.0)
GRID_PREVIEW = (0.0, 20.0, 40.0)
#: condition (v) of round 7: the time bound against the unscheduled PID
TIME_BOUND = 1.10


def choose(rows: list[dict], base_time: float) -> dict | None:
    """The rule of the module docstring over ``rows`` (dicts with ``f``, ``angle``,
    ``preview``, ``completed``, ``runs``, ``rms``, ``time``); None when none qualifies."""
    ok = [r for r in rows if r["completed"] == r["runs"] and r["time"] <= TIME_BOUND * base_time]
    if not ok:
        return None
    return min(ok, key=lambda r: (r["rms"], -r["f"], r["preview"], -r["angle"]))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--paths", type=int, default=50)
    ap.add_argument("--out", help="also write the table here (Markdown)")
    a = ap.parse_args(argv)
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario
    from auvpf.evaluation.stats import bootstrap_ci

    sc = make_scenario("suite:val", seeds=a.paths)
    schedules = [None, *itertools.product(GRID_F, GRID_ANGLE, GRID_PREVIEW)]
    pids = []
    for sch in schedules:
        pid = load_pid("pid")
        if sch is not None:
            f, angle, preview = sch
            pid.task_overrides = {"turn_speed": f, "turn_angle": angle, "turn_preview": preview}
        pids.append(pid)
    results = run_policies(sc, pids)
    rows = []
    for sch, res in zip(schedules, results, strict=True):
        rms = np.array([r.metrics["path_error_rms_m"] for r in res], float)
        t = np.array([r.metrics["completion_time_s"] for r in res], float)
        lo, hi = bootstrap_ci(rms)
        f, angle, preview = sch if sch is not None else (1.0, float("nan"), float("nan"))
        rows.append({"f": f, "angle": angle, "preview": preview, "runs": len(res),
                     "completed": sum(bool(r.metrics["completed"]) for r in res),
                     "rms": float(rms.mean()), "lo": lo, "hi": hi,
                     "time": float(np.nanmean(t))})  # fmt: skip
    base, grid = rows[0], rows[1:]
    best = choose(grid, base["time"])
    lines = [
        f"PID on {a.paths} suite:val paths; time bound {TIME_BOUND:g} x {base['time']:.1f} s",
        "",
        "| f | χ_0 [rad] | D [m] | completed | mean 3D RMS [m] [95 % CI] | mean time [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        label = ("none", "–", "–") if r is base else (f"{r['f']:g}", f"{r['angle']:g}",
                                                     f"{r['preview']:g}")  # fmt: skip
        mark = " **(chosen)**" if r is best else ""
        lines.append(f"| {' | '.join(label)} | {r['completed']}/{r['runs']} | {r['rms']:.3f} "
                     f"[{r['lo']:.3f}, {r['hi']:.3f}]{mark} | {r['time']:.1f} |")  # fmt: skip
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
