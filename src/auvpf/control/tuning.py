"""Reproducible tuning of the PID baseline's gains on Part II random paths.

Procedure (seeded; never touches the paper's test path):

1. Draw ``n_paths`` Part II scenarios with ``auvpf/PathFollowing-v0``
   ``reset(seed=s)`` for s = 0, 1, … (random P0 → WP1 → WP2, random initial
   attitude and desired speed, Table 2). Evaluation uses seeds from 1000 on.
2. Random search: ``n_random`` gain sets drawn log-uniformly within
   :data:`GAIN_RANGES` by ``numpy.random.default_rng(seed)``, plus the
   starting gains.
3. Pattern (compass) search from the best: each round tries every gain
   multiplied and divided by a step factor (2, then shrinking by √2 whenever
   no move improves), and keeps the best improving move.

The cost of a gain set is the mean over the paths of

    J = RMS 3D path error [m] + 5 · RMS u_e [m/s] + 10 · chattering index [1/s]
        + 20 · (not completed)

(the u_e term keeps the search from buying path accuracy by sailing slower
than the desired speed; the chattering term from bang-bang gains)

with each run lasting until the last waypoint is reached or ``max_time_s``
(the terms are the metrics of docs/evaluation.md; a run that fails, e.g. by
pitching past the limit, has not completed). This module is the search; the
runs are priced by the ``evaluate`` it is given (the layering: ``control`` is
below ``evaluation``, so it never imports the rollout engine).
:func:`auvpf.evaluation.pid_cost.evaluate_gains` runs all candidates × paths
as one batch of the rollout engine (:mod:`auvpf.evaluation.engine`) with the
PID's JAX function, whose runs are those of the shipped
:class:`~auvpf.control.pid.PidPolicy` in the Gymnasium env (the engine's
equivalence tests), so the result is the same controller that
``auvpf evaluate --policy pid`` runs. Run
``auvpf tune-pid --seed 0 --out gains.json``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from auvpf.control.pid import PidGains
from auvpf.seeds import TUNING

__all__ = ["GAIN_RANGES", "START_GAINS", "Evaluate", "TuningResult", "run_cost", "tune_pid"]

#: log-uniform search ranges of the random phase (gain name -> (low, high))
GAIN_RANGES: dict[str, tuple[float, float]] = {
    "surge_ff": (0.8, 3.0),
    "surge_kp": (1.0, 40.0),
    "surge_ki": (0.01, 5.0),
    "pitch_kp": (1.0, 40.0),
    "pitch_ki": (0.001, 2.0),
    "pitch_kd": (0.5, 40.0),
    "heading_kp": (1.0, 40.0),
    "heading_ki": (0.001, 1.0),
    "heading_kd": (0.5, 40.0),
}

#: the hand-set starting point of the search (the shipped defaults are its result)
START_GAINS = PidGains(
    surge_ff=1.62, surge_kp=8.0, surge_ki=1.0,
    pitch_kp=6.0, pitch_ki=0.2, pitch_kd=6.0,
    heading_kp=4.0, heading_ki=0.0, heading_kd=4.0,
)  # fmt: skip

W_SPEED = 5.0  # cost weight of the RMS surge-speed error [s]
W_CHATTER = 10.0  # cost weight of the chattering index [s]
W_INCOMPLETE = 20.0  # cost of a run that does not reach the last waypoint [m]

#: what :func:`tune_pid` calls to price candidates: ``evaluate(gains, path_seeds,
#: max_time_s=...)`` -> the cost J of each gain set (shape ``(len(gains),)``)
Evaluate = Callable[..., np.ndarray]


def run_cost(metrics: Mapping[str, Any]) -> float:
    """The cost J (module docstring) of one run, from its metrics (docs/evaluation.md)."""
    return float(
        metrics["path_error_rms_m"]
        + W_SPEED * metrics["u_e_rms_mps"]
        + W_CHATTER * metrics["chattering_index"]
        + W_INCOMPLETE * (not metrics["completed"])
    )


@dataclass
class TuningResult:
    """Outcome of :func:`tune_pid`."""

    gains: PidGains
    cost: float
    start_cost: float
    history: list[dict[str, Any]]
    settings: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``{"gains": ..., ...}``, loadable by ``auvpf.control.pid.load_pid``)."""
        return {
            "gains": self.gains.to_dict(),
            "cost": self.cost,
            "start_cost": self.start_cost,
            "settings": self.settings,
            "history": self.history,
        }


def _sample(rng: np.random.Generator, start: PidGains) -> PidGains:
    vals = {k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            for k, (lo, hi) in GAIN_RANGES.items()}  # fmt: skip
    return replace(start, **vals)


def tune_pid(
    evaluate: Evaluate,
    *,
    seed: int = 0,
    n_paths: int = 16,
    n_random: int = 48,
    rounds: int = 24,
    max_time_s: float = 900.0,
    start: PidGains | None = None,
    log: Any = None,
) -> TuningResult:
    """Tune the PID gains by seeded random search + pattern search (module docstring).

    Parameters
    ----------
    evaluate : callable
        Prices the candidates (:data:`Evaluate`); the rollout engine's is
        :func:`auvpf.evaluation.pid_cost.evaluate_gains`.
    seed : int
        Seed of the random search (the path seeds are 0 … n_paths − 1).
    n_paths : int
        Number of Part II paths in the cost.
    n_random : int
        Random candidates besides ``start``.
    rounds : int
        Pattern-search rounds.
    max_time_s : float
        Time limit of each run [s].
    start : PidGains, optional
        Starting gains (:data:`START_GAINS` when omitted).
    log : callable, optional
        Called with a progress line.

    Returns
    -------
    TuningResult
    """
    say = log or (lambda _msg: None)
    start = start if start is not None else START_GAINS
    if not 1 <= n_paths <= len(TUNING):
        raise ValueError(
            f"n_paths = {n_paths}: the tuning paths are reset seeds "
            f"{TUNING.start}-{TUNING.stop - 1} (auvpf.seeds), so 1 to {len(TUNING)}"
        )
    seeds = tuple(TUNING[:n_paths])
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    cands = [start] + [_sample(rng, start) for _ in range(n_random)]
    costs = evaluate(cands, seeds, max_time_s=max_time_s)
    start_cost = float(costs[0])
    i = int(np.argmin(costs))
    best, best_cost = cands[i], float(costs[i])
    history = [{"phase": "random", "cost": best_cost, "candidates": len(cands)}]
    say(f"random search: start J={start_cost:.4f}, best J={best_cost:.4f} "
        f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    factor = 2.0
    for r in range(rounds):
        moves = []
        for k in GAIN_RANGES:
            v = getattr(best, k)
            moves += [replace(best, **{k: v * factor}), replace(best, **{k: v / factor})]
        costs = evaluate(moves, seeds, max_time_s=max_time_s)
        j = int(np.argmin(costs))
        if costs[j] < best_cost:
            best, best_cost = moves[j], float(costs[j])
        else:
            factor = math.sqrt(factor)
        history.append({"phase": f"pattern {r + 1}", "cost": best_cost, "factor": factor})
        say(f"pattern round {r + 1}: J={best_cost:.4f} step x{factor:.3f} "
            f"({time.perf_counter() - t0:.0f} s)")  # fmt: skip
    settings = {"seed": seed, "path_seeds": list(seeds), "n_random": n_random,
                "rounds": rounds, "max_time_s": max_time_s, "w_speed": W_SPEED,
                "w_chatter": W_CHATTER, "w_incomplete": W_INCOMPLETE,
                "start": start.to_dict()}  # fmt: skip
    rounded = PidGains(**{k: float(f"{v:.4g}") for k, v in best.to_dict().items()})
    return TuningResult(rounded, best_cost, start_cost, history, settings)
