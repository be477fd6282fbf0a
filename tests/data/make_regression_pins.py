"""Write ``regression_pins.json``: the shipped paper policies and the PID, as they run now.

Run it only for a deliberate change of behaviour, and say so in the commit::

    python tests/data/make_regression_pins.py

It records, for ``td3-paper``, ``ddpg-paper`` and ``pid`` on the paper path and on
Part II reset seeds 1000-1009, each run's completion, 3D path-error RMS and
chattering index (the rollout engine, as ``auvpf compare`` runs them).
``tests/test_regression_pins.py`` checks that they still run so.
"""

from __future__ import annotations

import json
from pathlib import Path

CONTROLLERS = ("td3-paper", "ddpg-paper", "pid")
SCENARIOS = {"paper": {}, "part2": {"seeds": 10}}
KEYS = ("completed", "path_error_rms_m", "chattering_index")


def measure() -> dict:
    from auvpf.evaluation.scoring import score_policies

    out: dict = {}
    for name, kw in SCENARIOS.items():
        scores = score_policies(list(CONTROLLERS), name, spectral=False, **kw)
        out[name] = {
            ctrl: {run: {k: m[k] for k in KEYS} for run, m in s["per_run"].items()}
            for ctrl, s in zip(CONTROLLERS, scores, strict=True)
        }
    return out


if __name__ == "__main__":
    path = Path(__file__).with_name("regression_pins.json")
    path.write_text(json.dumps(measure(), indent=1) + "\n")
    print(f"wrote {path}")
