"""Obstacles in evaluation scenarios: ``--obstacles FILE`` and the scene of a scenario.

A scenario file's own ``obstacles:`` / ``seabed:`` (docs/obstacles.md) come with its
path (the env builder reads them, :func:`auvpf.tasks.scene_file.read_scene`);
:func:`add_obstacles` adds a file's scene to any other scenario (``paper``,
``part2``, a suite, a waypoint CSV) through its task config, and
:func:`scene_summary` describes a scenario's scene for ``metrics.json``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

__all__ = ["add_obstacles", "obstacle_suite", "scene_summary"]


def add_obstacles(scenario: Any, path: str | Path | None) -> Any:
    """``scenario`` (a :class:`~auvpf.evaluation.scenarios.Scenario`) with the obstacles and
    seabed of the file ``path`` added to every run (each part of a family suite); the
    scenario itself when ``path`` is None."""
    if path is None:
        return scenario
    from auvpf.tasks.config import TaskConfig
    from auvpf.tasks.scene_file import merge_scenes, read_scene

    scene = read_scene(path, need=True)

    def one(sc: Any) -> Any:
        kwargs = dict(sc.env_kwargs)
        cfg = kwargs.get("config") or TaskConfig()
        kwargs["config"] = cfg.replace(obstacles=merge_scenes(cfg.obstacles, scene))
        return dataclasses.replace(sc, env_kwargs=kwargs, obstacles_file=str(path))

    if scenario.parts:
        parts = tuple(one(p) for p in scenario.parts)
        return dataclasses.replace(one(scenario), parts=parts)
    return one(scenario)


def scene_summary(scenario: Any) -> dict[str, Any] | None:
    """``{"spheres", "cylinders", "seabed_m", "safety_radius_m"}`` of the scenario's scene
    (the obstacles of its task core), or None when it has none."""
    oc = scenario.make_core().config.obstacles
    if not oc.active:
        return None
    out: dict[str, Any] = {
        "spheres": len(oc.spheres),
        "cylinders": len(oc.cylinders),
        "seabed_m": oc.seabed,
        "safety_radius_m": oc.safety_radius,
    }
    if scenario.obstacles_file is not None:
        out["file"] = scenario.obstacles_file
    return out


def obstacle_suite(
    name: str,
    *,
    seeds: int | None = None,
    current: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_time_s: float = 3000.0,
    vehicle: str | Path | None = None,
) -> Any:
    """``suite:obstacles-val`` / ``suite:obstacles-test``: multi-leg paths (the ``multileg``
    generator) started on the path as a path file is, each with a scene of the ``mixed``
    obstacle generator drawn around it (:mod:`auvpf.tasks.obstacle_generators`), from
    the reset seeds of :data:`auvpf.seeds.OBSTACLES_VAL` / ``OBSTACLES_TEST``."""
    from auvpf.evaluation.scenarios import OBSTACLE_SUITES, ON_PATH_START, Scenario, suite_config
    from auvpf.tasks.obstacles import ObstacleConfig

    first, count = OBSTACLE_SUITES[name]
    n = count if seeds is None else seeds
    if n > count:
        raise ValueError(f"scenario {name!r} has {count} paths; --seeds {n} asks for more")
    kwargs: dict[str, Any] = {"current": current} if any(current) else {}
    if vehicle is not None:
        kwargs["vehicle"] = str(vehicle)
    cfg = suite_config("multileg", "path")
    kwargs["config"] = cfg.replace(obstacles=ObstacleConfig(generator="mixed"))
    runs = tuple((f"seed_{s}", s, dict(ON_PATH_START)) for s in range(first, first + n))
    return Scenario(name, "auvpf/PathFollowing-v0", kwargs, runs, max_time_s, current)
