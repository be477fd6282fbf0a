"""The LOS + PID's path error against the desired surge speed (a diagnostic, validation data).

::

    python docs/results/controller/speed_scaling.py [--paths 50] [--speeds 0.7,1.0,1.25,1.5]

Runs the PID (``pid``, the tuned defaults) on the first ``--paths`` ``suite:val`` paths with
the desired speed u_d fixed at each value (the suite draws it from [1.0, 1.5] m/s; the path
geometry is the same, the generator's draws unchanged), and prints the completion, the
mean 3D RMS and its 95 % bootstrap interval over the paths.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--paths", type=int, default=50)
    ap.add_argument("--speeds", default="0.7,1.0,1.25,1.5")
    a = ap.parse_args(argv)
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario, suite_config
    from auvpf.evaluation.stats import bootstrap_ci

    base = make_scenario("suite:val", seeds=a.paths)
    print("| u_d [m/s] | completed | mean 3D RMS [m] [95 % CI] |")
    print("|---|---|---|")
    for v in (float(s) for s in a.speeds.split(",")):
        cfg = suite_config().replace(desired_speed_range=(v, v))
        sc = dataclasses.replace(base, env_kwargs={**base.env_kwargs, "config": cfg})
        res = run_policies(sc, [load_pid("pid")])[0]
        rms = np.array([r.metrics["path_error_rms_m"] for r in res], float)
        done = sum(bool(r.metrics["completed"]) for r in res)
        lo, hi = bootstrap_ci(rms)
        print(f"| {v:g} | {done}/{len(res)} | {rms.mean():.3f} [{lo:.3f}, {hi:.3f}] |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
