"""``auvpf tune-pid [--seed N] [--paths N] [--vehicle FILE] [--out FILE]``: tune the PID's gains.

The procedure is :mod:`auvpf.control.tuning`'s (seeded random search, then a
pattern search, on Part II random paths); the runs are
:func:`auvpf.evaluation.pid_cost.evaluate_gains`'. The result (JSON, loadable
by ``--policy pid:FILE``) goes to stdout and, with ``--out``, to a file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf tune-pid``."""
    import functools

    from auvpf.cli.common import log
    from auvpf.control.tuning import tune_pid
    from auvpf.evaluation.pid_cost import evaluate_gains
    from auvpf.storage import atomic_write

    evaluate = functools.partial(evaluate_gains, vehicle=args.vehicle or "remus100")
    res = tune_pid(evaluate, seed=args.seed, n_paths=args.paths, n_random=args.random,
                   rounds=args.rounds, max_time_s=args.max_time, log=log)  # fmt: skip
    if args.vehicle:
        res.settings["vehicle"] = str(args.vehicle)
    text = json.dumps(res.to_dict(), indent=2)
    if args.out:
        atomic_write(args.out, text + "\n")
    print(text)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``tune-pid`` sub-command."""
    from auvpf.control import tuning

    p = subparsers.add_parser(
        "tune-pid",
        help="tune the PID baseline's gains on Part II random paths (seeded, reproducible)",
        description=tuning.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random search (default 0)")
    p.add_argument("--paths", type=int, default=16, help="Part II paths, seeds 0..N-1 (default 16)")
    p.add_argument("--random", type=int, default=48, help="random candidates (default 48)")
    p.add_argument("--rounds", type=int, default=24, help="pattern-search rounds (default 24)")
    p.add_argument("--max-time", type=float, default=900.0, help="run time limit [s]")
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="the vehicle (a shipped name or a parameter TOML; default remus100): "
                        "the PID takes its torque limits")  # fmt: skip
    p.add_argument("--out", type=Path, help="write the result as JSON here")
    p.set_defaults(func=run)
