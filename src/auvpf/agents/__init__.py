"""TD3 and DDPG agents in JAX (plain JAX networks + optax) and their hyperparameters (``[agent]``).

The run's whole config and the SB3 reference backend are :mod:`auvpf.training`'s.
"""

from auvpf.agents.config import ALGO_PRESETS, AgentConfig
from auvpf.agents.td3 import TD3, AgentState

__all__ = ["ALGO_PRESETS", "TD3", "AgentConfig", "AgentState"]
