"""Statistics across runs: bootstrap confidence intervals and the interquartile mean.

Written in NumPy after Agarwal et al. (2021, "Deep reinforcement learning at
the edge of the statistical precipice"; the rliable library): the
interquartile mean (IQM) is the mean of the middle 50 % of the scores, and
the stratified bootstrap resamples runs with replacement separately within
each task (here: each path or scenario), so every task keeps its weight.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["aggregate_runs", "bootstrap_ci", "iqm", "stratified_bootstrap_ci"]


def iqm(scores: Any) -> float:
    """Interquartile mean: the mean of the middle 50 % of the flattened scores.

    The lowest and highest 25 % of the sorted values are dropped, with
    fractional weights at the cut points, so that every n gives the mean of
    exactly the middle half (``scipy.stats.trim_mean(x, 0.25)`` drops whole
    values only; both agree when n is a multiple of 4).
    """
    x = np.sort(np.asarray(scores, dtype=float).ravel())
    n = x.size
    if n == 0:
        return float("nan")
    weight = _iqm_weights(n)
    return float(np.sum(weight * x) / np.sum(weight))


def _iqm_weights(n: int) -> np.ndarray:
    lo, hi = 0.25 * n, 0.75 * n
    edges = np.arange(n + 1, dtype=float)
    return np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """:func:`iqm` of each row of ``x`` (n_rows, n)."""
    w = _iqm_weights(x.shape[1])
    return np.sum(w * np.sort(x, axis=1), axis=1) / np.sum(w)


def bootstrap_ci(
    values: Any,
    statistic: Callable[[np.ndarray], float] = np.mean,
    *,
    confidence: float = 0.95,
    n_boot: int = 5000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` over the values.

    Parameters
    ----------
    values : array-like, shape (n,)
        One value per run.
    statistic : callable
        Maps a resample (shape (n,)) to a number.
    confidence : float
        Coverage of the interval.
    n_boot : int
        Number of resamples.
    seed : int
        Seed of the resampling (the interval is reproducible).

    Returns
    -------
    (low, high) : tuple of float
        NaNs for no values; the single value twice for one value.
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        return (float("nan"), float("nan"))
    if x.size == 1:
        return (float(x[0]), float(x[0]))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    if statistic is np.mean:
        stats = x[idx].mean(axis=1)
    else:
        stats = np.array([statistic(x[i]) for i in idx])
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return (float(lo), float(hi))


def stratified_bootstrap_ci(
    scores: Any,
    statistic: Callable[[np.ndarray], float] = iqm,
    *,
    confidence: float = 0.95,
    n_boot: int = 5000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile interval of ``statistic`` with runs resampled within each task.

    Parameters
    ----------
    scores : array-like, shape (n_runs, n_tasks)
        Column j holds the runs (seeds) of task j; each resample draws
        n_runs rows with replacement independently per column.
    statistic : callable
        Maps a resampled (n_runs, n_tasks) matrix to a number; the IQM of all
        its entries by default.
    """
    s = np.asarray(scores, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    n_runs, n_tasks = s.shape
    if s.size == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)[None, :]
    stats = np.empty(n_boot)
    if statistic is iqm:
        # the same resamples as the loop below (one draw of n_boot blocks consumes the
        # generator like n_boot draws), the IQM of a block of them at once
        block = max(1, 2**20 // s.size)
        for b0 in range(0, n_boot, block):
            nb = min(block, n_boot - b0)
            rows = rng.integers(0, n_runs, size=(nb, n_runs, n_tasks))
            stats[b0 : b0 + nb] = _iqm_rows(s[rows, cols].reshape(nb, -1))
    else:
        for b in range(n_boot):
            rows = rng.integers(0, n_runs, size=(n_runs, n_tasks))
            stats[b] = statistic(s[rows, cols])
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return (float(lo), float(hi))


def _numbers(runs: Sequence[Mapping[str, Any]], key: str) -> np.ndarray | None:
    vals = [r.get(key) for r in runs]
    if any(isinstance(v, Mapping | str) for v in vals):
        return None  # a nested table or a label (``ended``): not a number to aggregate
    if all(v is None for v in vals):
        return None
    return np.array([np.nan if v is None else float(v) for v in vals])


def aggregate_runs(
    runs: Sequence[Mapping[str, Any]],
    *,
    confidence: float = 0.95,
    n_boot: int = 2000,
    seed: int = 0,
) -> dict[str, Any]:
    """Aggregate of per-run metrics: mean, 95 % bootstrap interval, IQM and its interval.

    For each numeric (or boolean) key of the runs, returns
    ``{"mean", "ci95", "iqm", "iqm_ci95", "median", "min", "max", "n"}``
    over the runs where it is defined (a completion time only counts for the
    completed runs; ``n`` says how many). ``completed`` becomes the
    completion rate.
    """
    out: dict[str, Any] = {"runs": len(runs)}
    keys: list[str] = []
    for r in runs:
        keys.extend(k for k in r if k not in keys)
    for key in keys:
        vals = _numbers(runs, key)
        if vals is None:
            continue
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            out[key] = {"n": 0}
            continue
        out[key] = {
            "mean": float(np.mean(vals)),
            "ci95": list(
                bootstrap_ci(vals, np.mean, confidence=confidence, n_boot=n_boot, seed=seed)
            ),
            "iqm": iqm(vals),
            "iqm_ci95": list(
                stratified_bootstrap_ci(vals, iqm, confidence=confidence, n_boot=n_boot, seed=seed)
            ),
            "median": float(np.median(vals)),
            "min": float(np.min(vals)),
            "max": float(np.max(vals)),
            "n": int(vals.size),
        }
    return out
