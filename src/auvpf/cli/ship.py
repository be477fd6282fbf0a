"""``auvpf ship NAME RUN... [--snapshots] [--out-dir DIR]``: ship one trained policy.

The rule and its scoring are :mod:`auvpf.training.ship`'s; this module reads
the options and records the command line.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from auvpf.training import ship

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf ship``."""
    from auvpf.evaluation.scenarios import parse_current
    from auvpf.storage import invoked_command

    items = [f"{k}=null" if v.strip().lower() == "none" else f"{k}={v}"
             for k, _, v in (i.partition("=") for i in args.guidance_change or [])]  # fmt: skip
    change = ship.parse_guidance_change(items)  # checked before scoring
    # a number is stored as the float it is (``guidance_gain=5`` is 5.0, as in a config)
    change = {k: float(v) if type(v) is int else v for k, v in change.items()}
    _check_runs(args.runs)
    _check_out_dir(Path(args.out_dir))
    ship.ship_policy(
        args.name,
        args.runs,
        args.out_dir,
        validation=args.validation,
        scenario=args.scenario,
        max_time=args.max_time,
        snapshots=args.snapshots,
        from_checkpoint=args.from_checkpoint,
        command=invoked_command(),
        overwrite=args.overwrite,
        guidance_change=change,
        current=parse_current(args.current),
    )
    return 0


def _check_runs(runs: list[str]) -> None:
    """Each run once: a folder given twice (or by a symlink alias, or a seed folder of a
    run also given whole) would count one seed as several candidates."""
    seen: list[tuple[Path, str]] = []
    for text in runs:
        real = Path(text).resolve()
        for other, given in seen:
            if real == other or other in real.parents or real in other.parents:
                raise ValueError(
                    f"run {text}: appears twice (it is {given}, or holds it or lies in it); "
                    "give each run once: a multi-seed folder counts each of its seeds"
                )
        seen.append((real, text))


def _check_out_dir(out_dir: Path) -> None:
    """``--out-dir`` can take the shipped files: a folder (or one that can be made) where
    a file can be created; checked before any scoring."""
    from auvpf.storage import OutputError, check_output

    try:
        check_output(out_dir, overwrite=True)
    except OutputError as exc:
        raise OutputError(str(exc).replace("output ", "--out-dir ", 1)) from None


def register(subparsers: Any) -> None:
    """Add the ``ship`` sub-command."""
    from auvpf.cli.common import MAX_RUNS, int_range, parse_max_time, plain_text

    default_dir = Path(__file__).resolve().parent.parent / "data" / "policies"
    p = subparsers.add_parser(
        "ship", help="choose the median seed on Part II validation paths and ship its policy",
        description=plain_text(ship.__doc__.split("\n\n")[1]) if ship.__doc__ else None,
    )  # fmt: skip
    p.add_argument(
        "name", help="shipped name, e.g. td3-paper (a plain name: letters, digits, '.', '_', '-')"
    )
    p.add_argument("runs", nargs="+", help="run folders (a multi-seed folder counts each seed)")
    p.add_argument("--validation", type=int_range(1, MAX_RUNS, "paths"), default=None,
                   metavar="N",
                   help="number of validation paths (default: 20 Part II paths, or the "
                        "whole suite)")  # fmt: skip
    p.add_argument("--scenario", default="part2", metavar="part2|suite:val|suite:families-val",
                   help="validation paths: Part II random paths from reset seed 500 "
                        "(default), the validation suite's multi-leg paths, or the path "
                        "families' validation suite (scored per family, each weighted "
                        "equally; --validation is then paths per family)")  # fmt: skip
    p.add_argument("--max-time", type=parse_max_time, default=3000.0, metavar="SECONDS",
                   help="time limit of each validation run (default 3000 s)")  # fmt: skip
    p.add_argument("--current", default=None, metavar="VX,VY,VZ",
                   help="score every candidate in this constant current in the earth frame "
                        "[m/s] (a controller chosen for currents)")  # fmt: skip
    p.add_argument("--out-dir", default=str(default_dir),
                   help="where the shipped policies live (default: the package's)")  # fmt: skip
    p.add_argument("--snapshots", action="store_true",
                   help="choose each seed's best snapshot or final policy first (the recipe's "
                        "rule; docs/agents.md)")  # fmt: skip
    p.add_argument(
        "--from-checkpoint",
        action="store_true",
        help="use each seed's latest checkpoint (a run stopped before its end)",
    )
    p.add_argument("--guidance-change", action="append", metavar="FIELD=VALUE",
                   help="score every candidate and ship the chosen one with this guidance "
                        "setting, without retraining (repeatable; "
                        f"{', '.join(ship.GUIDANCE_FIELDS)}; "
                        "e.g. waypoint_switching=passing)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing shipped policy NAME.json / NAME.npz")  # fmt: skip
    p.set_defaults(func=run)
