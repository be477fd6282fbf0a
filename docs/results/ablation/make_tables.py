"""The ablation's checkpoint choice, comparisons and table (docs/results/ablation/README.md).

::

    python docs/results/ablation/make_tables.py choose  RUNS RECIPE_RUNS  # chosen.json
    python docs/results/ablation/make_tables.py compare OUT ABCDE --pid  # auvpf compare
    python docs/results/ablation/make_tables.py compare OUT FG           # (4 scenarios)
    python docs/results/ablation/make_tables.py table         # table.md (and stdout)
    python docs/results/ablation/make_tables.py copy    RUNS  # the runs' logs into git

``RUNS`` holds the ablation's run folders ``<row>-s<seed>`` (``auvpf train ... --out
RUNS/a-s0``); ``RECIPE_RUNS`` the recipe's 1.0 M runs ``td3-s<seed>`` (row E, whose
snapshots at 300 k and 400 k steps are the row's checkpoints).

The choice reads only the in-run validation on ``suite:val`` (``part2/validation.csv``)
and uses ``auvpf ship``'s ranking (``auvpf.training.ship.score_key``); the test
scenarios are scored afterwards and never read by it.

``compare`` and ``copy`` keep the study compact (../compact.py): each evaluation's
per-run rows go into ``runs.csv.gz`` and ``evaluations.json``, each run's
``episodes.csv``, ``part2/validation.csv``, ``config.json``, ``run.json`` and
``command.txt`` into ``training.csv.gz``, ``validation.csv.gz`` and ``training.json``;
``table`` reads them, row E's validation from ``../recipe/validation.csv.gz``.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _compact():
    """docs/results/compact.py (the packed runs), loaded by its path."""
    spec = importlib.util.spec_from_file_location("compact", HERE.parent / "compact.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


compact = _compact()
ROWS = {
    "A": "paper",
    "B": "+ paths in every direction",
    "C": "+ heading-invariant observation",
    "D": "+ applied torques in the observation",
    "E": "+ CAPS (the recipe)",
    "F": "E + domain randomisation",
    "G": "E, CAPS x4",
    "H": "E, smoothing reward x10",
}
SEEDS = (0, 1, 2)
BUDGET = 400_000
SCENARIOS = {  # name -> (auvpf compare scenario arguments)
    "suite_val": ["--scenario", "suite:val", "--seeds", "50"],
    "suite_test": ["--scenario", "suite:test", "--seeds", "100"],
    "part2": ["--scenario", "part2", "--seeds", "100"],
    "paper": ["--scenario", "paper"],
}


def _validation_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return [r for r in csv.DictReader(fh) if int(r["global_step"]) <= BUDGET]


def _packed_validation_rows(study: Path, run: str) -> list[dict[str, str]]:
    """The ``part2/validation.csv`` rows of the run ``run`` packed in ``study``."""
    header, rows = compact.read_csv_gz(study / compact.VALIDATION)
    out = [dict(zip(header[1:], r[1:], strict=True)) for r in rows if r[0] == run]
    if not out:
        raise ValueError(f"{study / compact.VALIDATION}: no rows of the run {run!r}")
    return [r for r in out if int(r["global_step"]) <= BUDGET]


def _best(rows: list[dict[str, str]]) -> dict[str, str]:
    from auvpf.training.ship import score_key

    def key(r: dict[str, str]) -> tuple[float, float]:
        score = {k: float(r[k]) for k in ("completion_rate", "path_error_rms_m")}
        return score_key(score)

    return min(rows, key=key)  # the first of equals: the earlier step


def choose(runs: Path, recipe: Path) -> None:
    chosen: dict[str, list[dict[str, object]]] = {}
    for row in ROWS:
        entries = []
        for seed in SEEDS:
            if row == "E":
                folder = recipe / f"td3-s{seed}"
                # the recipe's runs predate in-run validation: their rows were scored
                # from the snapshots afterwards (../recipe/validation_from_snapshots.py)
                rows = _packed_validation_rows(HERE.parent / "recipe", folder.name)
                best = _best(rows)
                step = int(best["global_step"])
                policy = folder / "part2" / "snapshots" / f"step_{step:09d}.npz"
            else:
                folder = runs / f"{row.lower()}-s{seed}"
                done = (folder / "run.json").is_file() and (
                    folder / "part2" / "policy.npz"
                ).is_file()
                if not done:
                    print(f"row {row} seed {seed}: {folder} has not finished; left out")
                    continue
                rows = _validation_rows(folder / "part2" / "validation.csv")
                best = _best(rows)
                step = int(best["global_step"])
                policy = folder / "part2" / "policy_best.npz"
            entries.append({
                "seed": seed,
                "step": step,
                "policy": str(policy),
                "val_completed": int(best["completed"]),
                "val_runs": int(best["runs"]),
                "val_path_error_rms_m": float(best["path_error_rms_m"]),
                "val_chattering_index": float(best["chattering_index"]),
                "validation": [{k: r[k] for k in ("global_step", "completed", "path_error_rms_m",
                                                  "chattering_index")} for r in rows],
            })  # fmt: skip
        if entries:
            chosen[row] = entries
    (HERE / "chosen.json").write_text(json.dumps(chosen, indent=1) + "\n")
    for row, entries in chosen.items():
        print(row, [(e["seed"], e["step"], e["val_completed"], round(e["val_path_error_rms_m"], 3))
                    for e in entries])  # fmt: skip


def compare(out: Path, rows: str, pid: bool) -> None:
    """``auvpf compare`` of the chosen checkpoints of ``rows`` (e.g. "ABCDE") on each scenario."""
    chosen = json.loads((HERE / "chosen.json").read_text())
    specs = [f"{r}={','.join(str(e['policy']) for e in chosen[r])}" for r in rows]
    if pid:
        specs.append("pid=pid")
    for name, scen in SCENARIOS.items():
        dest = out / f"cmp_{name}_{rows}"
        cmd = ["auvpf", "compare", *specs, *scen, "--out", str(dest), "--overwrite", "--no-figures"]
        print(" ".join([*cmd[:2], "<rows>", *cmd[2 + len(specs) :]]), flush=True)
        subprocess.run(cmd, check=True)
        compact.add_evaluations(HERE, {f"{name}_metrics_{rows}": dest / "metrics.json"})


def _metrics(name: str, evals: dict) -> dict:
    """Every row's entry on scenario ``name``, from each evaluation ``<name>_metrics_<rows>``."""
    out: dict = {}
    for source in sorted(s for s in evals if s.startswith(f"{name}_metrics_")):
        out.update(evals[source]["controllers"])
    return out


def _cell(agg: dict, key: str, fmt: str) -> str:
    m = agg[key]
    lo, hi = m["ci95"]
    return f"{m['mean']:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def table() -> str:
    """Write ``table.md`` from the committed runs; returns its text."""
    text = render()
    (HERE / "table.md").write_text(text)
    return text


def render() -> str:
    """The text of ``table.md`` from the committed runs and ``chosen.json`` (nothing written)."""
    chosen = json.loads((HERE / "chosen.json").read_text())
    heads = [f"{s}: completed | 3D RMS [m] | chattering [1/s]"
             for s in ("suite:val", "suite:test", "Part II")]  # fmt: skip
    lines = [
        "| row | | seeds | checkpoints (k steps) | " + " | ".join(heads)
        + " | paper path: completed, RMS [m], chattering |",
        "|---|---|---|---|" + "---|" * 9 + "---|",
    ]  # fmt: skip
    evals = compact.load_evaluations(HERE, ("completed", "path_error_rms_m", "chattering_index"))
    metrics = {n: _metrics(n, evals) for n in SCENARIOS}
    for row in [r for r in [*chosen, "pid"] if r in metrics["suite_test"]]:
        label = ROWS.get(row, "LOS + PID")
        if row in chosen:
            seeds = str(len(chosen[row]))
            steps = ", ".join(str(e["step"] // 1000) for e in chosen[row])
        else:
            seeds, steps = "–", "–"
        cells = [row if row != "pid" else "PID", label, seeds, steps]
        for n in ("suite_val", "suite_test", "part2"):
            agg = metrics[n][row]["aggregate"]
            done = round(agg["completed"]["mean"] * agg["runs"])
            cells += [f"{done}/{agg['runs']}", _cell(agg, "path_error_rms_m", ".3g"),
                      _cell(agg, "chattering_index", ".3f")]  # fmt: skip
        entry = metrics["paper"][row]  # one run (the PID) has no aggregate
        runs = list(entry["runs"].values())
        done = sum(bool(r["completed"]) for r in runs)
        rms = sum(r["path_error_rms_m"] for r in runs) / len(runs)
        chat = sum(r["chattering_index"] for r in runs) / len(runs)
        cells.append(f"{done}/{len(runs)}, {rms:.3g}, {chat:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def copy(runs: Path) -> None:
    """Each chosen run's logs, config and command lines (no checkpoints, policies or
    trajectories) into the study's packed training runs (../compact.py)."""
    chosen = json.loads((HERE / "chosen.json").read_text())
    # row E is the recipe's runs (../recipe/)
    folders = [runs / f"{row.lower()}-s{e['seed']}" for row, entries in chosen.items()
               if row != "E" for e in entries]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:  # the small files alone, as a run folder holds them
        small = []
        for src in folders:
            dst = Path(tmp) / src.name
            for rel in ("episodes.csv", "config.json", "command.txt", "run.json",
                        "part2/validation.csv"):  # fmt: skip
                if (src / rel).is_file():
                    (dst / rel).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src / rel, dst / rel)
            small.append(dst)
        compact.pack_training(HERE, small)


if __name__ == "__main__":
    what = sys.argv[1]
    if what == "choose":
        choose(Path(sys.argv[2]), Path(sys.argv[3]))
    elif what == "compare":  # compare OUT ROWS [--pid]
        compare(Path(sys.argv[2]), sys.argv[3], "--pid" in sys.argv[4:])
    elif what == "table":
        print(table(), end="")
    elif what == "copy":
        copy(Path(sys.argv[2]))
    else:
        raise SystemExit(f"unknown step {what!r}: choose, compare, table or copy")
