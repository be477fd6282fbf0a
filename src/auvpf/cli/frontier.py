"""``auvpf frontier --scenario suite:families-val --out DIR [--points METRICS] [BASE=SPEC ...]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]

DEFAULT_BASES = ("pid", "pid-slow")


def _speeds(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speeds {text!r}: expected numbers in m/s, "
                                         "e.g. 0.5,0.7,1.0") from None  # fmt: skip
    if len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"--speeds {text!r}: a speed appears twice")
    return vals


def _points(path: str, scenario: Any) -> dict[str, dict[str, Any]]:
    """The controllers' runs of an earlier ``compare`` on the same scenario."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        name = doc["scenario"]["name"]
        ctrl = doc["controllers"]
    except FileNotFoundError:
        raise FileNotFoundError(f"--points {p}: no such file") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--points {p}: not a metrics.json of auvpf compare ({exc})") from None
    if name != scenario.name:
        raise ValueError(f"--points {p}: scenario = {name!r}, but the frontier runs on "
                         f"{scenario.name!r} (the points must be on the same paths)")  # fmt: skip
    return {n: e.get("runs") or {} for n, e in ctrl.items() if isinstance(e, dict)}


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf frontier``."""
    from auvpf.cli.common import log, scenario_from_args
    from auvpf.evaluation.comparison import parse_named_policy, resolve_policy
    from auvpf.evaluation.frontier import (
        DEFAULT_SPEEDS,
        frontier_verdicts,
        run_frontier,
        with_desired_speed,
    )
    from auvpf.storage import check_output, invoked_command, staged_output

    check_output(args.out, args.overwrite)  # before any computing
    scenario = scenario_from_args(args)
    speeds = args.speeds or DEFAULT_SPEEDS
    for v in speeds:
        with_desired_speed(scenario, v)  # refuses a speed out of range before running
    pairs = [parse_named_policy(t) for t in (args.base or DEFAULT_BASES)]
    names = [n for n, _ in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"base controllers {names}: a name is given twice")
    points: dict[str, dict[str, Any]] = {}
    for path in args.points or ():
        for n, runs in _points(path, scenario).items():
            if n not in names:
                points.setdefault(n, runs)
    bases = {n: resolve_policy(spec) for n, spec in pairs}
    rows, curves = run_frontier(bases, scenario, speeds, log=log)
    families = scenario.run_families()
    family_of = {r: (f or scenario.name) for (r, _, _), f in
                 zip(scenario.runs, families, strict=True)}  # fmt: skip
    verdicts = frontier_verdicts(rows, points, family_of) if points else {}
    from auvpf.evaluation.frontier import write_frontier

    meta = {"scenario": scenario.describe(), "command": invoked_command(),
            "bases": dict(pairs), "speeds": list(speeds),
            "points": [str(p) for p in args.points or ()],
            "definitions": "docs/evaluation.md (Path families)"}  # fmt: skip
    with staged_output(args.out, args.overwrite) as tmp:
        write_frontier(tmp, rows, curves, verdicts, meta)
    for fam, per in verdicts.items():
        for n, v in per.items():
            d = v["rms_minus_matched_m"]
            word = "beats" if v["beats_frontier"] else ("loses to" if v["loses_to_frontier"]
                                                         else "is level with")  # fmt: skip
            print(f"{fam} {n}: {word} the frontier ({v['matched']['base']} at "
                  f"u_d = {v['matched']['u_d']:g} m/s): RMS {d['mean']:+.3f} m "
                  f"[{d['ci95'][0]:+.3f}, {d['ci95'][1]:+.3f}]")  # fmt: skip
    print(f"wrote {args.out}/frontier.csv.gz, frontier.json, frontier.png")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``frontier`` sub-command."""
    from auvpf.cli.common import MAX_RUNS, add_run_arguments, int_range

    p = subparsers.add_parser(
        "frontier",
        help="the PID's accuracy-time frontier per path family, and who lies below it",
        description="Run the base controllers (default: pid, pid-slow) at each desired speed "
        "of a sweep on a scenario (a family suite: suite:families-val), and hold the "
        "controllers of an earlier 'auvpf compare' on the same scenario (--points) against "
        "that frontier per family with paired intervals; writes frontier.csv.gz, "
        "frontier.json and frontier.png (docs/evaluation.md, Path families).",
    )
    p.add_argument("base", nargs="*", metavar="NAME=SPEC|pid",
                   help=f"a base controller swept over the speeds (default: "
                        f"{', '.join(DEFAULT_BASES)})")  # fmt: skip
    p.add_argument("--scenario", default="suite:families-val", metavar="SUITE|FILE",
                   help="the scenario (default suite:families-val)")  # fmt: skip
    p.add_argument("--seeds", type=int_range(1, MAX_RUNS, "runs"), default=None, metavar="N",
                   help="paths per family (default: every path of the suite)")  # fmt: skip
    p.add_argument("--speeds", type=_speeds, default=None, metavar="V1,V2,...",
                   help="desired speeds [m/s] (default 0.5,0.7,0.85,1.0,1.2,1.5)")  # fmt: skip
    p.add_argument("--points", action="append", metavar="METRICS_JSON",
                   help="an 'auvpf compare' metrics.json on the same scenario: its "
                        "controllers are held against the frontier; repeat for more")  # fmt: skip
    add_run_arguments(p)
    from auvpf.evaluation.scenarios import PART2_SEED_START

    p.set_defaults(func=run, seed_start=PART2_SEED_START)  # a file's seeded runs: part2's
