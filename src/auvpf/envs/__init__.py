"""Gymnasium environments and their registration."""

from __future__ import annotations

import gymnasium as gym

from auvpf.envs.auv_env import AttitudeTrackingEnv, AUVEnv, PaperPathEnv, PathFollowingEnv
from auvpf.envs.vector import AUVVectorEnv

__all__ = [
    "ENV_IDS",
    "AUVEnv",
    "AUVVectorEnv",
    "AttitudeTrackingEnv",
    "PaperPathEnv",
    "PathFollowingEnv",
    "register_envs",
]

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
