"""Metrics of runs among obstacles (docs/obstacles.md, *Metrics*).

Per run (only in a scenario with obstacles, so that an obstacle-free
evaluation's metrics are as they were):

``collided``
    the run ended as the failure ``collision``.
``min_clearance_m``
    the smallest clearance (distance to the nearest obstacle surface) over the
    run's rows [m]; None when no obstacle was ever within :data:`~auvpf.tasks.obstacles.FAR`.
``time_near_obstacles_s``
    the time spent within twice the safety radius of an obstacle surface [s]
    (rows times the row interval).
``path_error_rms_clear_m``
    the 3D path error RMS over the rows more than :data:`CLEAR_M` from every
    obstacle [m] (None when there is no such row); ``clear_rows`` counts them.

Per controller: ``collisions`` (the runs that ended in a collision) and
``min_clearance_m`` (the smallest over its runs). The rollout engine
accumulates the same quantities inside its scan from the core's
``info["clearance"]``; :func:`trajectory_obstacle_metrics` computes them from
a recorded table with the core's own clearance function, so both agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from auvpf.tasks.config import TaskConfig

__all__ = [
    "CLEAR_M",
    "OBSTACLE_METRIC_KEYS",
    "controller_obstacle_summary",
    "run_obstacle_metrics",
    "trajectory_obstacle_metrics",
]

#: rows at least this far from every obstacle surface count as away from obstacles [m]
CLEAR_M = 30.0

#: the rows the report adds for a scenario with obstacles (key, label, format)
OBSTACLE_METRIC_KEYS: tuple[tuple[str, str, str], ...] = (
    ("collisions", "collisions (runs)", "{}"),
    ("min_clearance_m", "min clearance [m]", "{:.2f}"),
    ("time_near_obstacles_s", "time within 2 × safety radius [s]", "{:.1f}"),
    ("path_error_rms_clear_m", f"path error RMS > {CLEAR_M:g} m clear [m]", "{:.3f}"),
)


def run_obstacle_metrics(
    collided: bool, min_clear: float, near_rows: int, clear_rows: int, d2_clear: float,
    interval: float,
) -> dict[str, Any]:  # fmt: skip
    """The per-run metrics (module docstring) from their sums; every value finite or None."""
    from auvpf.tasks.obstacles import FAR

    mc = float(min_clear)
    rms = math.sqrt(d2_clear / clear_rows) if clear_rows and d2_clear >= 0 else None
    near = near_rows * interval if math.isfinite(interval) else None
    return {
        "collided": bool(collided),
        "min_clearance_m": mc if math.isfinite(mc) and mc < FAR / 2 else None,
        "time_near_obstacles_s": near,
        "path_error_rms_clear_m": rms if rms is not None and math.isfinite(rms) else None,
        "clear_rows": int(clear_rows),
    }


def trajectory_obstacle_metrics(traj: Any, obstacles: Any) -> dict[str, Any]:
    """The per-run metrics of a recorded run (a :class:`~auvpf.trajectory.Trajectory`: its
    ``x``, ``y``, ``z``, ``time``, waypoints and ``meta["failure"]``) in the scene
    ``obstacles`` (an ``ObstacleConfig``), with the core's own clearance function."""
    import jax
    import jax.numpy as jnp

    from auvpf.evaluation.metrics import path_errors
    from auvpf.tasks.obstacles import clearance, init_obstacles

    columns = traj.columns
    collided = traj.meta.get("failure") == "collision"
    pos = np.stack([np.asarray(columns[k], np.float32) for k in ("x", "y", "z")], axis=1)
    o = init_obstacles(obstacles)
    clear = np.asarray(jax.vmap(lambda p: clearance(p, o))(jnp.asarray(pos)), np.float64)
    radius = traj.meta.get("switch_radius", TaskConfig.switch_radius)
    d = path_errors(pos.astype(np.float64), traj.waypoints, radius)["distance"]
    away = clear > CLEAR_M
    time = np.asarray(columns["time"], np.float64)
    interval = float(np.median(np.diff(time))) if time.size > 1 else float("nan")
    return run_obstacle_metrics(
        collided, float(clear.min()), int((clear < 2 * obstacles.safety_radius).sum()),
        int(away.sum()), float(np.sum(d[away] ** 2)), interval,
    )  # fmt: skip


def controller_obstacle_summary(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """``collisions`` (runs that ended in one) and ``min_clearance_m`` (the smallest over the
    runs, None where none had an obstacle in range) of one controller's runs; {} when its
    runs have no obstacle metrics."""
    rows = [r for r in runs.values() if "collided" in r]
    if not rows:
        return {}
    clear = [r["min_clearance_m"] for r in rows if r.get("min_clearance_m") is not None]
    return {
        "collisions": sum(1 for r in rows if r["collided"]),
        "min_clearance_m": min(clear) if clear else None,
    }
