"""Score many policies on one scenario at once (choosing among seeds or training snapshots).

:func:`score_policies` runs every policy on every run of a scenario with the
rollout engine (all of them in one batch where they share a structure) and
returns one summary per policy: the mean of every metric over the runs, the
completion count and rate, and the per-run metrics::

    from auvpf.evaluation import score_policies

    snaps = sorted(Path("runs/td3/part2/snapshots").glob("step_*.json"))
    scores = score_policies(snaps, "suite:val")          # 50 multi-leg paths
    best = min(scores, key=lambda s: s["path_error_rms_m"])

The scenario is a name (``suite:val``, ``part2``, a path file; see
:func:`auvpf.evaluation.scenarios.make_scenario`) or a
:class:`~auvpf.evaluation.scenarios.Scenario`. Each policy runs in its own
observation and θ_d limit (``controller_task``), as in ``auvpf compare``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["score_policies"]

#: lanes (policies × runs) per engine call: bounds the memory of a call
MAX_LANES = 4096


def score_policies(
    policies: Sequence[Any],
    scenario: Any = "suite:val",
    *,
    seeds: int | None = None,
    max_time_s: float = 3000.0,
    current: tuple[float, float, float] | None = None,
    spectral: bool = True,
    aggregate: bool = False,
    max_lanes: int = MAX_LANES,
) -> list[dict[str, Any]]:
    """Every policy on every run of ``scenario``; one summary per policy, in order.

    Parameters
    ----------
    policies : sequence
        Policy files (``.json``/``.npz``), run folders, shipped names, ``pid``, or
        loaded controllers (anything with ``predict``).
    scenario : str, Path or Scenario
        Where to score them (default ``suite:val``, the 50 validation paths).
    seeds : int, optional
        Number of runs of a named scenario (its default when omitted).
    max_time_s : float
        Time limit of a run [s] (for a named scenario).
    current : 3 floats, optional
        Constant earth-frame current [m/s] (for a named scenario).
    spectral : bool
        Compute ``high_freq_power_share`` (keeps 8 bytes per step and run).
    aggregate : bool
        Add ``aggregate`` (bootstrap intervals and IQM, as in metrics.json; about
        0.2 s per policy).
    max_lanes : int
        At most this many policy × run lanes per engine call.

    Returns
    -------
    list of dict
        Per policy: ``policy`` (its spec), ``scenario``, ``runs`` (count),
        ``completed`` (count), ``completion_rate``, the mean over the runs of
        every numeric metric of ``compute_metrics`` (over the runs where it is
        defined, e.g. ``completion_time_s`` over the completed ones; None when
        no run defines it), ``per_run`` (run id -> metrics) and, with
        ``aggregate``, ``aggregate``.

    Raises
    ------
    FileNotFoundError, ValueError
        For a policy or scenario that cannot be loaded (the message names it).
    """
    from auvpf.evaluation.controllers import check_compatible, controller_task, resolve_policy
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import Scenario, make_scenario

    if isinstance(scenario, Scenario):
        sc = scenario
    else:
        sc = make_scenario(scenario, seeds=seeds, current=current, max_time_s=max_time_s)
    if not policies:
        raise ValueError("score_policies needs at least one policy")
    if int(max_lanes) != max_lanes or max_lanes < 1:
        raise ValueError(f"max_lanes = {max_lanes!r} must be an integer >= 1")
    specs, loaded = [], []
    for p in policies:
        if isinstance(p, str | Path):
            specs.append(str(p))
            loaded.append(resolve_policy(str(p)))
        else:
            specs.append(repr(p))
            loaded.append(p)
    for spec, pol in zip(specs, loaded, strict=True):
        check_compatible(spec, pol, sc.make_core(controller_task(pol)))
    n_runs = len(sc.runs)
    per_call = max(1, int(max_lanes) // n_runs)
    lanes: list[Any] = []
    for i in range(0, len(loaded), per_call):
        batch = loaded[i : i + per_call]
        short = per_call - len(batch)
        if short and i > 0:  # repeat the last policy: the batch keeps its compiled shape
            batch = batch + [batch[-1]] * short
        lanes.extend(run_policies(sc, batch, spectral=spectral)[: len(loaded) - i])
    return [_summary(spec, sc, res, aggregate) for spec, res in zip(specs, lanes, strict=True)]


def _summary(spec: str, sc: Any, lanes: Sequence[Any], aggregate: bool) -> dict[str, Any]:
    from auvpf.evaluation.stats import aggregate_runs

    per_run = {run_id: lane.metrics for (run_id, _, _), lane in zip(sc.runs, lanes, strict=True)}
    runs = list(per_run.values())
    done = sum(bool(r["completed"]) for r in runs)
    out: dict[str, Any] = {
        "policy": spec,
        "scenario": sc.name,
        "runs": len(runs),
        "completed": done,
        "completion_rate": done / len(runs),
    }
    for key, value in runs[0].items():
        if key == "completed":
            continue
        if isinstance(value, dict):
            out[key] = {k: _mean([r[key][k] for r in runs]) for k in value}
        elif not isinstance(value, bool):
            out[key] = _mean([r[key] for r in runs])
    out["per_run"] = per_run
    if aggregate:
        out["aggregate"] = aggregate_runs(runs)
    return out


def _mean(values: Sequence[Any]) -> float | None:
    """Mean of the finite values (None when there are none)."""
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return float(np.mean(xs)) if xs else None
