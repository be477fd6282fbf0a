"""``auvpf paper``: the paper's comparison on its test path, from the shipped policies.

Evaluates the shipped policies, the recipe's ``td3`` and ``ddpg`` and the residuals
(each shown when it is shipped), the faithful reproductions ``td3-paper`` and
``ddpg-paper``, and the controllers the README recommends (the LOS + PID baseline,
``pid-slow`` and ``pid-ilos``) on the test path of Tables 3-4,
and writes Figs. 7-10, ``metrics.json`` (one entry per controller, named as
the shipped policy, and ``pid``) and ``report.md`` into ``--out`` (default
``results/paper``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["PAPER_CONTROLLERS", "own_earlier_output", "register", "run"]

#: metrics.json entry -> controller spec (a shipped policy name or a PID variant): the
#: paper's faithful reproductions, the learned controllers, and the controllers the README
#: recommends per mission (``pid``; ``pid-slow`` for sharp turns; ``pid-ilos`` in a current:
#: docs/results/families)
PAPER_CONTROLLERS: dict[str, str] = {
    "td3": "td3", "ddpg": "ddpg", "td3-paper": "td3-paper", "ddpg-paper": "ddpg-paper",
    "td3-residual": "td3-residual", "ddpg-residual": "ddpg-residual", "pid": "pid",
    "pid-slow": "pid-slow", "pid-ilos": "pid-ilos",
}  # fmt: skip
#: the recipe's and the residual policies are shown when shipped; the paper's reproductions
#: are required
OPTIONAL = ("td3", "ddpg", "td3-residual", "ddpg-residual")


def register(subparsers: Any) -> None:
    """Add the ``paper`` sub-command."""
    from auvpf.cli.common import add_pdf_argument

    p = subparsers.add_parser(
        "paper",
        help="the paper's comparison: the shipped policies and the PIDs on the test path",
        description="Evaluate the shipped TD3 and DDPG policies (the paper's reproductions, "
        "the recipe's and the residuals) and the recommended PIDs (pid, pid-slow, pid-ilos) "
        "on the paper's test path (Tables 3-4); write Figs. 7-10, metrics.json and report.md.",
    )
    p.add_argument("--out", default="results/paper", metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an existing non-empty folder, replacing only this "
                        "command's files")  # fmt: skip
    # the old opt-in, now the default: accepted and ignored
    p.add_argument("--no-overwrite", action="store_true", help=argparse.SUPPRESS)
    add_pdf_argument(p)
    p.set_defaults(func=run)


def own_earlier_output(out: str | Path) -> bool:
    """Whether ``out`` holds exactly an earlier ``auvpf paper``'s output, unchanged.

    True when its ``metrics.json`` was written by ``auvpf paper``, every file in it is one
    that its output manifest (``.auvpf-output.json``) lists, none is missing, and each
    still has the recorded SHA-256, and none is a symbolic link: nothing in it is a
    user's. Such a folder is replaced
    by a re-run without ``--overwrite``; any other non-empty folder still needs it.
    """
    out = Path(out)
    try:
        files = json.loads((out / ".auvpf-output.json").read_text(encoding="utf-8"))["files"]
        command = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["command"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if not (isinstance(files, dict) and str(command).startswith("auvpf paper")):
        return False
    entries = list(out.rglob("*"))
    if any(p.is_symlink() for p in entries):  # a link is the user's, never an earlier output
        return False
    present = {p.relative_to(out).as_posix() for p in entries if not p.is_dir()}
    if present - {".auvpf-output.json"} != set(files):
        return False
    for name, digest in files.items():
        h = hashlib.sha256()
        with open(out / name, "rb") as fh:
            for block in iter(lambda fh=fh: fh.read(1 << 20), b""):
                h.update(block)
        if h.hexdigest() != digest:
            return False
    return True


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf paper``."""
    from auvpf.cli.common import (
        COMPARISON_FILES,
        figure_formats,
        print_paper_table,
        print_written,
    )
    from auvpf.control.pid import PID_VARIANTS
    from auvpf.control.policy import available_policies
    from auvpf.evaluation.comparison import resolve_policy, run_comparison
    from auvpf.evaluation.scenarios import make_scenario
    from auvpf.storage import check_output, invoked_command

    if not args.overwrite and own_earlier_output(args.out):
        print(f"auvpf paper: {args.out} holds only an earlier auvpf paper's output, unchanged: "
              "replacing it", file=sys.stderr)  # fmt: skip
        args.overwrite = True
    check_output(args.out, args.overwrite, writes=COMPARISON_FILES)  # before computing
    shipped = set(available_policies())
    missing = [spec for name, spec in PAPER_CONTROLLERS.items() if spec not in PID_VARIANTS
               and spec not in shipped and name not in OPTIONAL]  # fmt: skip
    if missing:
        raise FileNotFoundError(
            f"shipped policies {', '.join(missing)} are not in this installation "
            f"(shipped: {', '.join(sorted(shipped)) or 'none'}); train them with "
            "'auvpf train' (docs/agents.md) or compare saved ones with 'auvpf compare'"
        )
    controllers = {name: resolve_policy(spec) for name, spec in PAPER_CONTROLLERS.items()
                   if spec in PID_VARIANTS or spec in shipped}  # fmt: skip
    metrics = run_comparison(controllers, make_scenario("paper"), args.out,
                             overwrite=args.overwrite, command=invoked_command(),
                             log=lambda m: print(m, file=sys.stderr), log_runs=False,
                             figure_formats=figure_formats(args))  # fmt: skip
    print_paper_table(metrics)
    print_written(args.out)
    return 0
