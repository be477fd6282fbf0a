"""Training throughput: environment steps per second with one gradient update per step.

Paper networks and hyperparameters (Table 1), Part I task, after the warm-up
(every timed step does one update). Each measurement runs in its own process
pinned to one core (``taskset``-style affinity, XLA and torch single-threaded):

- ours TD3, ours DDPG, Stable-Baselines3 TD3 (same envs, networks, hyperparameters);
- two of our TD3 runs at once on two cores (the aggregate);
- with ``--recipe``, our TD3 on the recommended recipe's config (CAPS, 13 inputs) and its
  Part II paths;
- with ``--sbx-python``, SBX's TD3 (Stable-Baselines Jax) on the same env, networks and
  hyperparameters, run by an interpreter that has ``sbx-rl`` (kept out of auvpf's own
  dependencies: it pins its own flax and tfp);
- K seeds vmapped in one process on one core (the alternative for ``--seeds``), for each K
  of ``--vmap`` (default 2), reported in all and per seed.

Every worker runs with the XLA flags of auvpf's own processes (:mod:`auvpf.xla`);
``--baseline-flags`` adds the TD3 rows again without :data:`auvpf.xla.DEFAULT_FLAGS`
(XLA's defaults), measured in the same run.

Run by hand (not part of the tests)::

    python benchmarks/train_throughput.py [--steps 10000] [--skip-sb3] [--vmap 1,2,4]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from auvpf.xla import DEFAULT_FLAGS, ONE_THREAD, with_flags

FLAGS = with_flags("", DEFAULT_FLAGS + ONE_THREAD)
BASELINE_FLAGS = with_flags("", ONE_THREAD)


def trainer_chunk(cfg, n_seeds: int = 0, part: int = 1):
    """``(agent, core, chunk, carry)``: the real trainer's jitted chunk of ``cfg``'s Part I
    and a fresh carry from key 0 (``n_seeds`` vmapped seeds; 0 = one, not vmapped).
    Shared with ``train_profile.py``."""
    import jax

    from auvpf.agents.td3 import TD3
    from auvpf.training.loop import init_carry, make_chunk
    from auvpf.training.run import make_part_core

    core = make_part_core(cfg, part)
    agent = TD3(cfg.agent, core.obs_size, 3)
    if n_seeds:
        keys = jax.random.split(jax.random.PRNGKey(0), n_seeds)
        carry = jax.vmap(lambda k: init_carry(agent, core, k))(keys)
    else:
        carry = init_carry(agent, core, jax.random.PRNGKey(0))
    chunk = make_chunk(agent, core, cfg.train, episodes=10**6, n_seeds=n_seeds)
    return agent, core, chunk, carry


def worker(kind: str, steps: int) -> dict:
    """Measure one configuration in this (already pinned) process."""
    if kind == "sb3-td3":
        import torch
        from stable_baselines3.common.callbacks import BaseCallback  # noqa: F401

        from auvpf.training.config import load_config
        from auvpf.training.sb3 import make_env, make_sb3_model

        torch.set_num_threads(1)
        cfg = load_config("td3", overrides={"train": {"learning_starts": 1000}})
        model = make_sb3_model(cfg, make_env(cfg, 1), 0)
        model.learn(1500)
        t = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        return {"steps_per_s": steps / (time.perf_counter() - t)}

    if kind == "sbx-td3":
        return sbx_worker(steps)

    import jax

    from auvpf.training.config import load_config

    algo = kind.split("-")[1]
    n_seeds = int(kind.rsplit("vmap", 1)[1]) if "-vmap" in kind else 0
    over = {"train": {"learning_starts": 1000, "chunk_steps": 1000}}
    if algo == "recipe":  # the recipe (CAPS, 13 inputs) on its Part II paths
        from auvpf.training.config import shipped_config

        cfg = load_config("td3", shipped_config("recipe"), overrides=over)
        _, _, chunk, carry = trainer_chunk(cfg, n_seeds, part=2)
    else:
        cfg = load_config(algo, overrides=over)
        _, _, chunk, carry = trainer_chunk(cfg, n_seeds)
    for _ in range(2):  # compile, warm-up (1000 random steps), first updates
        carry, _ = chunk(carry)
    jax.block_until_ready(carry)
    n_chunks = max(1, steps // cfg.train.chunk_steps)
    t = time.perf_counter()
    for _ in range(n_chunks):
        carry, _ = chunk(carry)
    jax.block_until_ready(carry)
    dt = time.perf_counter() - t
    total = n_chunks * cfg.train.chunk_steps * max(n_seeds, 1)
    return {"steps_per_s": total / dt, "updates": int(jax.device_get(carry.agent.n_updates).max())}


def sbx_worker(steps: int) -> dict:
    """SBX's TD3 (Stable-Baselines Jax: JAX, flax and optax updates, SB3's Python loop and
    buffer) on the same env with the same networks and hyperparameters as the SB3 row."""
    from sbx import TD3 as SbxTD3

    from auvpf.training.config import load_config
    from auvpf.training.sb3 import make_env, td3_kwargs

    cfg = load_config("td3", overrides={"train": {"learning_starts": 1000}})
    model = SbxTD3("MlpPolicy", make_env(cfg, 1), learning_rate=cfg.agent.actor_lr,
                   qf_learning_rate=cfg.agent.critic_lr, **td3_kwargs(cfg, 0))  # fmt: skip
    model.learn(1500)  # the warm-up and the first updates (compilation)
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return {"steps_per_s": steps / (time.perf_counter() - t0)}


def spawn(
    kind: str, core: int, steps: int, flags: str = FLAGS, python: str | None = None
) -> subprocess.Popen:
    env = {**os.environ, "XLA_FLAGS": flags, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [python or sys.executable, __file__, "--worker", kind, "--steps", str(steps)],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: os.sched_setaffinity(0, {core}),
    )


def result(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed ({proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])["steps_per_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000, help="timed env steps per run")
    ap.add_argument("--skip-sb3", action="store_true")
    ap.add_argument("--vmap", default="2", help="seed counts K to vmap on one core (e.g. 1,2,4)")
    ap.add_argument("--only-vmap", action="store_true", help="skip the single-run rows")
    ap.add_argument("--sbx-python", metavar="PYTHON",
                    help="also run SBX's TD3 (pip install sbx-rl) with this interpreter, "
                         "one that has auvpf and sbx-rl installed")  # fmt: skip
    ap.add_argument("--only-sbx", action="store_true",
                    help="with --sbx-python: only ours-td3, SB3 and SBX")  # fmt: skip
    ap.add_argument("--recipe", action="store_true",
                    help="also run the recipe's config (CAPS, 13 inputs, Part II)")  # fmt: skip
    ap.add_argument("--baseline-flags", action="store_true",
                    help="also run the TD3 rows with XLA's default flags")  # fmt: skip
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.steps)))
        return
    cores = sorted(os.sched_getaffinity(0))
    one = cores[-1]
    print(f"load average before: {os.getloadavg()}", flush=True)
    rows = []
    # with --only-vmap, one unvmapped seed alone: the baseline of the per-seed ratios
    kinds = ["ours-td3"] if args.only_vmap else ["ours-td3", "ours-ddpg"]
    kinds += [] if args.skip_sb3 or args.only_vmap else ["sb3-td3"]
    if args.only_sbx:
        kinds = ["ours-td3", "sb3-td3"]
    if args.recipe:
        kinds.append("ours-recipe")
    if args.sbx_python:
        kinds.append("sbx-td3")
    for kind in kinds:
        steps = args.steps // 3 if kind == "sb3-td3" else args.steps
        rate = result(
            spawn(kind, one, steps, python=args.sbx_python if kind == "sbx-td3" else None)
        )
        rows.append((kind, "1 core", rate))
        print(f"{kind:12s} 1 core   {rate:8.0f} steps/s", flush=True)
    vmaps = [] if args.only_sbx else [int(x) for x in args.vmap.split(",") if x]
    if len(cores) >= 2 and not (args.only_vmap or args.only_sbx):
        pair = [spawn("ours-td3", c, args.steps) for c in cores[:2]]
        rates = [result(p) for p in pair]
        rows.append(("ours-td3 x2", "2 cores", sum(rates)))
        print(f"ours-td3 x2  2 cores  {sum(rates):8.0f} steps/s ({rates[0]:.0f} + {rates[1]:.0f})")
    single = rows[0][2]
    for k in vmaps:
        rate = result(spawn(f"ours-td3-vmap{k}", one, args.steps))
        rows.append((f"ours-td3 vmap {k} seeds", "1 core", rate))
        print(f"ours-td3 vmap{k} 1 core {rate:8.0f} steps/s in all, {rate / k:.0f} per seed "
              f"({rate / k / single:.2f}x one unvmapped seed)", flush=True)  # fmt: skip
    if args.baseline_flags:
        base = result(spawn("ours-td3", one, args.steps, BASELINE_FLAGS))
        rows.append(("ours-td3, XLA's default flags", "1 core", base))
        print(f"ours-td3 XLA defaults 1 core {base:8.0f} steps/s", flush=True)
        for k in vmaps:
            rate = result(spawn(f"ours-td3-vmap{k}", one, args.steps, BASELINE_FLAGS))
            rows.append((f"ours-td3 vmap {k} seeds, XLA's default flags", "1 core", rate))
            print(f"ours-td3 vmap{k} XLA defaults 1 core {rate:8.0f} steps/s in all, "
                  f"{rate / k:.0f} per seed ({rate / k / base:.2f}x one unvmapped seed, "
                  "same flags)", flush=True)  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    sb3 = next((r for k, _, r in rows if k == "sb3-td3"), None)
    print("\n| trainer | cores | env steps/s (1 update/step) | vs SB3 TD3 |\n|---|---|---|---|")
    for kind, where, rate in rows:
        ratio = f"{rate / sb3:.1f}x" if sb3 else "-"
        print(f"| {kind} | {where} | {rate:.0f} | {ratio} |")


if __name__ == "__main__":
    main()
