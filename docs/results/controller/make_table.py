"""The controller table of docs/results/controller/README.md from the committed runs.

::

    python docs/results/controller/make_table.py   # table.md (and stdout)

Reads the study's per-run rows (``runs.csv.gz`` and ``evaluations.json``, the compact
form of each ``auvpf compare``'s ``<scenario>_metrics*.json`` of the chosen checkpoints,
the shipped controllers and the PIDs: one evaluation per round or row, their controllers
merged; ../compact.py), ``robustness_runs.csv.gz`` (each ``auvpf robustness``
``robustness_<val|test>*_runs.csv``, pooled the same way) and ablation row E's runs
(``../ablation/``). Each aggregate is computed from the rows as ``auvpf compare`` does.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _compact():
    """docs/results/compact.py (the packed runs), loaded by its path."""
    spec = importlib.util.spec_from_file_location("compact", HERE.parent / "compact.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


compact = _compact()
SCENARIOS = ("suite_val", "suite_test", "paper")
ROWS = {
    "E": "ablation row E: the recipe at 400 k",
    "L": "E + ILOS + no v, w + mirror + disturbances and surface",
    "M": "L + residual on the PID (±0.3)",
    "N": "E + residual on the PID (±0.3)",
    "O": "M under DDPG",
    "P": "M with the smoothing penalty's size on the correction",
    "Q": "O + the next-leg preview + the path error in the reward",
    "R": "Q with the path-error weight tripled (c_path = 3)",
    "S": "R with the angle terms off (the path distance as the reward)",
    "T": "O with the discount 0.998 (a 50 s horizon)",
    "U": "T with the discount 0.999 (a 100 s horizon)",
    "W": "S with the discount 0.998 (the preview and path reward, 50 s)",
    "V": "M with the discount 0.998 (row T under TD3)",
    "X": "T with residual_surge = 1.0 (±5 N on τ_u)",
    "Y": "X with the speed term k3 = 3 (30)",
    "Z": "T with pid-slow's speed schedule for turns",
    "AA": "Z with P's smoothing penalty on the correction",
    "AAP": "AA with switching by passing (shipped as ddpg-residual)",
    "td3": "shipped td3 (the recipe, 1.0 M steps)",
    "ddpg": "shipped ddpg (the recipe)",
    "pid": "LOS + PID",
    "pid-ilos": "ILOS + PID",
    "AB": "AA under TD3",
    "ABP": "AB with switching by passing",
    "pid-slow": "LOS + PID slowing for turns (f 0.5, χ_0 1 rad, D 20 m), switching by passing",
    "pid-slow-sphere": "pid-slow under the sphere rule alone (as in rounds 7-8)",
}

#: the table's metrics and their formats
KEYS = (("path_error_rms_m", ".3g"), ("straight_leg_median_error_m", ".3f"),
        ("chattering_index", ".3f"))  # fmt: skip

#: artefacts written before a controller's name changed: file-name tag -> {old: new}.
#: ``pid-slow`` switched by the sphere rule until round 8 and is ``pid-slow-sphere`` now.
RENAMED = {"pidslow": {"pid-slow": "pid-slow-sphere"}}


def _renames(name: str) -> dict[str, str]:
    """The renames of the evaluation ``name`` (``suite_val_metrics_pidslow``,
    ``robustness_val_pidslow_runs``)."""
    tag = name.removesuffix("_runs").rsplit("_", 1)[-1]
    return RENAMED.get(tag, {})


def _load(name: str, evals: dict, ablation: dict) -> dict:
    out: dict = {}
    if f"{name}_metrics_ABCDE" in ablation:
        out["E"] = ablation[f"{name}_metrics_ABCDE"]["controllers"]["E"]
    for source in sorted(s for s in evals if s.startswith(f"{name}_metrics")):
        ren = _renames(source)
        for key, entry in evals[source]["controllers"].items():
            out[ren.get(key, key)] = entry
    return out


def _cell(entry: dict, key: str, fmt: str) -> str:
    agg = entry.get("aggregate")
    if agg is None:  # one run
        runs = list(entry["runs"].values())
        vals = [r[key] for r in runs if r.get(key) is not None]
        return f"{sum(vals) / len(vals):{fmt}}" if vals else "–"
    if key not in agg:
        return "–"
    m = agg[key]
    lo, hi = m["ci95"]
    return f"{m['mean']:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _done(entry: dict) -> str:
    agg = entry.get("aggregate")
    if agg is None:
        runs = list(entry["runs"].values())
        return f"{sum(bool(r['completed']) for r in runs)}/{len(runs)}"
    return f"{round(agg['completed']['mean'] * agg['runs'])}/{agg['runs']}"


def table() -> str:
    """Write ``table.md`` from the committed runs; returns its text."""
    text = render()
    (HERE / "table.md").write_text(text)
    return text


def render() -> str:
    """The text of ``table.md`` from the committed runs (nothing written)."""
    keys = ("completed", *(k for k, _ in KEYS))
    evals = compact.load_evaluations(HERE, keys)
    ablation = compact.load_evaluations(HERE.parent / "ablation", keys)
    metrics = {n: _load(n, evals, ablation) for n in SCENARIOS}
    head = "completed | 3D RMS [m] | straight-leg median [m] | chattering [1/s]"
    lines = ["| controller | | " + " | ".join(f"{s}: {head}" for s in SCENARIOS) + " |",
             "|---|---|" + "---|" * (4 * len(SCENARIOS))]  # fmt: skip
    for row, label in ROWS.items():
        if row not in metrics["suite_test"]:
            continue
        cells = [row, label]
        for s in SCENARIOS:
            entry = metrics[s].get(row)
            if entry is None:
                cells += ["–"] * 4
                continue
            cells.append(_done(entry))
            cells += [_cell(entry, k, f) for k, f in KEYS]
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    robustness = compact.load_robustness(HERE)
    for name, title in (("val", "suite:val (10 paths), validation"),
                        ("test", "suite:test (10 paths), reported")):  # fmt: skip
        files = {s: rows for s, rows in sorted(robustness.items())
                 if s.startswith(f"robustness_{name}") and s.endswith("_runs")}  # fmt: skip
        text += _robustness(files, title)
    return text


def _robustness(files: dict[str, list[dict[str, str]]], title: str) -> str:
    """Pooled rows of an ``auvpf robustness`` runs.csv; ``L-s0``, ``L-s1``, … pool as ``L``."""
    import math
    import re

    import numpy as np

    from auvpf.evaluation.stats import bootstrap_ci

    if not files:
        return ""
    # the same run of the same controller in two files (a controller run again beside
    # another) counts once, the later file's
    by_run: dict[tuple[str, float, str], dict[tuple[str, str, str], dict[str, str]]] = {}
    for source, rows in files.items():
        ren = _renames(source)
        for r in rows:
            ctrl = ren.get(r["controller"], r["controller"])
            name = re.sub(r"-s[0-9]+$", "", ctrl)
            key = (r["sweep"], float(r["level"]), name)
            by_run.setdefault(key, {})[(ctrl, r["scenario"], r["run"])] = r
    groups = {k: list(v.values()) for k, v in by_run.items()}
    out = [f"\n**Disturbed, {title}**\n",
           "| sweep | level | controller | completed | 3D RMS mean [95 % CI] (m) "
           "| straight-leg median (m) | surfaced |",
           "|---|---:|---|---:|---|---:|---:|"]  # fmt: skip
    for (sweep, level, name), runs in sorted(groups.items()):
        done = sum(r["completed"] == "True" for r in runs)
        rms = np.array([float(r["path_error_rms_m"]) for r in runs])
        rms = rms[np.isfinite(rms)]
        lo, hi = bootstrap_ci(rms, np.mean)
        sl = [float(r["straight_leg_median_error_m"]) for r in runs]
        sl = [v for v in sl if math.isfinite(v)]
        med = f"{np.median(sl):.3f}" if sl else "–"
        surf = sum(r["ended"] == "surfaced" for r in runs)
        out.append(f"| {sweep} | {level:g} | {name} | {done}/{len(runs)} | {rms.mean():.3g} "
                   f"[{lo:.3g}, {hi:.3g}] | {med} | {surf} |")  # fmt: skip
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(table(), end="")
