"""Options and output helpers shared by several commands (``evaluate``, ``compare``, ...)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from auvpf.evaluation.scenarios import PART2_SEED_START, make_scenario, parse_current

__all__ = [
    "add_scenario_arguments",
    "add_trajectory_argument",
    "add_vehicle_argument",
    "compare_and_report",
    "log",
    "parse_max_time",
    "print_summary",
    "scenario_from_args",
]


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The scenario and output options shared by ``evaluate`` and ``compare``."""
    p.add_argument("--scenario", required=True, metavar="paper|part2|FILE",
                   help="the paper's test path, seeded Part II random paths, or a path file "
                        "(CSV x,y,z / YAML / JSON, start point first)")  # fmt: skip
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="number of runs (part2: default 10; a FILE: default 1)")  # fmt: skip
    p.add_argument("--seed-start", type=int, default=PART2_SEED_START, metavar="S",
                   help=f"first reset seed of the runs (default {PART2_SEED_START}; "
                        "the PID was tuned on seeds below 1000)")  # fmt: skip
    p.add_argument("--current", default=None, metavar="VX,VY,VZ",
                   help="constant ocean current in the earth frame [m/s]")  # fmt: skip
    p.add_argument("--max-time", type=parse_max_time, default=3000.0, metavar="SECONDS",
                   help="time limit of a run (default 3000 s)")  # fmt: skip
    add_vehicle_argument(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an existing non-empty folder, replacing only this "
                        "command's files")  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="skip Figs. 7-10")


def add_vehicle_argument(p: argparse.ArgumentParser) -> None:
    """``--vehicle NAME|FILE`` (``simulate``, ``evaluate``, ``compare``, ``tune-pid``)."""
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="the vehicle: a shipped name or a parameter TOML (default "
                        "remus100); the PID takes its limits, a policy trained for other "
                        "limits is refused")  # fmt: skip


def parse_max_time(text: str) -> float:
    """``--max-time``: a number of seconds, at least one control step (0.1 s)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (value >= 0.1 and value < 1e9):  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"{text!r}: must be at least 0.1 s (one control step) and finite"
        )
    return value


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~auvpf.evaluation.scenarios.Scenario` the options describe."""
    return make_scenario(args.scenario, seeds=args.seeds, seed_start=args.seed_start,
                         current=parse_current(args.current), max_time_s=args.max_time,
                         vehicle=args.vehicle)  # fmt: skip


def log(msg: str) -> None:
    """A progress line on stderr (stdout carries the results)."""
    print(msg, file=sys.stderr)


def add_trajectory_argument(p: argparse.ArgumentParser) -> None:
    """``--save-trajectories`` (shared by ``evaluate`` and ``compare``)."""
    p.add_argument("--save-trajectories", action="store_true",
                   help="write every run's trajectory.csv (default: only the runs the "
                        "figures draw)")  # fmt: skip


def compare_and_report(controllers: dict[str, Any], scenario: Any,
                       args: argparse.Namespace, command: str) -> int:  # fmt: skip
    """``run_comparison`` with the options ``evaluate`` and ``compare`` share, the summary
    lines, and exit status 1 if a result is non-finite (``auvpf.evaluation.checks``)."""
    from auvpf.evaluation.checks import report_non_finite
    from auvpf.evaluation.comparison import run_comparison
    from auvpf.storage import invoked_command

    metrics = run_comparison(controllers, scenario, args.out, overwrite=args.overwrite,
                             figures=not args.no_figures, command=invoked_command(),
                             log=log, save_trajectories=args.save_trajectories)  # fmt: skip
    print_summary(metrics, args.out)
    return report_non_finite(metrics, command)


def print_summary(metrics: dict[str, Any], out: str) -> None:
    """One line per controller of ``metrics.json``, then where the outputs are."""
    for name, m in metrics["controllers"].items():
        rms = m.get("path_error_rms_m")
        t = m.get("completion_time_s")
        print(f"{name}: completed={m['completed']} path error RMS="
              f"{'n/a' if rms is None else f'{rms:.3f} m'} completion time="
              f"{'n/a' if t is None else f'{t:.1f} s'}")  # fmt: skip
    print(f"wrote {out}/metrics.json, {out}/report.md")
