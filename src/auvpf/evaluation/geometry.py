"""Path geometry for evaluation, in NumPy: distances, track errors, switching replay.

These functions recompute, from the recorded positions and the waypoints
alone, what the environment's guidance computes online (SPEC 3), so that
the metrics do not depend on any controller's or environment's bookkeeping
and can be checked on trajectories made by hand. The test suite checks them
against the environment's own ``info`` values.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["SwitchingReplay", "distance_to_polyline", "replay_switching", "segment_track_errors"]


def distance_to_polyline(positions: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Shortest 3D distance from each position to the polyline P0 → … → Pn [m].

    Parameters
    ----------
    positions : ndarray, shape (T, 3)
        NED positions [m].
    waypoints : ndarray, shape (N, 3)
        The path, P0 first.

    Returns
    -------
    ndarray, shape (T,)
    """
    p = np.asarray(positions, dtype=float)[:, None, :]
    wp = np.asarray(waypoints, dtype=float)
    a, b = wp[:-1][None], wp[1:][None]
    d = b - a
    dd = np.sum(d * d, axis=-1)
    t = np.clip(np.sum((p - a) * d, axis=-1) / dd, 0.0, 1.0)
    closest = a + t[..., None] * d
    return np.min(np.linalg.norm(p - closest, axis=-1), axis=-1)


def segment_track_errors(
    positions: np.ndarray, p0: np.ndarray, p1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Along-track s, horizontal cross-track e and vertical-track h (Breivik & Fossen 2005).

    The position relative to ``p0`` is expressed in the path-tangential frame
    R = Rz(χ) Ry(υ) of the segment ``p0 → p1`` with χ = atan2(Δy, Δx) and
    υ = atan2(−Δz, √(Δx² + Δy²)) (NED): s runs along the segment, e is
    positive to starboard of it, h is positive below it.

    Parameters
    ----------
    positions, p0, p1 : ndarray, shape (T, 3) or broadcastable
        Positions and the segment end points, row by row [m].

    Returns
    -------
    s, e, h : ndarray, shape (T,)
    """
    pos, a, b = (np.asarray(x, dtype=float) for x in (positions, p0, p1))
    d = b - a
    horiz = np.hypot(d[..., 0], d[..., 1])
    chi = np.arctan2(d[..., 1], d[..., 0])
    ups = np.arctan2(-d[..., 2], horiz)
    cc, sc, cu, su = np.cos(chi), np.sin(chi), np.cos(ups), np.sin(ups)
    r = pos - a
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    s = cc * cu * rx + sc * cu * ry - su * rz
    e = -sc * rx + cc * ry
    h = cc * su * rx + sc * su * ry + cu * rz
    return s, e, h


class SwitchingReplay(NamedTuple):
    """Result of :func:`replay_switching`."""

    segment: np.ndarray
    """(T,) index i of the active segment P_i → P_{i+1} at each row."""
    reached_step: int | None
    """First row at which the last waypoint is within the radius on the last segment, or None."""


def replay_switching(
    positions: np.ndarray, waypoints: np.ndarray, switch_radius: float
) -> SwitchingReplay:
    """Replay the waypoint switching of eqs. (6)-(7) along a recorded trajectory.

    Segment i becomes i + 1 at the first row where the distance to P_{i+1} is
    below ``switch_radius``; the errors of that row already refer to the new
    segment, as in the environment. On the last segment the same condition
    means the path is complete (eq. 17).

    Parameters
    ----------
    positions : ndarray, shape (T, 3)
        Positions after each step [m].
    waypoints : ndarray, shape (N, 3)
        The path, P0 (the start) first.
    switch_radius : float
        R_T [m].

    Returns
    -------
    SwitchingReplay
    """
    pos = np.asarray(positions, dtype=float)
    wp = np.asarray(waypoints, dtype=float)
    n_seg = len(wp) - 1
    segment = np.zeros(len(pos), dtype=int)
    i, reached = 0, None
    for t, p in enumerate(pos):
        if np.linalg.norm(wp[i + 1] - p) < switch_radius:
            if i == n_seg - 1:
                reached = t
            else:
                i += 1
        segment[t] = i
        if reached is not None:
            segment[t:] = i
            break
    return SwitchingReplay(segment, reached)
