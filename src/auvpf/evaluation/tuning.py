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
pitching past the limit, has not completed). All candidates × paths run as
one batch of the rollout engine (:mod:`auvpf.evaluation.engine`) with the
PID's JAX function, whose runs are those of the shipped
:class:`~auvpf.control.pid.PidPolicy` in the Gymnasium env (the engine's
equivalence tests), so the result is the same controller that
``auvpf evaluate --policy pid`` runs. Run
``python -m auvpf.evaluation.tuning --seed 0 --out gains.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.control.pid import PidGains, PidPolicy
from auvpf.seeds import TUNING

__all__ = ["GAIN_RANGES", "START_GAINS", "TuningResult", "evaluate_gains", "main", "tune_pid"]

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


def evaluate_gains(
    gains: Sequence[PidGains],
    path_seeds: Sequence[int] = tuple(range(8)),
    *,
    max_time_s: float = 900.0,
    current: Any = None,
    _cache: dict[str, Any] | None = None,
) -> np.ndarray:
    """Cost J (module docstring) of each gain set, averaged over the Part II paths.

    Parameters
    ----------
    gains : sequence of PidGains
        Candidates, run side by side.
    path_seeds : sequence of int
        Reset seeds of the Part II paths (``auvpf/PathFollowing-v0``).
    max_time_s : float
        Time limit of each run [s].
    current : 3 floats, optional
        A constant earth-frame current [m/s].

    Returns
    -------
    ndarray, shape (len(gains),)
    """
    from auvpf.control.functional import pid_fn, pid_params
    from auvpf.envs.common import build_core
    from auvpf.evaluation.engine import simulate_group

    if not gains:
        raise ValueError("evaluate_gains needs at least one gain set")
    cache = _cache if _cache is not None else {}
    key = ("core", None if current is None else tuple(current))
    if key not in cache:
        cache[key] = build_core("path", current=current)
    core = cache[key]
    pid = PidPolicy(dt=core.dt)
    fn = pid_fn(pid.tau_min, pid.tau_max, pid.obs_max, core.dt)
    seeds = [int(s) for s in path_seeds]
    results = simulate_group(
        core, [fn], [(0, pid_params(g)) for g in gains], seeds,
        np.full((len(seeds), 4), np.nan, np.float32), round(max_time_s / core.dt),
        spectral=False,
    )  # fmt: skip
    cost = np.array([
        [m.metrics["path_error_rms_m"] + W_SPEED * m.metrics["u_e_rms_mps"]
         + W_CHATTER * m.metrics["chattering_index"]
         + W_INCOMPLETE * (not m.metrics["completed"]) for m in row]
        for row in results
    ])  # fmt: skip
    return cost.mean(axis=1)


def _sample(rng: np.random.Generator, start: PidGains) -> PidGains:
    vals = {k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            for k, (lo, hi) in GAIN_RANGES.items()}  # fmt: skip
    return replace(start, **vals)


def tune_pid(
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
    cache: dict[str, Any] = {}
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    cands = [start] + [_sample(rng, start) for _ in range(n_random)]
    costs = evaluate_gains(cands, seeds, max_time_s=max_time_s, _cache=cache)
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
        costs = evaluate_gains(moves, seeds, max_time_s=max_time_s, _cache=cache)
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


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m auvpf.evaluation.tuning [--seed N] [--paths N] [--out FILE]``."""
    p = argparse.ArgumentParser(
        prog="python -m auvpf.evaluation.tuning",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random search (default 0)")
    p.add_argument("--paths", type=int, default=16, help="Part II paths, seeds 0..N-1 (default 16)")
    p.add_argument("--random", type=int, default=48, help="random candidates (default 48)")
    p.add_argument("--rounds", type=int, default=24, help="pattern-search rounds (default 24)")
    p.add_argument("--max-time", type=float, default=900.0, help="run time limit [s]")
    p.add_argument("--out", type=Path, help="write the result as JSON here")
    a = p.parse_args(argv)
    res = tune_pid(seed=a.seed, n_paths=a.paths, n_random=a.random, rounds=a.rounds,
                   max_time_s=a.max_time, log=lambda m: print(m, file=sys.stderr))  # fmt: skip
    text = json.dumps(res.to_dict(), indent=2)
    if a.out:
        a.out.write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
