"""Where the path error comes from: the mean squared 3D path error of each controller,
split into the approach from the displaced start, the first 40 s after each waypoint
switch, the 20 s before one, and the rest (the straight legs).

::

    auvpf compare Q=runs/q-s2/part2/policy_best.npz O=runs/o-s2/part2/policy_best.npz \\
        pid-ilos=pid-ilos pid=pid --scenario suite:val --seeds 10 --save-trajectories \\
        --out /tmp/budget --no-figures
    python docs/results/controller/error_budget.py /tmp/budget

Each share is Σ e² over the phase's steps divided by all steps of all runs, so the four
add up to the mean squared error (RMS² pooled over the runs).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from auvpf.trajectory import load_run

START_S, AFTER_S, BEFORE_S = 60.0, 40.0, 20.0


def budget(folder: Path) -> dict[str, float]:
    """The four shares of one controller's runs (``folder`` = ``runs/<controller>``)."""
    sums = dict.fromkeys(("start", "after switch", "before switch", "rest"), 0.0)
    steps = 0
    for run in sorted(p for p in folder.iterdir() if p.is_dir()):
        tr = load_run(run)
        t, e2 = tr["time"], tr["path_error"] ** 2
        switches = t[1:][np.diff(tr["waypoint_index"]) != 0]
        start = t < START_S
        after = np.zeros(len(t), bool)
        before = np.zeros(len(t), bool)
        for s in switches:
            after |= (t >= s) & (t < s + AFTER_S)
            before |= (t < s) & (t >= s - BEFORE_S)
        after &= ~start
        before &= ~(start | after)
        rest = ~(start | after | before)
        for key, mask in (("start", start), ("after switch", after),
                          ("before switch", before), ("rest", rest)):  # fmt: skip
            sums[key] += float(e2[mask].sum())
        steps += len(t)
    return {k: v / steps for k, v in sums.items()}


def main(out: str) -> None:
    print(
        "| controller | start (< 60 s) | 40 s after a switch | 20 s before one | rest | MS [m²] |"
    )
    print("|---|---|---|---|---|---|")
    for folder in sorted((Path(out) / "runs").iterdir()):
        b = budget(folder)
        cells = " | ".join(f"{v:.3f}" for v in b.values())
        print(f"| {folder.name} | {cells} | {sum(b.values()):.3f} |")


if __name__ == "__main__":
    main(sys.argv[1])
