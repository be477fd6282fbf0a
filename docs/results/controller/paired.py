"""Paired differences of the 3D RMS between two pooled compare entries on the same runs.

``python paired.py A.json B.json [...]``: for each file after the first, the mean over the
runs both entries share (the same member and reset seed; a single controller's run pairs
with every member of a pooled one on its seed) of RMS(B) − RMS(A), with a 95 %
bootstrap interval (``auvpf.evaluation.stats.bootstrap_ci``, 10,000 resamples of the runs,
seed 0), and the share of runs where B is
lower. Each file is a ``metrics.json`` of ``auvpf compare`` with one controller, or
``FILE.json:NAME`` for the controller NAME of a file with several; or a committed
evaluation, ``STUDY:SOURCE`` or ``STUDY:SOURCE:NAME`` (``docs/results/controller:
scaled/suite_val_metrics_o_k0.5``: the source's runs in ``STUDY/runs.csv.gz``,
../compact.py).
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

from auvpf.evaluation.stats import bootstrap_ci


def _runs(spec: str) -> dict[str, float]:
    """The runs' RMS of ``FILE`` (its one controller) or ``FILE:NAME`` (that controller),
    or of a committed evaluation ``STUDY:SOURCE[:NAME]``."""
    head = spec.split(":", 1)[0]
    if ":" in spec and Path(head, "evaluations.json").is_file():
        source, _, name = spec.split(":", 1)[1].partition(":")
        evals = _compact().load_evaluations(Path(head), keys=())  # the runs alone
        if source not in evals:
            raise SystemExit(f"{spec}: no evaluation {source!r} in {head} ({', '.join(evals)})")
        controllers = evals[source]["controllers"]
    else:
        path, name = spec.rsplit(":", 1) if ".json:" in spec else (spec, "")
        controllers = json.load(open(path))["controllers"]
    if name:
        entry = controllers[name]
    else:
        (entry,) = controllers.values()
    return {k: r["path_error_rms_m"] for k, r in entry["runs"].items()}


def _compact():
    """docs/results/compact.py (the packed runs), loaded by its path."""
    path = Path(__file__).resolve().parent.parent / "compact.py"
    spec = importlib.util.spec_from_file_location("compact", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _seed(key: str) -> str:
    """``s1-seed_2000`` (a pooled member's run) -> ``seed_2000``; a plain run id unchanged."""
    head, sep, rest = key.partition("-")
    return rest if sep and head[:1] == "s" and head[1:].isdigit() else key


def pairs(a: dict[str, float], b: dict[str, float]) -> list[tuple[float, float]]:
    """(a, b) RMS on the same runs: the same run id, or, where one side is a single
    controller and the other pooled, each member's run against the single one's run on
    the same reset seed."""
    shared = sorted(set(a) & set(b))
    if shared:
        return [(a[k], b[k]) for k in shared]
    sa, sb = {_seed(k) for k in a}, {_seed(k) for k in b}
    if sa == set(a):  # a is single: pair it with every member of b
        return [(a[_seed(k)], b[k]) for k in sorted(b) if _seed(k) in a]
    if sb == set(b):
        return [(a[k], b[_seed(k)]) for k in sorted(a) if _seed(k) in b]
    return []


def main(argv: list[str]) -> int:
    base = _runs(argv[0])
    for other in argv[1:]:
        pr = pairs(base, _runs(other))
        if not pr:
            raise SystemExit(f"{other}: no run in common with {argv[0]} (another scenario?)")
        d = np.array([y - x for x, y in pr])
        if not np.isfinite(d).all():
            raise SystemExit(f"{other}: a non-finite RMS among the shared runs")
        lo, hi = bootstrap_ci(d, n_boot=10_000, seed=0)
        print(f"{other}: n = {len(d)}, mean ΔRMS = {d.mean():+.4f} m [{lo:+.4f}, {hi:+.4f}], "
              f"lower on {(d < 0).mean():.0%} of runs")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
