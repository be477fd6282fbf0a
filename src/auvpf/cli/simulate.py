"""``auvpf simulate``: run a scenario with a trivial controller and write its trajectory.

Examples
--------
``auvpf simulate --scenario paper --controller constant --action 0,0,0 --out runs/sim``
``auvpf simulate --scenario my_path.csv --controller zero --steps 500``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ConstantController", "register"]


class ConstantController:
    """Applies one fixed action in [-1, 1]^3 at every step (``predict`` interface)."""

    def __init__(self, action: Any) -> None:
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1):
            raise ValueError(f"--action must be three numbers in [-1, 1], got {action!r}")
        self.action = a

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.action.copy(), None


#: zero thrust and zero torques: tau_u = 0 N is action -1 on [0, 10] N
ZERO_ACTION = (-1.0, 0.0, 0.0)


#: where simulate writes without --out
OUT = "runs/simulate"


def _parse_action(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not three numbers: {text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected A_U,A_Q,A_R, got {text!r}")
    return vals  # type: ignore[return-value]


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a scenario with a trivial controller and write the trajectory as CSV",
        description="Run the paper's test path (or a path file) with a zero or constant "
        "controller and write trajectory.csv (time, eta, nu, tau, errors, waypoint index).",
    )
    p.add_argument(
        "--scenario",
        default="paper",
        help="'paper' (Tables 3-4) or a waypoint file (.csv/.yaml/.json)",
    )
    p.add_argument(
        "--controller",
        choices=("zero", "constant"),
        default="constant",
        help="zero: tau = 0; constant: the fixed --action",
    )
    p.add_argument(
        "--action",
        type=_parse_action,
        default=None,
        help="constant action in [-1,1]^3 (default 0,0,0 = tau_u 5 N, no torque); "
        "not with --controller zero",
    )
    from auvpf.cli.common import MAX_SEED, MAX_TIME_S, add_obstacles_argument, int_range

    p.add_argument(
        "--steps",
        type=int_range(1, int(MAX_TIME_S * 10), "control steps"),
        default=None,
        help="step limit (default: the scenario's, 30,000 for the paper path)",
    )
    p.add_argument(
        "--seed",
        type=int_range(0, MAX_SEED),
        default=0,
        help="reset seed (random initial attitude of a path file's scenario)",
    )
    p.add_argument("--current", default=None, help="ocean current VX,VY,VZ [m/s]")
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="the vehicle: a shipped name or a parameter TOML "
                        "(default remus100)")  # fmt: skip
    add_obstacles_argument(p)
    p.add_argument("--out", default=OUT, help=f"output folder (default {OUT})")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="write into an existing non-empty folder, replacing only "
        "trajectory.csv and waypoints.csv",
    )
    p.set_defaults(func=run)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import auvpf  # noqa: F401
    from auvpf.evaluation.checks import DIVERGED_HINT
    from auvpf.evaluation.rollout import rollout
    from auvpf.evaluation.scenarios import parse_current
    from auvpf.storage import check_output, staged_output
    from auvpf.trajectory import save_run

    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    if args.controller == "zero" and args.action is not None:
        raise ValueError(
            f"--action {','.join(f'{a:g}' for a in args.action)}: --controller zero applies "
            "no thrust and no torque; give --controller constant for a fixed action"
        )
    out = check_output(args.out, args.overwrite)  # before any computing
    kwargs: dict[str, Any] = {}
    if args.current is not None:
        kwargs["current"] = parse_current(args.current)
    if args.vehicle is not None:
        kwargs["vehicle"] = args.vehicle
    if args.scenario == "paper":
        env_id = "auvpf/PaperPath-v0"
    else:
        if not Path(args.scenario).is_file():
            raise FileNotFoundError(f"scenario {args.scenario!r}: no such file (or use 'paper')")
        env_id = "auvpf/PathFollowing-v0"
        kwargs["waypoints"] = args.scenario  # with its own obstacles, if it has any
    if args.obstacles is not None:
        from auvpf.tasks.config import TaskConfig
        from auvpf.tasks.scene_file import merge_scenes, read_scene

        scene = merge_scenes(TaskConfig().obstacles, read_scene(args.obstacles, need=True))
        kwargs["config"] = TaskConfig(obstacles=scene)
    env = gym.make(env_id, max_episode_steps=args.steps, **kwargs)
    action = ZERO_ACTION if args.controller == "zero" else (args.action or (0.0, 0.0, 0.0))
    traj = rollout(ConstantController(action), env, seed=args.seed,
                   meta={"controller": args.controller, "scenario": args.scenario,
                         **({"vehicle": args.vehicle} if args.vehicle else {})})  # fmt: skip
    with staged_output(out, overwrite=args.overwrite) as tmp:  # never partial
        save_run(traj, tmp)
    last = {k: float(traj[k][-1]) for k in ("time", "x", "y", "z", "path_error")}
    bad = first_non_finite(traj)
    failure = traj.meta.get("failure") or ""
    if failure:
        end = f"failed: {failure}"
    elif traj.meta["terminated"]:
        end = "reached the last waypoint"
    else:
        end = "not complete"
    print(
        f"{len(traj)} steps, t = {last['time']:.1f} s, final position "
        f"[{last['x']:.1f}, {last['y']:.1f}, {last['z']:.1f}] m, "
        f"path error {last['path_error']:.2f} m, {end}"
    )
    where = " (the default --out; pass --out DIR for another folder)" if args.out == OUT else ""
    print(f"wrote {out / 'trajectory.csv'} and {out / 'waypoints.csv'}{where}")
    if bad is not None:
        column, row = bad
        print(
            f"auvpf simulate: error: the simulation diverged: {column} is not finite from "
            f"t = {float(traj['time'][row]):.1f} s (step {row + 1}); {DIVERGED_HINT}",
            file=sys.stderr,
        )
        return 1
    return 0


def first_non_finite(traj: Any) -> tuple[str, int] | None:
    """(column, row) of the first non-finite value of a trajectory, or None."""
    first: tuple[str, int] | None = None
    for name, col in traj.columns.items():
        bad = np.flatnonzero(~np.isfinite(np.asarray(col, dtype=float)))
        if bad.size and (first is None or bad[0] < first[1]):
            first = (name, int(bad[0]))
    return first
