"""``auvpf robustness --policy NAME=SPEC [...] --out DIR [--levels ...] [--scenario ...]``."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register", "run"]

DEFAULT_SCENARIOS = ("paper", "part2", "suite:val")


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf robustness``."""
    from auvpf.cli.common import log
    from auvpf.evaluation.comparison import parse_named_policy, resolve_policy
    from auvpf.evaluation.obstacle_scenarios import add_obstacles
    from auvpf.evaluation.robustness import parse_levels, run_robustness, suite_scenarios
    from auvpf.storage import check_output, invoked_command

    check_output(args.out, args.overwrite)  # before any computing
    if not args.policy:
        raise ValueError("--policy: give at least one controller (NAME=SPEC or pid)")
    pairs = [parse_named_policy(t) for t in args.policy]
    names = [n for n, _ in pairs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"--policy: controller name {dup[0]!r} is given twice")
    sweeps = parse_levels(args.levels)
    scenarios = suite_scenarios(args.scenario or DEFAULT_SCENARIOS, args.paths, args.max_time)
    scenarios = [add_obstacles(sc, args.obstacles) for sc in scenarios]
    controllers = {name: resolve_policy(spec) for name, spec in pairs}
    result = run_robustness(controllers, scenarios, sweeps, args.out, overwrite=args.overwrite,
                            command=invoked_command(), log=log,
                            precision=args.precision)  # fmt: skip
    for r in result["rows"]:
        if r["scenario"] == "all":
            print(f"{r['sweep']}={r['level']:g} {r['controller']}: completed "
                  f"{r['completed']}/{r['runs']}, path-error RMS mean "
                  f"{r['path_error_rms_mean_m']:.3f} m")  # fmt: skip
    print(f"wrote {args.out}/robustness.csv, {args.out}/robustness.md, {args.out}/figures/")
    return 0


def _paths(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number of paths: {text!r}") from None
    from auvpf.cli.common import MAX_RUNS

    if not 1 <= n <= MAX_RUNS:
        raise argparse.ArgumentTypeError(f"{text!r}: must be from 1 to {MAX_RUNS}")
    return n


def register(subparsers: Any) -> None:
    """Add the ``robustness`` sub-command."""
    from auvpf.cli.common import add_obstacles_argument, add_precision_argument, parse_max_time

    p = subparsers.add_parser(
        "robustness",
        help="sweep currents, sensor noise, model mismatch and actuator lag over levels",
        description="Run controllers on a path suite once per level of each disturbance "
        "(rollout engine) and write robustness.csv, runs.csv, robustness.md and figures of "
        "completion rate and path-error RMS against the level (docs/robustness.md).",
    )
    p.add_argument("--policy", action="append", metavar="NAME=SPEC",
                   help="a controller: NAME=<shipped name|policy file|run folder|pid>, or "
                        "a bare 'pid'; repeat for more")  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--levels", action="append", metavar="SWEEP[=L1,L2,...]",
                   help="a sweep (current, noise, mismatch, lag, combined) and its levels; "
                        "repeat for more (default: every sweep at its default levels)")  # fmt: skip
    p.add_argument("--scenario", action="append", metavar="paper|part2|suite:val|suite:test",
                   help="a scenario of the path suite; repeat for more "
                        f"(default: {', '.join(DEFAULT_SCENARIOS)})")  # fmt: skip
    p.add_argument(
        "--paths",
        type=_paths,
        default=10,
        metavar="N",
        help="runs per scenario (paper: disturbance seeds 0..N-1; default 10)",
    )
    p.add_argument(
        "--max-time",
        type=parse_max_time,
        default=3000.0,
        metavar="SECONDS",
        help="time limit of a run (default 3000 s)",
    )
    p.add_argument("--overwrite", action="store_true",
                   help="write into an existing non-empty folder, replacing only this "
                        "command's files")  # fmt: skip
    add_precision_argument(p)
    add_obstacles_argument(p)
    p.set_defaults(func=run)
