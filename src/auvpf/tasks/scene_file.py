"""Scenario files with obstacles: the ``obstacles:`` and ``seabed:`` keys (docs/obstacles.md).

A YAML or JSON path file may hold, beside its ``waypoints:`` (P0 first, read by
:func:`auvpf.guidance.path.load_waypoints`),

.. code-block:: yaml

    obstacles:
      - {type: sphere, center: [100, 0, 30], radius: 8}
      - {type: cylinder, center: [150, 5], radius: 4, z: [0, 80]}
    seabed: 90

:func:`read_scene` reads those two keys into an :class:`ObstacleConfig` (a CSV
path file has none); :func:`merge_scenes` adds one scene to another (the
``--obstacles FILE`` of the evaluation commands). Every refusal is one line
naming the file, the entry (its index in ``obstacles``) and the field.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from auvpf.mapping import ConfigError
from auvpf.tasks.obstacles import (
    ObstacleConfig,
    check_centre,
    check_radius,
    check_seabed,
    check_span,
)

__all__ = ["SCENE_KEYS", "SceneFileError", "merge_scenes", "read_scene"]

#: the keys a scenario file may hold beside ``waypoints``
SCENE_KEYS = ("obstacles", "seabed")
#: the fields of each obstacle type (``type`` aside)
_FIELDS = {"sphere": ("center", "radius"), "cylinder": ("center", "radius", "z")}


class SceneFileError(ConfigError):
    """A malformed ``obstacles:`` / ``seabed:`` entry of a scenario file."""


def _load(p: Path) -> Any:
    text = p.read_text(encoding="utf-8")
    if p.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise SceneFileError(f"{p}: not valid YAML: {' '.join(str(exc).split())}") from None
    if p.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise SceneFileError(f"{p}: not valid JSON: {exc}") from None
    raise SceneFileError(f"{p}: obstacles need a YAML or JSON file (.yaml, .yml, .json)")


def read_scene(path: str | Path, *, need: bool = False) -> ObstacleConfig | None:
    """The obstacles and seabed of the scenario file ``path`` (None when it has neither;
    a CSV path file has neither). ``need=True`` (an ``--obstacles`` file) refuses a file
    without them, and a CSV. The file's ``waypoints`` are not read here."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"obstacle file {p}: no such file")
    if p.suffix.lower() == ".csv" and not need:
        return None
    data = _load(p)
    if not isinstance(data, dict):
        if need:
            raise SceneFileError(f"{p}: expected a table with 'obstacles:' and/or 'seabed:'")
        return None
    if need:
        unknown = sorted(set(data) - {"waypoints", "name", "description", *SCENE_KEYS})
        if unknown:
            raise SceneFileError(f"{p}: unknown key {unknown[0]!r} (expected 'obstacles', "
                                 "'seabed')")  # fmt: skip
    if not any(k in data for k in SCENE_KEYS):
        if need:
            raise SceneFileError(f"{p}: no 'obstacles:' or 'seabed:' key")
        return None
    entries = data.get("obstacles") or []
    if not isinstance(entries, list):
        raise SceneFileError(f"{p}: obstacles must be a list of entries, got {entries!r}")
    spheres, cylinders = [], []
    for i, entry in enumerate(entries):
        kind, values = _entry(p, i, entry)
        (spheres if kind == "sphere" else cylinders).append(values)
    seabed = data.get("seabed")
    if seabed is not None:
        check_seabed(seabed, str(p), error=SceneFileError)
        seabed = float(seabed)
    return ObstacleConfig(spheres=tuple(spheres), cylinders=tuple(cylinders), seabed=seabed)


def _entry(p: Path, i: int, entry: Any) -> tuple[str, tuple[float, ...]]:
    """One ``obstacles`` entry as ("sphere", (n, e, d, R)) or ("cylinder", (n, e, R, z0, z1))."""
    where = f"{p}: obstacles[{i}]"
    if not isinstance(entry, dict):
        raise SceneFileError(f"{where}: expected a table {{type: sphere|cylinder, ...}}, got "
                             f"{entry!r}")  # fmt: skip
    kind = entry.get("type")
    if kind not in _FIELDS:
        raise SceneFileError(f"{where}: type = {kind!r} must be sphere or cylinder")
    where = f"{where} ({kind})"
    known = ("type", *_FIELDS[kind])
    for key in entry:
        if key not in known:
            raise SceneFileError(f"{where}: unknown field {key!r} (known: {', '.join(known)})")
    for key in _FIELDS[kind]:
        if key not in entry:
            raise SceneFileError(f"{where}: missing field {key!r}")
    centre, radius = entry["center"], entry["radius"]
    dims = 3 if kind == "sphere" else 2
    if not isinstance(centre, list | tuple) or len(centre) != dims:
        what = "[n, e, d]" if dims == 3 else "[n, e] (the vertical axis)"
        raise SceneFileError(f"{where}: center = {centre!r} must be {what} [m]")
    check_centre(centre, where, error=SceneFileError)
    check_radius(radius, where, error=SceneFileError)
    if kind == "sphere":
        return kind, (*(float(v) for v in centre), float(radius))
    span = entry["z"]
    if not isinstance(span, list | tuple):
        raise SceneFileError(f"{where}: z = {span!r} must be two depths [z0, z1] [m]")
    check_span(span, where, error=SceneFileError)
    return kind, (float(centre[0]), float(centre[1]), float(radius), *(float(v) for v in span))


def merge_scenes(base: ObstacleConfig, extra: ObstacleConfig | None) -> ObstacleConfig:
    """``base`` with the obstacles of ``extra`` added; of two seabeds the shallower (the one
    the vehicle meets first). The safety radius and slots stay ``base``'s."""
    if extra is None:
        return base
    beds = [d for d in (base.seabed, extra.seabed) if d is not None]
    return dataclasses.replace(
        base,
        spheres=base.spheres + extra.spheres,
        cylinders=base.cylinders + extra.cylinders,
        seabed=min(beds) if beds else None,
    )
