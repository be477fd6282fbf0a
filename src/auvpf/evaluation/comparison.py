"""Evaluate one or more controllers on a scenario and write the results.

:func:`run_comparison` is the one entry point behind ``auvpf evaluate`` and
``auvpf compare`` (and any later command that compares TD3, DDPG and the
PID baseline): it runs every controller on every run of the scenario,
computes the metrics and their aggregate, and writes into ``out``::

    metrics.json                      scenario, per-controller metrics, runs, aggregate
    report.md                         metrics table and figures
    figures/fig{7,8,9,10}_*.{png,pdf} Figs. 7-10 of the first run, all controllers
    view.html                         the same runs in an interactive 3D page (plotly,
                                      extra ``viewer``; skipped with a line without it)
    runs/<controller>/<run>/trajectory.csv, waypoints.csv
                                      the runs the figures draw; every run with
                                      ``save_trajectories``

The runs are made by the rollout engine (:mod:`auvpf.evaluation.engine`);
a controller it cannot run goes through the Gymnasium loop
(:func:`auvpf.evaluation.rollout`, the reference), with the same results.

A controller may be a :class:`PolicyGroup`: several policies of one method
(the seeds of a training configuration) whose runs are pooled into one entry,
so its mean and interval are across seeds and paths; its run ids are
``<member>-<run>`` (members ``s0``, ``s1``, … in the order given).

Everything is written into a temporary folder beside ``out`` and moved into
place at the end, so a failure leaves nothing partial behind.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from auvpf.evaluation.controllers import (  # noqa: F401  (re-exported: the comparison's API)
    PolicyGroup,
    check_compatible,
    controller_task,
    fit_pid,
    parse_named_policy,
    resolve_controller,
    resolve_policy,
)
from auvpf.evaluation.report import render_report
from auvpf.evaluation.rollout import Policy
from auvpf.evaluation.scenarios import Scenario
from auvpf.evaluation.stats import aggregate_runs
from auvpf.trajectory import Trajectory, save_run

__all__ = [
    "PolicyGroup",
    "check_compatible",
    "fit_pid",
    "parse_named_policy",
    "resolve_policy",
    "run_comparison",
    "staged_output",
]


@contextlib.contextmanager
def staged_output(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a staging folder whose files move into ``out`` when the block succeeds.

    :func:`auvpf.storage.staged_output`: ``out`` must not exist, be an empty
    folder, or ``overwrite`` must be true; then only the files the block writes
    replace their namesakes in ``out`` (nothing else there is touched). On an
    exception nothing in ``out`` changes.
    """
    from auvpf.storage import staged_output as _staged

    with _staged(out, overwrite) as tmp:
        yield tmp


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if hasattr(x, "item") and not isinstance(x, str):
        return _json_safe(x.item())
    return x


def _summary(runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    from auvpf.evaluation.engine import ended_counts
    from auvpf.evaluation.obstacle_metrics import controller_obstacle_summary

    if len(runs) == 1:
        entry = dict(next(iter(runs.values())))
        entry["ended"] = ended_counts(r["ended"] for r in runs.values())
        entry.update(controller_obstacle_summary(runs))
        entry["runs"] = runs
        return entry
    agg = aggregate_runs(list(runs.values()))
    entry: dict[str, Any] = {}
    for key, a in agg.items():
        if isinstance(a, dict) and a.get("n"):
            entry[key] = a["mean"]
    entry["completed"] = all(r["completed"] for r in runs.values())
    entry["completion_rate"] = agg["completed"]["mean"]
    entry["ended"] = ended_counts(r["ended"] for r in runs.values())
    entry["effort"] = {k: entry.get(f"effort_{k}") for k in ("tau_u", "tau_q", "tau_r")}
    if "collided" in entry:  # among obstacles: the rate, the count, the smallest clearance
        entry["collision_rate"] = entry.pop("collided")
    entry.update(controller_obstacle_summary(runs))
    entry["runs"] = runs
    entry["aggregate"] = agg
    return entry


def _members(policy: Any) -> dict[str, Any]:
    """Label -> policy: a group's members, or ``{"": policy}`` for a single policy."""
    if isinstance(policy, PolicyGroup):
        return dict(zip(policy.labels(), policy.members, strict=True))
    return {"": policy}


def run_comparison(
    controllers: Mapping[str, Policy],
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    overwrite: bool = False,
    figures: bool = True,
    command: str | None = None,
    log: Any = None,
    save_trajectories: bool = False,
    precision: str = "float64",
    figure_formats: Sequence[str] = ("png",),
    log_runs: bool = True,
) -> dict[str, Any]:
    """Run every controller on every run of ``scenario``; write results into ``out``.

    The runs are made by the rollout engine (:mod:`auvpf.evaluation.engine`: one
    jitted, vmapped scan for all the runs of all the controllers it can run,
    each in its own observation and θ_d limit), and by the Gymnasium loop for
    any other controller.

    Parameters
    ----------
    controllers : mapping of str to Policy or PolicyGroup
        Name -> anything with ``predict(obs, deterministic=True)``, or a
        :class:`PolicyGroup` whose members' runs are pooled into one entry.
    scenario : Scenario
        From :func:`auvpf.evaluation.scenarios.make_scenario`.
    out : path, optional
        Output folder (see the module docstring); nothing is written when None.
    overwrite : bool
        Replace a non-empty ``out``.
    figures : bool
        Draw Figs. 7-10 (of the scenario's first run).
    command : str, optional
        The command line, recorded in metrics.json and the report.
    log : callable, optional
        Called with each progress line (the engine's, and one per run with ``log_runs``).
    save_trajectories : bool
        Write every run's ``trajectory.csv``; otherwise only those of the runs
        the figures draw (each controller's first run, with ``figures``).
    precision : {"float64", "float32"}
        The MLP lanes' arithmetic (:func:`~auvpf.evaluation.engine.run_policies`);
        recorded in metrics.json.
    figure_formats : sequence of str
        The formats of Figs. 7-10 (PNG alone by default; ``("png", "pdf")`` adds PDFs).
    log_runs : bool
        Log a line per run (``auvpf paper`` prints its one run per controller as its
        results table on stdout instead, so that no result is on stderr too).

    Returns
    -------
    dict
        The content of ``metrics.json``: ``scenario``, ``command`` and
        ``controllers`` (name -> metrics; with several runs the means, plus
        ``runs`` and ``aggregate``).
    """
    from auvpf.evaluation.engine import ended_reason, run_policies

    if not controllers:
        raise ValueError("no controllers to evaluate")
    say = log or (lambda _msg: None)
    flat = [(name, label, member) for name, policy in controllers.items()
            for label, member in _members(policy).items()]  # fmt: skip
    for name, _, member in flat:
        check_compatible(name, member, scenario.make_core(controller_task(member)))
    all_runs = list(range(len(scenario.runs)))
    keep: list[list[int]] = []
    shown: set[str] = set()
    for name, _, _ in flat:
        if out is not None and save_trajectories:
            keep.append(all_runs)
        elif out is not None and figures and name not in shown:
            keep.append([0])  # the figures draw each controller's first member's first run
        else:
            keep.append([])
        shown.add(name)
    results = run_policies(scenario, [m for _, _, m in flat], keep=keep, log=log,
                           precision=precision)  # fmt: skip
    trajs: dict[str, dict[str, Trajectory]] = {name: {} for name in controllers}
    by_ctrl: dict[str, dict[str, dict[str, Any]]] = {name: {} for name in controllers}
    for (name, label, _), lanes in zip(flat, results, strict=True):
        for (scen_run, _, _), lane in zip(scenario.runs, lanes, strict=True):
            run_id = f"{label}-{scen_run}" if label else scen_run
            m = {**lane.metrics, "ended": ended_reason(lane.metrics, lane.meta)}
            by_ctrl[name][run_id] = m
            if lane.trajectory is not None:
                lane.trajectory.meta.update(controller=name, scenario=scenario.name, run=run_id)
                trajs[name][run_id] = lane.trajectory
            if log_runs:
                say(f"{name} {run_id}: completed={m['completed']} "
                    f"RMS={m['path_error_rms_m']:.3f} m, t={m['duration_s']:.0f} s")  # fmt: skip
    per_ctrl: dict[str, Any] = {}
    for name, policy in controllers.items():
        per_ctrl[name] = _summary(by_ctrl[name])
        if isinstance(policy, PolicyGroup):
            per_ctrl[name]["members"] = dict(
                zip(policy.labels(), policy.specs or policy.labels(), strict=True)
            )
    content: dict[str, Any] = {
        "scenario": scenario.describe(),
        "command": command,
        "precision": precision,
        "definitions": "docs/evaluation.md",
        "controllers": per_ctrl,
    }
    family_of = {run: fam for (run, _, _), fam in
                 zip(scenario.runs, scenario.run_families(), strict=True) if fam}  # fmt: skip
    if family_of:  # a family suite, or one family's part (evaluation.families)
        from auvpf.evaluation.families import families_section

        content["families"] = families_section(by_ctrl, family_of)
    metrics = _json_safe(content)
    if out is None:
        return metrics
    first = scenario.runs[0][0]
    with staged_output(out, overwrite) as tmp:
        for name, by_run in trajs.items():
            for run_id, tr in by_run.items():
                save_run(tr, tmp / "runs" / name / run_id)
        fig_paths: dict[str, str] = {}
        view_note = ""
        if figures:
            from auvpf.plotting.figures import draw_test_figures

            # a group shows its first member's run
            drawn_runs = {n: t[first] if first in t else next(iter(t.values()))
                          for n, t in trajs.items() if t}  # fmt: skip
            drawn = draw_test_figures(drawn_runs, tmp / "figures", figure_formats)
            fig_paths = {stem: f"figures/{p[0].name}" for stem, p in drawn.items()}
            if len(metrics.get("families") or ()) > 1:
                from auvpf.evaluation.families import families_figure

                fam_png = families_figure(metrics["families"], tmp / "figures" / "families_rms.png")
                fig_paths["families_rms"] = f"figures/{fam_png.name}"
            if drawn_runs:  # the interactive view of the same runs (docs/viewer.md)
                from auvpf.plotting.view import SKIPPED, write_view

                if write_view(tmp / "view.html", drawn_runs, metrics) is None:
                    say(SKIPPED)
                else:
                    view_note = "Interactive 3D view of these runs: [view.html](view.html)\n"
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
        (tmp / "report.md").write_text(render_report(metrics, fig_paths, first) + "\n"
                                       + view_note, encoding="utf-8")  # fmt: skip
    return metrics
