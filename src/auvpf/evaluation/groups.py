"""The groups of the rollout engine (:mod:`auvpf.evaluation.engine`): lanes that share a task
core and are stepped by one compiled program.

:func:`plan_groups` groups an evaluation's (core, controller) entries, :func:`merge_lanes`
moves cores that differ only in the switching rule and the speed schedule onto one
lane-guidance core, and :func:`simulate_group` runs every member of one group on every
run, chunk by chunk, and returns each lane's outcome (:mod:`auvpf.evaluation.outcomes`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.control.functional import ControllerFn, device_params
from auvpf.evaluation.lanes import CHUNK, Lane, MixedFn, compiled_group, reset_states
from auvpf.evaluation.outcomes import LaneResult, lane_outcome
from auvpf.evaluation.trajectories import kept_trajectory
from auvpf.tasks.core import lane_core, lane_vector

__all__ = ["merge_lanes", "plan_groups", "simulate_group"]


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
    n_m, n_r = len(members), len(seeds)
    _check_group(core, fns, n_m, n_r, max_steps, lanes)
    say = log or (lambda _msg: None)
    t_start = time.perf_counter()
    kinds = "+".join(fn.kind for fn in fns)
    say(f"engine: {n_m} {kinds} controller(s) x {n_r} run(s) on the {core.kind} task, "
        f"up to {max_steps} steps")  # fmt: skip
    stacked = _stack_members(fns, members)
    if lanes is not None:
        stacked["lane"] = jnp.asarray(np.stack([np.asarray(v, np.float32) for v in lanes]))
    ov = np.asarray(overrides, np.float32).reshape(n_r, 4)
    keep = [(int(m), int(r)) for m, r in keep]
    states, obs0 = reset_states(core, seeds, ov, levels)
    final, taus, recs, done_steps = _scan_group(
        core, MixedFn(fns), stacked, states, obs0, max_steps, keep, spectral, chunk
    )
    say(f"engine: {n_m * n_r} run(s) done in {done_steps} steps, "
        f"{time.perf_counter() - t_start:.1f} s with compilation")  # fmt: skip
    if final.bad_action.any():
        m, r = np.argwhere(final.bad_action)[0]
        raise ValueError(
            f"member {m} returned a non-finite action on run {r} (seed {seeds[r]}); "
            "expected 3 finite numbers"
        )
    return _lane_results(core, final, taus, recs, states, seeds, max_steps, keep, waypoints)


def _check_group(
    core: Any, fns: tuple[ControllerFn, ...], n_m: int, n_r: int, max_steps: int, lanes: Any
) -> None:
    """Refuse a group that :func:`simulate_group` cannot run, with the reason."""
    for fn in fns:
        if core.obs_size != fn.obs_size:
            raise ValueError(
                f"controller takes {fn.obs_size} observations, but the environment's "
                f"observation {core.config.observation!r} has {core.obs_size}"
            )
    if n_m == 0 or n_r == 0:
        raise ValueError("simulate_group needs at least one member and one run")
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be an integer >= 1")
    if (lanes is not None) != bool(getattr(core, "lane_guidance", False)):
        raise ValueError("simulate_group: a lane-guidance core needs lanes, and only it takes them")
    if lanes is not None and len(lanes) != n_m:
        raise ValueError(f"simulate_group: {len(lanes)} lanes for {n_m} members")


def _scan_group(
    core: Any, ctrl: MixedFn, stacked: dict[str, Any], states: Any, obs0: Any, max_steps: int,
    keep: list[tuple[int, int]], spectral: bool, chunk: int,
) -> tuple[Lane, list[np.ndarray], list[np.ndarray], int]:  # fmt: skip
    """Step the group chunk by chunk until every lane has ended: ``(final carry on the host,
    per chunk the raw τ_q, τ_r (chunk, M, R, 2), per chunk the kept lanes' records (chunk,
    P, width), steps done)``."""
    n_r = len(obs0)
    init, run_chunk = compiled_group(core, ctrl, int(chunk), bool(spectral), bool(keep))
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
    final = Lane(*(None if name in ("s", "obs", "cs") or v is None else
                   jax.tree_util.tree_map(np.asarray, v) if name in ("ob", "acc")
                   else np.asarray(v)
                   for name, v in zip(Lane._fields, carry, strict=True)))  # fmt: skip
    return final, taus, recs, done_steps


def _lane_results(
    core: Any, final: Lane, taus: list[np.ndarray], recs: list[np.ndarray], states: Any,
    seeds: Sequence[int], max_steps: int, keep: list[tuple[int, int]], waypoints: Any,
) -> list[list[LaneResult]]:  # fmt: skip
    """Every lane's outcome (and trajectory, for the kept ones): ``results[member][run]``."""
    kept = {lane: j for j, lane in enumerate(keep)}
    rec_all = np.concatenate(recs, axis=0) if recs else None
    out_rows: list[list[LaneResult]] = []
    for m in range(final.rows.shape[0]):
        row = []
        for r in range(len(seeds)):
            tqr = np.concatenate([t[:, m, r] for t in taus], axis=0) if taus else None
            metrics, meta, lane = lane_outcome(core, final, m, r, max_steps, tqr, seeds[r])
            traj = None
            if (m, r) in kept:
                assert rec_all is not None
                rec = rec_all[: lane["steps"], kept[(m, r)]]
                traj = kept_trajectory(rec, lane, core, waypoints, states, r, meta)
            row.append(LaneResult(metrics, meta, traj))
        out_rows.append(row)
    return out_rows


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
