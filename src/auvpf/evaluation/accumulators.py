"""The metrics as a registry of accumulators (definitions in docs/evaluation.md).

Each :class:`Accumulator` names itself, a per-row term (a function of the row's
:class:`MetricInputs`), an optional row mask and a reduction over the run's rows
(``sum``, ``max``, ``count``, ``first``, ``last`` or ``hist``). Each :class:`Metric`
names a key of the result dict and a finaliser that turns the reduced accumulators
(:class:`Reduced`) into its value; a metric with a report label is a row of the report
tables (:data:`METRIC_KEYS`). Two back-ends consume :data:`ACCUMULATORS`:

- :func:`reduce_table`, NumPy in float64 over a recorded table (the rows of
  :func:`~auvpf.evaluation.metrics.compute_metrics`);
- :func:`scan_init` / :func:`scan_step` / :func:`scan_reduced`, JAX in float32 inside the
  rollout engine's scan (compensated sums, held after a lane's last row), reduced on the
  host in float64;

and both finalise with :func:`finalise`, so the metric keys, their order, their
defaults (None where undefined) and their formulas exist once, here. A new metric is
an entry of :data:`METRICS` (with its accumulators, if it needs new ones).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from auvpf.evaluation.signals import (
    STRAIGHT_BIN_M,
    STRAIGHT_BINS,
    binned_median,
    caps_smoothness,
    high_frequency_share,
    straight_leg_bins,
)

__all__ = [
    "ACCUMULATORS",
    "CONVERGE_RADIUS",
    "CUTOFF_HZ",
    "METRICS",
    "METRIC_KEYS",
    "REDUCTIONS",
    "Accumulator",
    "Metric",
    "MetricInputs",
    "Reduced",
    "finalise",
    "kahan_add",
    "reduce_table",
    "scan_init",
    "scan_reduced",
    "scan_step",
]

#: the "converged" metrics start at the first row within this distance of the path [m]
CONVERGE_RADIUS = 2.0
#: torque power above this frequency counts as chattering [Hz]
CUTOFF_HZ = 1.0

REDUCTIONS = ("sum", "max", "count", "first", "last", "hist")


class MetricInputs(NamedTuple):
    """What an accumulator may read at a row: JAX scalars in the engine's scan, arrays of
    shape (T,) (the torque vectors (T, 3)) over a recorded table."""

    time: Any  # time after the step [s]
    d: Any  # 3D distance to the path's polyline [m]
    e: Any  # horizontal cross-track error of the replayed segment [m]
    h: Any  # vertical-track error of the replayed segment [m]
    u_e: Any  # surge speed error [m/s]
    psi_e: Any  # heading error [rad]
    theta_e: Any  # pitch error [rad]
    tau_n: Any  # (3,) applied torques over their limits [1]
    dtau_n: Any  # (3,) |change| of the applied torques since the last row, over the limits
    # (0 at the first row) [1]
    travel: Any  # distance moved since the last row (0 at the first row) [m]
    reward: Any  # the step's reward; None for a table without a reward column
    converged: Any  # bool: at or after the first row within CONVERGE_RADIUS of the path
    reached: Any  # bool: the row at which the replayed switching reaches the last waypoint
    straight: Any  # bool: a straight-leg row (signals.straight_leg_rows)


@dataclasses.dataclass(frozen=True)
class Accumulator:
    """One reduction over a run's rows."""

    name: str
    reduce: str
    """One of :data:`REDUCTIONS`: the sum, maximum or number of the (masked) rows' terms,
    the term at the first masked row (NaN if none) or at the last row, or the histogram of
    the terms in the straight-leg bins (:data:`~auvpf.evaluation.signals.STRAIGHT_BIN_M`)."""
    term: Callable[[MetricInputs], Any]
    """The row's value (``count`` ignores it)."""
    where: Callable[[MetricInputs], Any] | None = None
    """The rows that count (all when None)."""


def _time(r: MetricInputs) -> Any:
    return r.time


def _one(r: MetricInputs) -> Any:
    return 1


def _squared(field: str) -> Callable[[MetricInputs], Any]:
    def term(r: MetricInputs) -> Any:
        x = getattr(r, field)
        return x * x

    return term


def _channel(field: str, k: int) -> Callable[[MetricInputs], Any]:
    return lambda r: abs(getattr(r, field)[..., k])


def _converged(r: MetricInputs) -> Any:
    return r.converged


#: every accumulator; the sums are kept in this order
ACCUMULATORS: tuple[Accumulator, ...] = (
    Accumulator("d2", "sum", _squared("d")),
    Accumulator("e2", "sum", _squared("e")),
    Accumulator("h2", "sum", _squared("h")),
    Accumulator("ue2", "sum", _squared("u_e")),
    Accumulator("psie2", "sum", _squared("psi_e")),
    Accumulator("thetae2", "sum", _squared("theta_e")),
    Accumulator("eff_u", "sum", _channel("tau_n", 0)),
    Accumulator("eff_q", "sum", _channel("tau_n", 1)),
    Accumulator("eff_r", "sum", _channel("tau_n", 2)),
    Accumulator("chat_q", "sum", lambda r: r.dtau_n[..., 1]),
    Accumulator("chat_r", "sum", lambda r: r.dtau_n[..., 2]),
    Accumulator("travel", "sum", lambda r: r.travel),
    Accumulator("reward", "sum", lambda r: r.reward),
    Accumulator("d2_conv", "sum", _squared("d"), _converged),
    Accumulator("max_d", "max", lambda r: r.d),
    Accumulator("max_d_conv", "max", lambda r: r.d, _converged),
    Accumulator("n_conv", "count", _one, _converged),
    Accumulator("t_conv", "first", _time, _converged),
    Accumulator("t_reached", "first", _time, lambda r: r.reached),
    Accumulator("t_last", "last", _time),
    Accumulator("straight", "hist", lambda r: r.d, lambda r: r.straight),
)


def _of(kind: str) -> tuple[Accumulator, ...]:
    return tuple(a for a in ACCUMULATORS if a.reduce == kind)


@dataclasses.dataclass(frozen=True)
class Reduced:
    """A run's reduced accumulators, with what the finalisers also read."""

    acc: Mapping[str, Any]
    """Per accumulator name: a float64 (``sum``, ``max``, ``first``, ``last``), an int
    (``count``) or an int array (``hist``); an absent name was not recorded."""
    steps: int
    """Rows of the run."""
    interval: float
    """The median row interval [s]."""
    tau_qr: np.ndarray | None = None
    """(steps, 2) τ_q and τ_r over their limits, for the spectral metrics (None: omitted)."""
    cutoff_hz: float = CUTOFF_HZ

    def rms(self, name: str, rows: int | None = None) -> float:
        """``sqrt(acc[name] / rows)`` (NaN for a negative sum: a compensated sum's rounding)."""
        s = self.acc[name]
        return float(math.sqrt(s / (self.steps if rows is None else rows))) if s >= 0 else math.nan

    def mean(self, name: str) -> float:
        return float(self.acc[name] / self.steps)

    def rate(self, name: str) -> float:
        """The sum of a per-row change over the rows' time (``steps - 1`` intervals) [1/s]."""
        return float(self.acc[name] / (self.steps - 1) / self.interval)


def _defined(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _converged_only(f: Callable[[Reduced], Any]) -> Callable[[Reduced], Any]:
    return lambda r: _defined(f(r)) if r.acc["n_conv"] else None


def _high_freq(r: Reduced) -> float | None:
    return None if r.tau_qr is None else high_frequency_share(r.tau_qr, r.interval, r.cutoff_hz)


def _caps(r: Reduced) -> float | None:
    return None if r.tau_qr is None else caps_smoothness(r.tau_qr, r.interval)


def _effort(r: Reduced) -> dict[str, float]:
    return {f"tau_{k}": r.mean(f"eff_{k}") for k in "uqr"}


#: a finaliser's value for a metric whose accumulator was not recorded: the key is omitted
ABSENT = object()


@dataclasses.dataclass(frozen=True)
class Metric:
    """One key of the metrics dict."""

    key: str
    value: Callable[[Reduced], Any]
    """The finaliser: the metric from the run's reduced accumulators (None where undefined,
    :data:`ABSENT` to omit the key)."""
    label: str = ""
    """The row label in the report tables (none: not a report row)."""
    fmt: str = "{}"


#: every metric, in the order of the metrics dict (the report rows in that order too)
METRICS: tuple[Metric, ...] = (
    Metric("completed", lambda r: not math.isnan(r.acc["t_reached"]), "completed"),
    Metric(
        "completion_time_s", lambda r: _defined(r.acc["t_reached"]), "completion time [s]", "{:.1f}"
    ),
    Metric("duration_s", lambda r: float(r.acc["t_last"])),
    Metric("steps", lambda r: r.steps),
    Metric("path_error_rms_m", lambda r: r.rms("d2"), "3D path error RMS [m]", "{:.3f}"),
    Metric("path_error_max_m", lambda r: float(r.acc["max_d"]), "3D path error max [m]", "{:.2f}"),
    Metric(
        "straight_leg_median_error_m",
        lambda r: binned_median(r.acc["straight"]),
        "straight-leg median path error [m]",
        "{:.3f}",
    ),
    Metric("straight_leg_rows", lambda r: int(r.acc["straight"].sum())),
    Metric("converge_time_s", lambda r: _defined(r.acc["t_conv"])),
    Metric(
        "path_error_rms_converged_m",
        _converged_only(lambda r: r.rms("d2_conv", r.acc["n_conv"])),
        f"path error RMS after {CONVERGE_RADIUS:g} m [m]",
        "{:.3f}",
    ),
    Metric(
        "path_error_max_converged_m",
        _converged_only(lambda r: r.acc["max_d_conv"]),
        f"path error max after {CONVERGE_RADIUS:g} m [m]",
        "{:.2f}",
    ),
    Metric("cross_track_rms_m", lambda r: r.rms("e2"), "cross-track RMS [m]", "{:.3f}"),
    Metric("vertical_track_rms_m", lambda r: r.rms("h2"), "vertical-track RMS [m]", "{:.3f}"),
    Metric("u_e_rms_mps", lambda r: r.rms("ue2"), "u_e RMS [m/s]", "{:.3f}"),
    Metric("psi_e_rms_rad", lambda r: r.rms("psie2"), "ψ_e RMS [rad]", "{:.3f}"),
    Metric("theta_e_rms_rad", lambda r: r.rms("thetae2"), "θ_e RMS [rad]", "{:.3f}"),
    Metric("effort", _effort),
    Metric("effort_tau_u", lambda r: r.mean("eff_u"), "effort τ_u", "{:.3f}"),
    Metric("effort_tau_q", lambda r: r.mean("eff_q"), "effort τ_q", "{:.3f}"),
    Metric("effort_tau_r", lambda r: r.mean("eff_r"), "effort τ_r", "{:.3f}"),
    Metric(
        "chattering_index",
        lambda r: 0.5 * (r.rate("chat_q") + r.rate("chat_r")),
        "chattering index [1/s]",
        "{:.4f}",
    ),
    Metric("chattering_tau_q", lambda r: r.rate("chat_q")),
    Metric("chattering_tau_r", lambda r: r.rate("chat_r")),
    Metric("high_freq_power_share", _high_freq, "power share > 1 Hz", "{:.4f}"),
    Metric("caps_smoothness", _caps, "CAPS smoothness Sm", "{:.2e}"),
    Metric("distance_travelled_m", lambda r: float(r.acc["travel"])),
    Metric("return", lambda r: float(r.acc["reward"]) if "reward" in r.acc else ABSENT),
)

#: the report rows: (key, label, format) of every labelled metric, in the registry's order
METRIC_KEYS: tuple[tuple[str, str, str], ...] = tuple(
    (m.key, m.label, m.fmt) for m in METRICS if m.label
)


def finalise(reduced: Reduced) -> dict[str, Any]:
    """The metrics dict of a run: every :data:`METRICS` key in order (less the absent)."""
    if reduced.steps < 2:
        raise ValueError("a trajectory needs at least two rows to be evaluated")
    out = {m.key: m.value(reduced) for m in METRICS}
    return {k: v for k, v in out.items() if v is not ABSENT}


# ---------------------------------------------------------------- the NumPy back-end
def reduce_table(rows: MetricInputs) -> dict[str, Any]:
    """Every accumulator over a recorded table's rows, in float64 (one that reads an
    absent column, None, is left out)."""
    time = np.asarray(rows.time, dtype=float)
    out: dict[str, Any] = {}
    for a in ACCUMULATORS:
        x = a.term(rows)
        if x is None:
            continue
        x = np.broadcast_to(np.asarray(x, dtype=float), time.shape)
        mask = slice(None) if a.where is None else np.asarray(a.where(rows), dtype=bool)
        kept = x[mask]
        if a.reduce == "sum":
            out[a.name] = float(np.sum(kept))
        elif a.reduce == "max":
            out[a.name] = float(np.max(kept)) if kept.size else -math.inf
        elif a.reduce == "count":
            out[a.name] = int(kept.size)
        elif a.reduce == "first":
            out[a.name] = float(kept[0]) if kept.size else math.nan
        elif a.reduce == "last":
            out[a.name] = float(kept[-1])
        else:  # hist
            out[a.name] = np.bincount(straight_leg_bins(kept), minlength=STRAIGHT_BINS)
    return out


# ------------------------------------------------------------------ the JAX back-end
def kahan_add(s: Any, c: Any, x: Any) -> tuple[Any, Any]:
    y = x - c
    t = s + y
    return t, (t - s) - y


def scan_init() -> dict[str, Any]:
    """The accumulators of one lane before its first row (float32; ``comp`` holds the
    compensation terms of the sums)."""
    f32, i32 = jnp.float32, jnp.int32
    return {
        "sum": jnp.zeros(len(_of("sum")), f32),
        "comp": jnp.zeros(len(_of("sum")), f32),
        "max": jnp.full(len(_of("max")), -jnp.inf, f32),
        "count": jnp.zeros(len(_of("count")), i32),
        "first": jnp.full(len(_of("first")), jnp.nan, f32),
        "last": jnp.zeros(len(_of("last")), f32),
        "hist": jnp.zeros((len(_of("hist")), STRAIGHT_BINS), i32),
    }


def _masks(kind: str, r: MetricInputs, live: Any) -> Any:
    return jnp.stack([live if a.where is None else live & a.where(r) for a in _of(kind)])


def _terms(kind: str, r: MetricInputs) -> Any:
    return jnp.stack([a.term(r) for a in _of(kind)]).astype(jnp.float32)


def scan_step(acc: Mapping[str, Any], r: MetricInputs, live: Any) -> dict[str, Any]:
    """The accumulators after a row; where ``live`` is false (after the lane's last row)
    they are held."""
    x = jnp.stack([a.term(r) if a.where is None else jnp.where(a.where(r), a.term(r), 0.0)
                   for a in _of("sum")]).astype(jnp.float32)  # fmt: skip
    sums, comp = kahan_add(acc["sum"], acc["comp"], x)
    m_max, m_first, m_last = (_masks(k, r, live) for k in ("max", "first", "last"))
    hist = acc["hist"]
    for j, (a, m) in enumerate(zip(_of("hist"), _masks("hist", r, live), strict=True)):
        b = jnp.clip(jnp.floor(a.term(r) / STRAIGHT_BIN_M), 0, STRAIGHT_BINS - 1)
        b = jnp.where(jnp.isfinite(b), b, STRAIGHT_BINS - 1).astype(jnp.int32)
        hist = hist.at[j, b].add(m.astype(jnp.int32))
    return {
        "sum": jnp.where(live, sums, acc["sum"]),
        "comp": jnp.where(live, comp, acc["comp"]),
        "max": jnp.where(m_max, jnp.maximum(acc["max"], _terms("max", r)), acc["max"]),
        "count": acc["count"] + _masks("count", r, live).astype(jnp.int32),
        "first": jnp.where(m_first & jnp.isnan(acc["first"]), _terms("first", r), acc["first"]),
        "last": jnp.where(m_last, _terms("last", r), acc["last"]),
        "hist": hist,
    }


def scan_reduced(acc: Mapping[str, np.ndarray], index: tuple[int, ...] = ()) -> dict[str, Any]:
    """One lane's accumulators (``acc``'s arrays at ``index``, on the host) by name, in
    float64: a sum less its compensation term."""
    at = {k: np.asarray(v)[index] for k, v in acc.items()}
    sums = at["sum"].astype(np.float64) - at["comp"].astype(np.float64)
    out: dict[str, Any] = {a.name: sums[j] for j, a in enumerate(_of("sum"))}
    for kind in ("max", "first", "last"):
        out.update({a.name: float(at[kind][j]) for j, a in enumerate(_of(kind))})
    out.update({a.name: int(at["count"][j]) for j, a in enumerate(_of("count"))})
    out.update({a.name: np.asarray(at["hist"][j]) for j, a in enumerate(_of("hist"))})
    return out
