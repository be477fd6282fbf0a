"""What a lane's run comes to: its metrics, its meta and why it ended.

The metrics are the registry's (:mod:`auvpf.evaluation.accumulators`), finalised from
the lane's accumulators with the median row interval of its own time column
(:func:`row_interval`), as :func:`~auvpf.evaluation.metrics.compute_metrics` finalises
them from a recorded table. :func:`ended_reason`, :func:`ended_counts` and
:func:`ended_text` are read by the report, the robustness study and the comparison.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvpf.evaluation.accumulators import Reduced, finalise, scan_reduced
from auvpf.evaluation.lanes import Lane
from auvpf.evaluation.obstacle_metrics import run_obstacle_metrics
from auvpf.tasks.core import FAILURE_COLLISION, FAILURE_REASONS
from auvpf.trajectory import Trajectory

__all__ = [
    "LaneResult",
    "ended_counts",
    "ended_reason",
    "ended_text",
    "lane_outcome",
    "row_interval",
]


@functools.lru_cache(maxsize=32)
def _time_column(dt: float, n: int) -> np.ndarray:
    """The core's time after each of ``n`` steps: float32 ``t += dt`` from 0, as float64."""
    t = np.cumsum(np.full(n, np.float32(dt), dtype=np.float32), dtype=np.float32)
    return t.astype(np.float64)


@functools.lru_cache(maxsize=32)
def _interval_counts(dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Distinct row intervals of the time column and their cumulative counts per prefix."""
    d = np.diff(_time_column(dt, n))
    values, inverse = np.unique(d, return_inverse=True)
    counts = np.zeros((len(d) + 1, len(values)), np.int32)
    np.add.at(counts, (np.arange(1, len(d) + 1), inverse), 1)
    return values, np.cumsum(counts, axis=0)


def row_interval(dt: float, rows: int, max_rows: int) -> float:
    """``median(diff(time[:rows]))`` of the core's time column (compute_metrics' Δt).

    The time column of every run of a core is the same float32 sequence, so the
    median over a prefix comes from counts of its few distinct intervals.
    """
    if rows < 2:
        return float("nan")
    values, cum = _interval_counts(float(dt), int(max_rows))
    c = cum[rows - 1]  # counts over the first rows - 1 intervals
    m = rows - 1
    order = np.cumsum(c)

    def kth(k: int) -> float:  # k-th smallest (0-based)
        return float(values[int(np.searchsorted(order, k + 1))])

    if m % 2:
        return kth(m // 2)
    return 0.5 * (kth(m // 2 - 1) + kth(m // 2))


@dataclass
class LaneResult:
    """What the engine returns for one lane (one member on one run)."""

    metrics: dict[str, Any]
    """The metrics of :func:`~auvpf.evaluation.metrics.compute_metrics`."""
    meta: dict[str, Any]
    """``seed``, ``terminated``, ``truncated``, ``failure`` (as a rollout's meta)."""
    trajectory: Trajectory | None = None
    """The recorded run, when it was asked for."""


def lane_outcome(
    core: Any, final: Lane, m: int, r: int, max_steps: int, tau_qr: np.ndarray | None, seed: int
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The metrics, the meta (as a rollout's) and the host values of lane (m, r) of a group's
    final carry; ``tau_qr`` is its raw τ_q, τ_r per step (None: no spectral metrics)."""
    lane = lane_values(final, m, r)
    steps = lane["steps"]
    dt = float(core.config.dt)
    scale = np.asarray(core.vehicle.tau_scale, np.float64)
    metrics = lane_metrics(lane, steps, dt, scale, max_steps,
                           None if tau_qr is None else tau_qr[:steps])  # fmt: skip
    if final.ob is not None:  # only among obstacles (evaluation.obstacle_metrics)
        metrics.update(_ob_metrics(final.ob, m, r, lane, dt, max_steps))
    meta = {
        "seed": int(seed),
        "terminated": lane["term"],
        "truncated": lane["trunc"],
        "failure": failure_reason(lane["failure"]),
    }
    return metrics, meta, lane


def lane_values(final: Lane, m: int, r: int) -> dict[str, Any]:
    return {
        "steps": int(final.rows[m, r]),
        "acc": scan_reduced(final.acc, (m, r)),
        "term": bool(final.term[m, r]),
        "trunc": bool(final.trunc[m, r]),
        "failure": int(final.failure[m, r]),
    }


def lane_metrics(
    lane: dict[str, Any],
    steps: int,
    dt: float,
    scale: np.ndarray,
    max_steps: int,
    tau_qr: np.ndarray | None,
) -> dict[str, Any]:
    """compute_metrics' dict from the accumulators of one lane (the registry's finalisers)."""
    if steps < 2:
        raise ValueError("a trajectory needs at least two rows to be evaluated")
    interval = row_interval(dt, steps, max(max_steps, steps))
    tau_n = None if tau_qr is None else tau_qr.astype(np.float64) / scale[1:]
    return finalise(Reduced(lane["acc"], steps, interval, tau_n))


def _ob_metrics(ob: tuple[np.ndarray, ...], m: int, r: int, lane: dict[str, Any], dt: float,
                max_steps: int) -> dict[str, Any]:  # fmt: skip
    """The obstacle metrics of lane (m, r) from its accumulators."""
    min_c, near, n_clear, s, comp = (x[m, r] for x in ob)
    steps = lane["steps"]
    interval = row_interval(dt, steps, max(max_steps, steps))
    d2 = float(np.float64(s) - np.float64(comp))
    return run_obstacle_metrics(lane["failure"] == FAILURE_COLLISION, float(min_c), int(near),
                                int(n_clear), d2, interval)  # fmt: skip


def failure_reason(code: int) -> str:
    return FAILURE_REASONS.get(int(code), "unknown")


def ended_reason(metrics: dict[str, Any], meta: dict[str, Any]) -> str:
    """Why a run ended: ``completed``, a failure (``pitch limit``, ``surfaced``, ``floor``,
    ``non-finite state``), ``time limit``, or ``ended`` (terminated otherwise)."""
    if metrics["completed"]:
        return "completed"
    if meta.get("failure"):
        return str(meta["failure"])
    return "time limit" if meta.get("truncated") else "ended"


def ended_counts(reasons: Any) -> dict[str, int]:
    """How many runs ended which way (:func:`ended_reason`), sorted by reason."""
    counts: dict[str, int] = {}
    for why in reasons:
        counts[why] = counts.get(why, 0) + 1
    return dict(sorted(counts.items()))


def ended_text(counts: dict[str, int]) -> str:
    """The counts as one table cell: ``completed 14; surfaced 1``."""
    return "; ".join(f"{k} {v}" for k, v in counts.items())
