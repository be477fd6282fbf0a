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
    from auvpf.storage import atomic_write, check_file_output

    if args.out:  # before the search: it takes minutes
        check_file_output(args.out, args.overwrite, make_parent=False)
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
    from auvpf.cli.common import MAX_SEED, int_range, parse_max_time, plain_text
    from auvpf.control import tuning
    from auvpf.seeds import TUNING

    p = subparsers.add_parser(
        "tune-pid",
        help="tune the PID baseline's gains on Part II random paths (seeded, reproducible)",
        description=plain_text(tuning.__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seed", type=int_range(0, MAX_SEED), default=0,
                   help="seed of the random search (default 0)")  # fmt: skip
    p.add_argument(
        "--paths",
        type=int_range(1, len(TUNING), "the tuning seeds"),
        default=16,
        help=f"Part II paths, seeds 0..N-1, N <= {len(TUNING)} (default 16)",
    )
    p.add_argument("--random", type=int_range(0, 10_000), default=48,
                   help="random candidates, 0 to 10000 (default 48)")  # fmt: skip
    p.add_argument("--rounds", type=int_range(0, 1_000), default=24,
                   help="pattern-search rounds, 0 to 1000 (default 24)")  # fmt: skip
    p.add_argument("--max-time", type=parse_max_time, default=900.0,
                   help="run time limit [s] (default 900)")  # fmt: skip
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="the vehicle (a shipped name or a parameter TOML; default remus100): "
                        "the PID takes its torque limits")  # fmt: skip
    p.add_argument("--out", type=Path, help="write the result as JSON here")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=run)
