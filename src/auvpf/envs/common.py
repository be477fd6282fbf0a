"""Shared pieces of the Gymnasium wrappers: building a core from keyword options,
compiled-function caching and action validation."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.guidance.path import (
    check_below_surface,
    check_leaves_start,
    load_waypoints,
    validate_waypoints,
)
from auvpf.tasks.config import ConfigError, ObservationScale, RewardWeights, TaskConfig
from auvpf.tasks.core import OVERRIDE_FIELDS, TaskCore, make_core
from auvpf.tasks.layout import (  # noqa: F401  (the wrappers' packing, re-exported)
    SCALAR,
    SLICES,
    STEP_LAYOUT,
    TERM_NAMES,
    pack_reset,
    pack_step,
    unpack_info,
    unpack_reset,
)
from auvpf.tasks.scene_file import merge_scenes, read_scene
from auvpf.vehicle.params import VehicleParams

#: the core never truncates behind a Gymnasium wrapper: the registered TimeLimit does
NO_LIMIT = 2**31 - 1


def build_core(
    kind: str,
    *,
    waypoints: Any = None,
    vehicle: str | Path | VehicleParams = "remus100",
    config: TaskConfig | None = None,
    current: Any = None,
    lookahead: float | None = None,
    switch_radius: float | None = None,
    filter_time_constant: float | None = None,
    reward_weights: RewardWeights | dict[str, float] | None = None,
    obs_max: ObservationScale | dict[str, float] | None = None,
    max_steps: int = NO_LIMIT,
) -> TaskCore:
    """A :class:`TaskCore` from the keyword options that every env accepts."""
    cfg = config if config is not None else TaskConfig()
    changes: dict[str, Any] = {"max_steps": max_steps}
    if current is not None:
        cur = tuple(float(c) for c in np.asarray(current, dtype=float).reshape(-1))
        if len(cur) != 3:
            raise ConfigError(f"current must be 3 numbers [V_x, V_y, V_z], got {current!r}")
        changes["current"] = cur
    for name, value in (
        ("lookahead", lookahead),
        ("switch_radius", switch_radius),
        ("filter_time_constant", filter_time_constant),
    ):
        if value is not None:
            changes[name] = float(value)
    if reward_weights is not None:
        changes["reward"] = _sub(RewardWeights, reward_weights, "reward_weights")
    if obs_max is not None:
        changes["obs_max"] = _sub(ObservationScale, obs_max, "obs_max")
    cfg = cfg.replace(**changes)
    if waypoints is not None:
        if kind not in ("path", "fixed"):
            raise ConfigError(f"waypoints= is only for auvpf/PathFollowing-v0, not {kind!r}")
        if isinstance(waypoints, str | Path):
            wp = load_waypoints(waypoints)  # refuses a waypoint above the surface too
            scene = read_scene(waypoints)  # a scenario file's obstacles and seabed
            if scene is not None:
                cfg = cfg.replace(obstacles=merge_scenes(cfg.obstacles, scene))
        else:
            wp = validate_waypoints(waypoints)
            check_below_surface(wp, "waypoints", ConfigError)
        source = waypoints if isinstance(waypoints, str | Path) else "waypoints"
        check_leaves_start(wp, cfg.switch_radius, source, ConfigError)
        return make_core("fixed", cfg, vehicle, wp)
    return make_core(kind, cfg, vehicle)


def _sub(cls: type, value: Any, name: str) -> Any:
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"{name} must be a {cls.__name__} or a dict, got {value!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    for k in value:
        if k not in known:
            raise ConfigError(f"{name}: unknown key {k!r} (known: {', '.join(sorted(known))})")
    return cls(**{k: float(v) for k, v in value.items()})


@functools.lru_cache(maxsize=64)
def compiled(core: TaskCore) -> dict[str, Any]:
    """Jitted functions of a core, shared by every env instance with the same core."""
    import jax
    from jax.flatten_util import ravel_pytree

    proto, _ = core.reset(jax.random.key(0))
    _, unravel = ravel_pytree(proto)

    def reset_flat(key: Any, overrides: Any) -> tuple[Any, Any]:
        s, obs = core.reset(key, overrides)
        return ravel_pytree(s)[0], pack_reset(s, obs)

    def step_flat(flat: Any, action: Any) -> tuple[Any, Any]:
        s = unravel(flat)
        ns, obs, reward, term, trunc, info = core.step(s, action)
        return ravel_pytree(ns)[0], pack_step(obs, reward, term, info)

    return {
        "reset": jax.jit(reset_flat),
        "step": jax.jit(step_flat, donate_argnums=0),
        "unravel": unravel,
    }


def check_action(action: Any) -> np.ndarray:
    """Validate an action: shape (3,), finite, inside [-1, 1]. Raises ValueError."""
    a = np.asarray(action, dtype=np.float32)
    if a.shape != (3,):
        raise ValueError(f"action must have shape (3,) [tau_u, tau_q, tau_r], got {a.shape}")
    a0, a1, a2 = a.tolist()
    if -1.0 <= a0 <= 1.0 and -1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0:
        return a
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action contains NaN or inf: {a.tolist()}; refusing to step")
    raise ValueError(f"action {a.tolist()} lies outside [-1, 1]; refusing to step")


def overrides_from_options(
    options: dict[str, Any] | None, config: TaskConfig | None = None
) -> np.ndarray:
    """Reset options {psi, theta, u, u_d} as the core's overrides array (NaN = draw).

    Each must be a finite number in its physical range (:func:`auvpf.tasks.core.reset_ranges`
    of ``config``); anything else is a ``ValueError`` naming the option and the range.
    """
    from auvpf.tasks.core import reset_ranges

    ov = np.full(len(OVERRIDE_FIELDS), np.nan, dtype=np.float32)
    if not options:
        return ov
    ranges = reset_ranges(config if config is not None else TaskConfig())
    for k, v in options.items():
        if k not in OVERRIDE_FIELDS:
            raise ValueError(f"unknown reset option {k!r} (known: {', '.join(OVERRIDE_FIELDS)})")
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"reset option {k} = {v!r} must be a number") from None
        if not np.isfinite(fv):
            raise ValueError(f"reset option {k} = {v!r} must be finite")
        lo, hi, unit = ranges[k]
        if not lo <= fv <= hi:
            raise ValueError(
                f"reset option {k} = {v!r} {unit} is outside the physical range "
                f"[{lo:.4g}, {hi:.4g}] {unit}"
            )
        ov[OVERRIDE_FIELDS.index(k)] = fv
    return ov
