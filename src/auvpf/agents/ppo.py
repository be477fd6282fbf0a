"""PPO (Schulman et al. 2017, "Proximal Policy Optimization Algorithms"): the agent's
pure functions; the jitted rollout-and-update chunk is :mod:`auvpf.training.ppo_loop`.

- Policy: a Gaussian N(m(s), diag(σ^2)) with the mean m(s) the actor MLP in the TD3
  actor's layout (tanh output, so m(s) lies in [-1, 1]^3) and a state-independent
  log σ; the environment receives the draw clipped to [-1, 1], the log-probability is
  that of the draw. The written policy is the mean m(s).
- Value V(s): an MLP of ``critic_hidden`` with a linear output.
- Observations are standardised by their running mean and variance
  (:class:`RunningStats`, merged batch by batch with Chan et al.'s formula); the shipped
  actor has the standardisation folded into its first layer
  (:func:`fold_normaliser`), so it takes the raw observation like every other policy.
- Rewards are divided by the running std of the discounted return (as SB3's
  ``VecNormalize``), clipped to ±:data:`REWARD_CLIP`.
- Advantages: GAE(λ) (Schulman et al. 2016, :func:`gae`), standardised per minibatch.
- Loss of a minibatch: ``-mean min(ρ A, clip(ρ, 1 - ε, 1 + ε) A) + vf_coef 0.5 mean(V - R)^2
  - ent_coef H[π]`` (ρ = π/π_old, :func:`clipped_surrogate`), plus the CAPS terms of
  :func:`auvpf.agents.td3.caps_terms` on the mean action; one Adam per network
  (``actor_lr``, ``critic_lr``) after clipping the global gradient norm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from auvpf.agents.config import AgentConfig
from auvpf.agents.plain import mlp_apply, mlp_init
from auvpf.agents.td3 import caps_terms

__all__ = ["PPO", "REWARD_CLIP", "PPOState", "RunningStats", "clipped_surrogate",
           "fold_normaliser", "gae", "stats_merge"]  # fmt: skip

#: normalised rewards are clipped to [-REWARD_CLIP, REWARD_CLIP] (SB3's VecNormalize)
REWARD_CLIP = 10.0
#: added to a running variance before its square root
NORM_EPS = 1e-8


class RunningStats(NamedTuple):
    """Running mean, variance and count of a stream of vectors (or scalars)."""

    mean: Array
    var: Array
    count: Array


def stats_init(shape: tuple[int, ...]) -> RunningStats:
    """No data yet: mean 0, variance 1 (standardising is then the identity), count 0."""
    return RunningStats(jnp.zeros(shape, jnp.float32), jnp.ones(shape, jnp.float32),
                        jnp.float32(0.0))  # fmt: skip


def stats_merge(s: RunningStats, x: Array) -> RunningStats:
    """``s`` merged with the rows of ``x`` (Chan, Golub and LeVeque 1979):
    ``M2 = var n + var_b n_b + δ^2 n n_b / (n + n_b)``, δ = mean_b - mean."""
    n_b = jnp.float32(x.shape[0])
    mean_b, var_b = jnp.mean(x, axis=0), jnp.var(x, axis=0)
    tot = s.count + n_b
    delta = mean_b - s.mean
    mean = s.mean + delta * n_b / tot
    m2 = s.var * s.count + var_b * n_b + delta * delta * s.count * n_b / tot
    return RunningStats(mean, m2 / tot, tot)


def standardise(s: RunningStats, x: Array) -> Array:
    """(x - mean) / sqrt(var + eps)."""
    return (x - s.mean) / jnp.sqrt(s.var + NORM_EPS)


def gae(reward: Array, value: Array, done: Array, last_value: Array, gamma: float,
        lam: float) -> tuple[Array, Array]:  # fmt: skip
    """Advantages and returns of a rollout of T steps (leading axis) by GAE(λ).

    ``δ_t = r_t + γ (1 - d_t) V_{t+1} - V_t``, ``A_t = δ_t + γ λ (1 - d_t) A_{t+1}``, with
    ``d_t`` = 1 where the episode ended at step t (the next value and advantage belong to
    a fresh episode) and ``V_T = last_value``; the return target is ``A_t + V_t``.
    """
    next_value = jnp.concatenate([value[1:], last_value[None]], axis=0)
    keep = 1.0 - done
    delta = reward + gamma * keep * next_value - value

    def back(a_next: Array, x: tuple[Array, Array]) -> tuple[Array, Array]:
        d, k = x
        a = d + gamma * lam * k * a_next
        return a, a

    _, adv = jax.lax.scan(back, jnp.zeros_like(last_value), (delta, keep), reverse=True)
    return adv, adv + value


def clipped_surrogate(log_ratio: Array, adv: Array, clip_eps: float) -> Array:
    """``mean min(ρ A, clip(ρ, 1 - ε, 1 + ε) A)``, ρ = exp(log_ratio): PPO's objective
    (eq. 7 of Schulman et al. 2017; maximised)."""
    ratio = jnp.exp(log_ratio)
    return jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * adv))


def gaussian_log_prob(a: Array, mean: Array, log_std: Array) -> Array:
    """log N(a; mean, exp(log_std)^2), the last axis summed."""
    z = (a - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi), axis=-1)


def fold_normaliser(layers: list[tuple[np.ndarray, np.ndarray]], mean: np.ndarray,
                    var: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """``layers`` with ``x -> (x - mean) / sqrt(var + eps)`` folded into the first layer:
    ``W' = W / s`` (row-wise), ``b' = b - (mean / s) W``, s = sqrt(var + eps), so that the
    network on a raw x equals the original on the standardised x."""
    w, b = (np.asarray(a, np.float64) for a in layers[0])
    s = np.sqrt(np.asarray(var, np.float64) + NORM_EPS)
    m = np.asarray(mean, np.float64)
    w2 = w / s[:, None]
    b2 = b - (m / s) @ w
    dt = np.asarray(layers[0][0]).dtype
    return [(w2.astype(dt), b2.astype(dt)), *layers[1:]]


class PPOState(NamedTuple):
    """Everything PPO's training changes: networks, optimizers and normalisers."""

    actor: Any
    """The mean's MLP (the TD3 actor's layout) on standardised observations."""
    log_std: Array
    critic: Any
    actor_opt: Any
    critic_opt: Any
    obs_norm: RunningStats
    ret_norm: RunningStats
    """Running statistics of the discounted return (scalar), for reward scaling."""
    ret: Array
    """Per environment, the discounted return so far of its current episode."""
    n_updates: Array
    """PPO iterations (rollout + update) done so far (int32)."""

    def policy_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The shipped actor: the mean's layers with the observation standardisation
        folded in (it takes raw observations; :func:`fold_normaliser`)."""
        from auvpf.agents.networks import actor_layers

        host = jax.device_get(self)
        return fold_normaliser(actor_layers(host.actor), host.obs_norm.mean, host.obs_norm.var)


class Minibatch(NamedTuple):
    """A minibatch of a rollout (standardised observations)."""

    obs: Array
    next_obs: Array
    action: Array
    log_prob: Array
    adv: Array
    ret: Array


@dataclass(frozen=True)
class PPO:
    """The PPO agent: static sizes and optimizers, pure functions of :class:`PPOState`."""

    config: AgentConfig
    obs_size: int
    action_size: int

    def init(self, key: Array, num_envs: int = 1) -> PPOState:
        """Fresh networks and normalisers for ``num_envs`` environments."""
        c = self.config
        k_a, k_c = jax.random.split(key)
        actor = mlp_init(k_a, (self.obs_size, *c.actor_hidden, self.action_size), c.weight_init)
        critic = mlp_init(k_c, (self.obs_size, *c.critic_hidden, 1), c.weight_init)
        log_std = jnp.full((self.action_size,), c.log_std_init, jnp.float32)
        return PPOState(
            actor=actor, log_std=log_std, critic=critic,
            actor_opt=optax.adam(c.actor_lr).init((actor, log_std)),
            critic_opt=optax.adam(c.critic_lr).init(critic),
            obs_norm=stats_init((self.obs_size,)), ret_norm=stats_init(()),
            ret=jnp.zeros((num_envs,), jnp.float32), n_updates=jnp.int32(0),
        )  # fmt: skip

    def mean(self, actor: Any, obs_n: Array) -> Array:
        """The deterministic action m(s) on standardised observations."""
        return mlp_apply(actor, obs_n, "tanh")

    def value(self, critic: Any, obs_n: Array) -> Array:
        """V(s) on standardised observations."""
        return mlp_apply(critic, obs_n, "identity")[..., 0]

    def loss(self, params: tuple[Any, Array, Any], mb: Minibatch,
             key: Array) -> tuple[Array, tuple[Array, Array, Array]]:  # fmt: skip
        """The minibatch loss and its parts ``(policy loss, value loss, entropy)``."""
        c = self.config
        actor, log_std, critic = params
        m = self.mean(actor, mb.obs)
        log_ratio = gaussian_log_prob(mb.action, m, log_std) - mb.log_prob
        adv = (mb.adv - mb.adv.mean()) / (mb.adv.std() + 1e-8)
        pg = -clipped_surrogate(log_ratio, adv, c.clip_eps)
        v_loss = 0.5 * jnp.mean((self.value(critic, mb.obs) - mb.ret) ** 2)
        entropy = jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e))
        loss = pg + c.vf_coef * v_loss - c.ent_coef * entropy
        if c.caps_temporal > 0 or c.caps_spatial > 0:
            l_t, l_s = caps_terms(lambda o: self.mean(actor, o), mb.obs, mb.next_obs,
                                  key if c.caps_spatial > 0 else None, c.caps_sigma, m)  # fmt: skip
            loss = loss + c.caps_temporal * l_t + c.caps_spatial * l_s
        return loss, (pg, v_loss, entropy)

    def update(self, s: PPOState, data: Minibatch, key: Array) -> tuple[PPOState, Array, Array]:
        """``n_epochs`` passes over the flat rollout ``data``, each in ``n_minibatches``
        shuffled minibatches; returns the state and the mean policy and value losses."""
        c = self.config
        n = data.adv.shape[0]
        size = n // c.n_minibatches
        a_tx, c_tx = optax.adam(c.actor_lr), optax.adam(c.critic_lr)

        def step(st: PPOState, x: tuple[Minibatch, Array]) -> tuple[PPOState, Array]:
            mb, k = x
            params = (st.actor, st.log_std, st.critic)
            (_, (pg, vl, _)), g = jax.value_and_grad(self.loss, has_aux=True)(params, mb, k)
            if c.max_grad_norm > 0:
                norm = optax.tree.norm(g)
                g = jax.tree.map(lambda x: x * jnp.minimum(1.0, c.max_grad_norm / (norm + 1e-6)), g)
            ua, a_opt = a_tx.update((g[0], g[1]), st.actor_opt, (st.actor, st.log_std))
            actor, log_std = optax.apply_updates((st.actor, st.log_std), ua)
            uc, c_opt = c_tx.update(g[2], st.critic_opt, st.critic)
            critic = optax.apply_updates(st.critic, uc)
            st = st._replace(actor=actor, log_std=log_std, critic=critic, actor_opt=a_opt,
                             critic_opt=c_opt)  # fmt: skip
            return st, jnp.stack([pg, vl])

        def epoch(st: PPOState, k: Array) -> tuple[PPOState, Array]:
            k_perm, k_mb = jax.random.split(k)
            perm = jax.random.permutation(k_perm, n)[: size * c.n_minibatches]
            mbs = jax.tree.map(lambda x: x[perm].reshape((c.n_minibatches, size, *x.shape[1:])),
                               data)  # fmt: skip
            return jax.lax.scan(step, st, (mbs, jax.random.split(k_mb, c.n_minibatches)))

        s, losses = jax.lax.scan(epoch, s, jax.random.split(key, c.n_epochs))
        losses = losses.reshape(-1, 2).mean(axis=0)
        return s._replace(n_updates=s.n_updates + 1), losses[0], losses[1]
