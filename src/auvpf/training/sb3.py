"""Stable-Baselines3 reference backend: the same envs, networks, hyperparameters and outputs.

``auvpf train --backend sb3`` trains SB3's ``TD3`` on the Gymnasium envs
``auvpf/AttitudeTracking-v0`` (Part I) and ``auvpf/PathFollowing-v0`` (Part II)
with ``net_arch = {pi: [200, 100], qf: [100, 100, 200]}`` and the values of
:class:`~auvpf.agents.config.AgentConfig`. DDPG is the same class with one
critic, ``policy_delay = 1`` and no target noise (what SB3's own ``DDPG`` does).
Part II continues the Part I model on the new env with its replay buffer (or an
emptied one, ``train.keep_buffer = false``). The run folder gets the same
``episodes.csv`` and policy files as the JAX trainer (no SB3 zip, which pickles);
checkpoints, ``--init`` and ``--resume`` are JAX-backend features.

Install: ``pip install torch==2.13.0`` first (the CPU build), then
``pip install 'auvpf[sb3]'``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.training.config import RunConfig, config_to_dict, task_config

__all__ = ["make_sb3_model", "sb3_actor_layers", "td3_kwargs", "train_sb3"]

ENV_IDS = {"attitude": "auvpf/AttitudeTracking-v0", "path": "auvpf/PathFollowing-v0"}


def _require_sb3() -> Any:
    try:
        import stable_baselines3
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "the sb3 backend needs Stable-Baselines3: pip install torch==2.13.0 (CPU build) "
            "first, then pip install 'auvpf[sb3]'"
        ) from exc
    return stable_baselines3


def make_env(cfg: RunConfig, part: int) -> Any:
    """The Gymnasium env of Part ``part``, with the part's episode step limit."""
    import gymnasium as gym

    pcfg = cfg.part1 if part == 1 else cfg.part2
    tcfg = task_config(cfg, pcfg)
    return gym.make(ENV_IDS[pcfg.task], config=tcfg, max_episode_steps=tcfg.max_steps)


def td3_kwargs(cfg: RunConfig, seed: int) -> dict[str, Any]:
    """The arguments of an SB3-style ``TD3(policy, env, **kwargs)`` configured like our agent
    (DDPG = one critic, delay 1, no noise), but the learning rate: shared by SB3's TD3
    (:func:`make_sb3_model`) and SBX's (``benchmarks/train_throughput.py``)."""
    _require_sb3()
    from stable_baselines3.common.noise import NormalActionNoise

    a, t = cfg.agent, cfg.train
    return dict(
        buffer_size=a.buffer_size, learning_starts=t.learning_starts, batch_size=a.batch_size,
        tau=a.tau, gamma=a.gamma, train_freq=(t.train_freq, "step"),
        gradient_steps=t.gradient_steps,
        action_noise=NormalActionNoise(np.zeros(3), a.exploration_noise * np.ones(3)),
        policy_delay=a.policy_delay, target_policy_noise=a.target_noise,
        target_noise_clip=a.target_noise_clip, seed=seed, verbose=0,
        policy_kwargs={"net_arch": {"pi": list(a.actor_hidden), "qf": list(a.critic_hidden)},
                       "n_critics": a.n_critics},
    )  # fmt: skip


def make_sb3_model(cfg: RunConfig, env: Any, seed: int) -> Any:
    """An SB3 ``TD3`` configured like our agent (DDPG = one critic, delay 1, no noise)."""
    _require_sb3()
    import torch
    from stable_baselines3 import TD3

    torch.set_num_threads(1)  # small networks: one thread is faster, and one core per run
    a = cfg.agent
    if a.algo not in ("td3", "ddpg"):
        raise ValueError(f"the sb3 backend trains td3 or ddpg, not agent.algo = {a.algo!r}")
    if a.actor_lr != a.critic_lr:
        raise ValueError("the sb3 backend uses one learning rate for actor and critic")
    return TD3("MlpPolicy", env, learning_rate=a.actor_lr, device="cpu",
               **td3_kwargs(cfg, seed))  # fmt: skip


def sb3_actor_layers(model: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """(kernel (in, out), bias) of each Linear layer of an SB3 TD3 actor."""
    import torch

    linears = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)]
    return [
        (m.weight.detach().cpu().numpy().T.copy(), m.bias.detach().cpu().numpy().copy())
        for m in linears
    ]


def _callback(log: Any, episodes: int, t_start: float, wall0: float) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeCSV(BaseCallback):
        """Writes episodes.csv rows and stops after ``episodes`` episodes."""

        def _on_training_start(self) -> None:
            self.ret, self.length, self.n = 0.0, 0, 0
            self.t_last, self.s_last = time.perf_counter(), self.num_timesteps

        def _on_step(self) -> bool:
            self.ret += float(self.locals["rewards"][0])
            self.length += 1
            if not bool(self.locals["dones"][0]):
                return True
            info = self.locals["infos"][0]
            vals = self.model.logger.name_to_value
            now = time.perf_counter()
            rate = (self.num_timesteps - self.s_last) / max(now - self.t_last, 1e-9)
            log.add(
                self.num_timesteps,
                self.ret,
                self.length,
                bool(info.get("is_success")),
                float(vals.get("train/critic_loss", np.nan)),
                float(vals.get("train/actor_loss", np.nan)),
                rate,
                wall0 + now - t_start,
            )
            log.flush()
            self.t_last, self.s_last = now, self.num_timesteps
            self.ret, self.length, self.n = 0.0, 0, self.n + 1
            return self.n < episodes

    return EpisodeCSV()


def train_sb3(
    cfg: RunConfig,
    folder: Path,
    seed: int,
    parts: Sequence[int],
) -> Any:
    """Train with Stable-Baselines3 through ``parts``, write the run folder, return the model."""
    _require_sb3()
    from auvpf.control.policy import save_policy
    from auvpf.training.logs import EpisodeLog, policy_metadata
    from auvpf.training.run import make_part_core

    folder = Path(folder)
    model, t_start, wall = None, time.perf_counter(), 0.0
    for part in parts:
        pcfg = cfg.part1 if part == 1 else cfg.part2
        env = make_env(cfg, part)
        if model is None:
            model = make_sb3_model(cfg, env, seed)
        else:
            model.set_env(env)
            if not cfg.train.keep_buffer:
                model.replay_buffer.reset()
        log = EpisodeLog(folder, part, tensorboard=cfg.train.tensorboard)
        budget = pcfg.total_steps or pcfg.episodes * task_config(cfg, pcfg).max_steps
        model.learn(
            total_timesteps=budget,
            callback=_callback(log, pcfg.episodes, t_start, wall),
            reset_num_timesteps=False,
            progress_bar=False,
        )
        log.close()
        wall = time.perf_counter() - t_start
        core = make_part_core(cfg, part)
        meta = policy_metadata(
            cfg.agent.algo,
            "sb3",
            core,
            core.kind,
            {
                "part": part,
                "seed": seed,
                "global_step": int(model.num_timesteps),
                "hyperparameters": config_to_dict(cfg)["agent"],
            },
        )
        for where in (folder / f"part{part}", folder):
            save_policy(where / "policy", sb3_actor_layers(model), meta)
    return model
