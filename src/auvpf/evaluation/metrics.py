"""Path-following metrics of one recorded run (definitions in docs/evaluation.md).

All metrics are functions of the trajectory table (see :mod:`auvpf.trajectory`) and
the waypoints. Path errors and completion are recomputed from the positions
(:mod:`auvpf.evaluation.geometry`); the kinematic errors u_e, ψ_e, θ_e and the applied
torques are read from the table. The rows become the registry's
:class:`~auvpf.evaluation.accumulators.MetricInputs`, reduced and finalised by
:mod:`auvpf.evaluation.accumulators` (with the signal measures of
:mod:`auvpf.evaluation.signals`), as the rollout engine's scan reduces and finalises its
own.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from auvpf.evaluation.accumulators import (
    CONVERGE_RADIUS,
    CUTOFF_HZ,
    MetricInputs,
    Reduced,
    finalise,
    reduce_table,
)
from auvpf.evaluation.geometry import distance_to_polyline, replay_switching, segment_track_errors
from auvpf.evaluation.signals import straight_leg_rows
from auvpf.tasks.config import TaskConfig
from auvpf.vehicle.params import default_vehicle

__all__ = ["compute_metrics", "path_errors"]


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
    converge_radius: float = CONVERGE_RADIUS,
    cutoff_hz: float = CUTOFF_HZ,
    spectral: bool = True,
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
    spectral : bool
        Compute ``high_freq_power_share`` and ``caps_smoothness`` (else they are None).

    Returns
    -------
    dict
        The keys of :data:`~auvpf.evaluation.accumulators.METRICS` in its order: the report
        rows of :data:`~auvpf.evaluation.accumulators.METRIC_KEYS` plus ``duration_s``,
        ``steps``, ``converge_time_s``, ``distance_travelled_m``, ``return`` (sum of
        ``reward``, only when recorded), the per-channel ``chattering_tau_q``,
        ``chattering_tau_r`` and ``effort`` (a mapping per channel). Undefined values (for
        example a completion time of an incomplete run) are None.
    """
    time = np.asarray(columns["time"], dtype=float)
    if time.size < 2:
        raise ValueError("a trajectory needs at least two rows to be evaluated")
    pos = np.stack([np.asarray(columns[k], dtype=float) for k in ("x", "y", "z")], axis=1)
    if switch_radius is None:
        switch_radius = TaskConfig.switch_radius  # the field's default (R_T, Table 1)
    err = path_errors(pos, waypoints, switch_radius)
    dist = err["distance"]
    tau = np.stack([np.asarray(columns[k], dtype=float) for k in ("tau_u", "tau_q", "tau_r")], 1)
    if tau_scale is None:
        tau_scale = default_vehicle().tau_scale
    scale = np.asarray(tau_scale, dtype=float)
    tau_n = tau / scale
    first_rows = np.zeros((1, 3))
    rows = MetricInputs(
        time=time,
        d=dist,
        e=err["cross"],
        h=err["vertical"],
        u_e=np.asarray(columns["u_e"], dtype=float),
        psi_e=np.asarray(columns["psi_e"], dtype=float),
        theta_e=np.asarray(columns["theta_e"], dtype=float),
        tau_n=tau_n,
        dtau_n=np.concatenate([first_rows, np.abs(np.diff(tau, axis=0)) / scale]),
        travel=np.concatenate([[0.0], np.linalg.norm(np.diff(pos, axis=0), axis=1)]),
        reward=np.asarray(columns["reward"], dtype=float) if "reward" in columns else None,
        converged=np.logical_or.accumulate(dist <= converge_radius),
        reached=np.arange(time.size) == err["reached_step"],
        straight=straight_leg_rows(time, err["segment"], err["along"], err["length"]),
    )
    interval = float(np.median(np.diff(time)))
    tau_qr = tau_n[:, 1:] if spectral else None
    return finalise(Reduced(reduce_table(rows), int(time.size), interval, tau_qr, cutoff_hz))
