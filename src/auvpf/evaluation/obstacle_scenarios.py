"""Obstacles in evaluation scenarios: ``--obstacles FILE`` and the scene of a scenario.

A scenario file's own ``obstacles:`` / ``seabed:`` (docs/obstacles.md) come with its
path (the env builder reads them, :func:`auvpf.tasks.scene_file.read_scene`);
:func:`add_obstacles` adds a file's scene to any other scenario (``paper``,
``part2``, a suite, a waypoint CSV) through its task config (the obstacle suites and a
scenario's description are :mod:`auvpf.evaluation.scenarios`').
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

__all__ = ["add_obstacles"]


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
