"""The price of PID gains for :func:`auvpf.control.tuning.tune_pid`: batched engine runs.

``tune_pid(evaluate_gains, seed=0)`` is the procedure of ``auvpf tune-pid``
(:mod:`auvpf.control.tuning` has the search and the cost J; this module runs
the candidates on the rollout engine).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.control.pid import PidGains, PidPolicy
from auvpf.control.tuning import run_cost

__all__ = ["evaluate_gains"]

#: task cores built so far, by (current, vehicle): the engine's compilations are kept per core
_CORES: dict[Any, Any] = {}


def evaluate_gains(
    gains: Sequence[PidGains],
    path_seeds: Sequence[int] = tuple(range(8)),
    *,
    max_time_s: float = 900.0,
    current: Any = None,
    vehicle: str | Path = "remus100",
    _cache: dict[Any, Any] | None = None,
) -> np.ndarray:
    """Cost J (:mod:`auvpf.control.tuning`) of each gain set, averaged over the Part II paths.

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
    vehicle : str or path
        The vehicle (a shipped name or a parameter file); the PID takes its limits
        (:meth:`~auvpf.control.pid.PidPolicy.for_core`).

    Returns
    -------
    ndarray, shape (len(gains),)
    """
    from auvpf.control.functional import pid_fn, pid_params
    from auvpf.envs.common import build_core
    from auvpf.evaluation.engine import simulate_group

    if not gains:
        raise ValueError("evaluate_gains needs at least one gain set")
    cache = _cache if _cache is not None else _CORES
    key = ("core", None if current is None else tuple(current), str(vehicle))
    if key not in cache:
        cache[key] = build_core("path", current=current, vehicle=vehicle)
    core = cache[key]
    pid = PidPolicy.for_core(core)
    fn = pid_fn(pid.tau_min, pid.tau_max, pid.obs_max, core.dt)
    seeds = [int(s) for s in path_seeds]
    results = simulate_group(
        core, [fn], [(0, pid_params(g)) for g in gains], seeds,
        np.full((len(seeds), 4), np.nan, np.float32), round(max_time_s / core.dt),
        spectral=False,
    )  # fmt: skip
    cost = np.array([[run_cost(m.metrics) for m in row] for row in results])
    return cost.mean(axis=1)
