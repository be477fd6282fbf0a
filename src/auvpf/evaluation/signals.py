"""Signal measures of a recorded run: RMS, chattering, spectral shares, the straight-leg bins.

Pure NumPy functions of arrays (definitions in docs/evaluation.md); the metric registry
(:mod:`auvpf.evaluation.accumulators`) finalises its metrics with them, for the
rollout engine and for :func:`~auvpf.evaluation.metrics.compute_metrics` alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "STRAIGHT_AFTER_SWITCH_S",
    "STRAIGHT_BEFORE_END_M",
    "STRAIGHT_BINS",
    "STRAIGHT_BIN_M",
    "binned_median",
    "caps_smoothness",
    "chattering_index",
    "high_frequency_share",
    "rms",
    "straight_leg_bins",
    "straight_leg_rows",
]


def rms(x: Any) -> float:
    """Root mean square of ``x`` (NaN for an empty array)."""
    a = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def chattering_index(tau_normalised: np.ndarray, dt: float) -> float:
    """Mean absolute change per second of normalised torques, averaged over channels.

    ``CI = mean_k |τ̄[k] − τ̄[k−1]| / Δt`` per channel, then the mean over the
    channels (columns). A torque that flips between ±limit every step gives
    2 / Δt.

    Parameters
    ----------
    tau_normalised : ndarray, shape (T,) or (T, C)
        Torques divided by their limits.
    dt : float
        Sample interval [s].
    """
    t = np.asarray(tau_normalised, dtype=float)
    if t.ndim == 1:
        t = t[:, None]
    if len(t) < 2:
        return float("nan")
    return float(np.mean(np.abs(np.diff(t, axis=0)), axis=0).mean() / dt)


def high_frequency_share(tau_normalised: np.ndarray, dt: float, cutoff_hz: float = 1.0) -> float:
    """Share of the signal's spectral power above ``cutoff_hz`` (0 to 1).

    The periodogram |FFT|² of each mean-removed channel is summed over the
    channels; the share is the power at frequencies strictly above the cutoff
    over the power at all non-zero frequencies. A constant signal has no
    power: the share is then 0.
    """
    t = np.asarray(tau_normalised, dtype=float)
    if t.ndim == 1:
        t = t[:, None]
    if len(t) < 2:
        return float("nan")
    spec = np.abs(np.fft.rfft(t - t.mean(axis=0), axis=0)) ** 2
    # one-sided spectrum: interior bins stand for two (±f), DC and Nyquist for one
    weight = np.full(len(spec), 2.0)
    weight[0] = 1.0
    if len(t) % 2 == 0:
        weight[-1] = 1.0
    power = (spec * weight[:, None]).sum(axis=1)
    freq = np.fft.rfftfreq(len(t), d=dt)
    total = power[freq > 0].sum()
    if total <= 1e-300:
        return 0.0
    return float(power[freq > cutoff_hz].sum() / total)


def caps_smoothness(tau_normalised: np.ndarray, dt: float) -> float:
    """The FFT smoothness measure of CAPS (Mysore et al., ICRA 2021), averaged over channels.

    ``Sm = 2 / (n f_s) · Σ_{i=1}^{n} M_i f_i``: the amplitude-weighted mean
    frequency of each mean-removed channel, with ``M_i`` the one-sided amplitude
    spectrum (a sinusoid of amplitude A on a frequency bin gives ``M = A`` there),
    ``f_i`` the bins' frequencies (``numpy.fft.rfftfreq``), ``n`` their number and
    ``f_s = 1 / dt``. Smaller is smoother; a constant signal gives 0, and the
    value grows with both the amplitude and the frequency of what moves (the
    chattering index counts only step-to-step changes).
    """
    t = np.asarray(tau_normalised, dtype=float)
    if t.ndim == 1:
        t = t[:, None]
    if len(t) < 2:
        return float("nan")
    n_t = len(t)
    amp = np.abs(np.fft.rfft(t - t.mean(axis=0), axis=0)) * (2.0 / n_t)
    amp[0] *= 0.5  # DC (zero after the mean is removed) and Nyquist count once
    if n_t % 2 == 0:
        amp[-1] *= 0.5
    freq = np.fft.rfftfreq(n_t, d=dt)
    n_bins = len(freq)
    return float((2.0 / (n_bins / dt) * (amp * freq[:, None]).sum(axis=0)).mean())


#: the straight-leg steady state (docs/evaluation.md): rows at least this long after the
#: start or the last waypoint switch [s] ...
STRAIGHT_AFTER_SWITCH_S = 30.0
#: ... and at least this far (along the track) before the active segment's end [m]
STRAIGHT_BEFORE_END_M = 10.0
#: the path error of those rows is binned in bins this wide [m] ...
STRAIGHT_BIN_M = 0.005
#: ... this many (the last one holds every error beyond 9.995 m)
STRAIGHT_BINS = 2000


def straight_leg_rows(
    time: np.ndarray, segment: np.ndarray, along: np.ndarray, length: np.ndarray
) -> np.ndarray:
    """Boolean mask of the straight-leg rows: ``time`` minus the time the row's segment
    became active (0 for the first) >= :data:`STRAIGHT_AFTER_SWITCH_S`, and the
    along-track distance to the segment's end >= :data:`STRAIGHT_BEFORE_END_M`."""
    seg = np.asarray(segment)
    t = np.asarray(time, dtype=float)
    changed = np.concatenate([[False], seg[1:] != seg[:-1]])
    start = np.where(changed, t, 0.0)
    start = np.maximum.accumulate(start)  # time of the row's segment switch
    return (t - start >= STRAIGHT_AFTER_SWITCH_S) & (
        np.asarray(length) - np.asarray(along) >= STRAIGHT_BEFORE_END_M
    )


def binned_median(counts: np.ndarray) -> float | None:
    """The lower median of binned path errors, as its bin's centre [m] (None if empty)."""
    counts = np.asarray(counts, dtype=np.int64)
    n = int(counts.sum())
    if n == 0:
        return None
    k = (n - 1) // 2  # the k-th smallest, 0-based
    b = int(np.searchsorted(np.cumsum(counts), k + 1))
    return (b + 0.5) * STRAIGHT_BIN_M


def straight_leg_bins(distance: np.ndarray) -> np.ndarray:
    """The bin of each path error (:data:`STRAIGHT_BIN_M`, the last bin open)."""
    b = np.floor(np.asarray(distance, dtype=float) / STRAIGHT_BIN_M)
    return np.clip(np.nan_to_num(b, nan=STRAIGHT_BINS - 1), 0, STRAIGHT_BINS - 1).astype(int)
