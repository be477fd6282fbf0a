"""The per-step record of one run and its CSV form.

One row per environment step holds the state *after* the step and the
inputs applied *during* it. Columns (units in docs/evaluation.md):

``time``; η: ``x y z theta psi``; ν: ``u v w q r``; applied τ:
``tau_u tau_q tau_r``; commanded action: ``action_u action_q action_r``;
desired values ``u_d theta_d psi_d``; kinematic errors ``u_e psi_e theta_e``;
track errors ``along_track_error horizontal_cross_track_error
vertical_track_error``; ``path_error`` (3D distance to the path);
``waypoint_index`` (the targeted waypoint, P0 = 0); ``reward`` and one
``reward_<term>`` column per reward term; ``terminated``, ``truncated``.

A run folder holds ``trajectory.csv`` and ``waypoints.csv`` (header
``x,y,z``, P0 first, readable by :func:`auvpf.guidance.load_waypoints`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BASE_COLUMNS", "INFO_SCALARS", "INFO_VECTORS", "Trajectory", "load_run", "save_run"]

BASE_COLUMNS: tuple[str, ...] = (
    "time", "x", "y", "z", "theta", "psi", "u", "v", "w", "q", "r",
    "tau_u", "tau_q", "tau_r", "action_u", "action_q", "action_r",
    "u_d", "theta_d", "psi_d", "u_e", "psi_e", "theta_e",
    "along_track_error", "horizontal_cross_track_error", "vertical_track_error",
    "path_error", "waypoint_index", "reward",
)  # fmt: skip

#: a run folder's scene beside its trajectory (``Trajectory.meta["obstacles"]``: the
#: spheres, cylinders and seabed of ``auvpf.tasks.obstacles.scene_dict``), when it has one
SCENE_FILE = "obstacles.json"

#: the step ``info`` vectors and the columns their entries become
INFO_VECTORS: dict[str, tuple[str, ...]] = {
    "eta": ("x", "y", "z", "theta", "psi"),
    "nu": ("u", "v", "w", "q", "r"),
    "tau": ("tau_u", "tau_q", "tau_r"),
    "action": ("action_u", "action_q", "action_r"),
}
#: the step ``info`` scalars recorded as columns under their own names
INFO_SCALARS: tuple[str, ...] = (
    "u_d", "theta_d", "psi_d", "u_e", "psi_e", "theta_e", "along_track_error",
    "horizontal_cross_track_error", "vertical_track_error", "waypoint_index",
)  # fmt: skip


@dataclass
class Trajectory:
    """A recorded run: column arrays, the path and a few facts about the run.

    Attributes
    ----------
    columns : dict of str to ndarray
        One array of length T per column (see the module docstring).
    waypoints : ndarray, shape (N, 3)
        The path, P0 first [m].
    meta : dict
        ``controller``, ``scenario``, ``run``, ``seed``, ``dt``,
        ``switch_radius``, ``tau_scale``, ``current`` where known.
    """

    columns: dict[str, np.ndarray]
    waypoints: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["time"])

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]

    @property
    def positions(self) -> np.ndarray:
        """(T, 3) NED positions [m]."""
        return np.stack([self.columns[k] for k in ("x", "y", "z")], axis=1)


def _write_csv(path: Path, data: np.ndarray, fmt: str, header: str) -> None:
    """What ``np.savetxt(path, data, fmt=fmt, delimiter=",", header=header, comments="")``
    writes, byte for byte, at about 1.4x its speed: each row is formatted from Python
    floats (``tolist``) in one pass instead of NumPy scalars row by row. A paper-path
    run is 10,000-30,000 rows of 40-odd columns, and ``auvpf paper`` writes one per
    controller."""
    row = ",".join([fmt] * data.shape[1])
    text = "\n".join([row % tuple(r) for r in data.tolist()])
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"{header}\n{text}\n" if len(data) else f"{header}\n")


def save_run(traj: Trajectory, folder: str | Path) -> Path:
    """Write ``trajectory.csv`` and ``waypoints.csv`` into ``folder`` (created)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    names = list(traj.columns)
    data = np.column_stack([np.asarray(traj.columns[k], dtype=float) for k in names])
    _write_csv(out / "trajectory.csv", data, "%.8g", ",".join(names))
    wp = np.asarray(traj.waypoints, dtype=float)
    np.savetxt(out / "waypoints.csv", wp, fmt="%.10g", delimiter=",", header="x,y,z", comments="")
    if traj.meta.get("obstacles"):  # the run's scene (docs/obstacles.md), for Fig. 7 and the view
        import json

        from auvpf.storage import atomic_write

        atomic_write(out / SCENE_FILE, json.dumps(traj.meta["obstacles"]) + "\n")
    return out


def load_run(folder: str | Path) -> Trajectory:
    """Read a run folder written by :func:`save_run`.

    Raises
    ------
    FileNotFoundError
        When ``trajectory.csv`` or ``waypoints.csv`` is missing.
    ValueError
        When a file is malformed (names the file and the row).
    """
    from auvpf.guidance.path import load_waypoints

    folder = Path(folder)
    path = folder / "trajectory.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with path.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r]
    if len(rows) < 2:
        raise ValueError(f"{path}: needs a header row and at least one data row")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in ("time", "x", "y", "z") if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise ValueError(f"{path}: row {i} has {len(r)} values, the header has {len(header)}")
    try:
        data = np.array(rows[1:], dtype=float)
    except ValueError:
        bad = next(i for i, r in enumerate(rows[1:], 2) if not _numeric(r))
        raise ValueError(f"{path}: row {bad} is not numeric") from None
    columns = {name: data[:, j] for j, name in enumerate(header)}
    meta: dict[str, Any] = {"run": folder.name}
    if (folder / SCENE_FILE).is_file():
        meta["obstacles"] = _read_scene(folder / SCENE_FILE)
    return Trajectory(columns, load_waypoints(folder / "waypoints.csv"), meta)


def _read_scene(path: Path) -> dict[str, Any]:
    """A run folder's ``obstacles.json`` (``scene_dict``'s keys), or a ValueError naming it."""
    import json

    try:
        scene = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the run's scene ({exc})") from None
    if not isinstance(scene, dict) or set(scene) != {"spheres", "cylinders", "seabed"}:
        raise ValueError(f"{path}: a scene needs exactly the keys spheres, cylinders, seabed")
    return scene


def _numeric(row: list[str]) -> bool:
    try:
        [float(v) for v in row]
    except ValueError:
        return False
    return True
