"""``auvpf plot-training RUN_DIR ... --out DIR``: Fig. 6 from training run folders."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from auvpf.storage import staged_output

__all__ = ["register", "run"]


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf plot-training``."""
    from auvpf.cli.common import figure_formats
    from auvpf.plotting.training import (
        load_training_run,
        load_validation_run,
        save_training_figure,
        save_validation_figure,
    )

    if args.window < 1:
        raise ValueError(f"--window must be at least 1, got {args.window}")
    runs: dict[str, Any] = {}
    vals: dict[str, Any] = {}
    for item in args.runs:
        name, _, folder = item.rpartition("=") if "=" in item else ("", "", item)
        label = name or Path(folder.split(",")[0]).resolve().name
        if label in runs:
            raise ValueError(f"training run label {label!r} is given twice (use NAME=RUN_DIR)")
        runs[label] = load_training_run(folder)
        val = load_validation_run(folder)
        if val:
            vals[label] = val
    with staged_output(args.out, args.overwrite) as tmp:
        formats = figure_formats(args)
        paths = save_training_figure(runs, tmp, window=args.window, formats=formats)
        if vals:  # runs trained with train.validate_every: their validation curves too
            paths += save_validation_figure(vals, tmp, formats)
    print(f"wrote {', '.join(str(Path(args.out) / p.name) for p in paths)}")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``plot-training`` sub-command."""
    p = subparsers.add_parser(
        "plot-training", help="draw Fig. 6 (episode rewards per training part) from run folders",
        description="Draw episode rewards and their moving average per training part (Fig. 6). "
                    "A run folder holds episodes.csv or seed_<n>/episodes.csv (seeds shaded); "
                    "NAME=DIR1,DIR2,... pools the seeds of several run folders into one curve. "
                    "Runs with part<N>/validation.csv (train.validate_every) also get "
                    "fig6_validation: completion and path error on validation against steps.",
    )  # fmt: skip
    p.add_argument("runs", nargs="+", metavar="[NAME=]RUN_DIR", help="training run folders")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    from auvpf.cli.common import add_pdf_argument, int_range

    p.add_argument("--window", type=int_range(1, 100_000, "episodes"), default=20,
                   help="moving-average window (episodes, default 20)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    add_pdf_argument(p)
    p.set_defaults(func=run)
