"""A vector env stepping N vehicles in one jitted, vmapped call.

Reached through ``gymnasium.make_vec("auvpf/PathFollowing-v0", num_envs=N)``.
Autoreset follows Gymnasium's default next-step mode: the step after an
episode ends resets that sub-env (its action is ignored, reward 0).
The time limit is ``max_episode_steps`` (the registered value by default).
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from auvpf.envs.common import build_core
from auvpf.tasks.core import TaskCore

__all__ = ["AUVVectorEnv"]


@functools.lru_cache(maxsize=32)
def _compiled(core: TaskCore) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    def reset(keys: Any) -> Any:
        return jax.vmap(core.reset)(keys)

    def one(s: Any, need: Any, key: Any, a: Any) -> Any:
        ns, obs, r, term, trunc, info = core.step(s, a)
        rs, robs = core.reset(key)
        pick = lambda x, y: jnp.where(need, x, y)  # noqa: E731
        out_s = jax.tree_util.tree_map(pick, rs, ns)
        obs = pick(robs, obs)
        r = pick(0.0, r)
        term = pick(False, term)
        trunc = pick(False, trunc)
        keep = {k: info[k] for k in ("eta", "nu", "tau", "waypoint_index", "path_error",
                                      "is_success", "time")}  # fmt: skip
        keep["reward_terms"] = info["reward_terms"]
        return out_s, obs, r, term, trunc, keep

    return {"reset": jax.jit(reset), "step": jax.jit(jax.vmap(one))}


class AUVVectorEnv(gym.vector.VectorEnv):
    """N independent vehicles of one task, batched with ``jax.vmap``."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, kind: str = "path", max_episode_steps: int = 3500,
                 **kwargs: Any) -> None:  # fmt: skip
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.core = build_core(kind, max_steps=int(max_episode_steps), **kwargs)
        self._fns = _compiled(self.core)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, (self.core.obs_size,), np.float32
        )
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._state: Any = None
        self._need_reset = np.zeros(self.num_envs, dtype=bool)

    def _keys(self) -> Any:
        import jax

        seeds = self.np_random.integers(0, 2**31 - 1, size=self.num_envs)
        return jax.vmap(jax.random.key)(np.asarray(seeds, dtype=np.uint32))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:  # fmt: skip
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed)
        elif self._np_random is None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random()
        if options:
            raise ValueError(f"AUVVectorEnv.reset takes no options, got {sorted(options)}")
        self._state, obs = self._fns["reset"](self._keys())
        self._need_reset[:] = False
        return np.asarray(obs), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float32)
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {a.shape}")
        live = ~self._need_reset
        if not np.all(np.isfinite(a[live])):
            raise ValueError("actions contain NaN or inf; refusing to step")
        if np.any(np.abs(a[live]) > 1.0):
            raise ValueError("actions lie outside [-1, 1]; refusing to step")
        a = np.where(live[:, None], a, 0.0).astype(np.float32)
        self._state, obs, r, term, trunc, info = self._fns["step"](
            self._state, self._need_reset, self._keys(), a
        )
        term, trunc = np.asarray(term), np.asarray(trunc)
        self._need_reset = term | trunc
        out_info: dict[str, Any] = {}
        for k, v in info.items():
            if k == "reward_terms":
                out_info[k] = {n: np.asarray(x) for n, x in v.items()}
            else:
                out_info[k] = np.asarray(v)
            out_info["_" + k] = live.copy()
        return np.asarray(obs), np.asarray(r), term, trunc, out_info


def make_attitude_vec(num_envs: int = 1, **kwargs: Any) -> AUVVectorEnv:
    kwargs.setdefault("max_episode_steps", 3500)
    return AUVVectorEnv(num_envs, kind="attitude", **kwargs)


def make_path_vec(num_envs: int = 1, **kwargs: Any) -> AUVVectorEnv:
    kwargs.setdefault("max_episode_steps", 3500)
    return AUVVectorEnv(num_envs, kind="path", **kwargs)


def make_paper_vec(num_envs: int = 1, **kwargs: Any) -> AUVVectorEnv:
    kwargs.setdefault("max_episode_steps", 30000)
    return AUVVectorEnv(num_envs, kind="paper", **kwargs)
