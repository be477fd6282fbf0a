"""Where a training step's time goes: the trainer's jitted chunk, one piece at a time.

Each row is one configuration of the real trainer (``training.loop.make_chunk``),
run in its own process pinned to one core with XLA single-threaded, after
compilation and warm-up; the cost of a piece is the difference in µs per env
step between two rows that differ only in it:

- ``collect``: the paper's config with no update at all (``learning_starts``
  past the run): actor forward, exploration noise, env step, replay insert;
- ``paper``: + one TD3 update per step (critic every step, actor and targets
  every 2nd, batch 128, Table 1): the update;
- ``paper-b256``: the same with batch 256 (128 rows more): the share that scales
  with the batch;
- ``paper-chunk100``: chunks of 100 steps instead of 1,000: the host round-trip
  per chunk (logs, flags);
- ``recipe``: the recipe's Part I (13 inputs, CAPS): CAPS and the wider input;
- ``recipe-nocaps``: the recipe without CAPS;
- ``residual-dr``: controller row M's Part I (residual PID, ILOS off in Part I's
  attitude task, every disturbance model): the disturbance models and the PID;
- ``paper-vmapK``: K seeds vmapped in one process (steps/s per seed).

Each row also reports the update's arithmetic, counted by XLA
(``compiled.cost_analysis()``): the critic half (target, critic gradient, Adam)
every update and the actor half (actor gradient through Q_1, CAPS, Adam, soft
targets) every ``policy_delay``-th, as MFLOP per env step, and the rate it
reaches; and ``matmul`` measures the dense rate of this core in the same run
(a (128, 200) x (200, 200) float32 product in a scan), the ceiling that rate is
compared with.

Run by hand (not part of the tests)::

    python benchmarks/train_profile.py [--steps 10000] [--core 1]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

FLAGS = "--xla_cpu_multi_thread_eigen=false"
ROOT = Path(__file__).resolve().parents[1]

VARIANTS: dict[str, dict] = {
    "collect": {"config": None, "train": {"learning_starts": 10**9}},
    "paper": {"config": None},
    "paper-b256": {"config": None, "agent": {"batch_size": 256}},
    "paper-chunk100": {"config": None, "train": {"chunk_steps": 100}},
    "recipe": {"config": "src/auvpf/data/configs/recipe.toml"},
    "recipe-nocaps": {"config": "src/auvpf/data/configs/recipe.toml",
                      "agent": {"caps_temporal": 0.0, "caps_spatial": 0.0}},
    "residual-dr": {"config": "docs/results/controller/configs/m_residual_dr.toml"},
    "paper-vmap1": {"config": None, "seeds": 1},
    "paper-vmap2": {"config": None, "seeds": 2},
    "paper-vmap4": {"config": None, "seeds": 4},
    "matmul": {},
}  # fmt: skip


def _flops(fn, *args) -> float:
    """XLA's count of the floating-point operations of ``fn(*args)`` (both branches of a
    ``cond`` are counted)."""
    import jax

    ca = jax.jit(fn).lower(*args).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return float(ca.get("flops", float("nan")))


def update_flops(agent, obs_size: int) -> dict:
    """MFLOP of one TD3 update's critic half and actor half, and per env step."""
    import jax
    import jax.numpy as jnp

    from auvpf.agents.replay import Batch

    c = agent.config
    b = c.batch_size
    batch = Batch(jnp.ones((b, obs_size)), jnp.zeros((b, 3)), jnp.zeros(b),
                  jnp.ones((b, obs_size)), jnp.zeros(b))  # fmt: skip
    state = agent.init(jax.random.PRNGKey(0))
    both = _flops(agent.update, state, batch, jax.random.PRNGKey(1))

    def critic_half(st, bt, key):
        y = agent.critic_target(st, bt, agent.smoothing_noise(key, bt.action.shape))
        g = jax.grad(lambda p: agent.critic_loss(p, bt, y)[0])(st.critic)
        upd, _ = agent.critic_tx.update(g, st.critic_opt, st.critic)
        return upd

    critic = _flops(critic_half, state, batch, jax.random.PRNGKey(1))
    actor = both - critic
    return {"mflop_critic": critic / 1e6, "mflop_actor": actor / 1e6,
            "mflop_per_step": (critic + actor / c.policy_delay) / 1e6}  # fmt: skip


def matmul_rate(n_iter: int = 3000) -> float:
    """GFLOP/s of a (128, 200) x (200, 200) float32 product repeated in a scan."""
    import jax
    import jax.numpy as jnp

    w = jax.random.normal(jax.random.PRNGKey(0), (200, 200)) * 0.05

    @jax.jit
    def run(x):
        return jax.lax.scan(lambda h, _: (jnp.tanh(h @ w), None), x, None, length=n_iter)[0]

    x = jnp.ones((128, 200))
    jax.block_until_ready(run(x))
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(run(x))
        best = min(best, time.perf_counter() - t)
    return 2 * 128 * 200 * 200 * n_iter / best / 1e9


def worker(name: str, steps: int) -> dict:
    """Measure one variant in this (already pinned) process."""
    import jax

    if name == "matmul":
        return {"gflops": matmul_rate()}

    from auvpf.training.config import load_config
    from train_throughput import trainer_chunk  # this folder (sys.path[0] of a script)

    v = VARIANTS[name]
    over: dict = {"train": {"learning_starts": 1000, "chunk_steps": 1000, **v.get("train", {})}}
    if "agent" in v:
        over["agent"] = v["agent"]
    cfg = load_config("td3", str(ROOT / v["config"]) if v["config"] else None,
                      overrides=over)  # fmt: skip
    n = v.get("seeds", 0)
    agent, core, chunk, carry = trainer_chunk(cfg, n)
    per = cfg.train.chunk_steps
    t0 = time.perf_counter()
    carry, _ = chunk(carry)  # compilation + the random warm-up
    jax.block_until_ready(carry)
    compile_s = time.perf_counter() - t0
    for _ in range(max(1, 2000 // per)):  # first updates
        carry, _ = chunk(carry)
    jax.block_until_ready(carry)
    n_chunks = max(1, steps // per)
    t = time.perf_counter()
    for _ in range(n_chunks):
        carry, _ = chunk(carry)
    jax.block_until_ready(carry)
    dt = time.perf_counter() - t
    out = {"steps_per_s_per_seed": n_chunks * per / dt, "seeds": max(n, 1),
           "first_chunk_s": compile_s}  # fmt: skip
    if cfg.train.learning_starts < 10**9:
        out.update(update_flops(agent, core.obs_size))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000, help="timed env steps per variant")
    ap.add_argument("--core", type=int, default=None, help="core to pin to (default: the last)")
    ap.add_argument("--only", default=None, help="comma-separated variants")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.steps)))
        return
    core = args.core if args.core is not None else sorted(os.sched_getaffinity(0))[-1]
    names = args.only.split(",") if args.only else list(VARIANTS)
    print(f"load average before: {os.getloadavg()}", flush=True)
    res: dict[str, dict] = {}
    for name in names:
        env = {**os.environ, "XLA_FLAGS": FLAGS, "OMP_NUM_THREADS": "1"}
        out = subprocess.run(
            [sys.executable, __file__, "--worker", name, "--steps", str(args.steps)],
            env=env, capture_output=True, text=True, check=False,
            preexec_fn=lambda: os.sched_setaffinity(0, {core}),
        )  # fmt: skip
        if out.returncode != 0:
            print(f"{name}: failed\n{out.stderr[-1500:]}", flush=True)
            continue
        res[name] = json.loads(out.stdout.strip().splitlines()[-1])
        r = res[name]
        if name == "matmul":
            print(f"{name:15s} {r['gflops']:8.1f} GFLOP/s dense float32", flush=True)
            continue
        print(f"{name:15s} {r['steps_per_s_per_seed']:8.0f} steps/s per seed "
              f"({1e6 / r['steps_per_s_per_seed']:7.0f} µs/step; first chunk "
              f"{r['first_chunk_s']:.1f} s)", flush=True)  # fmt: skip
        if "mflop_per_step" in r:
            rate = r["mflop_per_step"] * r["steps_per_s_per_seed"] * r["seeds"] / 1e3
            print(f"{'':15s} update: {r['mflop_critic']:.1f} MFLOP critic half + "
                  f"{r['mflop_actor']:.1f} actor half = {r['mflop_per_step']:.1f} per env "
                  f"step, {rate:.1f} GFLOP/s", flush=True)  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    us = {k: 1e6 / v["steps_per_s_per_seed"] for k, v in res.items() if k != "matmul"}

    def diff(a: str, b: str) -> str:
        return f"{us[a] - us[b]:.0f}" if a in us and b in us else "–"

    print("\n| piece | µs per env step | from |\n|---|---|---|")
    for piece, a, b in (
        ("collection (actor, noise, env step, replay insert)", "collect", None),
        ("one TD3 update (batch 128, actor every 2nd step)", "paper", "collect"),
        ("batch 128 → 256 (128 rows more)", "paper-b256", "paper"),
        ("host round-trip: chunks of 100 instead of 1,000 steps", "paper-chunk100", "paper"),
        ("CAPS (λ_T, λ_S)", "recipe", "recipe-nocaps"),
        ("13 inputs and the recipe's Part I, without CAPS", "recipe-nocaps", "paper"),
        ("residual PID + every disturbance model (row M, Part I)", "residual-dr", "recipe"),
    ):
        val = f"{us[a]:.0f}" if b is None and a in us else diff(a, b) if b else "–"
        print(f"| {piece} | {val} | {a}{' − ' + b if b else ''} |")
    print("\n| seeds vmapped on one core | steps/s per seed | all seeds |\n|---|---|---|")
    for k in (1, 2, 4):
        r = res.get(f"paper-vmap{k}")
        if r:
            s = r["steps_per_s_per_seed"]
            print(f"| {k} | {s:.0f} | {s * k:.0f} |")


if __name__ == "__main__":
    main()
