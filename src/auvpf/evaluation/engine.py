"""The rollout engine: many evaluation runs as one jitted ``lax.scan``, vmapped over runs.

Every run of an evaluation (controllers × policy members × paths × seeds) is
one lane of a batch. Lanes that share a task core and a controller structure
(:class:`~auvpf.control.functional.ControllerFn`) form a *group*: their
controller params are stacked (members) and their resets are stacked (the
scenario's runs), and the group is stepped by one compiled function,

    vmap over members ∘ vmap over runs ∘ (controller → core.step → metric accumulators),

scanned over chunks of :data:`CHUNK` steps until every lane has ended
(termination, failure or the time limit). A lane that has ended goes on
stepping (cheaper than freezing its state) but its accumulators are held:
nothing after its last row enters its metrics.

The metrics of :func:`auvpf.evaluation.metrics.compute_metrics` are
accumulated inside the scan (compensated float32 sums, maxima, first-event
times), with completion and the track errors from an independent replay of the
waypoint switching (eqs. 6-7) on the positions, exactly as ``compute_metrics``
does on a recorded table; so a run needs no trajectory in memory. Two metrics
need more than running sums: ``high_freq_power_share`` (a periodogram of the
whole run) is computed on the host from the two torque channels, which are the
only per-step values kept for every lane (8 bytes a step; ``spectral=False``
drops them and the metric), and the sample interval is the median row
interval of the run's own time column, as in ``compute_metrics``.

Full trajectories (the columns of :class:`~auvpf.trajectory.Trajectory`,
the same values the Gymnasium loop records) are kept only for the lanes asked
for.

Resets reproduce the Gymnasium envs exactly: the JAX key of a reset with
``seed=s`` is ``np_random(s).integers(0, 2**31 - 1)`` (what
:meth:`auvpf.envs.auv_env.AUVEnv.reset` draws), the reset options become the
core's overrides, and the env's time limit is the scan's step limit; each run
is reset by a single-run program, as the env resets. With the controllers'
float64 arithmetic (:mod:`auvpf.control.functional`) a lane is the run the
Gymnasium loop (:func:`auvpf.evaluation.rollout`, the reference) makes: the
equivalence tests find the states and actions equal over whole runs (to the
last bit on the machines measured; the tests allow float32 rounding, since XLA's
CPU code may differ with the batch shape and the machine).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.control.functional import ControllerFn, device_params
from auvpf.evaluation.accumulators import (
    CONVERGE_RADIUS,
    MetricInputs,
    Reduced,
    finalise,
    kahan_add,
    scan_init,
    scan_reduced,
    scan_step,
)
from auvpf.evaluation.signals import STRAIGHT_AFTER_SWITCH_S, STRAIGHT_BEFORE_END_M
from auvpf.guidance.los import switch_waypoint, track_errors
from auvpf.trajectory import BASE_COLUMNS, INFO_SCALARS, INFO_VECTORS, Trajectory

__all__ = [
    "CHUNK",
    "LaneResult",
    "MixedFn",
    "gym_reset_key",
    "merge_lanes",
    "plan_groups",
    "row_interval",
    "run_policies",
    "simulate_group",
]

#: steps per compiled scan call; the host checks between chunks whether every lane has ended
CHUNK = 500


def gym_reset_key(seed: int) -> int:
    """The integer of the JAX key that ``env.reset(seed=seed)`` of an auvpf env uses."""
    from gymnasium.utils import seeding

    rng, _ = seeding.np_random(int(seed))
    return int(rng.integers(0, 2**31 - 1))


@functools.lru_cache(maxsize=32)
def _time_column(dt: float, n: int) -> np.ndarray:
    """The core's time after each of ``n`` steps: float32 ``t += dt`` from 0, as float64."""
    t = np.cumsum(np.full(n, np.float32(dt), dtype=np.float32), dtype=np.float32)
    return t.astype(np.float64)


@functools.lru_cache(maxsize=32)
def _interval_counts(dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Distinct row intervals of the time column and their cumulative counts per prefix."""
    d = np.diff(_time_column(dt, n))
    values, inverse = np.unique(d, return_inverse=True)
    counts = np.zeros((len(d) + 1, len(values)), np.int32)
    np.add.at(counts, (np.arange(1, len(d) + 1), inverse), 1)
    return values, np.cumsum(counts, axis=0)


def row_interval(dt: float, rows: int, max_rows: int) -> float:
    """``median(diff(time[:rows]))`` of the core's time column (compute_metrics' Δt).

    The time column of every run of a core is the same float32 sequence, so the
    median over a prefix comes from counts of its few distinct intervals.
    """
    if rows < 2:
        return float("nan")
    values, cum = _interval_counts(float(dt), int(max_rows))
    c = cum[rows - 1]  # counts over the first rows - 1 intervals
    m = rows - 1
    order = np.cumsum(c)

    def kth(k: int) -> float:  # k-th smallest (0-based)
        return float(values[int(np.searchsorted(order, k + 1))])

    if m % 2:
        return kth(m // 2)
    return 0.5 * (kth(m // 2 - 1) + kth(m // 2))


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


class _Lane(NamedTuple):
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


def _reset_states(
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


def _init_lane(core: Any, ctrl: MixedFn, params: Any, s: Any, obs: Any) -> _Lane:
    if "lane" in params:  # a lane-guidance core: the member's own switching and schedule
        s, obs = core.with_lane(s, params["lane"])
    no = jnp.asarray(False)
    return _Lane(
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
    from auvpf.tasks.obstacles import FAR

    f32, i32 = jnp.float32, jnp.int32
    return (jnp.full((), FAR, f32), jnp.zeros((), i32), jnp.zeros((), i32), jnp.zeros((), f32),
            jnp.zeros((), f32))  # fmt: skip


def _step_ob(cfg: Any, ob: tuple[Any, ...], clear: Any, d: Any, live: Any) -> tuple[Any, ...]:
    """The obstacle accumulators after a row with clearance ``clear`` and path error ``d``."""
    from auvpf.evaluation.obstacle_metrics import CLEAR_M

    min_c, near, n_clear, s, comp = ob
    away = clear > CLEAR_M
    s2, comp2 = kahan_add(s, comp, jnp.where(away, d * d, 0.0).astype(jnp.float32))
    new = (jnp.minimum(min_c, clear), near + (clear < 2 * cfg.obstacles.safety_radius),
           n_clear + away, s2, comp2)  # fmt: skip
    return tuple(jnp.where(live, a, b) for a, b in zip(new, ob, strict=True))


def _step_lane(
    core: Any, ctrl: MixedFn, params: Any, c: _Lane, limit: Any
) -> tuple[_Lane, Any, Any]:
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

    new = _Lane(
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
def _compiled(core: Any, ctrl: MixedFn, chunk: int, spectral: bool, keep: bool) -> Any:
    """The jitted init and chunk functions of one group (cached per structure)."""

    def init(params: Any, states: Any, obs: Any) -> _Lane:
        runs = jax.vmap(lambda p, s, o: _init_lane(core, ctrl, p, s, o), in_axes=(None, 0, 0))
        return jax.vmap(runs, in_axes=(0, None, None))(params, states, obs)

    step_runs = jax.vmap(
        lambda p, c, lim: _step_lane(core, ctrl, p, c, lim), in_axes=(None, 0, None)
    )
    step_all = jax.vmap(step_runs, in_axes=(0, 0, None))

    from auvpf.tasks.layout import pack_step

    def run_chunk(params: Any, carry: _Lane, limit: Any, keep_idx: Any) -> tuple[_Lane, Any]:
        def body(c: _Lane, _: Any) -> tuple[_Lane, Any]:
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


@dataclass
class LaneResult:
    """What the engine returns for one lane (one member on one run)."""

    metrics: dict[str, Any]
    """The metrics of :func:`~auvpf.evaluation.metrics.compute_metrics`."""
    meta: dict[str, Any]
    """``seed``, ``terminated``, ``truncated``, ``failure`` (as a rollout's meta)."""
    trajectory: Trajectory | None = None
    """The recorded run, when it was asked for."""


def _stack_members(
    fns: Sequence[ControllerFn], members: Sequence[tuple[int, Any]]
) -> dict[str, Any]:
    """Params of a :class:`MixedFn` group: per structure, every member's (a zero stand-in
    where the member uses another structure), stacked; ``which`` picks a member's own."""
    own: dict[int, Any] = {}
    for j, p in members:
        own.setdefault(j, p)
    per_fn = []
    for j in range(len(fns)):
        if j not in own:
            raise ValueError(f"controller structure {j} has no member")
        zero = jax.tree_util.tree_map(np.zeros_like, own[j])
        rows = [p if k == j else zero for k, p in members]
        per_fn.append(jax.tree_util.tree_map(lambda *xs: np.stack(xs), *rows))
    return {
        "which": jnp.asarray([k for k, _ in members], jnp.int32),
        "p": device_params(tuple(per_fn)),
    }


def simulate_group(
    core: Any,
    fns: Sequence[ControllerFn],
    members: Sequence[tuple[int, Any]],
    seeds: Sequence[int],
    overrides: np.ndarray,
    max_steps: int,
    *,
    keep: Sequence[tuple[int, int]] = (),
    spectral: bool = True,
    chunk: int = CHUNK,
    waypoints: Sequence[np.ndarray] | None = None,
    log: Any = None,
    levels: Any = None,
    lanes: Sequence[np.ndarray] | None = None,
) -> list[list[LaneResult]]:
    """Run every member on every run of one core; returns ``results[member][run]``.

    Parameters
    ----------
    core : TaskCore
        The task (the env's core: ``Scenario.make_core``).
    fns : sequence of ControllerFn
        The controller structures of the group.
    members : sequence of (int, params)
        Each member's structure (an index into ``fns``) and params pytree.
    seeds : sequence of int
        Reset seed of each run (the Gymnasium ``reset(seed=...)``).
    overrides : ndarray, shape (runs, 4)
        The reset overrides of each run (NaN = drawn; ``overrides_from_options``).
    max_steps : int
        The step limit of a run (the env's ``max_episode_steps``).
    keep : sequence of (member, run)
        Lanes whose full trajectory is recorded.
    spectral : bool
        Keep the torque channels of every lane for ``high_freq_power_share``
        (else that metric is None).
    chunk : int
        Steps per compiled scan call.
    waypoints : sequence of ndarray, optional
        The path of each run as the Gymnasium env reports it (for the kept
        trajectories); taken from the reset state when omitted.
    log : callable, optional
        Called with a line when the group starts and when it ends.
    levels : DisturbanceLevels, optional
        Per-run disturbance levels (each leaf of shape (runs,)), given to the core's
        reset (:mod:`auvpf.tasks.disturbances`); the core's draws when omitted.
    lanes : sequence of ndarray, optional
        Per member, its task's switching rule and speed schedule
        (:func:`~auvpf.tasks.core.lane_vector`), for a lane-guidance ``core``
        (:func:`~auvpf.tasks.core.lane_core`): each member runs its own task.
    """
    fns = tuple(fns)
    for fn in fns:
        if core.obs_size != fn.obs_size:
            raise ValueError(
                f"controller takes {fn.obs_size} observations, but the environment's "
                f"observation {core.config.observation!r} has {core.obs_size}"
            )
    n_m, n_r = len(members), len(seeds)
    if n_m == 0 or n_r == 0:
        raise ValueError("simulate_group needs at least one member and one run")
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be an integer >= 1")
    say = log or (lambda _msg: None)
    t_start = time.perf_counter()
    kinds = "+".join(fn.kind for fn in fns)
    say(f"engine: {n_m} {kinds} controller(s) x {n_r} run(s) on the {core.kind} task, "
        f"up to {max_steps} steps")  # fmt: skip
    if (lanes is not None) != bool(getattr(core, "lane_guidance", False)):
        raise ValueError("simulate_group: a lane-guidance core needs lanes, and only it takes them")
    if lanes is not None and len(lanes) != n_m:
        raise ValueError(f"simulate_group: {len(lanes)} lanes for {n_m} members")
    ctrl = MixedFn(fns)
    stacked = _stack_members(fns, members)
    if lanes is not None:
        stacked["lane"] = jnp.asarray(np.stack([np.asarray(v, np.float32) for v in lanes]))
    ov = np.asarray(overrides, np.float32).reshape(n_r, 4)
    keep = [(int(m), int(r)) for m, r in keep]
    init, run_chunk = _compiled(core, ctrl, int(chunk), bool(spectral), bool(keep))
    states, obs0 = _reset_states(core, seeds, ov, levels)
    carry = init(stacked, states, obs0)
    keep_idx = jnp.asarray([m * n_r + r for m, r in keep] or [0], jnp.int32)
    limit = jnp.asarray(int(max_steps), jnp.int32)
    taus: list[np.ndarray] = []
    recs: list[np.ndarray] = []
    done_steps = 0
    while done_steps < max_steps:
        carry, out = run_chunk(stacked, carry, limit, keep_idx)
        done_steps += chunk
        if spectral:
            taus.append(np.asarray(out["tau"]))  # (chunk, M, R, 2)
        if keep:
            recs.append(np.asarray(out["rec"]))  # (chunk, P, width)
        if not bool(np.asarray(carry.alive).any()):
            break
    final = _Lane(*(None if name in ("s", "obs", "cs") or v is None else
                    jax.tree_util.tree_map(np.asarray, v) if name in ("ob", "acc")
                    else np.asarray(v)
                    for name, v in zip(_Lane._fields, carry, strict=True)))  # fmt: skip
    say(f"engine: {n_m * n_r} run(s) done in {done_steps} steps, "
        f"{time.perf_counter() - t_start:.1f} s with compilation")  # fmt: skip
    if final.bad_action.any():
        m, r = np.argwhere(final.bad_action)[0]
        raise ValueError(
            f"member {m} returned a non-finite action on run {r} (seed {seeds[r]}); "
            "expected 3 finite numbers"
        )
    dt = float(core.config.dt)
    scale = np.asarray(core.vehicle.tau_scale, np.float64)
    kept = {lane: j for j, lane in enumerate(keep)}
    rec_all = np.concatenate(recs, axis=0) if recs else None
    wp_state = None
    if keep and waypoints is None and core.fixed_waypoints is None:
        wp_state = (states.waypoints, states.n_waypoints)
    out_rows: list[list[LaneResult]] = []
    for m in range(n_m):
        row = []
        for r in range(n_r):
            lane = _lane_values(final, m, r)
            steps = lane["steps"]
            tqr = None
            if spectral:
                tqr = np.concatenate([t[:, m, r] for t in taus], axis=0)[:steps]
            metrics = _metrics(lane, steps, dt, scale, max_steps, tqr)
            if final.ob is not None:  # only among obstacles (evaluation.obstacle_metrics)
                metrics.update(_ob_metrics(final.ob, m, r, lane, dt, max_steps))
            meta = {
                "seed": int(seeds[r]),
                "terminated": lane["term"],
                "truncated": lane["trunc"],
                "failure": _failure_reason(lane["failure"]),
            }
            traj = None
            if (m, r) in kept:
                assert rec_all is not None
                if waypoints is not None:
                    wp = np.asarray(waypoints[r], dtype=float)
                elif wp_state is not None:
                    wp = wp_state[0][r].astype(np.float64)[: int(wp_state[1][r])]
                else:
                    wp = None
                traj = _trajectory(rec_all[:steps, kept[(m, r)]], lane, core, wp)
                traj.meta.update(meta)
                if states.obst is not None:  # the run's scene, for the figures and the view
                    from auvpf.tasks.obstacles import scene_dict

                    run_scene = jax.tree_util.tree_map(lambda x, r=r: x[r], states.obst)
                    traj.meta["obstacles"] = scene_dict(run_scene)
            row.append(LaneResult(metrics, meta, traj))
        out_rows.append(row)
    return out_rows


def _ob_metrics(ob: tuple[np.ndarray, ...], m: int, r: int, lane: dict[str, Any], dt: float,
                max_steps: int) -> dict[str, Any]:  # fmt: skip
    """The obstacle metrics of lane (m, r) from its accumulators."""
    from auvpf.evaluation.obstacle_metrics import run_obstacle_metrics
    from auvpf.tasks.core import FAILURE_COLLISION

    min_c, near, n_clear, s, comp = (x[m, r] for x in ob)
    steps = lane["steps"]
    interval = row_interval(dt, steps, max(max_steps, steps))
    d2 = float(np.float64(s) - np.float64(comp))
    return run_obstacle_metrics(lane["failure"] == FAILURE_COLLISION, float(min_c), int(near),
                                int(n_clear), d2, interval)  # fmt: skip


def _failure_reason(code: int) -> str:
    from auvpf.tasks.core import FAILURE_REASONS

    return FAILURE_REASONS.get(int(code), "unknown")


def ended_reason(metrics: dict[str, Any], meta: dict[str, Any]) -> str:
    """Why a run ended: ``completed``, a failure (``pitch limit``, ``surfaced``, ``floor``,
    ``non-finite state``), ``time limit``, or ``ended`` (terminated otherwise)."""
    if metrics["completed"]:
        return "completed"
    if meta.get("failure"):
        return str(meta["failure"])
    return "time limit" if meta.get("truncated") else "ended"


def ended_counts(reasons: Any) -> dict[str, int]:
    """How many runs ended which way (:func:`ended_reason`), sorted by reason."""
    counts: dict[str, int] = {}
    for why in reasons:
        counts[why] = counts.get(why, 0) + 1
    return dict(sorted(counts.items()))


def ended_text(counts: dict[str, int]) -> str:
    """The counts as one table cell: ``completed 14; surfaced 1``."""
    return "; ".join(f"{k} {v}" for k, v in counts.items())


def _lane_values(final: _Lane, m: int, r: int) -> dict[str, Any]:
    return {
        "steps": int(final.rows[m, r]),
        "acc": scan_reduced(final.acc, (m, r)),
        "term": bool(final.term[m, r]),
        "trunc": bool(final.trunc[m, r]),
        "failure": int(final.failure[m, r]),
    }


def _metrics(
    lane: dict[str, Any],
    steps: int,
    dt: float,
    scale: np.ndarray,
    max_steps: int,
    tau_qr: np.ndarray | None,
) -> dict[str, Any]:
    """compute_metrics' dict from the accumulators of one lane (the registry's finalisers)."""
    if steps < 2:
        raise ValueError("a trajectory needs at least two rows to be evaluated")
    interval = row_interval(dt, steps, max(max_steps, steps))
    tau_n = None if tau_qr is None else tau_qr.astype(np.float64) / scale[1:]
    return finalise(Reduced(lane["acc"], steps, interval, tau_n))


def _trajectory(
    rec: np.ndarray, lane: dict[str, Any], core: Any, waypoints: np.ndarray | None
) -> Trajectory:
    """The rollout's table from the packed step records of one lane."""
    from auvpf.tasks.core import waypoints_array
    from auvpf.tasks.layout import SLICES, TERM_NAMES

    wide = rec.astype(np.float64)
    cols: dict[str, np.ndarray] = {"time": wide[:, SLICES["time"].start]}
    for key, names in INFO_VECTORS.items():
        sl = SLICES[key]
        for j, name in enumerate(names):
            cols[name] = wide[:, sl.start + j]
    for name in INFO_SCALARS:
        cols[name] = wide[:, SLICES[name].start]
    cols["waypoint_index"] = np.round(cols["waypoint_index"])
    cols["path_error"] = wide[:, SLICES["path_error"].start]
    cols["reward"] = wide[:, SLICES["reward"].start]
    columns = {k: cols[k] for k in BASE_COLUMNS}
    t0 = SLICES["reward_terms"].start
    for j, name in enumerate(TERM_NAMES):
        columns[f"reward_{name}"] = wide[:, t0 + j]
    n = len(wide)
    terminated = np.zeros(n)
    truncated = np.zeros(n)
    terminated[-1] = float(lane["term"])
    truncated[-1] = float(lane["trunc"])
    columns["terminated"] = terminated
    columns["truncated"] = truncated
    if waypoints is None:
        waypoints = waypoints_array(core)
    meta = {
        "dt": float(core.config.dt),
        "switch_radius": float(core.config.switch_radius),
        "tau_scale": [float(v) for v in core.vehicle.tau_scale],
        "current": [float(v) for v in core.config.current],
    }
    return Trajectory(columns, np.asarray(waypoints, dtype=float), meta)


# ---------------------------------------------------------------------- many policies
def _expensive(fn: ControllerFn) -> bool:
    return fn.kind != "pid"


def plan_groups(
    entries: Sequence[tuple[Any, ControllerFn]], n_runs: int
) -> list[tuple[Any, tuple[ControllerFn, ...], list[int]]]:
    """Group lanes: ``entries[i] = (core, fn)`` → ``[(core, fns, entry indices), ...]``.

    One group per core and expensive structure (an MLP, the MPC); cheap structures (the
    PID) join the first MLP group of their core when their lanes are at most half of its lanes
    (or at most 64: few lanes are nearly free), saving a compilation, else they
    form a group of their own.
    """
    by_core: dict[Any, list[int]] = {}
    for i, (core, _) in enumerate(entries):
        by_core.setdefault(core, []).append(i)
    groups: list[tuple[Any, tuple[ControllerFn, ...], list[int]]] = []
    for core, idx in by_core.items():
        heavy: dict[ControllerFn, list[int]] = {}
        cheap: dict[ControllerFn, list[int]] = {}
        for i in idx:
            fn = entries[i][1]
            (heavy if _expensive(fn) else cheap).setdefault(fn, []).append(i)
        parts = [([fn], list(ix)) for fn, ix in heavy.items()]
        n_cheap = sum(len(ix) for ix in cheap.values()) * n_runs
        # only an MLP group takes them in: beside the MPC a PID lane would pay for its planning
        mlp = [p for p in parts if p[0][0].kind == "mlp"]
        if cheap:
            if mlp and n_cheap <= max(64, len(mlp[0][1]) * n_runs // 2):
                for fn, ix in cheap.items():
                    mlp[0][0].append(fn)
                    mlp[0][1].extend(ix)
            else:
                parts.append((list(cheap), [i for ix in cheap.values() for i in ix]))
        groups.extend((core, tuple(fns), ix) for fns, ix in parts)
    return groups


def merge_lanes(
    entries: Sequence[tuple[Any, ControllerFn]],
) -> tuple[list[tuple[Any, ControllerFn]], list[np.ndarray | None]]:
    """Entries whose task cores differ only in the switching rule and the speed schedule
    (:data:`~auvpf.tasks.core.LANE_FIELDS`) moved onto their common lane-guidance core
    (:func:`~auvpf.tasks.core.lane_core`), each with its own values
    (:func:`~auvpf.tasks.core.lane_vector`; None for an entry left on its core): one
    group, one compilation, where they would be one each. A core no other entry shares
    that way is left as it is."""
    from auvpf.tasks.core import lane_core, lane_vector

    base = [lane_core(core) if core.kind != "attitude" else None for core, _ in entries]
    cores: dict[Any, set[Any]] = {}
    for b, (core, _) in zip(base, entries, strict=True):
        if b is not None:
            cores.setdefault(b, set()).add(core)
    out: list[tuple[Any, ControllerFn]] = []
    lanes: list[np.ndarray | None] = []
    for b, (core, fn) in zip(base, entries, strict=True):
        if b is not None and len(cores[b]) > 1:
            out.append((b, fn))
            lanes.append(lane_vector(core.config))
        else:
            out.append((core, fn))
            lanes.append(None)
    return out, lanes


def run_policies(
    scenario: Any,
    policies: Sequence[Any],
    *,
    keep: Sequence[Sequence[int]] | None = None,
    spectral: bool = True,
    chunk: int = CHUNK,
    log: Any = None,
    levels: Any = None,
    precision: str = "float64",
) -> list[list[LaneResult]]:
    """Every policy on every run of ``scenario``: ``results[policy][run]``.

    Policies the engine can run (:func:`auvpf.control.functional.functional_controller`)
    are grouped (:func:`plan_groups`) and stepped together, each in its own
    task (its observation and θ_d limit, ``controller_task``); any other object
    with ``predict`` runs in the Gymnasium loop (:func:`auvpf.evaluation.rollout`),
    whose results have the same form.

    Parameters
    ----------
    scenario : Scenario
        From :func:`auvpf.evaluation.scenarios.make_scenario`.
    policies : sequence
        Controllers (``predict(obs, deterministic=True)``).
    keep : sequence of sequences of int, optional
        Per policy, the run indices whose trajectory is kept (none by default).
    spectral : bool
        Compute ``high_freq_power_share`` (keeps two torque channels per lane).
    chunk : int
        Steps per compiled scan call.
    log : callable, optional
        Called with a progress line per group.
    levels : DisturbanceLevels, optional
        Per-run disturbance levels (leaves of shape (runs,)) for the engine's lanes;
        the Gymnasium loop refuses them.
    precision : {"float64", "float32"}
        The arithmetic of the MLP lanes (:mod:`auvpf.control.functional`): float64 is
        the Gymnasium loop's run; float32 is 1.4-2x as fast, within float32
        rounding of it per step (docs/evaluation.md, *Precision*).
    """
    from auvpf.control.functional import check_precision, functional_controller
    from auvpf.evaluation.controllers import controller_task

    check_precision(precision)
    if scenario.parts:  # a family suite: each family on its own core, the runs in order
        return _run_parts(scenario, policies, keep=keep, spectral=spectral, chunk=chunk,
                          log=log, levels=levels, precision=precision)  # fmt: skip

    runs = scenario.runs
    seeds = [seed for _, seed, _ in runs]
    if any(s is None for s in seeds):
        raise ValueError(f"scenario {scenario.name}: every run needs a reset seed")
    keep_sets = [set(k) for k in keep] if keep is not None else [set() for _ in policies]
    if len(keep_sets) != len(policies):
        raise ValueError("keep needs one entry per policy")
    out: list[list[LaneResult] | None] = [None] * len(policies)
    entries: list[tuple[Any, ControllerFn]] = []
    params: list[Any] = []
    where: list[int] = []
    for i, pol in enumerate(policies):
        conv = functional_controller(pol, precision)
        if conv is None:
            if levels is not None:
                raise ValueError(f"policy {i}: per-run disturbance levels need the rollout engine")
            out[i] = _gym_runs(scenario, pol, keep_sets[i], spectral)
            continue
        entries.append((scenario.make_core(controller_task(pol)), conv[0]))
        params.append(conv[1])
        where.append(i)
    entries, lane_of = merge_lanes(entries)
    overrides = scenario.reset_overrides()
    for core, fns, idx in plan_groups(entries, len(runs)):
        members = [(fns.index(entries[e][1]), params[e]) for e in idx]
        kept = [(m, r) for m, e in enumerate(idx) for r in sorted(keep_sets[where[e]])]
        lanes = [lane_of[e] for e in idx] if core.lane_guidance else None
        res = simulate_group(core, fns, members, seeds, overrides, scenario.max_steps,
                             keep=kept, spectral=spectral, chunk=chunk, log=log,
                             levels=levels, lanes=lanes)  # fmt: skip
        for m, e in enumerate(idx):
            out[where[e]] = res[m]
    return out  # type: ignore[return-value]


def _run_parts(
    scenario: Any, policies: Sequence[Any], *, keep: Any, levels: Any, **kwargs: Any
) -> list[list[LaneResult]]:
    """:func:`run_policies` over a family suite's parts, concatenated in the runs' order:
    each part gets its own slice of ``keep`` (run indices) and of ``levels`` (per run)."""
    out: list[list[LaneResult]] = [[] for _ in policies]
    start = 0
    for part in scenario.parts:
        n = len(part.runs)
        k = None
        if keep is not None:
            k = [[r - start for r in ks if start <= r < start + n] for ks in keep]
        lv = None
        if levels is not None:
            lv = jax.tree_util.tree_map(lambda x, a=start, b=start + n: x[a:b], levels)
        res = run_policies(part, policies, keep=k, levels=lv, **kwargs)
        for i, lanes in enumerate(res):
            out[i].extend(lanes)
        start += n
    return out


def _gym_runs(scenario: Any, policy: Any, keep: set[int], spectral: bool) -> list[LaneResult]:
    """The Gymnasium loop (the reference) for a controller the engine cannot run."""
    from auvpf.evaluation.controllers import controller_task
    from auvpf.evaluation.metrics import compute_metrics
    from auvpf.evaluation.rollout import rollout

    env = scenario.make_env(controller_task(policy))
    results = []
    try:
        for r, (_, seed, options) in enumerate(scenario.runs):
            tr = rollout(policy, env, seed=seed, options=options)
            m = compute_metrics(
                tr.columns, tr.waypoints,
                switch_radius=tr.meta.get("switch_radius"),
                tau_scale=tuple(tr.meta["tau_scale"]) if "tau_scale" in tr.meta else None,
                spectral=spectral,
            )  # fmt: skip
            oc = env.unwrapped.core.config.obstacles
            if oc.active:  # the engine's obstacle metrics, from the table
                from auvpf.evaluation.obstacle_metrics import trajectory_obstacle_metrics

                m.update(trajectory_obstacle_metrics(tr, oc))
            meta = {k: tr.meta[k] for k in ("seed", "terminated", "truncated", "failure")}
            results.append(LaneResult(m, meta, tr if r in keep else None))
    finally:
        env.close()
    return results
