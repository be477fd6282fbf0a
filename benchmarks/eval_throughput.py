"""Evaluation throughput: the rollout engine against the Gymnasium loop, in one run.

Run pinned to one core, e.g.::

    taskset -c 1 python benchmarks/eval_throughput.py

Reports, for each controller (default: the PID baseline and the shipped
``td3-paper``) and N = 1, 4, 16, 64, 256, 1024 Part II runs (reset seeds
1000, 1001, ...; every run until it completes or the 3,000 s limit):

* the engine's wall time with compilation (the first call for that batch
  shape) and without (a second, identical call), runs per second and
  vehicle-steps per second (rows of the runs, not the masked steps of lanes
  that ended early) without compilation;
* the Gymnasium loop's (:func:`auvpf.evaluation.rollout` +
  :func:`~auvpf.evaluation.metrics.compute_metrics`, what every evaluation ran
  before the engine) runs per second on ``--gym-runs`` of the same runs; the
  loop runs one run at a time, so its rate does not depend on N;
* the speed-up, engine runs/s over Gymnasium runs/s.

Then the peak memory (max RSS of a fresh process) of 1,000 paper-path runs of
``td3-paper`` (it never completes the path: 1,000 × 30,000 steps, the worst
case) with every metric, one trajectory kept (what a figure draws) and
``high_freq_power_share`` (the one per-step buffer: 8 bytes per step and run).
CPU time of this process is printed beside the wall time: on a shared machine
it does not count time slices given to other processes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import numpy as np

MEMORY_CHILD = """
import os, resource, sys, time, dataclasses
os.environ.setdefault("XLA_FLAGS", {flags!r})
t0, c0 = time.perf_counter(), time.process_time()
from auvpf.evaluation.comparison import resolve_policy
from auvpf.evaluation.engine import run_policies
from auvpf.evaluation.scenarios import make_scenario
sc = make_scenario("paper")
sc = dataclasses.replace(sc, runs=tuple((f"paper_{{i}}", 0, None) for i in range({n})))
(lanes,) = run_policies(sc, [resolve_policy({controller!r})], keep=[[0]])
steps = sum(lane.metrics["steps"] for lane in lanes)
assert all(lane.metrics["high_freq_power_share"] is not None for lane in lanes)
print(steps, time.perf_counter() - t0, time.process_time() - c0,
      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def load(spec: str):
    from auvpf.evaluation.comparison import resolve_policy

    return resolve_policy(spec)


def engine_times(spec: str, n: int, precision: str = "float64") -> dict[str, float]:
    """Two identical engine calls on n Part II runs: with and without compilation."""
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario

    sc = make_scenario("part2", seeds=n)
    policy = load(spec)
    out = {}
    for label in ("first", "second"):
        t0, c0 = time.perf_counter(), time.process_time()
        (lanes,) = run_policies(sc, [policy], precision=precision)
        out[f"{label}_wall_s"] = time.perf_counter() - t0
        out[f"{label}_cpu_s"] = time.process_time() - c0
    out["steps"] = float(sum(lane.metrics["steps"] for lane in lanes))
    out["completed"] = float(sum(lane.metrics["completed"] for lane in lanes))
    return out


def gym_times(spec: str, n: int) -> dict[str, float]:
    """The Gymnasium loop on the first n Part II runs (after one warm-up run)."""
    from auvpf.evaluation.comparison import controller_task
    from auvpf.evaluation.metrics import compute_metrics
    from auvpf.evaluation.rollout import rollout
    from auvpf.evaluation.scenarios import make_scenario

    sc = make_scenario("part2", seeds=n + 1)
    policy = load(spec)
    env = sc.make_env(controller_task(policy))
    steps = 0
    t0 = c0 = 0.0
    for i, (_, seed, options) in enumerate(sc.runs):
        if i == 1:  # run 0 compiles the env's step: not counted
            t0, c0 = time.perf_counter(), time.process_time()
        tr = rollout(policy, env, seed=seed, options=options)
        compute_metrics(tr.columns, tr.waypoints)
        if i >= 1:
            steps += len(tr)
    env.close()
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "runs": float(n), "steps": float(steps)}  # fmt: skip


def memory(spec: str, n: int) -> dict[str, float]:
    code = MEMORY_CHILD.format(flags=os.environ["XLA_FLAGS"], n=n, controller=spec)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"memory run failed:\n{out.stderr}")
    steps, wall, cpu, rss_kb = out.stdout.split()[-4:]
    return {"runs": float(n), "steps": float(steps), "wall_s": float(wall),
            "cpu_s": float(cpu), "peak_rss_mib": float(rss_kb) / 1024}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="1,4,16,64,256,1024", help="numbers of runs N")
    p.add_argument("--controllers", default="pid,td3-paper", help="controller specs")
    p.add_argument("--gym-runs", type=int, default=3, help="runs timed in the Gymnasium loop")
    p.add_argument("--memory-runs", type=int, default=1000, help="paper-path runs (0: skip)")
    p.add_argument("--memory-controller", default="td3-paper")
    p.add_argument(
        "--precisions",
        default="float64,float32",
        help="the MLP lanes' arithmetic, each timed (docs/evaluation.md, Precision)",
    )
    p.add_argument("--json", default=None, help="write the results here")
    a = p.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    load_avg = os.getloadavg()[0]
    print(f"load average at start: {load_avg:.2f}; XLA_FLAGS={os.environ['XLA_FLAGS']}")
    results: dict[str, object] = {"load_average_start": load_avg, "sizes": sizes}
    for spec in a.controllers.split(","):
        g = gym_times(spec, a.gym_runs)
        gym_rate = g["runs"] / g["wall_s"]
        print(f"\n{spec}: Gymnasium loop {gym_rate:.3f} runs/s, "
              f"{g['steps'] / g['wall_s']:,.0f} vehicle-steps/s ({g['runs']:.0f} runs, "
              f"{g['wall_s']:.1f} s wall, {g['cpu_s']:.1f} s CPU)")  # fmt: skip
        print(
            "      N | precision | with compile [s] | run [s] (CPU) | runs/s | "
            "vehicle-steps/s | speed-up"
        )
        rows = []
        for n in sizes:
            for prec in a.precisions.split(","):
                e = engine_times(spec, n, prec)
                rate = n / e["second_wall_s"]
                row = {"n": n, "precision": prec, **e, "runs_per_s": rate,
                       "steps_per_s": e["steps"] / e["second_wall_s"],
                       "speedup": rate / gym_rate}  # fmt: skip
                rows.append(row)
                print(f"  {n:5d} | {prec:9s} | {e['first_wall_s']:16.2f} | "
                      f"{e['second_wall_s']:7.2f} ({e['second_cpu_s']:5.2f}) | {rate:6.1f} | "
                      f"{row['steps_per_s']:15,.0f} | {row['speedup']:7.0f}x")  # fmt: skip
        results[spec] = {"gym": {**g, "runs_per_s": gym_rate}, "engine": rows}
    if a.memory_runs > 0:
        m = memory(a.memory_controller, a.memory_runs)
        print(f"\npeak memory, {a.memory_runs} paper-path runs of {a.memory_controller} "
              f"({m['steps']:,.0f} vehicle-steps, fresh process): {m['peak_rss_mib']:,.0f} MiB; "
              f"{m['wall_s']:.1f} s wall, {m['cpu_s']:.1f} s CPU")  # fmt: skip
        results["memory"] = m
    results["load_average_end"] = os.getloadavg()[0]
    print(f"load average at end: {results['load_average_end']:.2f}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
