"""``auvpf export POLICY --format onnx --out FILE``: a policy for a vehicle's computer."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register", "run"]

FORMATS = ("onnx",)


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf export``."""
    if args.format not in FORMATS:  # argparse's choices already refuse it; kept for API callers
        raise ValueError(f"--format {args.format!r}: expected one of {', '.join(FORMATS)}")
    try:
        from auvpf.deploy.onnx_export import export_onnx

        contract = export_onnx(
            args.policy, args.out, precision=args.precision, overwrite=args.overwrite
        )
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    names = ", ".join(contract["obs_names"])
    print(
        f"wrote {args.out}: {contract['algorithm']} policy, observation "
        f"{contract['observation']!r} ({len(contract['obs_names'])} raw entries: {names}) -> "
        f"tau [N, N m, N m]; dt {contract['dt']:g} s, filter T_f "
        f"{contract['filter_time_constant']:g} s; {contract['precision']} graph "
        "(docs/deploy.md)"
    )
    return 0


def register(subparsers: Any) -> None:
    """Add the ``export`` sub-command."""
    p = subparsers.add_parser(
        "export",
        help="export a policy as an ONNX graph (raw measurements in, torques out)",
        description="Write a trained policy as an ONNX graph that takes the raw "
        "(un-normalised) observation and the filter state and returns the torques in N and "
        "N m, with the normalisation (eq. 11), the action mapping (eq. 12) and the filter "
        '(eq. 13) inside the graph. Needs the extra: pip install "auvpf[onnx]". '
        "See docs/deploy.md.",
    )
    p.add_argument("policy", metavar="POLICY",
                   help="a shipped policy name (td3, td3-paper, ddpg-paper), a run folder, "
                        "or a policy .npz/.json")  # fmt: skip
    p.add_argument("--format", default="onnx", choices=FORMATS, help="output format")
    p.add_argument("--out", required=True, metavar="FILE", help="the .onnx file to write")
    p.add_argument("--precision", default="float64", choices=("float64", "float32"),
                   help="arithmetic of the network inside the graph (default float64, as "
                        "Policy.predict; float32 for runtimes without double)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an existing FILE")
    p.set_defaults(func=run)
