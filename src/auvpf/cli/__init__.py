"""Command-line interface: ``auvpf <command> ...``.

Each command lives in its own module of this package (``auvpf.cli.<command>``,
with ``-`` as ``_``; options that several share are in :mod:`auvpf.cli.common`),
which exposes ``register(subparsers)``;
the module adds one sub-parser and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). Modules are imported lazily only for
the command that runs, so ``auvpf simulate`` never imports the trainer.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

#: command name -> module that registers it
COMMANDS: dict[str, str] = {
    "simulate": "auvpf.cli.simulate",
    "evaluate": "auvpf.cli.evaluate",
    "compare": "auvpf.cli.compare",
    "plot-training": "auvpf.cli.plot_training",
    "train": "auvpf.cli.train",
    "paper": "auvpf.cli.paper",
    "ship": "auvpf.cli.ship",
    "export": "auvpf.cli.export",
    "robustness": "auvpf.cli.robustness",
    "sweep": "auvpf.cli.sweep",
    "tune-pid": "auvpf.cli.tune_pid",
    "frontier": "auvpf.cli.frontier",
    "distill": "auvpf.cli.distill",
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


def default_jax_cache() -> str | None:
    """Where the command line keeps JAX's persistent compilation cache, or None for none.

    ``$AUVPF_JAX_CACHE`` (a folder, or ``0`` for none), else an already set
    ``$JAX_COMPILATION_CACHE_DIR``, else ``$XDG_CACHE_HOME/auvpf/jax`` (by default
    ``~/.cache/auvpf/jax``). A command's XLA compilations (seconds each) are then
    reused by the next command with the same shapes instead of redone.
    """
    own = os.environ.get("AUVPF_JAX_CACHE")
    if own is not None:
        return None if own.strip() in ("", "0") else own
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "auvpf", "jax")


def _enable_jax_cache() -> None:
    path = default_jax_cache()
    if path is None:
        return
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return  # an unwritable home: compile every time, as without the cache
    # JAX caches only compilations slower than 1 s by default, so every command redid
    # the smaller ones (2-3.5 s of a warm auvpf paper, benchmarks/paper_profile.py):
    # every compilation is cached unless the user's own
    # JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS says otherwise
    own_min = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" in os.environ
    if "jax" in sys.modules:  # called in a process that already uses JAX
        sys.modules["jax"].config.update("jax_compilation_cache_dir", path)
        if not own_min:
            sys.modules["jax"].config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    else:  # read by JAX when it is imported (commands that never need it do not pay)
        os.environ["JAX_COMPILATION_CACHE_DIR"] = path
        if not own_min:
            os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    from auvpf.xla import use_default_flags

    use_default_flags()  # before JAX starts its backend
    _enable_jax_cache()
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
        from auvpf.storage import check_fault_spec

        check_fault_spec()
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # Ctrl-C: one line, the shell's status for SIGINT
        print(f"auvpf {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, KeyError) as exc:
        # one line, whatever the message (a parser's may run to several)
        print(f"auvpf {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # a read-only folder, a full disk, ...: one line, no traceback
        from auvpf.storage import describe_os_error

        print(f"auvpf {args.command}: error: {describe_os_error(exc)}", file=sys.stderr)
        return 2
