"""Choose the LOS + PID's speed schedule for turns on validation data (``pid-slow``).

::

    python docs/results/controller/turn_speed_grid.py [--paths 50] [--out grid.md]
    python docs/results/controller/turn_speed_grid.py --paths 50 --disturbed 50 [--out grid.md]

Runs the PID (the tuned gains) on the first ``--paths`` ``suite:val`` paths with every
schedule of the grid (``TaskConfig.turn_speed`` f, ``turn_angle`` χ_0 and ``turn_preview``
D; docs/model.md, *Slowing for turns*) and without one, and prints one row each: the
completion, the mean 3D RMS with its 95 % bootstrap interval over the paths, and the mean
completion time.

The rule, fixed before the grid was run: among the schedules that complete every path
and whose mean completion time is at most 1.10 × the unscheduled PID's on the same
paths, the one with the lowest mean RMS is chosen (ties: the larger f, then the smaller
D, then the larger χ_0, i.e. the gentler schedule). No test scenario is read.

With ``--disturbed N`` (round 8) the grid is widened to f = 0.3 and 0.4 (``GRID_F_WIDE``),
and every schedule also runs on the first N ``suite:val`` paths under a 0.5 m/s current
and under ``combined`` level 1 (``auvpf robustness``'s levels; 2N disturbed runs). The
rule, fixed before that grid was run: among the schedules that pass the rule above's two
nominal conditions *and* complete at least as many disturbed runs as the unscheduled PID
on the same runs, the lowest nominal mean RMS is chosen (the same ties); None when no
schedule qualifies. 10 disturbed paths (the disturbed validation of the learned rows) are
too few to tell schedules apart: a probe on them found 17 to 20 of 20 completions without a
trend in f or D.
"""

from __future__ import annotations

import argparse
import itertools
import sys

import numpy as np

#: the grid: fraction of u_d in a full turn, the angle of a full turn [rad], the preview [m]
GRID_F = (0.5, 0.6, 0.7, 0.8)
#: the widened grid of ``--disturbed``
GRID_F_WIDE = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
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


def choose_robust(rows: list[dict], base_time: float, base_disturbed: int) -> dict | None:
    """The ``--disturbed`` rule of the module docstring: :func:`choose` over the rows that
    complete at least ``base_disturbed`` disturbed runs (``disturbed_completed``)."""
    return choose([r for r in rows if r["disturbed_completed"] >= base_disturbed], base_time)


def _disturbed(pids: list, paths: int) -> tuple[list[list], list[str]]:
    """Every PID on the first ``paths`` ``suite:val`` paths under a 0.5 m/s current and
    under ``combined`` level 1 (``auvpf robustness``'s levels): the results per PID and the
    sweep of each run."""
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.robustness import expand_levels, suite_scenarios

    sc = suite_scenarios(["suite:val"], paths)[0]
    wide, levels, labels = expand_levels(sc, {"current": (0.5,), "combined": (1.0,)})
    return run_policies(wide, pids, levels=levels), [lab[0] for lab in labels]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--paths", type=int, default=50)
    ap.add_argument("--disturbed", type=int, default=0, metavar="N",
                    help="also run N suite:val paths under the current and the combined level, "
                    "on the widened grid, and choose by the disturbed rule")  # fmt: skip
    ap.add_argument("--out", help="also write the table here (Markdown)")
    a = ap.parse_args(argv)
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario
    from auvpf.evaluation.stats import bootstrap_ci

    sc = make_scenario("suite:val", seeds=a.paths)
    grid_f = GRID_F_WIDE if a.disturbed else GRID_F
    schedules = [None, *itertools.product(grid_f, GRID_ANGLE, GRID_PREVIEW)]
    pids = []
    for sch in schedules:
        pid = load_pid("pid")
        if sch is not None:
            f, angle, preview = sch
            pid.task_overrides = {"turn_speed": f, "turn_angle": angle, "turn_preview": preview}
        pids.append(pid)
    results = run_policies(sc, pids)
    dist, sweeps = _disturbed(pids, a.disturbed) if a.disturbed else ([None] * len(pids), [])
    rows = []
    for sch, res, dres in zip(schedules, results, dist, strict=True):
        rms = np.array([r.metrics["path_error_rms_m"] for r in res], float)
        t = np.array([r.metrics["completion_time_s"] for r in res], float)
        lo, hi = bootstrap_ci(rms)
        f, angle, preview = sch if sch is not None else (1.0, float("nan"), float("nan"))
        row = {"f": f, "angle": angle, "preview": preview, "runs": len(res),
               "completed": sum(bool(r.metrics["completed"]) for r in res),
               "rms": float(rms.mean()), "lo": lo, "hi": hi,
               "time": float(np.nanmean(t))}  # fmt: skip
        if dres is not None:
            for sweep in ("current", "combined"):
                pairs = zip(dres, sweeps, strict=True)
                ok = [r.metrics["completed"] for r, w in pairs if w == sweep]
                row[f"{sweep}_completed"] = sum(bool(v) for v in ok)
            row["disturbed_completed"] = row["current_completed"] + row["combined_completed"]
            row["disturbed_runs"] = len(dres)
        rows.append(row)
    base, grid = rows[0], rows[1:]
    if a.disturbed:
        best = choose_robust(grid, base["time"], base["disturbed_completed"])
        head = (f"PID on {a.paths} suite:val paths, and on {a.disturbed} of them under a "
                f"0.5 m/s current and combined level 1; time bound {TIME_BOUND:g} x "
                f"{base['time']:.1f} s; disturbed runs at least the unscheduled PID's "
                f"{base['disturbed_completed']}/{base['disturbed_runs']}")  # fmt: skip
        extra_h, extra_s = " current 0.5 | combined 1 |", "---|---|"
    else:
        best = choose(grid, base["time"])
        head = f"PID on {a.paths} suite:val paths; time bound {TIME_BOUND:g} x {base['time']:.1f} s"
        extra_h = extra_s = ""
    lines = [
        head,
        "",
        "| f | χ_0 [rad] | D [m] | completed | mean 3D RMS [m] [95 % CI] | mean time [s] |"
        + extra_h,
        f"|---|---|---|---|---|---|{extra_s}",
    ]
    for r in rows:
        label = ("none", "–", "–") if r is base else (f"{r['f']:g}", f"{r['angle']:g}",
                                                     f"{r['preview']:g}")  # fmt: skip
        mark = " **(chosen)**" if r is best else ""
        extra = ""
        if a.disturbed:
            n = a.disturbed
            extra = f" {r['current_completed']}/{n} | {r['combined_completed']}/{n} |"
        lines.append(f"| {' | '.join(label)} | {r['completed']}/{r['runs']} | {r['rms']:.3f} "
                     f"[{r['lo']:.3f}, {r['hi']:.3f}]{mark} | {r['time']:.1f} |"
                     + extra)  # fmt: skip
    if best is None:
        lines += ["", "No schedule meets the rule."]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
