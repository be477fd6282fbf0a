"""Gymnasium environments and their registration."""

from __future__ import annotations

from auvpf.envs.auv_env import AttitudeTrackingEnv, AUVEnv, PaperPathEnv, PathFollowingEnv
from auvpf.envs.vector import AUVVectorEnv
from auvpf.registration import ENV_IDS, register_envs

__all__ = [
    "ENV_IDS",
    "AUVEnv",
    "AUVVectorEnv",
    "AttitudeTrackingEnv",
    "PaperPathEnv",
    "PathFollowingEnv",
    "register_envs",
]
