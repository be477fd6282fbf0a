"""``auvpf distill --seed N --out DIR [--config FILE.json] [--set FIELD=VALUE ...]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["distill_config", "register", "run"]


def distill_config(config: str | None, sets: list[str], seed: int) -> Any:
    """The :class:`~auvpf.training.distill.DistillConfig` of a JSON file's fields and
    ``--set FIELD=VALUE`` items (each value JSON, or a plain string), and the seed; each
    refused in one line naming its source (the file, or the command line), the field
    and the value (:func:`auvpf.mapping.dataclass_from_mapping`)."""
    from auvpf.mapping import dataclass_from_mapping, read_value
    from auvpf.training.distill import DistillConfig

    values: dict[str, Any] = {}
    if config is not None:
        p = Path(config)
        try:
            values = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise FileNotFoundError(f"--config {p}: no such file") from None
        except (OSError, ValueError) as exc:
            raise ValueError(f"--config {p}: not a JSON file ({exc})") from None
        dataclass_from_mapping(DistillConfig, values, str(p), table="distill")
    given: dict[str, Any] = {"seed": seed}
    for item in sets:
        key, eq, text = item.partition("=")
        if not eq:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE")
        given[key] = read_value(text)
    return dataclass_from_mapping(DistillConfig, {**values, **given}, "command line",
                                  table="distill")  # fmt: skip


def _resumed_config(folder: Path) -> Any:
    """The options a run folder was started with (its ``distill.json``), checked again."""
    from auvpf.mapping import options_from_json_file
    from auvpf.training.distill import DISTILL_CONFIG, DistillConfig

    path = folder / DISTILL_CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"--resume {folder}: no {DISTILL_CONFIG} (not a distill run)")
    return options_from_json_file(DistillConfig, path, "distill", table="distill")


def run(args: argparse.Namespace) -> int:
    """Run ``auvpf distill``: the run folder is written as the run goes (options first,
    then each iteration), so that ``--resume`` continues a killed run."""
    from auvpf.cli.common import log
    from auvpf.storage import RunLock, append_command, check_output, invoked_command
    from auvpf.training.distill import DISTILL_CONFIG, distill

    if args.resume is not None:
        given = [o for o, v in (("--out", args.out), ("--config", args.config),
                                ("--seed", args.seed), ("--overwrite", args.overwrite or None))
                 if v is not None] + (["--set"] if args.set else [])  # fmt: skip
        if given:
            raise ValueError(f"--resume continues {args.resume} with its own {DISTILL_CONFIG}; "
                             f"{', '.join(given)} cannot be given with it")  # fmt: skip
        out = Path(args.resume)
        cfg = _resumed_config(out)
    else:
        if args.out is None:
            raise ValueError("--out DIR is required (or --resume DIR)")
        out = Path(args.out)
        if (out / DISTILL_CONFIG).is_file():
            raise ValueError(f"--out {out} holds a distill run: continue it with --resume "
                             f"{out}, or choose another folder")  # fmt: skip
        cfg = distill_config(args.config, args.set, 0 if args.seed is None else args.seed)
        check_output(out, args.overwrite)  # before any computing
        out.mkdir(parents=True, exist_ok=True)
    say = (lambda _m: None) if args.quiet else log
    lock = RunLock(out, invoked_command()).acquire()
    try:
        final = distill(cfg, out, log=say, resume=args.resume is not None)
        append_command(out, invoked_command())
    finally:
        lock.release()
    rows = [json.loads(r) for r in (out / "distill.jsonl").read_text().splitlines()]
    last = rows[-1]
    print(f"distilled {last['labelled_steps']} labelled steps in {last['wall_s']:.0f} s "
          f"({len(rows)} DAgger iterations)")  # fmt: skip
    print(f"wrote {out / final.name}, part2/snapshots/, distill.json, distill.jsonl")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``distill`` sub-command."""
    p = subparsers.add_parser(
        "distill",
        help="train a policy by imitating the MPC (DAgger) on the path families",
        description="Distil the MPC (the optimal-control bound) into a policy MLP by "
        "DAgger: episodes of the training paths are driven by the MPC and then more and "
        "more by the policy, every step labelled with the MPC's action; the policy is "
        "regressed onto all labels so far. Writes a run folder with policy.json and one "
        "snapshot per iteration (part2/snapshots/), which auvpf ship --snapshots takes "
        "(docs/agents.md, Distilling the MPC).",
    )
    p.add_argument("--seed", type=int, help="seed of the whole run (default 0)")
    p.add_argument("--out", help="the run folder (new or empty)")
    p.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="continue the killed run in this folder, with its own options",
    )
    p.add_argument("--config", metavar="FILE.json",
                   help="a JSON mapping of distill options (auvpf.training.distill."
                        "DistillConfig)")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="one distill option, e.g. residual=0 (end to end) or lanes=64; "
                        "repeatable")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress lines")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty --out")  # fmt: skip
    p.set_defaults(func=run)
