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

The engine is split by concern: :mod:`~auvpf.evaluation.lanes` (a lane's carry, its step
and the compiled group program), :mod:`~auvpf.evaluation.groups` (grouping and
:func:`simulate_group`), :mod:`~auvpf.evaluation.outcomes` (a lane's metrics, meta and
why it ended) and :mod:`~auvpf.evaluation.trajectories` (the kept lanes' tables); this
module runs an evaluation's policies (:func:`run_policies`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax

from auvpf.control.functional import ControllerFn, check_precision, functional_controller
from auvpf.evaluation.controllers import controller_task
from auvpf.evaluation.groups import merge_lanes, plan_groups, simulate_group
from auvpf.evaluation.lanes import CHUNK, MixedFn, gym_reset_key
from auvpf.evaluation.metrics import compute_metrics
from auvpf.evaluation.obstacle_metrics import trajectory_obstacle_metrics
from auvpf.evaluation.outcomes import (
    LaneResult,
    ended_counts,
    ended_reason,
    ended_text,
    row_interval,
)
from auvpf.evaluation.rollout import rollout

__all__ = [
    "CHUNK",
    "LaneResult",
    "MixedFn",
    "ended_counts",
    "ended_reason",
    "ended_text",
    "gym_reset_key",
    "merge_lanes",
    "plan_groups",
    "row_interval",
    "run_policies",
    "simulate_group",
]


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
    out, entries, params, where = _engine_entries(scenario, policies, keep_sets, spectral,
                                                  levels, precision)  # fmt: skip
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


def _engine_entries(
    scenario: Any, policies: Sequence[Any], keep_sets: list[set[int]], spectral: bool,
    levels: Any, precision: str,
) -> tuple[list[Any], list[tuple[Any, ControllerFn]], list[Any], list[int]]:  # fmt: skip
    """The policies the engine runs, as ``(core, fn)`` entries with their params and their
    policy index; the others' results already run in the Gymnasium loop (in ``out``)."""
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
    return out, entries, params, where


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
                m.update(trajectory_obstacle_metrics(tr, oc))
            meta = {k: tr.meta[k] for k in ("seed", "terminated", "truncated", "failure")}
            results.append(LaneResult(m, meta, tr if r in keep else None))
    finally:
        env.close()
    return results
