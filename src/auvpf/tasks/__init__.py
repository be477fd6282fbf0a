"""The pure env core: state, observation, action filter, reward and the task resets.

The names below load their modules on first use (PEP 562), so that a JAX-free piece of
the package (the PID's gains, :mod:`auvpf.tasks.pid_law`) imports without JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the eager names, for type checkers
    from auvpf.tasks.config import (
        ConfigError,
        ObservationScale,
        RewardWeights,
        TaskConfig,
        from_mapping,
    )
    from auvpf.tasks.core import KINDS, OVERRIDE_FIELDS, EnvState, TaskCore, make_core

_WHERE = {
    "ConfigError": "auvpf.tasks.config",
    "ObservationScale": "auvpf.tasks.config",
    "RewardWeights": "auvpf.tasks.config",
    "TaskConfig": "auvpf.tasks.config",
    "from_mapping": "auvpf.tasks.config",
    "KINDS": "auvpf.tasks.core",
    "OVERRIDE_FIELDS": "auvpf.tasks.core",
    "EnvState": "auvpf.tasks.core",
    "TaskCore": "auvpf.tasks.core",
    "make_core": "auvpf.tasks.core",
}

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
assert sorted(__all__) == sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'auvpf.tasks' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
