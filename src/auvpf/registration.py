"""Registration of the auvpf Gymnasium environments.

Only entry-point strings are registered, so ``import auvpf`` imports neither
JAX nor the environment modules: a controller loaded with
:func:`auvpf.load_policy` runs with NumPy alone. ``gym.make`` imports the
environment when it is first made.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "register_envs"]

#: id -> (entry point, vector entry point, max_episode_steps)
ENV_IDS: dict[str, tuple[str, str, int]] = {
    "auvpf/AttitudeTracking-v0": (
        "auvpf.envs.auv_env:AttitudeTrackingEnv", "auvpf.envs.vector:make_attitude_vec", 3500),
    "auvpf/PathFollowing-v0": (
        "auvpf.envs.auv_env:PathFollowingEnv", "auvpf.envs.vector:make_path_vec", 3500),
    "auvpf/PaperPath-v0": (
        "auvpf.envs.auv_env:PaperPathEnv", "auvpf.envs.vector:make_paper_vec", 30000),
}  # fmt: skip


def register_envs() -> None:
    """Register the auvpf envs with Gymnasium (idempotent; done on ``import auvpf``)."""
    for env_id, (entry, vec_entry, steps) in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry,
            vector_entry_point=vec_entry,
            max_episode_steps=steps,
        )
