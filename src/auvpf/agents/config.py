"""The agent's own configuration: TD3 / DDPG hyperparameters and their allowed values.

A training run's whole config (trainer, curriculum parts, task) is
:mod:`auvpf.training.config`; its ``[agent]`` section is :class:`AgentConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["AGENT_RANGES", "ALGO_PRESETS", "INT_MAX", "AgentConfig", "Range"]


@dataclass(frozen=True)
class AgentConfig:
    """TD3 / DDPG hyperparameters (paper Table 1, docs/model.md)."""

    algo: str = "td3"
    """Algorithm name written into the policy metadata: ``"td3"`` or ``"ddpg"``."""
    actor_hidden: tuple[int, ...] = (200, 100)
    """Hidden layer widths of the actor (Fig. 5: FC 200 - ReLU - FC 100 - ReLU - FC 3 - tanh)."""
    critic_hidden: tuple[int, ...] = (100, 100, 200)
    """Hidden layer widths of each critic; [obs, action] is concatenated at the input (Fig. 5)."""
    n_critics: int = 2
    """Number of critics: 2 for TD3's clipped double-Q (eq. 18), 1 for DDPG."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor (Table 1)."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics (Table 1)."""
    gamma: float = 0.99
    """Discount factor (Table 1)."""
    tau: float = 0.005
    """Soft target update rate, target <- tau * online + (1 - tau) * target (not in the paper)."""
    policy_delay: int = 2
    """Actor and target networks update once every ``policy_delay`` critic updates (Table 1)."""
    target_noise: float = 0.2
    """Std of the Gaussian target policy smoothing noise (eq. 19); 0 disables it."""
    target_noise_clip: float = 0.5
    """The smoothing noise is clipped to [-clip, clip] (eq. 19)."""
    exploration_noise: float = 0.1
    """Std of the Gaussian noise added to the actor's action while collecting (not in the paper)."""
    exploration_noise_max: float = 0.0
    """Per-environment exploration noise (FastTD3, Seo et al. 2025): with ``train.num_envs``
    = N > 1 and this > 0, environment e collects with std ``exploration_noise + e / (N - 1)
    * (exploration_noise_max - exploration_noise)``, a fixed spread from the smallest to
    the largest; 0 = every environment uses ``exploration_noise``."""
    n_step: int = 1
    """Length of the multi-step return of the critic target: ``y = sum_{k<m} gamma^k r_k +
    gamma^m (1 - terminated) min Q'(s_m, .)``, m <= ``n_step`` stopping at the episode's
    end or the newest stored transition; 1 = the one-step target of eq. 18."""
    batch_size: int = 128
    """Minibatch size of every gradient update (Table 1)."""
    buffer_size: int = 100_000
    """Replay buffer capacity in transitions (Table 1)."""
    weight_init: str = "pytorch"
    """``"pytorch"``: U(+-1/sqrt(fan_in)) kernels and biases (torch.nn.Linear, as SB3);
    ``"flax"``: LeCun-normal kernels, zero biases (the flax library's defaults, with which
    ``td3-paper``/``ddpg-paper`` were trained; see :mod:`auvpf.agents.networks`)."""
    caps_temporal: float = 0.0
    """CAPS temporal weight λ_T (Mysore et al., ICRA 2021): the actor loss gains
    λ_T mean ||μ(s) − μ(s')||; 0 = the paper's objective."""
    caps_spatial: float = 0.0
    """CAPS spatial weight λ_S: the actor loss gains λ_S mean ||μ(s) − μ(s̃)||,
    s̃ ~ N(s, caps_sigma²) in the normalised observation; 0 = off."""
    caps_sigma: float = 0.05
    """Std of the CAPS spatial perturbation s̃ − s (normalised observation units)."""
    caps_q_scale: bool = False
    """Multiply the CAPS terms by the batch's mean |Q| (no gradient). Off by default: with
    the paper's reward, mean |Q| ≈ 2,000-4,500 while ||∂Q/∂a|| ≈ 25-30 (measured on a
    recipe run's buffer), so λ_T = 1 scaled by |Q| outweighs the policy gradient about
    100 times and the actor collapses to a constant action (||μ(s) − μ(s')|| ≈ 1e-6)."""


#: what each algorithm changes in AgentConfig: DDPG is TD3 with one critic, no smoothing, delay 1
ALGO_PRESETS: dict[str, dict[str, Any]] = {
    "td3": {"algo": "td3"},
    "ddpg": {
        "algo": "ddpg",
        "n_critics": 1,
        "policy_delay": 1,
        "target_noise": 0.0,
        "target_noise_clip": 0.0,
    },
}


@dataclass(frozen=True)
class Range:
    """The allowed values of a number: ``lo <= v <= hi`` (``<`` at an open end), finite."""

    lo: float
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        def num(x: float) -> str:
            return str(int(x)) if float(x).is_integer() else f"{x:g}"

        lo = num(self.lo)
        if self.hi == math.inf:
            return f"{'>' if self.lo_open else '>='} {lo}"
        left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
        return f"in {left}{lo}, {num(self.hi)}{right}"


#: the largest step count or size (step counters are int32)
INT_MAX = 2**31 - 1
_WIDTH = Range(1, 65_536)
#: field -> allowed values of :class:`AgentConfig` (a Range, or a tuple of choices)
AGENT_RANGES: dict[str, Any] = {
    "algo": ("td3", "ddpg"),
    "actor_hidden": _WIDTH,
    "critic_hidden": _WIDTH,
    "n_critics": Range(1, 16),
    "actor_lr": Range(0, 1, lo_open=True),
    "critic_lr": Range(0, 1, lo_open=True),
    "gamma": Range(0, 1),
    "tau": Range(0, 1, lo_open=True),
    "policy_delay": Range(1, INT_MAX),
    "target_noise": Range(0),
    "target_noise_clip": Range(0),
    "exploration_noise": Range(0),
    "exploration_noise_max": Range(0),
    "n_step": Range(1, 64),
    "batch_size": Range(1, INT_MAX),
    "buffer_size": Range(1, INT_MAX),
    "weight_init": ("pytorch", "flax"),
    "caps_temporal": Range(0),
    "caps_spatial": Range(0),
    "caps_sigma": Range(0),
    "caps_q_scale": (True, False),
}
