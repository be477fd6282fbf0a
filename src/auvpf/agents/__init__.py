"""TD3 and DDPG agents in JAX (flax + optax), their config, and the SB3 reference backend."""

from auvpf.agents.config import ALGO_PRESETS, AgentConfig, RunConfig, TrainConfig, load_config
from auvpf.agents.td3 import TD3, AgentState

__all__ = [
    "ALGO_PRESETS",
    "TD3",
    "AgentConfig",
    "AgentState",
    "RunConfig",
    "TrainConfig",
    "load_config",
]
