"""How often do the recipe's training tasks reach z < 0? (the surface decision, docs/model.md)

Run: ``PYTHONPATH=src python docs/results/robustness/surface_evidence.py 16`` (16 episodes
per task and controller, reset seeds 10000...); the output is surface_evidence.json.
Each episode runs with ``terminate_at_surface = true``; "surfaced" counts the episodes
that reached z < 0. The shipped ``td3`` was trained with recipe.toml.
"""

import json
import math
import sys

import jax
import numpy as np

from auvpf.training.config import load_config, shipped_config, task_config
from auvpf.control.functional import functional_controller
from auvpf.evaluation.comparison import controller_task, resolve_policy
from auvpf.evaluation.engine import simulate_group
from auvpf.tasks import make_core

N = int(sys.argv[1]) if len(sys.argv) > 1 else 16
cfg = load_config("td3", shipped_config("recipe"))
out = {}
for part_name in ("part1", "part2"):
    part = getattr(cfg, part_name)
    tc = task_config(cfg, part).replace(terminate_at_surface=True)
    core = make_core(part.task, tc)
    # reset depths of the task's episodes (P0 plus the start offset)
    z0 = [float(core.reset(jax.random.key(s))[0].eta[2]) for s in range(200)]
    row = {
        "task": part.task,
        "max_steps": core.max_steps,
        "start_depth_m": {
            "min": min(z0),
            "median": float(np.median(z0)),
            "below_5m_share": float(np.mean(np.array(z0) < 5.0)),
        },
    }
    for spec in ("td3", "pid") if part.task == "path" else ("td3",):
        pol = resolve_policy(spec)
        fn, params = functional_controller(pol)
        ov = controller_task(pol) or {"observation": "paper", "theta_d_max": math.pi / 2}
        core = make_core(part.task, tc.replace(**ov))
        res = simulate_group(
            core,
            [fn],
            [(0, params)],
            list(range(10_000, 10_000 + N)),
            np.full((N, 4), np.nan, np.float32),
            core.max_steps,
            spectral=False,
        )
        reasons = [
            r.meta["failure"] or ("completed" if r.metrics["completed"] else "time limit")
            for r in res[0]
        ]
        row[spec] = {k: reasons.count(k) for k in sorted(set(reasons))}
    out[part_name] = row
print(json.dumps(out, indent=1))
