"""The agent's own configuration: TD3 / DDPG / SAC / PPO hyperparameters and their allowed values.

Every number's range is declared on its field (:func:`auvpf.mapping.ranged`) and
checked by :func:`auvpf.mapping.check_ranges`; :data:`AGENT_RANGES` holds the
allowed values of the text fields.

A training run's whole config (trainer, curriculum parts, task) is
:mod:`auvpf.training.config`; its ``[agent]`` section is :class:`AgentConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from auvpf.mapping import ConfigError, Range, check_ranges, ranged

__all__ = ["AGENT_RANGES", "ALGO_PRESETS", "INT_MAX", "AgentConfig", "Range"]


#: the largest step count or size (step counters are int32)
INT_MAX = 2**31 - 1
#: the widest hidden layer
MAX_WIDTH = 65_536


@dataclass(frozen=True)
class AgentConfig:
    """TD3 / DDPG hyperparameters (paper Table 1, docs/model.md), then SAC's and PPO's own."""

    algo: str = "td3"
    """Algorithm: ``"td3"`` or ``"ddpg"`` (:mod:`auvpf.agents.td3`), ``"sac"``
    (:mod:`auvpf.agents.sac`) or ``"ppo"`` (:mod:`auvpf.agents.ppo`); written into the
    policy metadata."""
    actor_hidden: tuple[int, ...] = ranged((200, 100), 1, MAX_WIDTH)
    """Hidden layer widths of the actor (Fig. 5: FC 200 - ReLU - FC 100 - ReLU - FC 3 - tanh)."""
    critic_hidden: tuple[int, ...] = ranged((100, 100, 200), 1, MAX_WIDTH)
    """Hidden layer widths of each critic; [obs, action] is concatenated at the input (Fig. 5)."""
    n_critics: int = ranged(2, 1, 16)
    """Number of critics: 2 for TD3's clipped double-Q (eq. 18), 1 for DDPG."""
    actor_lr: float = ranged(1e-3, 0.0, 1.0, lo_open=True)
    """Adam learning rate of the actor (Table 1)."""
    critic_lr: float = ranged(1e-3, 0.0, 1.0, lo_open=True)
    """Adam learning rate of the critics (Table 1)."""
    gamma: float = ranged(0.99, 0.0, 1.0)
    """Discount factor (Table 1)."""
    tau: float = ranged(0.005, 0.0, 1.0, lo_open=True)
    """Soft target update rate, target <- tau * online + (1 - tau) * target (not in the paper)."""
    policy_delay: int = ranged(2, 1, INT_MAX)
    """Actor and target networks update once every ``policy_delay`` critic updates (Table 1)."""
    target_noise: float = ranged(0.2, 0.0, 10.0, why="action units")
    """Std of the Gaussian target policy smoothing noise (eq. 19); 0 disables it."""
    target_noise_clip: float = ranged(0.5, 0.0, 10.0, why="action units")
    """The smoothing noise is clipped to [-clip, clip] (eq. 19)."""
    exploration_noise: float = ranged(0.1, 0.0, 10.0, why="action units")
    """Std of the Gaussian noise added to the actor's action while collecting (not in the paper)."""
    exploration_noise_max: float = ranged(0.0, 0.0, 10.0, why="action units")
    """Per-environment exploration noise (FastTD3, Seo et al. 2025): with ``train.num_envs``
    = N > 1 and this > 0, environment e collects with std ``exploration_noise + e / (N - 1)
    * (exploration_noise_max - exploration_noise)``, a fixed spread from the smallest to
    the largest; 0 = every environment uses ``exploration_noise``."""
    n_step: int = ranged(1, 1, 64)
    """Length of the multi-step return of the critic target: ``y = sum_{k<m} gamma^k r_k +
    gamma^m (1 - terminated) min Q'(s_m, .)``, m <= ``n_step`` stopping at the episode's
    end or the newest stored transition; 1 = the one-step target of eq. 18."""
    batch_size: int = ranged(128, 1, INT_MAX)
    """Minibatch size of every gradient update (Table 1)."""
    buffer_size: int = ranged(100_000, 1, INT_MAX)
    """Replay buffer capacity in transitions (Table 1)."""
    weight_init: str = "pytorch"
    """``"pytorch"``: U(+-1/sqrt(fan_in)) kernels and biases (torch.nn.Linear, as SB3);
    ``"flax"``: LeCun-normal kernels, zero biases (the flax library's defaults, with which
    ``td3-paper``/``ddpg-paper`` were trained; see :mod:`auvpf.agents.networks`)."""
    caps_temporal: float = ranged(0.0, 0.0, 1e4)
    """CAPS temporal weight λ_T (Mysore et al., ICRA 2021): the actor loss gains
    λ_T mean ||μ(s) − μ(s')||; 0 = the paper's objective."""
    caps_spatial: float = ranged(0.0, 0.0, 1e4)
    """CAPS spatial weight λ_S: the actor loss gains λ_S mean ||μ(s) − μ(s̃)||,
    s̃ ~ N(s, caps_sigma²) in the normalised observation; 0 = off."""
    caps_sigma: float = ranged(0.05, 0.0, 10.0, why="normalised observation units")
    """Std of the CAPS spatial perturbation s̃ − s (normalised observation units)."""
    caps_q_scale: bool = False
    """Multiply the CAPS terms by the batch's mean |Q| (no gradient). Off by default: with
    the paper's reward, mean |Q| ≈ 2,000-4,500 while ||∂Q/∂a|| ≈ 25-30 (measured on a
    recipe run's buffer), so λ_T = 1 scaled by |Q| outweighs the policy gradient about
    100 times and the actor collapses to a constant action (||μ(s) − μ(s')|| ≈ 1e-6)."""

    # -- SAC (agent.algo = "sac"; auvpf.agents.sac) ---------------------------------------
    alpha_init: float = ranged(1.0, 0.0, 1e6, lo_open=True)
    """SAC: the entropy temperature α at the start (α = exp(log α), log α is learned)."""
    alpha_lr: float = ranged(1e-3, 0.0, 1.0, lo_open=True)
    """SAC: Adam learning rate of log α."""
    target_entropy_scale: float = ranged(1.0, -100.0, 100.0)
    """SAC: α is tuned towards the target entropy ``-target_entropy_scale * action_size``
    (1 = the usual -dim(A), Haarnoja et al. 2018)."""

    # -- PPO (agent.algo = "ppo"; auvpf.agents.ppo, auvpf.training.ppo_loop) --------------
    rollout_steps: int = ranged(64, 1, 1_000_000)
    """PPO: vector steps of each rollout (``rollout_steps * train.num_envs`` transitions
    per update)."""
    n_epochs: int = ranged(4, 1, 10_000)
    """PPO: passes over each rollout."""
    n_minibatches: int = ranged(4, 1, INT_MAX)
    """PPO: minibatches each pass is split into (``rollout_steps * num_envs`` must be a
    multiple of it)."""
    gae_lambda: float = ranged(0.95, 0.0, 1.0)
    """PPO: λ of the generalised advantage estimate (Schulman et al. 2016)."""
    clip_eps: float = ranged(0.2, 0.0, 1.0, lo_open=True)
    """PPO: the ratio π/π_old is clipped to [1 - clip_eps, 1 + clip_eps] (Schulman et al. 2017)."""
    ent_coef: float = ranged(0.0, 0.0, 1e3)
    """PPO: weight of the entropy bonus in the loss."""
    vf_coef: float = ranged(0.5, 0.0, 1e3)
    """PPO: weight of the value loss 0.5 mean (V - R)^2."""
    max_grad_norm: float = ranged(0.5, 0.0, 1e6)
    """PPO: the global gradient norm is clipped to this; 0 = no clipping."""
    log_std_init: float = ranged(-0.5, -20.0, 2.0)
    """PPO: the state-independent log-std of the Gaussian policy at the start."""
    normalize_obs: bool = True
    """PPO: observations are standardised by their running mean and variance (folded into
    the shipped actor's first layer)."""
    normalize_reward: bool = True
    """PPO: rewards are divided by the running std of the discounted return."""

    def __post_init__(self) -> None:
        check_ranges(self, "", "agent")
        for name in ("actor_hidden", "critic_hidden"):
            if not getattr(self, name):
                raise ConfigError(f"agent.{name} = []: needs at least one hidden layer")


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


#: field -> allowed values of the fields of :class:`AgentConfig` that are not numbers (a
#: tuple of choices); the numbers' ranges are on the fields
AGENT_RANGES: dict[str, Any] = {
    "algo": ("td3", "ddpg", "sac", "ppo"),
    "weight_init": ("pytorch", "flax"),
    "caps_q_scale": (True, False),
    "normalize_obs": (True, False),
    "normalize_reward": (True, False),
}
