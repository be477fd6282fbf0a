"""The kept lanes' trajectories: a lane's packed step records unpacked into the table the
Gymnasium loop records (:class:`~auvpf.trajectory.Trajectory`), with its path and scene."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from auvpf.tasks.core import waypoints_array
from auvpf.tasks.layout import SLICES, TERM_NAMES
from auvpf.tasks.obstacles import scene_dict
from auvpf.trajectory import BASE_COLUMNS, INFO_SCALARS, INFO_VECTORS, Trajectory

__all__ = ["kept_trajectory", "lane_trajectory"]


def lane_trajectory(
    rec: np.ndarray, lane: dict[str, Any], core: Any, waypoints: np.ndarray | None
) -> Trajectory:
    """The rollout's table from the packed step records of one lane."""
    wide = rec.astype(np.float64)
    cols: dict[str, np.ndarray] = {"time": wide[:, SLICES["time"].start]}
    for key, names in INFO_VECTORS.items():
        sl = SLICES[key]
        for j, name in enumerate(names):
            cols[name] = wide[:, sl.start + j]
    for name in INFO_SCALARS:
        cols[name] = wide[:, SLICES[name].start]
    cols["waypoint_index"] = np.round(cols["waypoint_index"])
    cols["path_error"] = wide[:, SLICES["path_error"].start]
    cols["reward"] = wide[:, SLICES["reward"].start]
    columns = {k: cols[k] for k in BASE_COLUMNS}
    t0 = SLICES["reward_terms"].start
    for j, name in enumerate(TERM_NAMES):
        columns[f"reward_{name}"] = wide[:, t0 + j]
    n = len(wide)
    terminated = np.zeros(n)
    truncated = np.zeros(n)
    terminated[-1] = float(lane["term"])
    truncated[-1] = float(lane["trunc"])
    columns["terminated"] = terminated
    columns["truncated"] = truncated
    if waypoints is None:
        waypoints = waypoints_array(core)
    meta = {
        "dt": float(core.config.dt),
        "switch_radius": float(core.config.switch_radius),
        "tau_scale": [float(v) for v in core.vehicle.tau_scale],
        "current": [float(v) for v in core.config.current],
    }
    return Trajectory(columns, np.asarray(waypoints, dtype=float), meta)


def kept_trajectory(
    rec: np.ndarray, lane: dict[str, Any], core: Any, waypoints: Any, states: Any, r: int,
    meta: dict[str, Any],
) -> Trajectory:  # fmt: skip
    """The trajectory of a kept lane on run ``r``: its records, the run's path (``waypoints[r]``
    as the env reports it; else the valid rows of the reset state's, or the core's fixed
    path), its ``meta`` and, among obstacles, the run's scene (for the figures and the view)."""
    if waypoints is not None:
        wp = np.asarray(waypoints[r], dtype=float)
    elif core.fixed_waypoints is None:
        wp = np.asarray(states.waypoints[r]).astype(np.float64)[: int(states.n_waypoints[r])]
    else:
        wp = None
    traj = lane_trajectory(rec, lane, core, wp)
    traj.meta.update(meta)
    if states.obst is not None:
        run_scene = jax.tree_util.tree_map(lambda x: x[r], states.obst)
        traj.meta["obstacles"] = scene_dict(run_scene)
    return traj
