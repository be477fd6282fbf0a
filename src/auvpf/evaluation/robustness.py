"""Robustness sweeps: each disturbance over levels, every controller, a path suite.

:func:`run_robustness` (behind ``auvpf robustness``) runs every controller on
every path of a suite of scenarios once per (sweep, level) with the rollout
engine: the levels are per-lane inputs of the engine
(:class:`~auvpf.tasks.disturbances.DisturbanceLevels`), so all levels of all
sweeps of one scenario run in one compiled batch. The task is the scenario's,
with every disturbance model switched on at zero (:func:`sweep_config`) and the
sea surface as a failure; a lane's level then sets one disturbance:

``current``   mean current speed [m/s]; its direction uniform in every direction per
              run, speed and direction Gauss–Markov (σ = 20 % of the mean, 10°; T = 300 s)
``noise``     multiple of the nominal sensor noise and bias (docs/model.md)
``mismatch``  half-width s of the factors U(1 − s, 1 + s) of the added-mass, damping
              and lift coefficients; the buoyancy offset's half-width is
              s / 0.3 × 7 N (Prestero's measured B − W at s = 30 %)
``lag``       actuator lag time constant [s]
``combined``  a multiple L of the target point: 0.3 L m/s current, L × nominal
              noise, ±20 L % mismatch

Output (``out``; staged and atomic, docs/reliability.md)::

    robustness.csv   one row per sweep, level, controller and scenario (and ``all``)
    runs.csv         every run: completion, path-error RMS, why it ended
    robustness.md    the tables and the figures
    figures/<sweep>.png   completion rate and path-error RMS against the level,
                          95 % bootstrap intervals, one curve per controller
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_LEVELS",
    "LEVEL_LIMITS",
    "SWEEPS",
    "expand_levels",
    "parse_levels",
    "run_robustness",
    "suite_scenarios",
    "sweep_config",
]

#: sweep -> (unit, description)
SWEEPS: dict[str, tuple[str, str]] = {
    "current": ("m/s", "current speed (random direction)"),
    "noise": ("x nominal", "sensor noise and bias"),
    "mismatch": ("fraction", "model mismatch half-width"),
    "lag": ("s", "actuator lag time constant"),
    "combined": ("x target", "0.3 m/s current, nominal noise, ±20 % mismatch, times L"),
}
DEFAULT_LEVELS: dict[str, tuple[float, ...]] = {
    "current": (0.0, 0.1, 0.2, 0.3, 0.4, 0.5),
    "noise": (0.0, 0.5, 1.0, 2.0, 3.0),
    "mismatch": (0.0, 0.1, 0.2, 0.3),
    "lag": (0.0, 0.1, 0.2, 0.3, 0.5),
    "combined": (0.0, 0.5, 1.0, 1.5),
}
#: the range a level of each sweep must lie in (what the models accept)
LEVEL_LIMITS: dict[str, tuple[float, float]] = {
    "current": (0.0, 3.0),
    "noise": (0.0, 100.0),
    "mismatch": (0.0, 0.9),
    "lag": (0.0, 60.0),
    "combined": (0.0, 4.5),
}
#: buoyancy offset half-width per unit of mismatch [N]: 7 N (Prestero's measured
#: B - W = 306 - 299 N) at the sweep's top level of 30 %
BUOYANCY_PER_MISMATCH = 7.0 / 0.3
#: the target point of ``combined`` at L = 1: current [m/s], noise, mismatch
COMBINED = (0.3, 1.0, 0.2)


def sweep_config(base: Any) -> Any:
    """``base`` with every disturbance model on at zero and the sea surface a failure."""
    from auvpf.tasks.disturbances import (
        ActuatorModel,
        DisturbanceConfig,
        GaussMarkovCurrent,
        ModelMismatch,
        SensorNoise,
    )

    dc = DisturbanceConfig(
        current=GaussMarkovCurrent(speed=(0.0, 0.0)),
        noise=SensorNoise(scale=(0.0, 0.0)),
        mismatch=ModelMismatch(0.0, 0.0),
        actuator=ActuatorModel(lag=(0.0, 0.0)),
    )
    return base.replace(disturbance=dc, terminate_at_surface=True)


def level_values(sweep: str, level: float) -> tuple[float, float, float, float, float]:
    """(current, noise, mismatch, buoyancy, lag) of one sweep's level."""
    cur = noise = mism = lag = 0.0
    if sweep == "current":
        cur = level
    elif sweep == "noise":
        noise = level
    elif sweep == "mismatch":
        mism = level
    elif sweep == "lag":
        lag = level
    elif sweep == "combined":
        cur, noise, mism = (v * level for v in COMBINED)
    else:
        raise ValueError(f"unknown sweep {sweep!r} (known: {', '.join(SWEEPS)})")
    return (cur, noise, mism, mism * BUOYANCY_PER_MISMATCH, lag)


def parse_levels(items: Sequence[str] | None) -> dict[str, tuple[float, ...]]:
    """``["current=0,0.2", "lag=0,0.5"]`` → the sweeps to run and their levels.

    No items: every sweep at :data:`DEFAULT_LEVELS`. A sweep named with no ``=``
    runs at its default levels. Raises ValueError naming the sweep and the value.
    """
    if not items:
        return dict(DEFAULT_LEVELS)
    out: dict[str, tuple[float, ...]] = {}
    for item in items:
        name, sep, values = str(item).partition("=")
        name = name.strip()
        if name not in SWEEPS:
            raise ValueError(f"--levels {item!r}: unknown sweep {name!r} "
                             f"(known: {', '.join(SWEEPS)})")  # fmt: skip
        if name in out:
            raise ValueError(f"--levels {item!r}: sweep {name!r} is given twice")
        if not sep:
            out[name] = DEFAULT_LEVELS[name]
            continue
        lo, hi = LEVEL_LIMITS[name]
        levels = []
        for text in values.split(","):
            try:
                v = float(text)
            except ValueError:
                raise ValueError(
                    f"--levels {name}: level {text.strip()!r} is not a number"
                ) from None
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"--levels {name}: level {v:g} is outside [{lo:g}, {hi:g}] "
                                 f"{SWEEPS[name][0]}")  # fmt: skip
            levels.append(v)
        if len(set(levels)) != len(levels):
            raise ValueError(f"--levels {name}: a level is given twice in {values!r}")
        out[name] = tuple(levels)
    return out


def suite_scenarios(specs: Sequence[str], paths: int, max_time_s: float = 3000.0) -> list[Any]:
    """The scenarios of the path suite, each with ``paths`` runs.

    ``paper`` is one path: its runs are reset seeds 0, 1, … (the start and the path
    are fixed; the seed draws the disturbances: current direction, noise, factors).
    ``part2`` and ``suite:val``/``suite:test`` take their first ``paths`` seeds; a family
    suite (``suite:families-val``) becomes one scenario per family, each with its first
    ``paths`` paths, so the table has a row per family.
    """
    from auvpf.evaluation.scenarios import Scenario, make_scenario

    if int(paths) != paths or paths < 1:
        raise ValueError(f"--paths {paths!r}: must be an integer >= 1")
    out = []
    for spec in specs:
        if spec == "paper":
            sc = make_scenario("paper", max_time_s=max_time_s)
            runs = tuple((f"paper_s{k}", k, None) for k in range(paths))
            out.append(Scenario(sc.name, sc.env_id, sc.env_kwargs, runs, sc.max_time_s))
        elif spec == "part2" or spec.startswith("suite:"):
            sc = make_scenario(spec, seeds=paths, max_time_s=max_time_s)
            out.extend(sc.parts or [sc])  # a family suite: one scenario (and row) per family
        else:
            raise ValueError(
                f"--scenario {spec!r}: use paper, part2, suite:val, suite:test "
                "or a family suite (suite:families-val, suite:helix-test, ...)"
            )
    return out


@dataclass
class _Cell:
    scenario: str
    sweep: str
    level: float
    controller: str
    completed: list[bool]
    rms: list[float]
    reasons: list[str]
    straight: list[float]
    """each run's straight-leg median path error (NaN where it has none)"""


def expand_levels(
    scenario: Any, sweeps: Mapping[str, Sequence[float]]
) -> tuple[Any, Any, list[Any]]:
    """The scenario with every run repeated per (sweep, level), its levels and its labels.

    Returns the widened scenario (every run once per sweep and level, ``sweep=L/run_id``,
    in :func:`sweep_config`'s task), the per-run
    :class:`~auvpf.tasks.disturbances.DisturbanceLevels` for ``run_policies(levels=...)``
    and one ``(sweep, level, run_id, seed)`` label per run."""
    from auvpf.tasks.config import TaskConfig
    from auvpf.tasks.disturbances import DisturbanceLevels

    if scenario.parts:  # its parts would run unwidened: one scenario per family instead
        raise ValueError(f"scenario {scenario.name}: a family suite is swept one family at a "
                         "time (suite_scenarios gives its parts)")  # fmt: skip
    runs, labels, values = [], [], []
    for sweep, levels in sweeps.items():
        for level in levels:
            lv = level_values(sweep, float(level))
            for run_id, seed, opt in scenario.runs:
                runs.append((f"{sweep}={level:g}/{run_id}", seed, opt))
                labels.append((sweep, float(level), run_id, seed))
                values.append(lv)
    arr = np.asarray(values, np.float32).reshape(-1, 5)
    levels = DisturbanceLevels(*(arr[:, j].copy() for j in range(5)))
    kwargs = dict(scenario.env_kwargs)
    kwargs["config"] = sweep_config(kwargs.get("config") or TaskConfig())
    from dataclasses import replace

    return replace(scenario, env_kwargs=kwargs, runs=tuple(runs)), levels, labels


def run_robustness(
    controllers: Mapping[str, Any],
    scenarios: Sequence[Any],
    sweeps: Mapping[str, Sequence[float]],
    out: str | Path | None = None,
    *,
    overwrite: bool = False,
    command: str | None = None,
    log: Any = None,
    precision: str = "float64",
) -> dict[str, Any]:
    """Sweep every disturbance over its levels for every controller on every scenario.

    Parameters
    ----------
    controllers : mapping of str to Policy
        Name -> controller (``resolve_policy``); each runs in its own task settings.
    scenarios : sequence of Scenario
        The path suite (:func:`suite_scenarios`).
    sweeps : mapping of str to levels
        Sweep name (:data:`SWEEPS`) -> its levels (:func:`parse_levels`).
    out : path, optional
        Output folder (module docstring); nothing is written when None.
    precision : {"float64", "float32"}
        The MLP lanes' arithmetic (:func:`~auvpf.evaluation.engine.run_policies`).

    Returns
    -------
    dict
        ``rows`` (the table: one dict per scenario or ``all`` × sweep × level ×
        controller) and ``runs`` (every run).
    """
    from auvpf.evaluation.controllers import check_compatible, controller_task
    from auvpf.evaluation.engine import ended_reason, run_policies

    if not controllers:
        raise ValueError("no controllers to evaluate")
    if not sweeps:
        raise ValueError("no sweeps to run")
    say = log or (lambda _msg: None)
    names = list(controllers)
    pols = [controllers[n] for n in names]
    cells: dict[tuple[str, str, float, str], _Cell] = {}
    run_rows: list[dict[str, Any]] = []
    for sc in scenarios:
        big, levels, labels = expand_levels(sc, sweeps)
        for name, pol in zip(names, pols, strict=True):
            check_compatible(name, pol, big.make_core(controller_task(pol)))
        say(f"robustness: {sc.name}: {len(sc.runs)} path(s) x {len(labels) // len(sc.runs)} "
            f"level(s) x {len(names)} controller(s)")  # fmt: skip
        results = run_policies(big, pols, spectral=False, levels=levels, log=log,
                               precision=precision)  # fmt: skip
        for name, lanes in zip(names, results, strict=True):
            for (sweep, level, run_id, seed), lane in zip(labels, lanes, strict=True):
                m = lane.metrics
                why = ended_reason(lane.metrics, lane.meta)
                for scope in (sc.name, "all"):
                    key = (scope, sweep, level, name)
                    cell = cells.setdefault(key, _Cell(scope, sweep, level, name, [], [], [], []))
                    cell.completed.append(bool(m["completed"]))
                    cell.rms.append(float(m["path_error_rms_m"]))
                    cell.reasons.append(why)
                    cell.straight.append(_straight(m))
                run_rows.append({
                    "scenario": sc.name, "sweep": sweep, "level": level, "controller": name,
                    "run": run_id, "seed": seed, "completed": bool(m["completed"]),
                    "path_error_rms_m": float(m["path_error_rms_m"]),
                    "straight_leg_median_error_m": _straight(m),
                    "duration_s": float(m["duration_s"]), "ended": why,
                })  # fmt: skip
    rows = [_row(c) for c in cells.values()]
    result = {"command": command, "precision": precision,
              "sweeps": {k: list(v) for k, v in sweeps.items()},
              "scenarios": [s.describe() for s in scenarios], "rows": rows,
              "runs": run_rows}  # fmt: skip
    if out is None:
        return result
    from auvpf.storage import staged_output

    with staged_output(out, overwrite) as tmp:
        (tmp / "robustness.csv").write_text(_csv(rows, _ROW_FIELDS), encoding="utf-8")
        (tmp / "runs.csv").write_text(_csv(run_rows, list(run_rows[0])), encoding="utf-8")
        figs = draw_sweeps(rows, names, tmp / "figures")
        (tmp / "robustness.md").write_text(render_markdown(result, figs), encoding="utf-8")
        meta = {k: result[k] for k in ("command", "sweeps", "scenarios")}
        (tmp / "robustness.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return result


_ROW_FIELDS = ["scenario", "sweep", "level", "controller", "runs", "completed",
               "completion_rate", "completion_ci_low", "completion_ci_high",
               "path_error_rms_mean_m", "rms_ci_low_m", "rms_ci_high_m",
               "path_error_rms_median_m", "straight_leg_median_m", "ended"]  # fmt: skip


def _straight(m: Mapping[str, Any]) -> float:
    """A run's straight-leg median path error (docs/evaluation.md); NaN if it has none."""
    v = m.get("straight_leg_median_error_m")
    return math.nan if v is None else float(v)


def _row(c: _Cell) -> dict[str, Any]:
    from auvpf.evaluation.stats import bootstrap_ci

    done = np.asarray(c.completed, float)
    rms = np.asarray(c.rms, float)
    finite = rms[np.isfinite(rms)]
    straight = np.asarray(c.straight, float)
    straight = straight[np.isfinite(straight)]
    clo, chi = bootstrap_ci(done, np.mean)
    rlo, rhi = bootstrap_ci(finite, np.mean) if finite.size else (math.nan, math.nan)
    from auvpf.evaluation.engine import ended_counts, ended_text

    return {
        "scenario": c.scenario, "sweep": c.sweep, "level": c.level, "controller": c.controller,
        "runs": len(done), "completed": int(done.sum()), "completion_rate": float(done.mean()),
        "completion_ci_low": clo, "completion_ci_high": chi,
        "path_error_rms_mean_m": float(finite.mean()) if finite.size else math.nan,
        "rms_ci_low_m": rlo, "rms_ci_high_m": rhi,
        "path_error_rms_median_m": float(np.median(finite)) if finite.size else math.nan,
        "straight_leg_median_m": float(np.median(straight)) if straight.size else math.nan,
        "ended": ended_text(ended_counts(c.reasons)),
    }  # fmt: skip


def _csv(rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def draw_sweeps(rows: Sequence[Mapping[str, Any]], controllers: Sequence[str],
                folder: Path) -> dict[str, str]:  # fmt: skip
    """One PNG per sweep (pooled ``all`` rows): completion rate and RMS against the level."""
    import matplotlib as mpl
    from matplotlib.figure import Figure

    from auvpf.plotting.colors import controller_colors
    from auvpf.plotting.figures import STYLE

    folder.mkdir(parents=True, exist_ok=True)
    palette = controller_colors(controllers)  # one colour per name, as in every figure
    out: dict[str, str] = {}
    sweeps = list(dict.fromkeys(r["sweep"] for r in rows))
    with mpl.rc_context(STYLE):
        for sweep in sweeps:
            fig = Figure(figsize=(6.5, 2.6), layout="constrained")
            ax_c, ax_r = fig.subplots(1, 2)
            for name in controllers:
                sel = sorted((r for r in rows if r["scenario"] == "all" and r["sweep"] == sweep
                              and r["controller"] == name), key=lambda r: r["level"])  # fmt: skip
                if not sel:
                    continue
                x = np.array([r["level"] for r in sel])
                col = palette[name]
                for ax, key, lo, hi in ((ax_c, "completion_rate", "completion_ci_low",
                                         "completion_ci_high"),
                                        (ax_r, "path_error_rms_mean_m", "rms_ci_low_m",
                                         "rms_ci_high_m")):  # fmt: skip
                    y = np.array([r[key] for r in sel], float)
                    ax.plot(x, y, "o-", color=col, label=name, ms=3)
                    ax.fill_between(x, [r[lo] for r in sel], [r[hi] for r in sel],
                                    color=col, alpha=0.15, lw=0)  # fmt: skip
            unit, desc = SWEEPS[sweep]
            for ax in (ax_c, ax_r):
                ax.set_xlabel(f"{sweep} level [{unit}]")
            ax_c.set_ylabel("completion rate")
            ax_c.set_ylim(-0.03, 1.03)
            ax_r.set_ylabel("path-error RMS [m]")
            ax_r.set_yscale("log")
            ax_c.legend(loc="lower left")
            fig.suptitle(f"{sweep}: {desc} (mean, 95 % bootstrap interval over the runs)")
            path = folder / f"{sweep}.png"
            fig.savefig(path, dpi=130)
            out[sweep] = f"figures/{path.name}"
    return out


def render_markdown(result: Mapping[str, Any], figs: Mapping[str, str]) -> str:
    """The report: command, suite, one table per sweep (pooled) and the figures."""
    lines = ["# Robustness sweep", ""]
    if result.get("command"):
        lines += [f"`{result['command']}`", ""]
    suite = ", ".join(f"{s['name']} ({len(s['runs'])} runs)" for s in result["scenarios"])
    lines += [f"Path suite: {suite}. Each run of each controller is repeated at every level "
              "of every sweep; intervals are 95 % bootstrap intervals over the runs. The sea "
              "surface ends a run as a failure (\"surfaced\"). Definitions: docs/robustness.md.",
              ""]  # fmt: skip
    rows = result["rows"]
    for sweep in dict.fromkeys(r["sweep"] for r in rows):
        unit, desc = SWEEPS[sweep]
        lines += [f"## {sweep}: {desc} [{unit}]", ""]
        if sweep in figs:
            lines += [f"![{sweep}]({figs[sweep]})", ""]
        lines += ["| level | controller | completed | rate [95 % CI] | RMS mean [95 % CI] (m) "
                  "| RMS median (m) | straight-leg median error (m) | how runs ended |",
                  "|---:|---|---:|---|---|---:|---:|---|"]  # fmt: skip
        sel = sorted((r for r in rows if r["sweep"] == sweep and r["scenario"] == "all"),
                     key=lambda r: (r["level"], r["controller"]))  # fmt: skip
        for r in sel:
            lines.append(
                f"| {r['level']:g} | {r['controller']} | {r['completed']}/{r['runs']} | "
                f"{r['completion_rate']:.2f} [{r['completion_ci_low']:.2f}, "
                f"{r['completion_ci_high']:.2f}] | {_num(r['path_error_rms_mean_m'])} "
                f"[{_num(r['rms_ci_low_m'])}, {_num(r['rms_ci_high_m'])}] | "
                f"{_num(r['path_error_rms_median_m'])} | "
                f"{_num(r['straight_leg_median_m'])} | {r['ended']} |"
            )
        lines.append("")
    lines += ["Per scenario: `robustness.csv` (rows with scenario ≠ `all`); every run: "
              "`runs.csv`.", ""]  # fmt: skip
    return "\n".join(lines)


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "n/a"
    return f"{v:.3g}" if v < 100 else f"{v:,.0f}"
