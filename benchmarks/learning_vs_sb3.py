"""Learning quality: our JAX trainer vs Stable-Baselines3 at an equal Part I budget.

For each of several seeds, each backend trains the same algorithm (TD3 by
default) on Part I with the same config and the same number of environment
steps; every final policy is then scored deterministically on the same seeded
Part I episodes. Reports mean and spread over seeds. Each backend runs in its
own process, pinned to its own core.

Run by hand (not part of the tests)::

    python benchmarks/learning_vs_sb3.py [--algo td3] [--seeds 0,1,2] [--steps 20000]
           [--max-steps 250] [--out runs/bench-learning]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

FLAGS = "--xla_cpu_multi_thread_eigen=false"


def config(algo: str, steps: int, max_steps: int):
    from auvpf.training.config import load_config

    return load_config(
        algo,
        overrides={
            "part1": {"episodes": 10**6, "total_steps": steps, "max_steps": max_steps},
            "train": {"tensorboard": False, "progress": False, "learning_starts": 1000},
        },
    )


def worker(
    backend: str, algo: str, seeds: list[int], steps: int, max_steps: int, out: Path, n_eval: int
) -> dict:
    from auvpf.control.policy import load_policy
    from auvpf.training.quick_eval import episode_returns
    from auvpf.training.run import make_part_core, train_seeds

    cfg = config(algo, steps, max_steps)
    core = make_part_core(cfg, 1)
    scores = {}
    for s in seeds:
        folder = out / backend / f"seed_{s}"
        if backend == "jax":
            train_seeds(cfg, [folder], [s], [1], quiet=True)
        else:
            from auvpf.training.sb3 import train_sb3

            train_sb3(cfg, folder, s, [1], quiet=True)
        ret = episode_returns(load_policy(folder).layers, core, n_eval, seed=10_000)
        scores[s] = float(ret.mean())
        print(f"{backend} seed {s}: eval return {scores[s]:.1f}", file=sys.stderr, flush=True)
    return scores


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", default="td3", choices=["td3", "ddpg"])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=20_000, help="env steps per run (Part I)")
    ap.add_argument("--max-steps", type=int, default=250, help="episode length during training")
    ap.add_argument("--eval-episodes", type=int, default=32)
    ap.add_argument("--out", type=Path, default=Path("runs/bench-learning"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.worker:
        print(
            json.dumps(
                worker(
                    args.worker,
                    args.algo,
                    seeds,
                    args.steps,
                    args.max_steps,
                    args.out,
                    args.eval_episodes,
                )
            )
        )
        return
    cores = sorted(os.sched_getaffinity(0))
    env = {**os.environ, "XLA_FLAGS": FLAGS, "OMP_NUM_THREADS": "1"}
    print(f"load average before: {os.getloadavg()}", flush=True)
    procs = {}
    for i, backend in enumerate(("jax", "sb3")):
        core = cores[i % len(cores)]
        procs[backend] = subprocess.Popen(
            [sys.executable, __file__, "--worker", backend, *sys.argv[1:]],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=lambda c=core: os.sched_setaffinity(0, {c}),
        )
    results = {}
    for backend, p in procs.items():
        out, _ = p.communicate()
        if p.returncode != 0:
            raise SystemExit(f"{backend} worker failed")
        results[backend] = json.loads(out.strip().splitlines()[-1])
    print(f"load average after: {os.getloadavg()}")
    print(
        f"\n{args.algo}, Part I, {args.steps} env steps per run, episodes of "
        f"{args.max_steps} steps, evaluation: mean return of {args.eval_episodes} "
        "deterministic episodes (same initial conditions for every policy)\n"
    )
    print("| backend | " + " | ".join(f"seed {s}" for s in seeds) + " | mean ± std |")
    print("|---|" + "---|" * (len(seeds) + 1))
    for backend, scores in results.items():
        vals = np.array([scores[str(s)] for s in seeds])
        print(
            f"| {backend} | "
            + " | ".join(f"{v:.0f}" for v in vals)
            + f" | {vals.mean():.0f} ± {vals.std(ddof=1) if len(vals) > 1 else 0.0:.0f} |"
        )


if __name__ == "__main__":
    main()
