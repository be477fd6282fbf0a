"""``auvpf compare NAME=PATH|pid ... --scenario paper|part2|FILE --out DIR``."""

from __future__ import annotations

import argparse
import shlex
import sys
from typing import Any

from auvpf.evaluation.comparison import parse_named_policy, resolve_controller, run_comparison
from auvpf.evaluation.scenarios import PART2_SEED_START, make_scenario, parse_current

__all__ = [
    "add_scenario_arguments",
    "add_trajectory_argument",
    "register",
    "run",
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
    p.add_argument("--max-time", type=_max_time, default=3000.0, metavar="SECONDS",
                   help="time limit of a run (default 3000 s)")  # fmt: skip
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an existing non-empty folder, replacing only this "
                        "command's files")  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="skip Figs. 7-10")


def _max_time(text: str) -> float:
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
                         current=parse_current(args.current), max_time_s=args.max_time)  # fmt: skip


def _log(msg: str) -> None:
    print(msg, file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf compare``."""
    from auvpf.storage import check_output

    check_output(args.out, args.overwrite)  # before any computing
    pairs = [parse_named_policy(t) for t in args.controllers]
    names = [n for n, _ in pairs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"controller name {dup[0]!r} is given twice")
    scenario = scenario_from_args(args)
    controllers = {name: resolve_controller(spec) for name, spec in pairs}
    metrics = run_comparison(controllers, scenario, args.out, overwrite=args.overwrite,
                             figures=not args.no_figures, command=invoked_command(),
                             log=_log, save_trajectories=args.save_trajectories)  # fmt: skip
    _print_summary(metrics, args.out)
    from auvpf.evaluation.checks import report_non_finite

    return report_non_finite(metrics, "compare")


def add_trajectory_argument(p: argparse.ArgumentParser) -> None:
    """``--save-trajectories`` (shared by ``evaluate`` and ``compare``)."""
    p.add_argument("--save-trajectories", action="store_true",
                   help="write every run's trajectory.csv (default: only the runs the "
                        "figures draw)")  # fmt: skip


def invoked_command() -> str:
    """This process's ``auvpf ...`` command line, shell-quoted (recorded in outputs)."""
    return "auvpf " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _print_summary(metrics: dict[str, Any], out: str) -> None:
    for name, m in metrics["controllers"].items():
        rms = m.get("path_error_rms_m")
        t = m.get("completion_time_s")
        print(f"{name}: completed={m['completed']} path error RMS="
              f"{'n/a' if rms is None else f'{rms:.3f} m'} completion time="
              f"{'n/a' if t is None else f'{t:.1f} s'}")  # fmt: skip
    print(f"wrote {out}/metrics.json, {out}/report.md")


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
