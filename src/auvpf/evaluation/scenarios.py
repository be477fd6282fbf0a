"""Evaluation scenarios: the paper's test, seeded Part II paths, a user path file.

``paper``
    ``auvpf/PaperPath-v0``: Table 3's start and Table 4's ten waypoints; one
    deterministic run.
``part2``
    ``auvpf/PathFollowing-v0`` reset with seeds ``seed_start, seed_start + 1,
    …``: random P0 → WP1 → WP2 paths, initial attitude and desired speed as in
    Table 2. The default seeds start at 1000; the PID gains were tuned on
    seeds below 1000 (:mod:`auvpf.control.tuning`).
``suite:val``, ``suite:test``
    ``auvpf/PathFollowing-v0`` with the ``multileg`` path generator
    (:mod:`auvpf.tasks.paths`: 3–8 legs of 50–250 m, turns up to ±150°,
    climbs up to ±25°, every direction), start attitude and speeds as in
    Table 2, reset seeds 2000–2049 (``val``, 50 paths: every choice is made on
    it) and 3000–3099 (``test``, 100 paths: reported, never used to choose).
    Training draws its multi-leg paths from seeds that never collide with
    these (JAX keys split from the run's seed, not reset seeds).
``suite:families-val``, ``suite:families-test``
    the path families (:mod:`auvpf.tasks.families`: lawnmower survey, transect, helix,
    depth yo-yo, inspection loop, multi-leg), 10 validation and 20 test paths each
    (:mod:`auvpf.seeds`: their own seeds), started on the path as a path file is
    (at P0, pointing along the first leg, θ = 0, u = 0.2 m/s, u_d = 1 m/s). With the
    suffix ``-displaced`` (``suite:families-val-displaced``) the same paths start as the
    multi-leg suites do: attitude and speeds drawn as in Table 2. ``suite:FAMILY-val``
    (``suite:helix-test``, ``suite:loop-val-displaced``, …) is one family's part. A
    family suite is one :class:`Scenario` of parts, one per family: its runs are
    ``<family>-seed_<s>``, and ``metrics.json`` gains a ``families`` section.
``FILE``
    ``auvpf/PathFollowing-v0`` with ``waypoints=FILE`` (CSV/YAML/JSON, P0
    first). With one run (the default) the start is set like Table 3: θ = 0,
    u = 0.2 m/s, u_d = 1 m/s and ψ pointing at P1; with ``seeds > 1`` the
    start attitude and speeds are drawn per seed as in Part II.

Every scenario runs until the last waypoint is reached (eq. 17) or
``max_time_s`` (default 3,000 s, the paper's test limit) passes, and may add
a constant ocean current.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvpf import seeds

__all__ = [
    "FAMILY_SPLITS",
    "SUITES",
    "Scenario",
    "family_suite",
    "make_scenario",
    "parse_current",
    "suite_config",
]


def suite_config(generator: str = "multileg", start_heading: str = "drawn") -> Any:
    """The task config of a suite: the generator's defaults (the multi-leg suites':
    ``multileg``, the heading drawn)."""
    from auvpf.tasks.config import PathConfig, TaskConfig

    return TaskConfig(paths=PathConfig(generator=generator, start_heading=start_heading))


#: the on-path start of the family suites (a path file's start: u = 0.2, u_d = 1 m/s; the
#: heading along the first leg and θ = 0 come from ``PathConfig.start_heading = "path"``)
ON_PATH_START = {"u": 0.2, "u_d": 1.0}


PART2_SEED_START = seeds.EVALUATION.start  # evaluation seeds (auvpf.seeds: the whole split)
#: registered env id -> task kind of its core (``auvpf.envs.auv_env``)
ENV_KINDS: dict[str, str] = {
    "auvpf/AttitudeTracking-v0": "attitude",
    "auvpf/PathFollowing-v0": "path",
    "auvpf/PaperPath-v0": "paper",
}
#: name -> (first reset seed, number of paths) of the multi-leg suites
SUITES: dict[str, tuple[int, int]] = {
    "val": (seeds.SUITE_VAL.start, len(seeds.SUITE_VAL)),
    "test": (seeds.SUITE_TEST.start, len(seeds.SUITE_TEST)),
}
#: name -> (first reset seed, number of paths) of the obstacle suites (obstacle_scenarios)
OBSTACLE_SUITES: dict[str, tuple[int, int]] = {
    "suite:obstacles-val": (seeds.OBSTACLES_VAL.start, len(seeds.OBSTACLES_VAL)),
    "suite:obstacles-test": (seeds.OBSTACLES_TEST.start, len(seeds.OBSTACLES_TEST)),
}
#: split -> (first reset seed of the family suites, paths per family)
FAMILY_SPLITS: dict[str, tuple[int, int]] = {
    "val": (seeds.FAMILIES_VAL.start, seeds.FAMILY_VAL_PATHS),
    "test": (seeds.FAMILIES_TEST.start, seeds.FAMILY_TEST_PATHS),
}


@dataclass(frozen=True)
class Scenario:
    """A reproducible set of evaluation runs in one kind of environment."""

    name: str
    """``paper``, ``part2`` or the path file's stem."""
    env_id: str
    """Registered Gymnasium id."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make`` (``waypoints``, ``current``, ``vehicle``)."""
    runs: tuple[tuple[str, int | None, dict[str, float] | None], ...] = ()
    """(run id, reset seed, reset options) of every run."""
    max_time_s: float = 3000.0
    """Time limit of a run [s]."""
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant earth-frame current [m/s]."""
    family: str | None = None
    """The path family of every run (a family suite's part), else None."""
    parts: tuple[Scenario, ...] = ()
    """A family suite: one scenario per family, whose runs are this one's in order (the
    engine runs each part on its own core); empty for any other scenario."""
    obstacles_file: str | None = None
    """The ``--obstacles`` file whose scene was added (``obstacle_scenarios.add_obstacles``)."""

    def run_families(self) -> list[str | None]:
        """The family of each run (None where the scenario has none)."""
        if self.parts:
            return [p.family for p in self.parts for _ in p.runs]
        return [self.family] * len(self.runs)

    @property
    def max_steps(self) -> int:
        """Step limit of a run (the env's ``max_episode_steps``; Δt = 0.1 s, Table 1)."""
        return round(self.max_time_s / 0.1)

    def _env_kwargs(self, task_overrides: dict[str, Any] | None) -> dict[str, Any]:
        kwargs = dict(self.env_kwargs)
        if task_overrides:
            from auvpf.tasks.config import CONTROLLER_FIELDS, TaskConfig

            bad = sorted(set(task_overrides) - set(CONTROLLER_FIELDS))
            if bad:
                raise ValueError(
                    f"task overrides {bad}: only {CONTROLLER_FIELDS} belong to a controller"
                )
            base = kwargs.get("config") or TaskConfig()
            kwargs["config"] = base.replace(**task_overrides)
        return kwargs

    def make_env(self, task_overrides: dict[str, Any] | None = None) -> Any:
        """A fresh environment for this scenario.

        ``task_overrides`` are a controller's own task settings (its observation
        variant and θ_d limit: ``auvpf.tasks.config.CONTROLLER_FIELDS``).
        """
        if self.parts:
            raise ValueError(
                f"scenario {self.name}: a family suite has one environment per family "
                f"(its parts); run it with the evaluation engine or take one part"
            )
        import gymnasium as gym

        from auvpf.envs import register_envs

        register_envs()
        kwargs = self._env_kwargs(task_overrides)
        return gym.make(self.env_id, max_episode_steps=self.max_steps, **kwargs)

    def make_core(self, task_overrides: dict[str, Any] | None = None) -> Any:
        """The pure core of :meth:`make_env`'s environment (equal to ``env.unwrapped.core``),
        built without the Gymnasium env; the evaluation engine steps it."""
        from auvpf.envs.common import build_core

        if self.parts:  # the parts differ only in the generator: the first part's core
            return self.parts[0].make_core(task_overrides)
        if self.env_id not in ENV_KINDS:
            raise ValueError(f"scenario {self.name}: no task core for env id {self.env_id!r}")
        return build_core(ENV_KINDS[self.env_id], **self._env_kwargs(task_overrides))

    def reset_overrides(self) -> np.ndarray:
        """(runs, 4) core overrides of the runs' reset options (NaN = drawn)."""
        from auvpf.envs.common import overrides_from_options

        if self.parts:
            return np.concatenate([p.reset_overrides() for p in self.parts])
        return np.stack([overrides_from_options(opt) for _, _, opt in self.runs])

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (for metrics.json and reports)."""
        out: dict[str, Any] = {
            "name": self.name,
            "env_id": self.env_id,
            "runs": [r[0] for r in self.runs],
            "seeds": [r[1] for r in self.runs],
            "max_time_s": self.max_time_s,
            "current": list(self.current),
        }
        if "waypoints" in self.env_kwargs:
            out["path_file"] = str(self.env_kwargs["waypoints"])
        if "vehicle" in self.env_kwargs:
            out["vehicle"] = str(self.env_kwargs["vehicle"])
        if self.parts:
            out["families"] = {p.family: len(p.runs) for p in self.parts}
        elif self.family is not None:
            out["family"] = self.family
        scene = scene_summary(self)
        if scene is not None:  # only with obstacles: the obstacle-free description is as it was
            out["obstacles"] = scene
        return out


def parse_current(text: str | None) -> tuple[float, float, float]:
    """``"VX,VY,VZ"`` → three floats [m/s]; None or empty → no current."""
    if text is None or not str(text).strip():
        return (0.0, 0.0, 0.0)
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--current {text!r}: expected three numbers VX,VY,VZ in m/s") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--current {text!r}: expected three finite numbers VX,VY,VZ in m/s")
    return vals  # type: ignore[return-value]


def make_scenario(
    spec: str | Path,
    *,
    seeds: int | None = None,
    seed_start: int = PART2_SEED_START,
    current: tuple[float, float, float] | None = None,
    max_time_s: float = 3000.0,
    vehicle: str | Path | None = None,
) -> Scenario:
    """Build a :class:`Scenario` from ``paper``, ``part2`` or a path file.

    Parameters
    ----------
    spec : str or Path
        ``"paper"``, ``"part2"`` or a waypoint file.
    seeds : int, optional
        Number of runs: default 1 for ``paper`` (which is deterministic, so
        more runs are refused) and for a file, 10 for ``part2``.
    seed_start : int
        First reset seed of ``part2`` (and of a file with ``seeds > 1``).
    current : 3 floats, optional
        Constant current [V_x, V_y, V_z] [m/s].
    max_time_s : float
        Time limit of each run [s].
    vehicle : str or Path, optional
        The vehicle (a shipped name or a parameter file; default ``remus100``).

    Raises
    ------
    FileNotFoundError
        When ``spec`` is neither a known name nor an existing file.
    ValueError
        When the file is malformed or an argument is invalid.
    """
    if seeds is not None and seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    if not (math.isfinite(max_time_s) and max_time_s > 0):
        raise ValueError(f"max_time_s must be positive, got {max_time_s}")
    cur = tuple(float(c) for c in (current or (0.0, 0.0, 0.0)))
    kwargs: dict[str, Any] = {"current": cur} if any(cur) else {}
    if vehicle is not None:
        kwargs["vehicle"] = str(vehicle)
    name = str(spec)
    if name == "paper":
        if seeds not in (None, 1):
            raise ValueError("scenario 'paper' is deterministic: it has one run (drop --seeds)")
        runs: tuple[Any, ...] = (("paper", 0, None),)
        return Scenario("paper", "auvpf/PaperPath-v0", kwargs, runs, max_time_s, cur)  # type: ignore[arg-type]
    if name == "part2":
        n = 10 if seeds is None else seeds
        runs = tuple((f"seed_{s}", s, None) for s in range(seed_start, seed_start + n))
        return Scenario("part2", "auvpf/PathFollowing-v0", kwargs, runs, max_time_s, cur)  # type: ignore[arg-type]
    if name in OBSTACLE_SUITES:
        return obstacle_suite(name, seeds=seeds, current=cur, max_time_s=max_time_s,
                              vehicle=vehicle)  # fmt: skip
    if name.startswith("suite:") and name.removeprefix("suite:") not in SUITES:
        return family_suite(name, seeds=seeds, current=cur, max_time_s=max_time_s,
                            vehicle=vehicle)  # fmt: skip
    if name.startswith("suite:"):
        which = name.removeprefix("suite:")
        if which not in SUITES:
            raise ValueError(f"scenario {name!r}: unknown suite (known: "
                             f"{', '.join('suite:' + k for k in SUITES)})")  # fmt: skip
        first, count = SUITES[which]
        n = count if seeds is None else seeds
        if n > count:
            raise ValueError(f"scenario {name!r} has {count} paths; --seeds {n} asks for more")
        kwargs["config"] = suite_config()
        runs = tuple((f"seed_{s}", s, None) for s in range(first, first + n))
        return Scenario(name, "auvpf/PathFollowing-v0", kwargs, runs, max_time_s, cur)  # type: ignore[arg-type]
    path = Path(name)
    if path.is_dir():
        raise ValueError(f"scenario {name!r}: is a folder, not a path file")
    if not path.is_file():
        raise FileNotFoundError(f"scenario {name!r}: not 'paper', 'part2' or a 'suite:' name, "
                                "and no such path file")  # fmt: skip
    from auvpf.guidance.path import check_leaves_start, load_waypoints
    from auvpf.tasks.config import TaskConfig

    wp = load_waypoints(path)  # validates; raises PathFileError (a ValueError)
    check_leaves_start(wp, TaskConfig().switch_radius, path, ValueError)
    kwargs["waypoints"] = str(path)
    n = 1 if seeds is None else seeds
    if n == 1:
        d = wp[1] - wp[0]
        start = {"psi": float(np.arctan2(d[1], d[0])), "theta": 0.0, "u": 0.2, "u_d": 1.0}
        runs = ((path.stem, 0, start),)
    else:
        runs = tuple((f"seed_{s}", s, None) for s in range(seed_start, seed_start + n))
    return Scenario(path.stem, "auvpf/PathFollowing-v0", kwargs, runs, max_time_s, cur)  # type: ignore[arg-type]


def family_suite(
    name: str,
    *,
    seeds: int | None = None,
    current: tuple[float, float, float] = (0.0, 0.0, 0.0),
    max_time_s: float = 3000.0,
    vehicle: str | Path | None = None,
) -> Scenario:
    """The family suite ``suite:families-SPLIT[-displaced]`` or one family's part
    ``suite:FAMILY-SPLIT[-displaced]`` (module docstring); ``seeds`` takes the first
    paths of each family (at most the family's count)."""
    from auvpf.tasks.families import FAMILIES

    body = name.removeprefix("suite:")
    displaced = body.endswith("-displaced")
    body = body.removesuffix("-displaced")
    fam, _, split = body.rpartition("-")
    known = (
        [f"suite:{k}" for k in SUITES]
        + list(OBSTACLE_SUITES)
        + [f"suite:{f}-{s}[-displaced]" for f in ("families", *FAMILIES) for s in FAMILY_SPLITS]
    )
    if split not in FAMILY_SPLITS or fam not in ("families", *FAMILIES):
        raise ValueError(f"scenario {name!r}: unknown suite (known: {', '.join(known)})")
    first, count = FAMILY_SPLITS[split]
    n = count if seeds is None else seeds
    if n > count:
        raise ValueError(f"scenario {name!r} has {count} paths per family; --seeds {n} asks "
                         f"for more")  # fmt: skip
    cur = tuple(float(c) for c in current)
    start = None if displaced else dict(ON_PATH_START)
    parts = []
    for i, family in enumerate(FAMILIES):
        if fam not in ("families", family):
            continue
        kwargs: dict[str, Any] = {"current": cur} if any(cur) else {}
        if vehicle is not None:
            kwargs["vehicle"] = str(vehicle)
        kwargs["config"] = suite_config(family, "drawn" if displaced else "path")
        base = first + count * i
        runs = tuple((f"{family}-seed_{s}", s, start) for s in range(base, base + n))
        parts.append(Scenario(f"suite:{family}-{split}" + ("-displaced" if displaced else ""),
                              "auvpf/PathFollowing-v0", kwargs, runs, max_time_s, cur,  # type: ignore[arg-type]
                              family=family))  # fmt: skip
    if len(parts) == 1:
        return parts[0]
    runs_all = tuple(r for p in parts for r in p.runs)
    return Scenario(name, "auvpf/PathFollowing-v0", dict(parts[0].env_kwargs), runs_all,
                    max_time_s, cur, parts=tuple(parts))  # type: ignore[arg-type]  # fmt: skip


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
    if oc.generator is not None:  # a scene drawn per run (tasks.obstacle_generators)
        out["generator"] = oc.generator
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
