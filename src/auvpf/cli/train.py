"""``auvpf train``: the two-part curriculum from the command line.

::

    auvpf train --algo td3 --out runs/td3                      # Part I (300 ep) + Part II (700 ep)
    auvpf train --algo ddpg --seeds 0,1,2 --out runs/ddpg      # three seeds
    auvpf train --part 2 --init runs/td3 --out runs/td3-p2     # Part II from Part I's networks
    auvpf train --resume runs/td3                              # continue after a stop
    auvpf train --backend sb3 --algo td3 --out runs/sb3        # Stable-Baselines3 reference

A run folder (:mod:`auvpf.training.run_folder`) holds ``config.json`` (resolved
config), ``command.txt`` (each command line that worked on it), ``run.json`` (the
plan: algorithm, seeds, parts, backend; written last, so a folder with it is a run)
and, per seed, the layout of :mod:`auvpf.training.run`. ``--out`` refuses an
existing run folder (continue it with ``--resume``) and, without ``--overwrite``,
any other non-empty folder. One process at a time writes a run folder (``.auvpf.lock``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``train`` sub-command."""
    from auvpf.cli.common import MAX_SEED, int_range, plain_text

    # fmt: off
    p = subparsers.add_parser("train", help="train TD3/DDPG: Part I (attitude) then Part II (path)",
                              description=plain_text(__doc__),
                              formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--algo", choices=["td3", "ddpg", "sac", "ppo"],
                   help="algorithm (preset; default td3)")
    p.add_argument("--config", type=Path, help="TOML/YAML/JSON file of overrides")
    p.add_argument("--seed", type=int_range(0, MAX_SEED), help="random seed (default 0)")
    p.add_argument("--seeds", help="several seeds, e.g. 0,1,2 (one seed_<n>/ folder each)")
    p.add_argument("--parallel", choices=["processes", "vmap"],
                   help="several seeds: one pinned process per core (default) or vmap in one")
    p.add_argument("--out", type=Path, help="run folder (created)")
    p.add_argument("--overwrite", action="store_true",
                   help="train into an existing non-empty folder that is not a run folder "
                        "(it must hold none of the files a run writes)")
    p.add_argument("--part", type=int, choices=[1, 2], help="run only this part")
    p.add_argument("--init", type=Path, help="run folder whose Part I state Part II starts from")
    p.add_argument("--episodes", type=int, help="episodes of each part run")
    p.add_argument("--total-steps", type=int, help="environment step budget of each part run")
    p.add_argument("--max-steps", type=int, help="episode step limit (default 3500 = 350 s)")
    p.add_argument("--vehicle", metavar="NAME|FILE",
                   help="the vehicle: a shipped name or a parameter TOML (default remus100; "
                        "sets train.vehicle)")
    p.add_argument("--resume", type=Path, help="continue the run in this folder")
    p.add_argument("--backend", choices=["jax", "sb3"], help="trainer backend (default jax)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value (JSON value), e.g. train.chunk_steps=500")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    # fmt: on


#: the options that define a run (``--resume`` refuses them: the run folder has its own)
_RUN_OPTIONS = ("--algo", "--config", "--seed", "--seeds", "--parallel", "--out", "--overwrite",
                "--part", "--init", "--episodes", "--total-steps", "--max-steps", "--vehicle",
                "--backend", "--set")  # fmt: skip


def _given(args: argparse.Namespace, options: tuple[str, ...]) -> list[tuple[str, Any]]:
    """(option, value) of each of ``options`` given a value (not None, False or [])."""
    values = [(opt, getattr(args, opt[2:].replace("-", "_"), None)) for opt in options]
    return [(opt, v) for opt, v in values if v is not None and v is not False and v != []]


def _command(args: argparse.Namespace) -> str:
    """The command line to record: ``storage.invoked_command()``; for an in-process
    ``auvpf.cli.main(argv)`` (``sys.argv`` is another program's), the equivalent of ``args``."""
    from auvpf.storage import invoked_command

    if sys.argv[1:2] == ["train"]:
        return invoked_command()
    words = ["auvpf", "train"]
    for opt, value in _given(args, (*_RUN_OPTIONS, "--resume", "--quiet")):
        values = value if isinstance(value, list) else [value]
        words += [opt] if value is True else [w for v in values for w in (opt, str(v))]
    return shlex.join(words)


def _overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """The config overrides of ``--set``, ``--vehicle`` and the per-part budget options."""
    from auvpf.cli.common import cli_value

    ov: dict[str, dict[str, Any]] = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot:
            raise ValueError(f"--set expects SECTION.KEY=VALUE, got '{item}'")
        ov.setdefault(section, {})[name] = cli_value(value)
    if args.vehicle is not None:
        from auvpf.vehicle.params import available_vehicles, load_vehicle

        load_vehicle(args.vehicle)  # a bad name or file stops here, before anything is written
        shipped = args.vehicle in available_vehicles()
        vehicle = args.vehicle if shipped else str(Path(args.vehicle).resolve())
        ov.setdefault("train", {})["vehicle"] = vehicle
    for p in [args.part] if args.part else [1, 2]:
        for name in ("episodes", "total_steps", "max_steps"):
            if getattr(args, name) is not None:
                ov.setdefault(f"part{p}", {})[name] = getattr(args, name)
    return {k: v for k, v in ov.items() if v}


def run(args: argparse.Namespace) -> int:
    """Entry point of ``auvpf train``."""
    from auvpf.cli.common import parse_seed_list
    from auvpf.training import run_folder
    from auvpf.training.config import load_config

    if args.resume is not None:
        if given := [opt for opt, _ in _given(args, _RUN_OPTIONS)]:
            raise ValueError(
                f"--resume continues {args.resume} with its own config.json and run.json; "
                f"it does not take {', '.join(given)} (start a new run with --out to change them)"
            )
        return _wrote(args.resume, run_folder.resume_run(args.resume, _command(args), args.quiet))
    if args.out is None:
        raise ValueError("--out DIR is required (or --resume DIR)")
    if args.seeds is not None and args.seed is not None:
        raise ValueError("--seed and --seeds: give one of them")
    seeds = parse_seed_list(args.seeds) if args.seeds is not None else [args.seed or 0]
    cfg = load_config(args.algo or "td3", args.config, _overrides(args))
    plan = run_folder.new_plan(args.algo, seeds, args.part, args.backend, args.parallel, args.init)
    rc = run_folder.start_run(args.out, cfg, plan, overwrite=args.overwrite,
                              command=_command(args), quiet=args.quiet)  # fmt: skip
    return _wrote(args.out, rc)


def _wrote(out: Path, rc: int) -> int:
    """The final line of a run that ended well: where its policies and logs are."""
    from auvpf.training import pool, run_folder

    if rc == 0 and not pool.is_child():
        seeds = run_folder.read_plan(out)["seeds"]
        where = f"{out}/" if len(seeds) == 1 else f"{out}/seed_{{{','.join(map(str, seeds))}}}/"
        print(f"wrote {where}policy.json (the final policy), episodes.csv and the checkpoints")
    return rc
