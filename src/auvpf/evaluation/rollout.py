"""Run a controller in an environment and record every step.

Any object with ``predict(obs, deterministic=True) -> (action, state)`` is a
controller here (the Stable-Baselines3 ``evaluate_policy`` convention): the
PID baseline, a loaded TD3/DDPG policy, an SB3 model. A controller that has
``reset()`` is reset after each env reset.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from auvpf.trajectory import BASE_COLUMNS, INFO_SCALARS, INFO_VECTORS, Trajectory

__all__ = ["Policy", "rollout"]


class Policy(Protocol):
    """What :func:`rollout` needs from a controller."""

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, Any]:
        """Action for one observation (and a recurrent state, ignored here)."""
        ...


def rollout(
    policy: Policy,
    env: Any,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    meta: dict[str, Any] | None = None,
) -> Trajectory:
    """One episode of ``policy`` in ``env``, recorded step by step.

    Parameters
    ----------
    policy : Policy
        Anything with ``predict(obs, deterministic=True)``.
    env : gymnasium.Env
        An auvpf environment (its ``info`` holds the keys of docs/INTERFACES.md).
        The episode runs until it terminates or is truncated.
    seed : int, optional
        Passed to ``env.reset``.
    options : dict, optional
        Reset options (``psi``, ``theta``, ``u``, ``u_d``).
    meta : dict, optional
        Extra facts stored in the trajectory's ``meta``.

    Returns
    -------
    Trajectory
        One row per step; ``meta`` gains ``dt``, ``switch_radius``,
        ``tau_scale``, ``current``, ``seed``, ``terminated`` and ``truncated``.

    Raises
    ------
    ValueError
        When the policy returns an action that is not three finite numbers.
    """
    obs, _ = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    rows: dict[str, list[float]] = {k: [] for k in BASE_COLUMNS}
    term_rows: dict[str, list[float]] = {}
    flags: dict[str, list[float]] = {"terminated": [], "truncated": []}
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=True)
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            got = np.asarray(action).tolist()
            raise ValueError(f"policy returned {got!r}; expected 3 finite numbers")
        obs, reward, terminated, truncated, info = env.step(np.clip(a, -1.0, 1.0))
        rows["time"].append(float(info["time"]))
        for key, names in INFO_VECTORS.items():
            for name, v in zip(names, np.asarray(info[key], dtype=float), strict=True):
                rows[name].append(float(v))
        for name in INFO_SCALARS:
            rows[name].append(float(info[name]))
        rows["path_error"].append(float(info["path_error"]))
        rows["reward"].append(float(reward))
        for name, v in info.get("reward_terms", {}).items():
            term_rows.setdefault(f"reward_{name}", []).append(float(v))
        flags["terminated"].append(float(terminated))
        flags["truncated"].append(float(truncated))
    columns = {k: np.asarray(v) for k, v in {**rows, **term_rows, **flags}.items()}
    core = getattr(env.unwrapped, "core", None)
    info_meta: dict[str, Any] = {"seed": seed, "terminated": bool(terminated),
                                 "truncated": bool(truncated),
                                 "failure": str(info.get("failure_reason", ""))}  # fmt: skip
    if core is not None:
        info_meta.update(
            dt=float(core.config.dt),
            switch_radius=float(core.config.switch_radius),
            tau_scale=[float(v) for v in core.vehicle.tau_scale],
            current=[float(v) for v in core.config.current],
        )
    info_meta.update(meta or {})
    return Trajectory(columns, np.asarray(env.unwrapped.waypoints, dtype=float), info_meta)
