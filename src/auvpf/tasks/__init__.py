"""The pure env core: state, observation, action filter, reward and the task resets."""

from auvpf.tasks.config import (
    ConfigError,
    ObservationScale,
    RewardWeights,
    TaskConfig,
    from_mapping,
)
from auvpf.tasks.core import KINDS, OVERRIDE_FIELDS, EnvState, TaskCore, make_core

__all__ = [
    "KINDS",
    "OVERRIDE_FIELDS",
    "ConfigError",
    "EnvState",
    "ObservationScale",
    "RewardWeights",
    "TaskConfig",
    "TaskCore",
    "from_mapping",
    "make_core",
]
