"""The lanes of the rollout engine (:mod:`auvpf.evaluation.engine`): one run of one controller.

A lane's scan carry (:class:`Lane`) holds the episode state, the controller state and
the metric accumulators (:mod:`auvpf.evaluation.accumulators`); :func:`compiled_group`
compiles the init and the chunk of steps of a whole group,

    vmap over members ∘ vmap over runs ∘ (controller → core.step → metric accumulators).

After a lane's last row the core and the controller go on stepping (cheaper than
freezing the state), and only the accumulators are held. Each run is reset by a
single-run program with the JAX key that ``env.reset(seed=s)`` of the Gymnasium env
draws (:func:`gym_reset_key`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.utils import seeding

from auvpf.control.functional import ControllerFn
from auvpf.evaluation.accumulators import (
    CONVERGE_RADIUS,
    MetricInputs,
    kahan_add,
    scan_init,
    scan_step,
)
from auvpf.evaluation.obstacle_metrics import CLEAR_M
from auvpf.evaluation.signals import STRAIGHT_AFTER_SWITCH_S, STRAIGHT_BEFORE_END_M
from auvpf.guidance.los import switch_waypoint, track_errors
from auvpf.tasks.layout import pack_step
from auvpf.tasks.obstacles import FAR

__all__ = ["CHUNK", "Lane", "MixedFn", "compiled_group", "gym_reset_key", "reset_states"]

#: steps per compiled scan call; the host checks between chunks whether every lane has ended
CHUNK = 500


def gym_reset_key(seed: int) -> int:
    """The integer of the JAX key that ``env.reset(seed=seed)`` of an auvpf env uses."""
    rng, _ = seeding.np_random(int(seed))
    return int(rng.integers(0, 2**31 - 1))


@dataclass(frozen=True)
class MixedFn:
    """Several controller structures in one group: each member picks one (its ``which``).

    Every structure is evaluated for every lane and the member's own action is
    selected, so a group pays for all of them; the engine merges only cheap
    ones (the PID) into a group with one MLP (:func:`plan_groups`).
    """

    fns: tuple[ControllerFn, ...]

    @property
    def obs_size(self) -> int:
        return self.fns[0].obs_size

    def init(self, params: Any) -> Any:
        return tuple(fn.init(p) for fn, p in zip(self.fns, params["p"], strict=True))

    def apply(
        self, params: Any, obs: Any, state: Any, env: Any = None, core: Any = None
    ) -> tuple[Any, Any]:
        """Every structure's ``(action, state)``; one that declares ``reads_state`` (the MPC,
        :mod:`auvpf.control.mpc`) also gets the lane's true episode state ``env`` and its
        task ``core``."""
        outs = [fn.apply(p, obs, st, env, core) if getattr(fn, "reads_state", False)
                else fn.apply(p, obs, st)
                for fn, p, st in zip(self.fns, params["p"], state, strict=True)]  # fmt: skip
        action = outs[0][0]
        for j in range(1, len(outs)):
            action = jnp.where(params["which"] == j, outs[j][0], action)
        return action, tuple(o[1] for o in outs)


class Lane(NamedTuple):
    """The scan carry of one lane. After the lane's last row the core and the controller
    go on stepping (cheaper than freezing the state), and only the accumulators are held."""

    s: Any  # EnvState
    obs: Any
    cs: Any  # controller state
    alive: Any  # bool: the next step is a row of the run
    rows: Any  # rows of the run so far
    acc: Any  # the metric accumulators (accumulators.scan_init)
    seg: Any  # replayed active segment
    reached: Any  # replayed completion
    conv: Any
    prev_pos: Any
    prev_tau: Any
    term: Any
    trunc: Any
    failure: Any
    bad_action: Any
    t_seg: Any  # time the replayed segment became active (0 for the first)
    ob: Any = None  # with obstacles: (min clearance, near rows, clear rows, d² sum, its comp.)


@functools.lru_cache(maxsize=32)
def _reset_fn(core: Any, with_levels: bool = False) -> Any:
    """The jitted reset of one run (one program per core, as the env's own reset)."""
    if with_levels:
        return jax.jit(lambda k, ov, lv: core.reset(jax.random.key(k), ov, lv))
    return jax.jit(lambda k, ov: core.reset(jax.random.key(k), ov))


def reset_states(
    core: Any, seeds: Sequence[int], overrides: np.ndarray, levels: Any = None
) -> tuple[Any, Any]:
    """The reset state and observation of every run, stacked (NumPy).

    Each run is reset on its own by a single-run program with the key the env
    draws, as the Gymnasium env resets (a batched reset may round the LOS angles
    of the first observation differently). ``levels`` (a per-run pytree of the
    disturbance levels, leading axis = runs) goes to the core's reset.
    """
    if levels is not None:
        reset = _reset_fn(core, True)
        outs = [reset(np.int32(gym_reset_key(seed)), np.asarray(ov, np.float32),
                      jax.tree_util.tree_map(lambda x, r=r: np.asarray(x[r], np.float32), levels))
                for r, (seed, ov) in enumerate(zip(seeds, overrides, strict=True))]  # fmt: skip
        return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *outs)
    reset = _reset_fn(core)
    outs = [reset(np.int32(gym_reset_key(seed)), np.asarray(ov, np.float32))
            for seed, ov in zip(seeds, overrides, strict=True)]  # fmt: skip
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *outs)


def _init_lane(core: Any, ctrl: MixedFn, params: Any, s: Any, obs: Any) -> Lane:
    if "lane" in params:  # a lane-guidance core: the member's own switching and schedule
        s, obs = core.with_lane(s, params["lane"])
    no = jnp.asarray(False)
    return Lane(
        s=s, obs=obs, cs=ctrl.init(params), alive=jnp.asarray(True),
        rows=jnp.zeros((), jnp.int32), acc=scan_init(),
        seg=jnp.zeros((), jnp.int32), reached=no, conv=no,
        prev_pos=s.eta[:3], prev_tau=s.tau, term=no, trunc=no,
        failure=jnp.zeros((), jnp.int32), bad_action=no,
        t_seg=jnp.zeros((), jnp.float32),
        ob=_init_ob() if core.config.obstacles.active else None,
    )  # fmt: skip


def _init_ob() -> tuple[Any, ...]:
    """The obstacle accumulators of a lane (evaluation.obstacle_metrics)."""
    f32, i32 = jnp.float32, jnp.int32
    return (jnp.full((), FAR, f32), jnp.zeros((), i32), jnp.zeros((), i32), jnp.zeros((), f32),
            jnp.zeros((), f32))  # fmt: skip


def _step_ob(cfg: Any, ob: tuple[Any, ...], clear: Any, d: Any, live: Any) -> tuple[Any, ...]:
    """The obstacle accumulators after a row with clearance ``clear`` and path error ``d``."""
    min_c, near, n_clear, s, comp = ob
    away = clear > CLEAR_M
    s2, comp2 = kahan_add(s, comp, jnp.where(away, d * d, 0.0).astype(jnp.float32))
    new = (jnp.minimum(min_c, clear), near + (clear < 2 * cfg.obstacles.safety_radius),
           n_clear + away, s2, comp2)  # fmt: skip
    return tuple(jnp.where(live, a, b) for a, b in zip(new, ob, strict=True))


def _step_lane(core: Any, ctrl: MixedFn, params: Any, c: Lane, limit: Any) -> tuple[Lane, Any, Any]:
    """One step of one lane: (new carry, (obs, reward, terminated, info), raw τ_q, τ_r)."""
    cfg = core.config
    action, cs = ctrl.apply(params, c.obs, c.cs, c.s, core)
    bad = ~jnp.all(jnp.isfinite(action))
    action = jnp.clip(action, -1.0, 1.0)
    ns, obs, reward, term, _, info = core.step(c.s, action)
    live = c.alive
    pos = info["eta"][:3]
    t = info["time"]
    d = info["path_error"]
    tau = info["tau"]
    scale = jnp.asarray(core.vehicle.tau_scale, jnp.float32)

    # the waypoint switching of eqs. (6)-(7) replayed on the position, by the sphere rule
    # (geometry.replay_switching): a reached path stays on its last segment
    wp = c.s.waypoints
    seg, hit_last = switch_waypoint(pos, wp, c.seg, c.s.n_waypoints, cfg.switch_radius)
    reached_now = hit_last & ~c.reached
    s_al, e, h, length = track_errors(pos, jnp.take(wp, seg, axis=0), jnp.take(wp, seg + 1, axis=0))
    t_seg = jnp.where(seg != c.seg, t, c.t_seg)
    straight = (t - t_seg >= STRAIGHT_AFTER_SWITCH_S) & (length - s_al >= STRAIGHT_BEFORE_END_M)
    conv_now = c.conv | (d <= CONVERGE_RADIUS)
    later = jnp.where(c.rows == 0, 0.0, 1.0)  # differences start at the second row
    row = MetricInputs(
        time=t, d=d, e=e, h=h, u_e=info["u_e"], psi_e=info["psi_e"], theta_e=info["theta_e"],
        tau_n=tau / scale, dtau_n=later * (jnp.abs(tau - c.prev_tau) / scale),
        travel=later * jnp.linalg.norm(pos - c.prev_pos), reward=reward,
        converged=conv_now, reached=reached_now, straight=straight,
    )  # fmt: skip
    rows = c.rows + 1
    ended = term | (rows >= limit)

    def held(new: Any, old: Any) -> Any:
        return jnp.where(live, new, old)

    new = Lane(
        s=ns, obs=obs, cs=cs, alive=live & ~ended, rows=held(rows, c.rows),
        acc=scan_step(c.acc, row, live), seg=held(seg, c.seg),
        reached=held(c.reached | reached_now, c.reached), conv=held(conv_now, c.conv),
        prev_pos=pos, prev_tau=tau, term=held(term, c.term),
        trunc=held(ended & ~term, c.trunc),
        failure=held(info["failure"].astype(jnp.int32), c.failure),
        bad_action=c.bad_action | (live & bad), t_seg=held(t_seg, c.t_seg),
        ob=None if c.ob is None else _step_ob(cfg, c.ob, info["clearance"], d, live),
    )  # fmt: skip
    return new, (obs, reward, term, info), tau[1:]


@functools.lru_cache(maxsize=32)
def compiled_group(core: Any, ctrl: MixedFn, chunk: int, spectral: bool, keep: bool) -> Any:
    """The jitted init and chunk functions of one group (cached per structure)."""

    def init(params: Any, states: Any, obs: Any) -> Lane:
        runs = jax.vmap(lambda p, s, o: _init_lane(core, ctrl, p, s, o), in_axes=(None, 0, 0))
        return jax.vmap(runs, in_axes=(0, None, None))(params, states, obs)

    step_runs = jax.vmap(
        lambda p, c, lim: _step_lane(core, ctrl, p, c, lim), in_axes=(None, 0, None)
    )
    step_all = jax.vmap(step_runs, in_axes=(0, 0, None))

    def run_chunk(params: Any, carry: Lane, limit: Any, keep_idx: Any) -> tuple[Lane, Any]:
        def body(c: Lane, _: Any) -> tuple[Lane, Any]:
            c2, step_out, tq = step_all(params, c, limit)
            out = {}
            if spectral:
                out["tau"] = tq
            if keep:  # the packed record (the Gymnasium env's step output) of the kept lanes
                kept = jax.tree_util.tree_map(
                    lambda x: x.reshape((-1, *x.shape[2:]))[keep_idx], step_out
                )
                out["rec"] = jax.vmap(pack_step)(*kept)
            return c2, out

        return jax.lax.scan(body, carry, None, length=chunk)

    return jax.jit(init), jax.jit(run_chunk, donate_argnums=1)
