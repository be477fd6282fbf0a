"""How much of each controller's path error falls while a torque is at its limit.

::

    auvpf compare T=ddpg-residual pid=pid --scenario suite:val --seeds 50 \\
        --save-trajectories --out /tmp/sat --no-figures
    python docs/results/controller/saturation_budget.py /tmp/sat [--after 5] [--vehicle remus100]

A step is *saturated* when τ_q or τ_r (the pitch and heading torques) sits at one of the
vehicle's bounds, within 0.01 N m. For each controller the script pools
every run's steps and prints: the mean squared 3D path error (RMS² pooled over the runs),
the share of steps that are saturated, and the share of Σ e² that falls on saturated
steps and on the steps up to ``--after`` seconds after one (the turn's end). What is left,
Σ e² outside those windows over all steps, is the error a controller could lower with a
torque that the bound still allows.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

TOL = 0.01  # N m: how close to the bound counts as at it


def saturated(tau_q: np.ndarray, tau_r: np.ndarray, lo: tuple, hi: tuple) -> np.ndarray:
    """Per step: τ_q or τ_r at a bound (``lo``/``hi`` = (τ_q, τ_r) bounds), within :data:`TOL`."""
    at = lambda x, a, b: (np.asarray(x) <= a + TOL) | (np.asarray(x) >= b - TOL)  # noqa: E731
    return at(tau_q, lo[0], hi[0]) | at(tau_r, lo[1], hi[1])


def widen(mask: np.ndarray, steps: int) -> np.ndarray:
    """``mask`` with each true step extended ``steps`` steps forward (within the run)."""
    out = mask.copy()
    for k in range(1, min(steps, len(mask)) + 1):
        out[k:] |= mask[:-k]
    return out


def shares(e: np.ndarray, sat: np.ndarray, after_steps: int) -> dict[str, float]:
    """Sums of one run: ``steps``, ``sat_steps``, ``e2`` (Σ e²), ``e2_sat`` (on saturated
    steps) and ``e2_window`` (on saturated steps and ``after_steps`` after each)."""
    e2 = np.asarray(e, float) ** 2
    return {
        "steps": float(len(e2)),
        "sat_steps": float(sat.sum()),
        "e2": float(e2.sum()),
        "e2_sat": float(e2[sat].sum()),
        "e2_window": float(e2[widen(sat, after_steps)].sum()),
    }


def budget(folder: Path, lo: tuple, hi: tuple, after_s: float) -> dict[str, float]:
    """The pooled shares of one controller's runs (``folder`` = ``runs/<controller>``)."""
    from auvpf.trajectory import load_run

    total = dict.fromkeys(("steps", "sat_steps", "e2", "e2_sat", "e2_window"), 0.0)
    runs = sorted(p for p in folder.iterdir() if p.is_dir())
    if not runs:
        raise ValueError(f"{folder}: no run folders (run the compare with --save-trajectories)")
    for run in runs:
        tr = load_run(run)
        dt = float(np.median(np.diff(tr["time"])))
        sat = saturated(tr["tau_q"], tr["tau_r"], lo, hi)
        for k, v in shares(tr["path_error"], sat, round(after_s / dt)).items():
            total[k] += v
    total["runs"] = float(len(runs))
    return total


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="an `auvpf compare --save-trajectories` output")
    ap.add_argument("--after", type=float, default=5.0, help="seconds after a saturated step")
    ap.add_argument("--vehicle", default="remus100", help="the vehicle whose bounds apply")
    a = ap.parse_args(argv)
    from auvpf.vehicle.params import load_vehicle

    p = load_vehicle(a.vehicle)
    lo, hi = p.tau_min[1:], p.tau_max[1:]
    root = a.folder / "runs"
    if not root.is_dir():
        print(f"{root}: no such folder", file=sys.stderr)
        return 2
    print(f"| controller | runs | MS [m²] | saturated steps | Σe² on them | "
          f"+ {a.after:g} s after | MS outside [m²] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for ctrl in sorted(d for d in root.iterdir() if d.is_dir()):
        b = budget(ctrl, lo, hi, a.after)
        ms = b["e2"] / b["steps"]
        print(f"| {ctrl.name} | {b['runs']:.0f} | {ms:.3f} | {b['sat_steps'] / b['steps']:.1%} | "
              f"{b['e2_sat'] / b['e2']:.0%} | {b['e2_window'] / b['e2']:.0%} | "
              f"{(b['e2'] - b['e2_window']) / b['steps']:.3f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
