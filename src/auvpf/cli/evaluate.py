"""``auvpf evaluate --policy PATH|pid --scenario paper|part2|FILE --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from auvpf.cli.common import (
    add_scenario_arguments,
    add_trajectory_argument,
    compare_and_report,
    scenario_from_args,
)
from auvpf.evaluation.comparison import fit_pid, resolve_policy

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf evaluate``."""
    from auvpf.cli.common import COMPARISON_FILES
    from auvpf.control.pid import PID_VARIANTS
    from auvpf.storage import NAME_PATTERN, check_name, check_output

    check_output(args.out, args.overwrite, writes=COMPARISON_FILES)  # before computing
    if args.name:
        name = check_name(args.name, "--name")  # a folder of the output: runs/<name>/
    elif args.policy in PID_VARIANTS:
        name = args.policy
    elif args.policy.startswith("pid:"):
        name = "pid"
    else:
        stem = Path(args.policy).stem
        name = stem if NAME_PATTERN.fullmatch(stem) else "policy"
    scenario = scenario_from_args(args)
    policy = fit_pid(resolve_policy(args.policy), scenario)
    return compare_and_report({name: policy}, scenario, args, "evaluate")


def register(subparsers: Any) -> None:
    """Add the ``evaluate`` sub-command."""
    p = subparsers.add_parser(
        "evaluate", help="evaluate one controller (trajectories, metrics.json, figures)",
        description="Run a controller on a scenario and write the trajectories (CSV), "
                    "metrics.json, Figs. 7-10 and report.md.",
    )  # fmt: skip
    p.add_argument("--policy", required=True, metavar="PATH|pid",
                   help="a saved policy, 'pid' (tuned defaults) or 'pid:GAINS.json'")  # fmt: skip
    p.add_argument("--name", default=None, help="the controller's name in the outputs")
    add_scenario_arguments(p)
    add_trajectory_argument(p)
    p.set_defaults(func=run)
