"""Environment throughput: Gymnasium ``step`` latency and batched core vehicle-steps/s.

Run pinned to one core, e.g.::

    taskset -c 0 python benchmarks/env_throughput.py

Reports (1) microseconds per ``env.step`` of ``auvpf/PaperPath-v0`` (the
Gymnasium path, including action validation and the ``info`` dict), with a
pure-NumPy no-op env step measured in the same run as the baseline, and
(2) vehicle-steps per second of the jitted, vmapped core (``lax.scan`` over
steps) for N = 1 ... 4096 vehicles.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

import auvpf  # noqa: F401
from auvpf.tasks import TaskConfig, make_core


class _NoopEnv(gym.Env):
    """Baseline: the cheapest possible Gymnasium step with the same spaces."""

    def __init__(self) -> None:
        self.action_space = gym.spaces.Box(-1, 1, (3,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (10,), np.float32)
        self._obs = np.zeros(10, np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs.copy(), {}

    def step(self, action):
        return self._obs.copy(), 0.0, False, False, {}


def gym_step_us(env: gym.Env, n: int, repeats: int) -> tuple[float, float]:
    """Best wall-clock and process-CPU microseconds per step over ``repeats``.

    The CPU time of this process is reported beside the wall time because it
    does not count time slices given to other processes on a busy machine.
    """
    env.reset(seed=0)
    a = np.array([0.3, 0.1, -0.1], np.float32)
    for _ in range(500):
        env.step(a)
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        env.reset(seed=0)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            env.step(a)
        best_wall = min(best_wall, (time.perf_counter() - t0) / n * 1e6)
        best_cpu = min(best_cpu, (time.process_time() - c0) / n * 1e6)
    return best_wall, best_cpu


def batched_rate(n_vehicles: int, steps: int, repeats: int) -> tuple[float, float]:
    core = make_core("path", TaskConfig(max_steps=10**9))
    keys = jax.random.split(jax.random.key(0), n_vehicles)
    state, _ = jax.vmap(core.reset)(keys)
    action = jnp.tile(jnp.array([0.3, 0.1, -0.1]), (n_vehicles, 1))
    vstep = jax.vmap(core.step)

    @jax.jit
    def run(s):
        def body(s, _):
            s, obs, r, *_ = vstep(s, action)
            return s, r[0]

        return jax.lax.scan(body, s, None, length=steps)

    jax.block_until_ready(run(state))
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(run(state))
        best_wall = min(best_wall, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return n_vehicles * steps / best_wall, n_vehicles * steps / best_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20_000, help="Gymnasium steps per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    res: dict[str, object] = {"jax": jax.__version__, "device": str(jax.devices()[0])}
    res["load_average_1min"] = os.getloadavg()[0]
    noop, noop_cpu = gym_step_us(_NoopEnv(), args.steps, args.repeats)
    env = gym.make("auvpf/PaperPath-v0", max_episode_steps=10**9)
    us, us_cpu = gym_step_us(env, args.steps, args.repeats)
    raw, raw_cpu = gym_step_us(env.unwrapped, args.steps, args.repeats)
    res["gym_step_us"] = {"wall": round(us, 2), "cpu": round(us_cpu, 2)}
    res["gym_step_unwrapped_us"] = {"wall": round(raw, 2), "cpu": round(raw_cpu, 2)}
    res["noop_env_step_us"] = {"wall": round(noop, 2), "cpu": round(noop_cpu, 2)}
    print(f"load average (1 min) at start: {res['load_average_1min']:.2f}")
    print(
        f"Gymnasium step, auvpf/PaperPath-v0 via gym.make: {us:7.2f} us wall, "
        f"{us_cpu:.2f} us CPU (unwrapped {raw:.2f} / {raw_cpu:.2f} us; no-op env "
        f"baseline {noop:.2f} / {noop_cpu:.2f} us)"
    )
    rates = {}
    for n in (1, 16, 64, 256, 1024, 4096):
        steps = max(50, min(4000, 400_000 // n))
        wall, cpu = batched_rate(n, steps, args.repeats)
        rates[n] = {"wall": round(wall), "cpu": round(cpu)}
        print(
            f"batched core, N = {n:5d}: {wall / 1e6:8.3f} M vehicle-steps/s wall, "
            f"{cpu / 1e6:.3f} M per CPU-second"
        )
    res["batched_vehicle_steps_per_s"] = {str(k): v for k, v in rates.items()}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
