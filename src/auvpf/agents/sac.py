"""SAC (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications") on the
off-policy trainer of :mod:`auvpf.training.loop`, beside TD3.

The policy is a tanh-squashed Gaussian: the actor MLP's output layer gives the mean μ(s)
of u ~ N(μ(s), σ(s)^2) and a = tanh(u). log σ(s) is a separate linear head on the actor's
last hidden features (clipped to [:data:`LOG_STD_MIN`, :data:`LOG_STD_MAX`]), kept beside
the actor in :class:`SACState`. The actor's own arrays are exactly the TD3 actor's
layout with its tanh output, so the policy written from them is the deterministic mean
action tanh(μ(s)) and every consumer of policy files reads it unchanged.

The log-probability of a = tanh(u) by the change of variables (eq. 26 of Haarnoja et al.)::

    log π(a|s) = sum_j [log N(u_j; μ_j, σ_j^2) - log(1 - tanh(u_j)^2)],
    log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))       (a stable form)

One update (the trainer draws the minibatch; n-step, mirroring and CAPS as for TD3):

1. critic target ``y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - α log π(a'|s'))``,
   a' ~ π(.|s') (an n-step batch holds the m-step reward sum and gamma^m);
2. critic step on ``sum_i mean((Q_i(s, a) - y)^2)``;
3. every ``policy_delay`` critic updates (1 in the preset): actor step on
   ``mean(α log π(ã|s) - min_i Q_i(s, ã))``, ã ~ π(.|s) reparameterised, plus the CAPS terms
   on the mean action tanh(μ(s)); temperature step on ``-mean(log α (log π(ã|s) + H̄))``
   with the target entropy H̄ = ``-target_entropy_scale * action_size`` (a gradient that
   raises α while the policy's entropy is below H̄); soft target update of the critics.

While collecting, the trainer draws actions from π itself (:meth:`SAC.sample_action`)
instead of adding Gaussian noise to the mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import Array

from auvpf.agents.config import AgentConfig
from auvpf.agents.plain import dense_init, ensemble_apply, ensemble_init, mlp_hidden, mlp_init
from auvpf.agents.replay import Batch
from auvpf.agents.td3 import UpdateInfo, caps_terms, delayed_step

__all__ = ["LOG_STD_MAX", "LOG_STD_MIN", "SAC", "SACState", "squashed_log_prob"]

#: bounds of the log-std head's output (as Stable-Baselines3's SAC)
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
_LOG_2PI = math.log(2.0 * math.pi)


class SACState(NamedTuple):
    """Everything a SAC update changes."""

    actor: Any
    """The actor MLP (TD3's layout, tanh output): tanh(μ(s)) is the shipped policy."""
    log_std: Any
    """``{"kernel", "bias"}`` of the log σ head on the actor's last hidden features."""
    critic: Any
    critic_target: Any
    log_alpha: Array
    """log of the entropy temperature α."""
    actor_opt: Any
    """Adam state of (actor, log_std) together."""
    critic_opt: Any
    alpha_opt: Any
    n_updates: Array
    """Critic updates done so far (int32)."""


def squashed_log_prob(u: Array, mu: Array, log_std: Array) -> Array:
    """log π(tanh(u)) of u ~ N(mu, exp(log_std)^2) per row (the last axis summed)."""
    z = (u - mu) * jnp.exp(-log_std)
    gauss = -0.5 * z * z - log_std - 0.5 * _LOG_2PI
    log_det = 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))  # log(1 - tanh(u)^2)
    return jnp.sum(gauss - log_det, axis=-1)


@dataclass(frozen=True)
class SAC:
    """The SAC agent: static sizes and optimizers, pure functions of :class:`SACState`.

    Parameters
    ----------
    config : AgentConfig
        Hyperparameters (``n_critics``, ``alpha_*``, ``target_entropy_scale``, CAPS, ...).
    obs_size, action_size : int
        Observation and action (3) sizes.
    """

    config: AgentConfig
    obs_size: int
    action_size: int

    @property
    def target_entropy(self) -> float:
        """H̄ = -target_entropy_scale * action_size."""
        return -self.config.target_entropy_scale * self.action_size

    def init(self, key: Array) -> SACState:
        """Fresh networks, α = ``alpha_init``; the target critics start as copies."""
        c = self.config
        k_a, k_s, k_c = jax.random.split(key, 3)
        actor = mlp_init(k_a, (self.obs_size, *c.actor_hidden, self.action_size), c.weight_init)
        log_std = dense_init(k_s, c.actor_hidden[-1], self.action_size, c.weight_init)
        critic = ensemble_init(k_c, c.n_critics,
                               (self.obs_size + self.action_size, *c.critic_hidden, 1),
                               c.weight_init)  # fmt: skip
        log_alpha = jnp.float32(math.log(c.alpha_init))
        return SACState(
            actor=actor,
            log_std=log_std,
            critic=critic,
            critic_target=jax.tree.map(jnp.copy, critic),
            log_alpha=log_alpha,
            actor_opt=optax.adam(c.actor_lr).init((actor, log_std)),
            critic_opt=optax.adam(c.critic_lr).init(critic),
            alpha_opt=optax.adam(c.alpha_lr).init(log_alpha),
            n_updates=jnp.int32(0),
        )

    # -- the policy ----------------------------------------------------------------------

    def gaussian(self, actor: Any, log_std: Any, obs: Array) -> tuple[Array, Array]:
        """``(μ(s), log σ(s))`` of the pre-tanh Gaussian."""
        h, mu = mlp_hidden(actor, obs)
        ls = h @ log_std["kernel"] + log_std["bias"]
        return mu, jnp.clip(ls, LOG_STD_MIN, LOG_STD_MAX)

    def act(self, actor: Any, obs: Array) -> Array:
        """The deterministic (mean) action tanh(μ(s)): what the written policy computes."""
        return jnp.tanh(mlp_hidden(actor, obs)[1])

    def sample(self, actor: Any, log_std: Any, obs: Array, key: Array) -> tuple[Array, Array]:
        """A reparameterised draw ``(a, log π(a|s))``, a = tanh(μ + σ ε), ε ~ N(0, I)."""
        mu, ls = self.gaussian(actor, log_std, obs)
        u = mu + jnp.exp(ls) * jax.random.normal(key, mu.shape, mu.dtype)
        return jnp.tanh(u), squashed_log_prob(u, mu, ls)

    def sample_action(self, state: SACState, obs: Array, key: Array) -> Array:
        """The trainer's exploration: an action drawn from π(.|s)."""
        return self.sample(state.actor, state.log_std, obs, key)[0]

    def q_values(self, critic: Any, obs: Array, action: Array) -> Array:
        """Q_i(s, a) of every critic, shape (n_critics, batch)."""
        return ensemble_apply(critic, jnp.concatenate([obs, action], axis=-1))

    # -- the update ----------------------------------------------------------------------

    def critic_target(self, state: SACState, batch: Batch, key: Array) -> Array:
        """y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - α log π(a'|s')), a' ~ π(.|s')."""
        a2, logp2 = self.sample(state.actor, state.log_std, batch.next_obs, key)
        q_next = self.q_values(state.critic_target, batch.next_obs, a2).min(axis=0)
        soft = q_next - jnp.exp(state.log_alpha) * logp2
        disc = self.config.gamma if batch.discount is None else batch.discount
        return batch.reward + disc * (1.0 - batch.terminated) * soft

    def alpha_loss(self, log_alpha: Array, log_prob: Array) -> Array:
        """``-mean(log α (log π + H̄))`` with log π held fixed: its gradient in log α is
        ``-mean(log π) - H̄`` = (policy entropy) - H̄, so descent raises α while the
        entropy is below the target."""
        return -jnp.mean(log_alpha * jax.lax.stop_gradient(log_prob + self.target_entropy))

    def update(
        self, state: SACState, batch: Batch, key: Array, seed_axis: str | None = None
    ) -> tuple[SACState, UpdateInfo]:
        """One critic update and, every ``policy_delay`` of them, the actor, temperature and
        target updates (``seed_axis``: as :meth:`auvpf.agents.td3.TD3.update`)."""
        c = self.config
        k_t, k_a, k_caps = jax.random.split(key, 3)
        y = jax.lax.stop_gradient(self.critic_target(state, batch, k_t))

        def critic_loss_fn(params: Any) -> tuple[Array, Array]:
            q = self.q_values(params, batch.obs, batch.action)
            return jnp.mean((q - y[None, :]) ** 2, axis=-1).sum(), q.mean()

        (critic_loss, q_mean), g = jax.value_and_grad(critic_loss_fn, has_aux=True)(state.critic)
        upd, critic_opt = optax.adam(c.critic_lr).update(g, state.critic_opt, state.critic)
        n_updates = state.n_updates + 1
        state = state._replace(critic=optax.apply_updates(state.critic, upd),
                               critic_opt=critic_opt, n_updates=n_updates)  # fmt: skip

        def actor_step(s: SACState) -> tuple[SACState, Array]:
            alpha = jnp.exp(s.log_alpha)

            def actor_loss_fn(p: tuple[Any, Any]) -> tuple[Array, Array]:
                a, logp = self.sample(p[0], p[1], batch.obs, k_a)
                q = self.q_values(s.critic, batch.obs, a).min(axis=0)
                loss = jnp.mean(alpha * logp - q)
                if c.caps_temporal > 0 or c.caps_spatial > 0:
                    act = lambda o: self.act(p[0], o)  # noqa: E731  the mean action
                    k_s = k_caps if c.caps_spatial > 0 else None
                    l_t, l_s = caps_terms(act, batch.obs, batch.next_obs, k_s, c.caps_sigma)
                    k = jax.lax.stop_gradient(jnp.abs(q).mean()) if c.caps_q_scale else 1.0
                    loss = loss + k * (c.caps_temporal * l_t + c.caps_spatial * l_s)
                return loss, logp

            params = (s.actor, s.log_std)
            (loss, logp), g = jax.value_and_grad(actor_loss_fn, has_aux=True)(params)
            u, actor_opt = optax.adam(c.actor_lr).update(g, s.actor_opt, params)
            actor, log_std = optax.apply_updates(params, u)
            ga = jax.grad(self.alpha_loss)(s.log_alpha, logp)
            ua, alpha_opt = optax.adam(c.alpha_lr).update(ga, s.alpha_opt, s.log_alpha)
            s = s._replace(
                actor=actor, log_std=log_std, actor_opt=actor_opt,
                log_alpha=optax.apply_updates(s.log_alpha, ua), alpha_opt=alpha_opt,
                critic_target=optax.incremental_update(s.critic, s.critic_target, c.tau),
            )  # fmt: skip
            return s, loss

        state, actor_loss = delayed_step(actor_step, state, n_updates, c.policy_delay, seed_axis)
        return state, UpdateInfo(critic_loss=critic_loss, actor_loss=actor_loss, q_mean=q_mean)
