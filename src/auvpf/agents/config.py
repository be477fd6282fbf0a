"""The agent's own configuration: TD3 / DDPG / SAC / PPO hyperparameters and their allowed values.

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
    """TD3 / DDPG hyperparameters (paper Table 1, docs/model.md), then SAC's and PPO's own."""

    algo: str = "td3"
    """Algorithm: ``"td3"`` or ``"ddpg"`` (:mod:`auvpf.agents.td3`), ``"sac"``
    (:mod:`auvpf.agents.sac`) or ``"ppo"`` (:mod:`auvpf.agents.ppo`); written into the
    policy metadata."""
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
    ``"flax"``: LeCun-normal kernels, zero biases."""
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

    # -- SAC (agent.algo = "sac"; auvpf.agents.sac) ---------------------------------------
    alpha_init: float = 1.0
    """SAC: the entropy temperature α at the start (α = exp(log α), log α is learned)."""
    alpha_lr: float = 1e-3
    """SAC: Adam learning rate of log α."""
    target_entropy_scale: float = 1.0
    """SAC: α is tuned towards the target entropy ``-target_entropy_scale * action_size``
    (1 = the usual -dim(A), Haarnoja et al. 2018)."""

    # -- PPO (agent.algo = "ppo"; auvpf.agents.ppo, auvpf.training.ppo_loop) --------------
    rollout_steps: int = 64
    """PPO: vector steps of each rollout (``rollout_steps * train.num_envs`` transitions
    per update)."""
    n_epochs: int = 4
    """PPO: passes over each rollout."""
    n_minibatches: int = 4
    """PPO: minibatches each pass is split into (``rollout_steps * num_envs`` must be a
    multiple of it)."""
    gae_lambda: float = 0.95
    """PPO: λ of the generalised advantage estimate (Schulman et al. 2016)."""
    clip_eps: float = 0.2
    """PPO: the ratio π/π_old is clipped to [1 - clip_eps, 1 + clip_eps] (Schulman et al. 2017)."""
    ent_coef: float = 0.0
    """PPO: weight of the entropy bonus in the loss."""
    vf_coef: float = 0.5
    """PPO: weight of the value loss 0.5 mean (V - R)^2."""
    max_grad_norm: float = 0.5
    """PPO: the global gradient norm is clipped to this; 0 = no clipping."""
    log_std_init: float = -0.5
    """PPO: the state-independent log-std of the Gaussian policy at the start."""
    normalize_obs: bool = True
    """PPO: observations are standardised by their running mean and variance (folded into
    the shipped actor's first layer)."""
    normalize_reward: bool = True
    """PPO: rewards are divided by the running std of the discounted return."""


#: what each algorithm changes in AgentConfig: DDPG is TD3 with one critic, no smoothing,
#: delay 1; SAC updates its actor at every critic update and draws no added noise; PPO
#: learns at the usual on-policy rates (Schulman et al. 2017; SB3's defaults)
ALGO_PRESETS: dict[str, dict[str, Any]] = {
    "td3": {"algo": "td3"},
    "ddpg": {
        "algo": "ddpg",
        "n_critics": 1,
        "policy_delay": 1,
        "target_noise": 0.0,
        "target_noise_clip": 0.0,
    },
    "sac": {
        "algo": "sac",
        "policy_delay": 1,
        "target_noise": 0.0,
        "target_noise_clip": 0.0,
        "exploration_noise": 0.0,
        "actor_lr": 3e-4,
        "critic_lr": 3e-4,
        "alpha_lr": 3e-4,
        "batch_size": 256,
    },
    "ppo": {
        "algo": "ppo",
        "actor_lr": 3e-4,
        "critic_lr": 3e-4,
        "actor_hidden": (64, 64),
        "critic_hidden": (64, 64),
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
    "algo": ("td3", "ddpg", "sac", "ppo"),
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
    # SAC
    "alpha_init": Range(0, 1e6, lo_open=True),
    "alpha_lr": Range(0, 1, lo_open=True),
    "target_entropy_scale": Range(-100, 100),
    # PPO
    "rollout_steps": Range(1, 1_000_000),
    "n_epochs": Range(1, 10_000),
    "n_minibatches": Range(1, INT_MAX),
    "gae_lambda": Range(0, 1),
    "clip_eps": Range(0, 1, lo_open=True),
    "ent_coef": Range(0, 1e3),
    "vf_coef": Range(0, 1e3),
    "max_grad_norm": Range(0, 1e6),
    "log_std_init": Range(-20, 2),
    "normalize_obs": (True, False),
    "normalize_reward": (True, False),
}
