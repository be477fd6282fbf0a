"""Path geometry for evaluation, in NumPy: distances, track errors, switching replay.

These functions recompute, from the recorded positions and the waypoints
alone, what the environment's guidance computes online (docs/model.md), with the
guidance's own functions, so that the metrics depend on no controller's or
environment's bookkeeping and can be checked on trajectories made by hand.
The test suite checks them against the environment's own ``info`` values.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.guidance.los import distance_to_path, switch_waypoint, track_errors

__all__ = ["SwitchingReplay", "distance_to_polyline", "replay_switching", "segment_track_errors"]


def _padded(rows: np.ndarray) -> np.ndarray:
    """``rows`` (T, 3) as float32, zero-padded to a power of two (at least 256) of rows.

    The guidance functions run jitted on whole trajectories; padding the length to
    a few sizes compiles them a few times per process instead of once per length
    (each row is computed on its own, so the padding changes no value).
    """
    r = np.asarray(rows, dtype=np.float32).reshape(-1, 3)
    out = np.zeros((max(256, 1 << max(0, len(r) - 1).bit_length()), 3), np.float32)
    out[: len(r)] = r
    return out


@functools.lru_cache(maxsize=1)
def _jitted() -> tuple[object, object]:
    dist = jax.jit(distance_to_path)
    track = jax.jit(lambda pos, a, b: track_errors(pos, a, b)[:3])
    return dist, track


def distance_to_polyline(positions: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Shortest 3D distance from each position to the polyline P0 → … → Pn [m].

    The guidance's own :func:`auvpf.guidance.distance_to_path`, applied to a
    whole recorded trajectory at once.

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
    wp = np.asarray(waypoints, dtype=np.float32)
    n = len(np.asarray(positions).reshape(-1, 3))
    d = _jitted()[0](_padded(positions), wp, np.int32(len(wp)))  # type: ignore[operator]
    return np.asarray(d, dtype=float)[:n]


def segment_track_errors(
    positions: np.ndarray, p0: np.ndarray, p1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Along-track s, horizontal cross-track e and vertical-track h (Breivik & Fossen 2005).

    The guidance's own :func:`auvpf.guidance.track_errors` row by row: the
    position relative to ``p0`` in the path-tangential frame of ``p0 → p1``;
    s runs along the segment, e is positive to starboard of it, h is positive
    below it.

    Parameters
    ----------
    positions, p0, p1 : ndarray, shape (T, 3) or broadcastable
        Positions and the segment end points, row by row [m].

    Returns
    -------
    s, e, h : ndarray, shape (T,)
    """
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    n = len(pos)
    a, b = (np.broadcast_to(np.asarray(x, dtype=float), pos.shape) for x in (p0, p1))
    out = _jitted()[1](_padded(pos), _padded(a), _padded(b))  # type: ignore[operator]
    return tuple(np.asarray(v, dtype=float)[:n] for v in out)  # type: ignore[return-value]


class SwitchingReplay(NamedTuple):
    """Result of :func:`replay_switching`."""

    segment: np.ndarray
    """(T,) index i of the active segment P_i → P_{i+1} at each row."""
    reached_step: int | None
    """First row at which the last waypoint is within the radius on the last segment, or None."""


def _padded_waypoints(waypoints: np.ndarray) -> np.ndarray:
    """``waypoints`` (N, 3) as float32, zero-padded to a multiple of 8 rows (few compilations;
    the switching never reads a row past P_{N-1})."""
    wp = np.asarray(waypoints, dtype=np.float32).reshape(-1, 3)
    out = np.zeros((-(-len(wp) // 8) * 8, 3), np.float32)
    out[: len(wp)] = wp
    return out


@functools.lru_cache(maxsize=1)
def _jitted_replay() -> object:
    def replay(pos: jax.Array, wp: jax.Array, n: jax.Array, radius: jax.Array) -> tuple:
        def row(i: jax.Array, p: jax.Array) -> tuple:
            i_new, done = switch_waypoint(p, wp, i, n, radius)
            return i_new, (i_new, done)

        return jax.lax.scan(row, jnp.zeros((), jnp.int32), pos)[1]

    return jax.jit(replay)


def replay_switching(
    positions: np.ndarray, waypoints: np.ndarray, switch_radius: float
) -> SwitchingReplay:
    """Replay the waypoint switching of eqs. (6)-(7) along a recorded trajectory.

    The guidance's own :func:`auvpf.guidance.switch_waypoint` (the sphere rule) row by
    row, in the core's float32, as the rollout engine replays it: segment i becomes
    i + 1 at the first row where the distance to P_{i+1} is below ``switch_radius``;
    the errors of that row already refer to the new segment, as in the environment.
    On the last segment the same condition means the path is complete (eq. 17).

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
    n = len(np.asarray(positions).reshape(-1, 3))
    wp = np.asarray(waypoints).reshape(-1, 3)
    seg, done = _jitted_replay()(  # type: ignore[operator]
        _padded(positions), _padded_waypoints(wp), np.int32(len(wp)), np.float32(switch_radius)
    )
    segment = np.asarray(seg, dtype=int)[:n]
    hits = np.flatnonzero(np.asarray(done)[:n])
    return SwitchingReplay(segment, int(hits[0]) if hits.size else None)
