"""TD3 (Fujimoto et al. 2018; paper eqs. 18-19) with DDPG as a configuration of it.

One update, as in the paper's Fig. 4:

1. critic target ``y = r + gamma (1 - terminated) min_i Q'_i(s', clip(mu'(s') + eps, -1, 1))``,
   ``eps = clip(N(0, sigma), -c, c)`` (clipped double-Q, eq. 18; smoothing, eq. 19);
2. critic step on ``sum_i mean((Q_i(s, a) - y)^2)``;
3. every ``policy_delay`` critic updates: actor step on ``-mean(Q_1(s, mu(s)))`` and soft
   target updates ``theta' <- tau theta + (1 - tau) theta'`` of the actor and the critics.

With CAPS (Mysore et al., "Regularizing Action Policies for Smooth Control with
Reinforcement Learning", ICRA 2021; ``caps_temporal`` λ_T, ``caps_spatial`` λ_S)
the actor loss of step 3 is

    -mean Q_1(s, mu(s)) + k (λ_T mean ||mu(s) - mu(s')|| + λ_S mean ||mu(s) - mu(s~)||),

with s' the stored next observation, s~ = s + N(0, caps_sigma^2) and k = 1 (or mean |Q_1|,
without gradient, when ``caps_q_scale``). λ_T = λ_S = 0 is the paper's objective.

DDPG (``ALGO_PRESETS["ddpg"]``) is the same code with one critic, no smoothing noise and
``policy_delay = 1``. ``terminated`` is 1 only for a true terminal state: a time-limit
truncation is stored as 0, so the target bootstraps through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import Array

from auvpf.agents.config import AgentConfig
from auvpf.agents.networks import Actor, Critic, CriticEnsemble
from auvpf.agents.replay import Batch

__all__ = ["TD3", "AgentState", "UpdateInfo", "caps_terms", "delayed_step"]


def caps_terms(act: Any, obs: Array, next_obs: Array, key: Array | None, sigma: float,
               a: Array | None = None) -> tuple[Array, Array]:  # fmt: skip
    """CAPS temporal and spatial terms of an actor ``act(obs) -> action``.

    Returns ``(L_T, L_S)``: the batch means of ||act(s) - act(s')||_2 and of
    ||act(s) - act(s~)||_2 with s~ = s + sigma N(0, I) drawn from ``key`` (L_S = 0
    when ``key`` is None). ``a`` is ``act(obs)`` where the caller has it already (the
    actor loss does: one forward pass and one backward pass fewer).
    """
    a = act(obs) if a is None else a
    l_t = jnp.mean(_safe_norm(a - act(next_obs)))
    if key is None:
        return l_t, jnp.zeros((), a.dtype)
    noisy = obs + sigma * jax.random.normal(key, obs.shape, obs.dtype)
    l_s = jnp.mean(_safe_norm(a - act(noisy)))
    return l_t, l_s


def _safe_norm(d: Array) -> Array:
    """||d||_2 over the last axis with a finite gradient at d = 0.

    The plain norm's gradient d / ||d|| is 0 / 0 where two actions are equal (two
    saturated tanh outputs are exactly ±1), and one NaN gradient ruins the actor.
    """
    return jnp.sqrt(jnp.sum(d * d, axis=-1) + 1e-12)


class AgentState(NamedTuple):
    """Everything an update changes: networks, targets, optimizer states and the counter."""

    actor: Any
    critic: Any
    actor_target: Any
    critic_target: Any
    actor_opt: Any
    critic_opt: Any
    n_updates: Array
    """Critic updates done so far (int32)."""


class UpdateInfo(NamedTuple):
    """Scalars of one update; ``actor_loss`` is NaN where the actor did not update."""

    critic_loss: Array
    actor_loss: Array
    q_mean: Array


@dataclass(frozen=True)
class TD3:
    """The TD3 / DDPG agent: static networks and optimizers, pure functions of AgentState.

    Parameters
    ----------
    config : AgentConfig
        Hyperparameters (``n_critics``, ``policy_delay``, noise, ...).
    obs_size, action_size : int
        Observation (10) and action (3) sizes.
    """

    config: AgentConfig
    obs_size: int
    action_size: int

    @property
    def actor_net(self) -> Actor:
        return Actor(
            hidden=tuple(self.config.actor_hidden),
            action_size=self.action_size,
            weight_init=self.config.weight_init,
        )

    @property
    def critic_net(self) -> CriticEnsemble:
        return CriticEnsemble(
            hidden=tuple(self.config.critic_hidden),
            n_critics=self.config.n_critics,
            weight_init=self.config.weight_init,
        )

    @property
    def actor_tx(self) -> optax.GradientTransformation:
        return optax.adam(self.config.actor_lr)

    @property
    def critic_tx(self) -> optax.GradientTransformation:
        return optax.adam(self.config.critic_lr)

    def init(self, key: Array) -> AgentState:
        """Fresh networks; the targets start as copies of the online networks."""
        k_a, k_c = jax.random.split(key)
        obs = jnp.zeros((1, self.obs_size), jnp.float32)
        act = jnp.zeros((1, self.action_size), jnp.float32)
        actor = self.actor_net.init(k_a, obs)
        critic = self.critic_net.init(k_c, obs, act)
        return AgentState(
            actor=actor,
            critic=critic,
            actor_target=jax.tree.map(jnp.copy, actor),
            critic_target=jax.tree.map(jnp.copy, critic),
            actor_opt=self.actor_tx.init(actor),
            critic_opt=self.critic_tx.init(critic),
            n_updates=jnp.int32(0),
        )

    def act(self, actor_params: Any, obs: Array) -> Array:
        """Deterministic action mu(s) in [-1, 1]."""
        return self.actor_net.apply(actor_params, obs)

    def q_values(self, critic_params: Any, obs: Array, action: Array) -> Array:
        """Q_i(s, a) of every critic, shape (n_critics, batch)."""
        return self.critic_net.apply(critic_params, obs, action)

    def q1_value(self, critic_params: Any, obs: Array, action: Array) -> Array:
        """Q_1(s, a) of the first critic alone (the actor's objective needs no other)."""
        q1 = jax.tree.map(lambda p: p[0], critic_params["params"]["critics"])
        critic = Critic(
            hidden=tuple(self.config.critic_hidden), weight_init=self.config.weight_init
        )
        return critic.apply({"params": q1}, obs, action)

    def smoothing_noise(self, key: Array, shape: tuple[int, ...]) -> Array:
        """Clipped target policy smoothing noise eps (eq. 19)."""
        c = self.config
        eps = c.target_noise * jax.random.normal(key, shape, jnp.float32)
        return jnp.clip(eps, -c.target_noise_clip, c.target_noise_clip)

    def critic_target(self, state: AgentState, batch: Batch, noise: Array) -> Array:
        """y = r + gamma (1 - terminated) min_i Q'_i(s', clip(mu'(s') + noise, -1, 1)) (eq. 18).

        ``noise`` is the already clipped smoothing noise (zeros for DDPG). An n-step batch
        (``batch.discount`` set) holds the m-step reward sum and gamma^m in place of gamma.
        """
        next_action = jnp.clip(self.act(state.actor_target, batch.next_obs) + noise, -1.0, 1.0)
        q_next = self.q_values(state.critic_target, batch.next_obs, next_action).min(axis=0)
        disc = self.config.gamma if batch.discount is None else batch.discount  # n-step: gamma^m
        return batch.reward + disc * (1.0 - batch.terminated) * q_next

    def critic_loss(self, params: Any, batch: Batch, y: Array) -> tuple[Array, Array]:
        """``(sum_i mean((Q_i(s, a) - y)^2), mean Q)``: the critic step's loss (step 2)."""
        q = self.q_values(params, batch.obs, batch.action)
        return jnp.mean((q - y[None, :]) ** 2, axis=-1).sum(), q.mean()

    def update(
        self, state: AgentState, batch: Batch, key: Array, seed_axis: str | None = None
    ) -> tuple[AgentState, UpdateInfo]:
        """One critic update and, every ``policy_delay`` of them, an actor + target update.

        ``seed_axis`` names the ``vmap`` axis of several seeds' states (the trainer's
        ``--parallel vmap``). There a per-seed ``lax.cond`` would become a select that
        runs the actor update for every seed at every update. Instead the actor update
        runs when any seed's is due (an unbatched predicate, ``pmax`` over the seeds) and
        each seed keeps it only where its own is due: with the seeds in step, every
        other update skips it. The values are those of the per-seed cond.
        """
        c = self.config
        caps = c.caps_temporal > 0 or c.caps_spatial > 0
        k_caps = None
        if c.caps_spatial > 0:  # only then is the key split (the paper's runs stay bit-equal)
            key, k_caps = jax.random.split(key)
        noise = self.smoothing_noise(key, batch.action.shape)
        y = jax.lax.stop_gradient(self.critic_target(state, batch, noise))

        (critic_loss, q_mean), grads = jax.value_and_grad(self.critic_loss, has_aux=True)(
            state.critic, batch, y
        )
        upd, critic_opt = self.critic_tx.update(grads, state.critic_opt, state.critic)
        critic = optax.apply_updates(state.critic, upd)
        n_updates = state.n_updates + 1
        state = state._replace(critic=critic, critic_opt=critic_opt, n_updates=n_updates)

        def actor_step(s: AgentState) -> tuple[AgentState, Array]:
            def actor_loss_fn(params: Any) -> Array:
                a = self.act(params, batch.obs)
                q = self.q1_value(s.critic, batch.obs, a)
                loss = -q.mean()
                if caps:
                    l_t, l_s = caps_terms(
                        lambda o: self.act(params, o), batch.obs, batch.next_obs, k_caps,
                        c.caps_sigma, a,
                    )  # fmt: skip
                    k = jax.lax.stop_gradient(jnp.abs(q).mean()) if c.caps_q_scale else 1.0
                    loss = loss + k * (c.caps_temporal * l_t + c.caps_spatial * l_s)
                return loss

            loss, g = jax.value_and_grad(actor_loss_fn)(s.actor)
            u, actor_opt = self.actor_tx.update(g, s.actor_opt, s.actor)
            actor = optax.apply_updates(s.actor, u)
            s = s._replace(
                actor=actor,
                actor_opt=actor_opt,
                actor_target=optax.incremental_update(actor, s.actor_target, c.tau),
                critic_target=optax.incremental_update(s.critic, s.critic_target, c.tau),
            )
            return s, loss

        state, actor_loss = delayed_step(actor_step, state, n_updates, c.policy_delay, seed_axis)
        return state, UpdateInfo(critic_loss=critic_loss, actor_loss=actor_loss, q_mean=q_mean)


def delayed_step(
    step: Any, state: Any, n_updates: Array, delay: int, seed_axis: str | None = None
) -> tuple[Any, Array]:
    """``step(state) -> (state, loss)`` on every ``delay``-th update (TD3's delayed actor
    update), else ``(state, NaN)``. Under a vmap over seeds (``seed_axis``) the branch is
    taken when any seed is due, and each seed keeps its own state where it is not."""

    def skip(s: Any) -> tuple[Any, Array]:
        return s, jnp.float32(jnp.nan)

    if delay == 1:
        return step(state)
    due = n_updates % delay == 0
    if seed_axis is None:
        return jax.lax.cond(due, step, skip, state)

    def where_due(s: Any) -> tuple[Any, Array]:
        new, loss = step(s)
        kept = jax.tree.map(lambda a, b: jnp.where(due, a, b), new, s)
        return kept, jnp.where(due, loss, jnp.float32(jnp.nan))

    any_due = jax.lax.pmax(due.astype(jnp.int32), seed_axis) > 0
    return jax.lax.cond(any_due, where_due, skip, state)
