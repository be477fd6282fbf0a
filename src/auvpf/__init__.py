"""auvpf: 3D path following of an underactuated AUV with TD3 and 3D LOS guidance.

Importing the package registers the Gymnasium environments
``auvpf/AttitudeTracking-v0``, ``auvpf/PathFollowing-v0`` and
``auvpf/PaperPath-v0``.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

from auvpf.registration import register_envs as _register_envs

_register_envs()


def load_policy(path: Any) -> Any:
    """Load a trained policy (a file, a run folder or a shipped name); see
    :func:`auvpf.control.policy.load_policy`."""
    from auvpf.control.policy import load_policy as _load

    return _load(path)


def make_env(env_id: str, policy: Any = None, **kwargs: Any) -> Any:
    """``gymnasium.make(env_id, **kwargs)`` with the task settings ``policy`` was trained
    for (its observation, guidance, filter, residual: ``policy.task_overrides``), so that
    ``policy.predict(obs)`` gets the observation it expects::

        policy = auvpf.load_policy("td3")
        env = auvpf.make_env("auvpf/PathFollowing-v0", policy, waypoints="path.csv")

    A ``config`` in ``kwargs`` is the base the policy's settings are applied to; a PID
    or ``None`` adds nothing.
    """
    import gymnasium as gym

    from auvpf.evaluation.controllers import controller_task

    own = controller_task(policy) if policy is not None else {}
    if own:
        from auvpf.tasks.config import TaskConfig

        base = kwargs.pop("config", None) or TaskConfig()
        kwargs["config"] = base.replace(**own)
    return gym.make(env_id, **kwargs)


__all__ = ["__version__", "load_policy", "make_env"]
