"""Score a finished run's Part II actor snapshots on ``suite:val`` into ``validation.csv``.

The recipe's runs were trained with ``train.snapshot_every`` before
``train.validate_every`` existed; this writes for them the rows that periodic
validation writes during training (same scorer, same columns,
``auvpf.training.validation``), so ``auvpf plot-training`` draws their
validation curves::

    python docs/results/recipe/validation_from_snapshots.py RUNS_ROOT OUT_ROOT td3-s0 td3-s1 ...

reads ``RUNS_ROOT/<run>/part2/snapshots/step_*.json`` and writes
``OUT_ROOT/<run>/part2/validation.csv``.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path


def main(runs_root: str, out_root: str, names: list[str]) -> None:
    from auvpf.control.policy import load_policy
    from auvpf.evaluation.scoring import score_policies
    from auvpf.training.validation import ValidationLog, summary_row

    files, owners = [], []
    for name in names:
        snaps = sorted(Path(runs_root, name, "part2", "snapshots").glob("step_*.json"))
        files += snaps
        owners += [name] * len(snaps)
    t0 = time.perf_counter()
    scores = score_policies([str(f) for f in files], "suite:val")
    secs = (time.perf_counter() - t0) / len(files)
    logs: dict[str, ValidationLog] = {}
    for f, name, score in zip(files, owners, scores, strict=True):
        meta = load_policy(f).meta
        step = int(meta["global_step"])
        episodes = Path(runs_root, name, "episodes.csv")
        with episodes.open(newline="") as fh:
            episode = sum(1 for r in csv.DictReader(fh)
                          if r["part"] == "2" and int(r["global_step"]) <= step)  # fmt: skip
        if name not in logs:
            logs[name] = ValidationLog(Path(out_root, name, "part2"), 2)
        logs[name].add(summary_row(2, step, episode, score, secs))
        print(f"{name} {step}: {score['completed']}/{score['runs']} "
              f"RMS {score['path_error_rms_m']:.3f} m chattering {score['chattering_index']:.3f}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
