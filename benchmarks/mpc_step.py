"""Compute per control step of the MPC (``mpc``) against the PID's, measured in the same run.

Run pinned to one core, e.g.::

    taskset -c 0 python benchmarks/mpc_step.py
    taskset -c 0 python benchmarks/mpc_step.py --samples 96 --horizon 15

Both controllers close the loop on the paper path's task core inside one jitted
``lax.scan`` of ``--steps`` control steps (controller + plant step, as the evaluation
engine steps one lane); the best of ``--repeats`` wall-clock times over the steps gives
the milliseconds per control step, and the real-time factor is that over the control
step Δt = 0.1 s (below 1: faster than real time on this CPU). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.control.functional import device_params, functional_controller
from auvpf.control.mpc import MpcConfig, MpcPolicy
from auvpf.control.pid import load_pid
from auvpf.evaluation.engine import MixedFn
from auvpf.evaluation.scenarios import make_scenario


def ms_per_step(core, policy, steps: int, repeats: int) -> tuple[float, float]:
    """(best ms per control step, first call's seconds with compilation)."""
    fn, params = functional_controller(policy)
    ctrl = MixedFn((fn,))
    p = {"which": jnp.zeros((), jnp.int32), "p": device_params((params,))}
    s0, obs0 = core.reset(jax.random.key(0))

    @jax.jit
    def run(p, s, obs):
        def body(c, _):
            s, obs, cs = c
            action, cs = ctrl.apply(p, obs, cs, s, core)
            s, obs, *_ = core.step(s, jnp.clip(action, -1.0, 1.0))
            return (s, obs, cs), None

        (s, _, _), _ = jax.lax.scan(body, (s, obs, ctrl.init(p)), None, length=steps)
        return s.eta

    t = time.perf_counter()
    run(p, s0, obs0).block_until_ready()
    first = time.perf_counter() - t
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        run(p, s0, obs0).block_until_ready()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best / steps, first


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="control steps per timing")
    ap.add_argument("--repeats", type=int, default=3, help="timings; the best is reported")
    ap.add_argument("--samples", type=int, default=None, help="MpcConfig.samples")
    ap.add_argument("--horizon", type=float, default=None, help="MpcConfig.horizon_s [s]")
    args = ap.parse_args()
    over = {k: v for k, v in (("samples", args.samples), ("horizon_s", args.horizon))
            if v is not None}  # fmt: skip
    cfg = dataclasses.replace(MpcConfig(), **over)
    core = make_scenario("paper").make_core()
    dt = float(core.config.dt)
    pid_ms, _ = ms_per_step(core, load_pid(), args.steps, args.repeats)
    mpc_ms, first = ms_per_step(core, MpcPolicy(cfg, dt), args.steps, args.repeats)
    out = {
        "machine": platform.processor() or platform.machine(),
        "affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "mpc": dataclasses.asdict(cfg),
        "steps": args.steps,
        "pid_ms_per_step": round(pid_ms, 4),
        "mpc_ms_per_step": round(mpc_ms, 3),
        "mpc_over_pid": round(mpc_ms / pid_ms, 1),
        "mpc_real_time_factor": round(mpc_ms / (1e3 * dt), 3),
        "mpc_first_call_s": round(first, 1),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
