"""``auvpf train``: the two-part curriculum from the command line.

::

    auvpf train --algo td3 --out runs/td3                      # Part I (300 ep) + Part II (700 ep)
    auvpf train --algo ddpg --seeds 0,1,2 --out runs/ddpg      # three seeds
    auvpf train --part 2 --init runs/td3 --out runs/td3-p2     # Part II from Part I's networks
    auvpf train --resume runs/td3                              # continue after a stop
    auvpf train --backend sb3 --algo td3 --out runs/sb3        # Stable-Baselines3 reference

A run folder holds ``config.json`` (resolved config), ``command.txt`` (each
command line that worked on it), ``run.json`` (the plan: algorithm, seeds,
parts, backend) and, per seed, the layout of :mod:`auvpf.training.run`.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``train`` sub-command."""
    p = subparsers.add_parser(
        "train",
        help="train TD3/DDPG: Part I (attitude) then Part II (path)",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    p.add_argument("--algo", choices=["td3", "ddpg"], default="td3", help="algorithm (preset)")
    p.add_argument("--config", type=Path, help="TOML/YAML/JSON file of overrides")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--seeds", help="several seeds, e.g. 0,1,2 (one seed_<n>/ folder each)")
    p.add_argument(
        "--parallel",
        choices=["processes", "vmap"],
        default="processes",
        help="several seeds: one pinned process per core (default) or vmap in one",
    )
    p.add_argument("--out", type=Path, help="run folder (created)")
    p.add_argument("--part", type=int, choices=[1, 2], help="run only this part")
    p.add_argument("--init", type=Path, help="run folder whose Part I state Part II starts from")
    p.add_argument("--episodes", type=int, help="episodes of each part run")
    p.add_argument("--total-steps", type=int, help="environment step budget of each part run")
    p.add_argument("--max-steps", type=int, help="episode step limit (default 3500 = 350 s)")
    p.add_argument("--resume", type=Path, help="continue the run in this folder")
    p.add_argument("--backend", choices=["jax", "sb3"], default="jax", help="trainer backend")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (JSON value), e.g. train.chunk_steps=500",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    _PARSER["train"] = p


#: the parser made by register(), used to write command.txt
_PARSER: dict[str, argparse.ArgumentParser] = {}


def command_line(args: argparse.Namespace) -> str:
    """The ``auvpf train`` command line equivalent to ``args`` (non-default options only)."""
    words = ["auvpf", "train"]
    parser = _PARSER.get("train")
    for action in parser._actions if parser is not None else []:
        if not action.option_strings or action.dest in ("help", "func"):
            continue
        value = getattr(args, action.dest, None)
        if value is None or value == action.default or value is False:
            continue
        opt = action.option_strings[-1]
        if value is True:
            words.append(opt)
        elif isinstance(value, list):
            for v in value:
                words += [opt, str(v)]
        else:
            words += [opt, str(value)]
    return shlex.join(words)


def _overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    ov: dict[str, dict[str, Any]] = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot:
            raise ValueError(f"--set expects SECTION.KEY=VALUE, got '{item}'")
        try:
            parsed = json.loads(value)
        except ValueError:
            parsed = value
        ov.setdefault(section, {})[name] = parsed
    parts = [args.part] if args.part else [1, 2]
    for p in parts:
        sec = ov.setdefault(f"part{p}", {})
        if args.episodes is not None:
            sec["episodes"] = args.episodes
        if args.total_steps is not None:
            sec["total_steps"] = args.total_steps
        if args.max_steps is not None:
            sec["max_steps"] = args.max_steps
    return {k: v for k, v in ov.items() if v}


def _seed_dirs(out: Path, seeds: list[int]) -> list[Path]:
    return [out] if len(seeds) == 1 else [out / f"seed_{s}" for s in seeds]


def _write_run(out: Path, cfg: Any, plan: dict[str, Any]) -> None:
    from auvpf.agents.config import config_to_dict

    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config_to_dict(cfg), indent=1) + "\n")
    (out / "run.json").write_text(json.dumps(plan, indent=1) + "\n")


def _log_command(out: Path, args: argparse.Namespace) -> None:
    with open(out / "command.txt", "a") as fh:
        fh.write(command_line(args) + "\n")


def _cores() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def _spawn(commands: list[list[str]]) -> int:
    """Run child trainings, at most one per core, each pinned to its own core."""
    import time

    cores, running, rc = _cores(), {}, 0
    flags = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    env = {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} {flags}".strip()}
    pending = list(commands)
    while pending or running:
        while pending and len(running) < len(cores):
            core = next(c for c in cores if c not in running)
            running[core] = subprocess.Popen(
                pending.pop(0), env=env, preexec_fn=lambda c=core: os.sched_setaffinity(0, {c})
            )
        for core, proc in list(running.items()):
            if proc.poll() is not None:
                rc = rc or proc.returncode
                del running[core]
        time.sleep(0.2)
    return rc


def run(args: argparse.Namespace) -> int:
    """Entry point of ``auvpf train``."""
    from auvpf.agents.config import config_from_dict, load_config

    if args.resume is not None:
        out = args.resume
        if not (out / "run.json").is_file():
            raise FileNotFoundError(f"{out}: not a run folder (run.json is missing)")
        plan = json.loads((out / "run.json").read_text())
        cfg = config_from_dict(json.loads((out / "config.json").read_text()), str(out))
        _log_command(out, args)
        if plan.get("backend", "jax") == "sb3":
            raise ValueError("--resume is supported by the jax backend only")
        seeds = list(plan["seeds"])
        if len(seeds) > 1 and plan.get("parallel") == "processes":
            base = [sys.executable, "-m", "auvpf.cli", "train", "--quiet", "--resume"]
            return _spawn([[*base, str(out / f"seed_{s}")] for s in seeds])
        from auvpf.training.run import train_seeds

        train_seeds(
            cfg,
            _seed_dirs(out, seeds),
            seeds,
            plan["parts"],
            init=None,
            resume=True,
            quiet=args.quiet,
        )
        return 0

    if args.out is None:
        raise ValueError("--out DIR is required (or --resume DIR)")
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else [args.seed]
    cfg = load_config(args.algo, args.config, _overrides(args))
    parts = [args.part] if args.part else [1, 2]
    if args.init is not None and parts[0] != 2:
        raise ValueError("--init starts Part II from a Part I run: use it with --part 2")
    out: Path = args.out
    plan = {
        "algo": args.algo,
        "seeds": seeds,
        "parts": parts,
        "backend": args.backend,
        "parallel": args.parallel if len(seeds) > 1 else None,
        "init": str(args.init) if args.init else None,
    }
    _write_run(out, cfg, plan)
    _log_command(out, args)
    if args.backend == "sb3":
        from auvpf.agents.sb3 import train_sb3

        inits = _init_dirs(args.init, seeds)
        for i, (s, d) in enumerate(zip(seeds, _seed_dirs(out, seeds), strict=True)):
            train_sb3(cfg, d, s, parts, init=inits[i] if inits else None, quiet=args.quiet)
        return 0
    if len(seeds) > 1 and args.parallel == "processes":
        cmds = []
        for s in seeds:
            cmd = [
                sys.executable,
                "-m",
                "auvpf.cli",
                "train",
                "--quiet",
                "--algo",
                args.algo,
                "--config",
                str(out / "config.json"),
                "--seed",
                str(s),
                "--out",
                str(out / f"seed_{s}"),
            ]
            if args.part:
                cmd += ["--part", str(args.part)]
            if args.init:
                cmd += ["--init", str(_init_dirs(args.init, [s])[0].parent)]
            cmds.append(cmd)
        return _spawn(cmds)
    from auvpf.training.run import train_seeds

    train_seeds(
        cfg,
        _seed_dirs(out, seeds),
        seeds,
        parts,
        init=_init_dirs(args.init, seeds),
        quiet=args.quiet,
    )
    return 0


def _init_dirs(init: Path | None, seeds: list[int]) -> list[Path] | None:
    """The Part I checkpoint folder (``part1/``) of each seed in the run ``init``."""
    if init is None:
        return None
    dirs = []
    for s in seeds:
        base = init / f"seed_{s}" if (init / f"seed_{s}").is_dir() else init
        if not (base / "part1" / "checkpoint.json").is_file():
            raise FileNotFoundError(f"{base / 'part1'}: no Part I checkpoint to start from")
        dirs.append(base / "part1")
    return dirs
