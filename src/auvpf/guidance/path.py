"""Waypoint paths: the paper's test path and loading user paths from files.

A path is a polyline P0 -> P1 -> ... -> Pn of NED points [x, y, z] in metres
(z down, depth positive). Files may be CSV (a header row ``x,y,z``), YAML or
JSON (a list of ``[x, y, z]`` rows, or a mapping with a ``waypoints`` key
holding that list). Every problem is reported with the file and the row.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "PAPER_INITIAL_STATE",
    "PAPER_START",
    "PAPER_WAYPOINTS",
    "PathFileError",
    "check_below_surface",
    "check_leaves_start",
    "load_waypoints",
    "path_length",
    "validate_waypoints",
]


class PathFileError(ValueError):
    """A waypoint file or array is invalid."""


#: Table 3: initial position [x, y, z] [m]
PAPER_START: tuple[float, float, float] = (200.0, 0.0, 80.0)

#: Table 3: initial state of the test (heading, pitch [rad], surge [m/s], desired surge [m/s])
PAPER_INITIAL_STATE: dict[str, float] = {"psi": 0.0, "theta": 0.0, "u": 0.2, "u_d": 1.0}

#: Table 4: the ten waypoints [x, y, z] [m] (NED, z is depth)
PAPER_WAYPOINTS: tuple[tuple[float, float, float], ...] = (
    (100.0, 70.0, 45.0),
    (135.0, 210.0, 70.0),
    (205.0, 200.0, 85.0),
    (240.0, 120.0, 90.0),
    (160.0, 80.0, 100.0),
    (60.0, 160.0, 120.0),
    (60.0, 300.0, 120.0),
    (180.0, 320.0, 120.0),
    (320.0, 240.0, 70.0),
    (320.0, 40.0, 40.0),
)

MIN_SEGMENT_LENGTH = 1e-6  # [m] shorter consecutive segments count as repeated points

#: largest |coordinate| of a waypoint [m]. The simulator's state is float32, whose spacing
#: at 10 km is 1 mm: a 0.1 s step of a vehicle at 1 m/s (0.1 m) is then resolved to
#: 1 %. At UTM scale (x ~ 5.5e6 m, spacing 0.5 m) the vehicle cannot move at all, so
#: such paths are refused: give positions in a local frame (relative to an origin near
#: the path, e.g. P0), as NED is meant to be used.
MAX_COORDINATE = 10_000.0


def path_length(waypoints: Any) -> float:
    """Total length of the polyline [m]."""
    wp = np.asarray(waypoints, dtype=float)
    return float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum())


def _has_complex(data: Any) -> bool:
    """Whether a (nested) table of waypoints holds a complex number (which ``float``
    conversion would silently cut to its real part)."""
    if isinstance(data, complex):
        return True
    if isinstance(data, np.ndarray):
        return bool(np.iscomplexobj(data)) or (data.dtype == object and any(
            _has_complex(v) for v in data.ravel()))  # fmt: skip
    if isinstance(data, list | tuple):
        return any(_has_complex(v) for v in data)
    return False


def validate_waypoints(waypoints: Any, source: str = "waypoints") -> np.ndarray:
    """Check a path and return it as a float64 array of shape (N, 3).

    Raises :class:`PathFileError` (naming ``source`` and the row) for fewer than
    two points, a wrong number of columns, a non-finite value or two equal
    consecutive points.
    """
    if _has_complex(waypoints):
        raise PathFileError(f"{source}: waypoints must be real numbers, got a complex value")
    try:
        wp = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PathFileError(f"{source}: waypoints are not a numeric table ({exc})") from None
    if wp.ndim != 2 or wp.shape[1] != 3:
        raise PathFileError(
            f"{source}: waypoints must have shape (N, 3) with columns x, y, z; got {wp.shape}"
        )
    if wp.shape[0] < 2:
        raise PathFileError(f"{source}: a path needs at least two points, got {wp.shape[0]}")
    for i, row in enumerate(wp):
        if not np.all(np.isfinite(row)):
            raise PathFileError(f"{source}: row {i + 1} has a non-finite value: {row.tolist()}")
    for i, row in enumerate(wp):
        far = np.flatnonzero(np.abs(row) > MAX_COORDINATE)
        if far.size:
            axis = "xyz"[int(far[0])]
            raise PathFileError(
                f"{source}: row {i + 1} has {axis} = {row[far[0]]:.10g} m, beyond "
                f"±{MAX_COORDINATE:g} m, where the float32 simulation cannot resolve the "
                f"vehicle's motion; give the path in a local frame (subtract an origin such "
                f"as P0 = {wp[0].tolist()} from every row)"
            )
    seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    for i, length in enumerate(seg):
        if length < MIN_SEGMENT_LENGTH:
            raise PathFileError(
                f"{source}: row {i + 2} repeats row {i + 1} ({wp[i + 1].tolist()}); "
                "consecutive waypoints must differ"
            )
    return wp


#: a CSV number: decimal or scientific notation (``float`` alone would also take ``5_0``
#: as 50, ``nan`` and ``inf``, which are refused here or by the finite check)
_CSV_NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*|\s*[+-]?(nan|inf)\s*", re.I)


def _rows_from_csv(path: Path) -> list[list[float]]:
    """The waypoints of a CSV file. Messages name the waypoint's row (row 1 = the first
    waypoint, P0, as in the other formats) and its line in the file (the header is
    line 1)."""
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        rows = [(reader.line_num, r) for r in reader if r and any(c.strip() for c in r)]
    if not rows:
        raise PathFileError(f"{path}: empty file")
    line, first = rows[0]
    header = [c.strip().lower() for c in first]
    if header != ["x", "y", "z"]:
        raise PathFileError(
            f"{path}: line {line} must be the header 'x,y,z', got {','.join(first)!r}"
        )
    out: list[list[float]] = []
    for i, (line, row) in enumerate(rows[1:], start=1):
        if len(row) != 3:
            raise PathFileError(
                f"{path}: row {i} has {len(row)} columns, expected 3 (x, y, z) (line {line})"
            )
        if not all(_CSV_NUMBER.fullmatch(c) for c in row):
            raise PathFileError(f"{path}: row {i} is not numeric: {','.join(row)!r} (line {line})")
        out.append([float(c) for c in row])
    return out


def _rows_from_data(data: Any, path: Path) -> list[list[float]]:
    if isinstance(data, dict):
        # obstacles and seabed are a scenario file's (auvpf.tasks.scene_file), not the path's
        unknown = sorted(set(data) - {"waypoints", "name", "description", "obstacles", "seabed"})
        if unknown:
            raise PathFileError(f"{path}: unknown key {unknown[0]!r} (expected 'waypoints')")
        if "waypoints" not in data:
            raise PathFileError(f"{path}: missing key 'waypoints'")
        data = data["waypoints"]
    if not isinstance(data, list):
        raise PathFileError(f"{path}: expected a list of [x, y, z] rows")
    out: list[list[float]] = []
    for i, row in enumerate(data, start=1):
        if isinstance(row, dict):
            keys = sorted(row)
            if keys != ["x", "y", "z"]:
                raise PathFileError(f"{path}: row {i} must have keys x, y, z; got {keys}")
            row = [row["x"], row["y"], row["z"]]
        if not isinstance(row, list | tuple) or len(row) != 3:
            raise PathFileError(f"{path}: row {i} must be [x, y, z], got {row!r}")
        vals = []
        for v in row:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise PathFileError(f"{path}: row {i} is not numeric: {row!r}")
            vals.append(float(v))
        out.append(vals)
    return out


def check_below_surface(wp: np.ndarray, source: Any, error: type = PathFileError) -> None:
    """Refuse (``error``, naming ``source`` and the row) a waypoint above the sea surface."""
    above = np.flatnonzero(wp[:, 2] < 0.0)
    if above.size:
        i = int(above[0])
        raise error(
            f"{source}: row {i + 1} has z = {wp[i, 2]:.10g} m, above the sea surface (z is "
            "depth, NED, positive down: z >= 0)"
        )


def check_leaves_start(
    wp: np.ndarray, radius: float, source: Any, error: type = PathFileError
) -> None:
    """Refuse (``error``, naming ``source``) a path whose every waypoint lies within the
    acceptance radius R_T of its start P0: a run on it would end at its first step."""
    if np.all(np.linalg.norm(wp[1:] - wp[0], axis=1) <= radius):
        raise error(
            f"{source}: every waypoint is within {radius:g} m of the start P0 (the acceptance "
            f"radius R_T), so a run would end at its first step; give a path that leaves the "
            f"start by more than {radius:g} m"
        )


def load_waypoints(path: str | Path) -> np.ndarray:
    """Load a path file (``.csv``, ``.yaml``/``.yml`` or ``.json``) as an (N, 3) array.

    The first row is P0, where the vehicle starts. z is depth (NED, positive down): a
    waypoint above the sea surface (z < 0) is refused, naming the file and the row.
    """
    p = Path(path)
    if p.is_dir():
        raise PathFileError(f"path file {p}: is a folder, not a file")
    if not p.is_file():
        raise FileNotFoundError(f"path file {p}: no such file")
    try:
        return _load_waypoints(p)
    except UnicodeDecodeError as exc:
        raise PathFileError(
            f"{p}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None


def _load_waypoints(p: Path) -> np.ndarray:
    suffix = p.suffix.lower()
    if suffix == ".csv":
        rows = _rows_from_csv(p)
    elif suffix in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(p.read_text(encoding="utf-8"))
        except yaml.YAMLError as exc:  # PyYAML's message runs to several lines
            raise PathFileError(f"{p}: not valid YAML: {' '.join(str(exc).split())}") from None
        rows = _rows_from_data(data, p)
    elif suffix == ".json":
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise PathFileError(f"{p}: not valid JSON: {exc}") from None
        rows = _rows_from_data(data, p)
    else:
        raise PathFileError(f"{p}: unknown path file type {suffix!r} (use .csv, .yaml or .json)")
    for i, row in enumerate(rows, start=1):
        if not all(math.isfinite(v) for v in row):
            raise PathFileError(f"{p}: row {i} has a non-finite value: {row}")
    wp = validate_waypoints(rows, source=str(p))
    check_below_surface(wp, p)
    return wp


def paper_path() -> np.ndarray:
    """The paper's test path: Table 3's start (P0) followed by Table 4's waypoints."""
    return np.array((PAPER_START, *PAPER_WAYPOINTS), dtype=float)
