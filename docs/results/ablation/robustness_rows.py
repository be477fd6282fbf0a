"""Pool an ``auvpf robustness`` sweep's per-seed controllers into one row each.

::

    auvpf robustness --policy E0=... --policy E1=... --policy E2=... --policy F0=... ... \\
        --policy pid --out DIR ...
    python docs/results/ablation/robustness_rows.py DIR/runs.csv > robustness_rows.md

Controllers named ``<row><seed>`` (``E0``, ``E1``, ``E2``) are pooled into ``<row>``; the
table gives, per sweep and level, completion and mean 3D path-error RMS over every
run of the row's seeds and scenarios, with 95 % bootstrap intervals
(``auvpf.evaluation.stats.bootstrap_ci``).
"""

from __future__ import annotations

import csv
import re
import sys
from collections import defaultdict

import numpy as np

from auvpf.evaluation.stats import bootstrap_ci


def rows(path: str) -> str:
    groups: dict[tuple[str, float, str], list[tuple[bool, float]]] = defaultdict(list)
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            name = re.sub(r"\d+$", "", r["controller"]) or r["controller"]
            rms = float(r["path_error_rms_m"])
            if not np.isfinite(rms):
                raise SystemExit(f"{path}: non-finite path_error_rms_m in run {r['run']}")
            groups[(r["sweep"], float(r["level"]), name)].append((r["completed"] == "True", rms))
    out = ["| sweep | level | row | runs | completed [95 % CI] "
           "| 3D RMS mean [95 % CI] (m) | median (m) |",
           "|---|---:|---|---:|---|---|---:|"]  # fmt: skip
    for (sweep, level, name), runs in sorted(groups.items()):
        done = np.array([c for c, _ in runs], float)
        rms = np.array([x for _, x in runs], float)
        clo, chi = bootstrap_ci(done)
        rlo, rhi = bootstrap_ci(rms)
        out.append(f"| {sweep} | {level:g} | {name} | {len(runs)} | {done.mean():.2f} "
                   f"[{clo:.2f}, {chi:.2f}] | {rms.mean():.3g} [{rlo:.3g}, {rhi:.3g}] | "
                   f"{np.median(rms):.3g} |")  # fmt: skip
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(rows(sys.argv[1]), end="")
