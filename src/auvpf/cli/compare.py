"""``auvpf compare NAME=PATH|pid ... --scenario paper|part2|FILE --out DIR``."""

from __future__ import annotations

import argparse
from typing import Any

from auvpf.cli.common import (
    add_scenario_arguments,
    add_trajectory_argument,
    compare_and_report,
    scenario_from_args,
)
from auvpf.evaluation.comparison import fit_pid, parse_named_policy, resolve_controller

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf compare``."""
    from auvpf.cli.common import COMPARISON_FILES
    from auvpf.storage import check_output

    check_output(args.out, args.overwrite, writes=COMPARISON_FILES)  # before computing
    pairs = [parse_named_policy(t) for t in args.controllers]
    names = [n for n, _ in pairs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"controller name {dup[0]!r} is given twice")
    scenario = scenario_from_args(args)
    controllers = {name: fit_pid(resolve_controller(spec), scenario) for name, spec in pairs}
    return compare_and_report(controllers, scenario, args, "compare")


def register(subparsers: Any) -> None:
    """Add the ``compare`` sub-command."""
    p = subparsers.add_parser(
        "compare", help="compare controllers on a scenario (metrics.json, report.md, figures)",
        description="Run several controllers on the same scenario and write metrics.json "
                    "(one entry per name), Figs. 7-10 and report.md with a metrics table.",
    )  # fmt: skip
    p.add_argument("controllers", nargs="+", metavar="NAME=PATH|pid",
                   help="a controller: a saved policy, 'pid' or 'pid:GAINS.json'; "
                        "PATH1,PATH2,... pools several policies (e.g. seeds) into one entry, "
                        "whose mean and interval are then across policies and runs")  # fmt: skip
    add_scenario_arguments(p)
    add_trajectory_argument(p)
    p.set_defaults(func=run)
