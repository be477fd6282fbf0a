"""Paired differences of the 3D RMS between two pooled compare entries on the same runs.

``python paired.py A.json B.json [...]``: for each file after the first, the mean over the
runs both entries share (the same member and reset seed) of RMS(B) − RMS(A), with a 95 %
bootstrap interval (``auvpf.evaluation.stats.bootstrap_ci``, 10,000 resamples of the runs,
seed 0), and the share of runs where B is
lower. Each file is a ``metrics.json`` of ``auvpf compare`` with one pooled controller.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from auvpf.evaluation.stats import bootstrap_ci


def _runs(path: str) -> dict[str, float]:
    (entry,) = json.load(open(path))["controllers"].values()
    return {k: r["path_error_rms_m"] for k, r in entry["runs"].items()}


def main(argv: list[str]) -> int:
    base = _runs(argv[0])
    for other in argv[1:]:
        b = _runs(other)
        keys = sorted(set(base) & set(b))
        if not keys:
            raise SystemExit(f"{other}: no run in common with {argv[0]} (another scenario?)")
        d = np.array([b[k] - base[k] for k in keys])
        if not np.isfinite(d).all():
            raise SystemExit(f"{other}: a non-finite RMS among the shared runs")
        lo, hi = bootstrap_ci(d, n_boot=10_000, seed=0)
        print(f"{other}: n = {len(d)}, mean ΔRMS = {d.mean():+.4f} m [{lo:+.4f}, {hi:+.4f}], "
              f"lower on {(d < 0).mean():.0%} of runs")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
