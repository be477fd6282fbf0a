"""Path-following metrics of one recorded run (definitions in docs/evaluation.md).

All metrics are functions of the trajectory table (see
:mod:`auvpf.trajectory`) and the waypoints. Path errors and
completion are recomputed from the positions (:mod:`auvpf.evaluation.geometry`);
the kinematic errors u_e, ψ_e, θ_e and the applied torques are read from the
table.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from auvpf.evaluation.geometry import distance_to_polyline, replay_switching, segment_track_errors
from auvpf.tasks.config import TaskConfig
from auvpf.vehicle.params import default_vehicle

__all__ = [
    "METRIC_KEYS",
    "STRAIGHT_AFTER_SWITCH_S",
    "STRAIGHT_BEFORE_END_M",
    "STRAIGHT_BINS",
    "STRAIGHT_BIN_M",
    "caps_smoothness",
    "chattering_index",
    "compute_metrics",
    "high_frequency_share",
    "path_errors",
    "rms",
]

#: scalar metrics in the order of the report tables (key, label, format)
METRIC_KEYS: tuple[tuple[str, str, str], ...] = (
    ("completed", "completed", "{}"),
    ("completion_time_s", "completion time [s]", "{:.1f}"),
    ("path_error_rms_m", "3D path error RMS [m]", "{:.3f}"),
    ("path_error_max_m", "3D path error max [m]", "{:.2f}"),
    ("straight_leg_median_error_m", "straight-leg median path error [m]", "{:.3f}"),
    ("path_error_rms_converged_m", "path error RMS after 2 m [m]", "{:.3f}"),
    ("path_error_max_converged_m", "path error max after 2 m [m]", "{:.2f}"),
    ("cross_track_rms_m", "cross-track RMS [m]", "{:.3f}"),
    ("vertical_track_rms_m", "vertical-track RMS [m]", "{:.3f}"),
    ("u_e_rms_mps", "u_e RMS [m/s]", "{:.3f}"),
    ("psi_e_rms_rad", "ψ_e RMS [rad]", "{:.3f}"),
    ("theta_e_rms_rad", "θ_e RMS [rad]", "{:.3f}"),
    ("effort_tau_u", "effort τ_u", "{:.3f}"),
    ("effort_tau_q", "effort τ_q", "{:.3f}"),
    ("effort_tau_r", "effort τ_r", "{:.3f}"),
    ("chattering_index", "chattering index [1/s]", "{:.4f}"),
    ("high_freq_power_share", "power share > 1 Hz", "{:.4f}"),
    ("caps_smoothness", "CAPS smoothness Sm", "{:.2e}"),
)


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


def path_errors(
    positions: np.ndarray, waypoints: np.ndarray, switch_radius: float
) -> dict[str, Any]:
    """3D distance to the path and the track errors of the active segment, per row.

    Returns a mapping with ``distance``, ``length`` (of the active segment), ``along``,
    ``cross``, ``vertical``
    (arrays of shape (T,)), ``segment`` (the replayed active segment) and
    ``reached_step`` (row of completion or None).
    """
    wp = np.asarray(waypoints, dtype=float)
    pos = np.asarray(positions, dtype=float)
    replay = replay_switching(pos, wp, switch_radius)
    p0, p1 = wp[replay.segment], wp[replay.segment + 1]
    s, e, h = segment_track_errors(pos, p0, p1)
    return {
        "distance": distance_to_polyline(pos, wp),
        "length": np.linalg.norm(p1 - p0, axis=1),
        "along": s,
        "cross": e,
        "vertical": h,
        "segment": replay.segment,
        "reached_step": replay.reached_step,
    }


def compute_metrics(
    columns: Mapping[str, np.ndarray],
    waypoints: np.ndarray,
    *,
    switch_radius: float | None = None,
    tau_scale: tuple[float, float, float] | None = None,
    converge_radius: float = 2.0,
    cutoff_hz: float = 1.0,
) -> dict[str, Any]:
    """All metrics of one run.

    Parameters
    ----------
    columns : mapping of str to ndarray
        The trajectory table; needs ``time``, ``x``, ``y``, ``z``, ``tau_u``,
        ``tau_q``, ``tau_r``, ``u_e``, ``psi_e``, ``theta_e`` (one row per step,
        the state after the step).
    waypoints : ndarray, shape (N, 3)
        The path, P0 first.
    switch_radius : float, optional
        R_T [m], for completion (eq. 17) and the active segment; the task's default
        (``TaskConfig.switch_radius``) when omitted.
    tau_scale : 3 floats, optional
        Limits that normalise τ_u, τ_q, τ_r; the shipped vehicle's
        (``VehicleParams.tau_scale``: 10 N, 5 N m, 5 N m) when omitted.
    converge_radius : float
        The "converged" metrics start at the first row within this distance of the path [m].
    cutoff_hz : float
        Frequency above which torque power counts as chattering [Hz].

    Returns
    -------
    dict
        Keys of :data:`METRIC_KEYS` plus ``duration_s``, ``steps``,
        ``converge_time_s``, ``distance_travelled_m``, ``return`` (sum of
        ``reward`` when recorded), and the per-channel ``chattering_tau_q``,
        ``chattering_tau_r``, ``effort`` (a mapping per channel). Undefined
        values (for example a completion time of an incomplete run) are None.
    """
    time = np.asarray(columns["time"], dtype=float)
    if time.size < 2:
        raise ValueError("a trajectory needs at least two rows to be evaluated")
    dt = float(np.median(np.diff(time)))
    pos = np.stack([np.asarray(columns[k], dtype=float) for k in ("x", "y", "z")], axis=1)
    if switch_radius is None:
        switch_radius = TaskConfig.switch_radius  # the field's default (R_T, Table 1)
    err = path_errors(pos, waypoints, switch_radius)
    dist = err["distance"]
    reached = err["reached_step"]
    near = np.flatnonzero(dist <= converge_radius)
    first = int(near[0]) if near.size else None
    straight = straight_leg_rows(time, err["segment"], err["along"], err["length"])
    counts = np.bincount(straight_leg_bins(dist[straight]), minlength=STRAIGHT_BINS)

    tau = np.stack([np.asarray(columns[k], dtype=float) for k in ("tau_u", "tau_q", "tau_r")], 1)
    if tau_scale is None:
        tau_scale = default_vehicle().tau_scale
    tau_n = tau / np.asarray(tau_scale, dtype=float)
    names = ("tau_u", "tau_q", "tau_r")
    effort = {k: float(np.mean(np.abs(tau_n[:, j]))) for j, k in enumerate(names)}

    def opt(x: float | None) -> float | None:
        return None if x is None or not np.isfinite(x) else float(x)

    out: dict[str, Any] = {
        "completed": reached is not None,
        "completion_time_s": float(time[reached]) if reached is not None else None,
        "duration_s": float(time[-1]),
        "steps": int(time.size),
        "path_error_rms_m": rms(dist),
        "path_error_max_m": float(np.max(dist)),
        "straight_leg_median_error_m": binned_median(counts),
        "straight_leg_rows": int(straight.sum()),
        "converge_time_s": float(time[first]) if first is not None else None,
        "path_error_rms_converged_m": opt(rms(dist[first:])) if first is not None else None,
        "path_error_max_converged_m": float(np.max(dist[first:])) if first is not None else None,
        "cross_track_rms_m": rms(err["cross"]),
        "vertical_track_rms_m": rms(err["vertical"]),
        "u_e_rms_mps": rms(columns["u_e"]),
        "psi_e_rms_rad": rms(columns["psi_e"]),
        "theta_e_rms_rad": rms(columns["theta_e"]),
        "effort": effort,
        **{f"effort_{k}": v for k, v in effort.items()},
        "chattering_index": chattering_index(tau_n[:, 1:], dt),
        "chattering_tau_q": chattering_index(tau_n[:, 1], dt),
        "chattering_tau_r": chattering_index(tau_n[:, 2], dt),
        "high_freq_power_share": high_frequency_share(tau_n[:, 1:], dt, cutoff_hz),
        "caps_smoothness": caps_smoothness(tau_n[:, 1:], dt),
        "distance_travelled_m": float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
    }
    if "reward" in columns:
        out["return"] = float(np.sum(np.asarray(columns["reward"], dtype=float)))
    return out
