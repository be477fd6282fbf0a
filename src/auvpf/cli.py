"""Command-line interface: ``auvpf <command> ...``.

Each command lives in its own module, which exposes ``register(subparsers)``;
the module adds one sub-parser and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). Modules are imported lazily only for
the command that runs, so ``auvpf simulate`` never imports the trainer.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: command name -> module that registers it
COMMANDS: dict[str, str] = {
    "simulate": "auvpf.evaluation.simulate_cli",
    "evaluate": "auvpf.evaluation.evaluate_cli",
    "compare": "auvpf.evaluation.compare_cli",
    "plot-training": "auvpf.evaluation.plot_training_cli",
    "train": "auvpf.training.cli_train",
    "paper": "auvpf.evaluation.paper_cli",
    "ship": "auvpf.training.ship",
    "robustness": "auvpf.evaluation.robustness_cli",
}


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    from auvpf import __version__

    parser = argparse.ArgumentParser(
        prog="auvpf",
        description="3D path following of an underactuated AUV: simulate, train, evaluate.",
    )
    parser.add_argument("--version", action="version", version=f"auvpf {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=f"(run 'auvpf {name} -h')", add_help=False)
            continue
        importlib.import_module(module).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in args_list if not a.startswith("-")), None)
    parser = build_parser(only=command if command in COMMANDS else None)
    if command not in COMMANDS:
        # top-level help (or an unknown command): list every command with its help
        parser = build_parser()
    args = parser.parse_args(args_list)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"auvpf {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only folder, a full disk, ...: one line, no traceback
        from auvpf.storage import describe_os_error

        print(f"auvpf {args.command}: error: {describe_os_error(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
