"""Wall-clock time to a quality bar: how soon does each trainer configuration reach it?

Each candidate (a shipped config plus ``--set`` overrides) trains with each seed in its
own ``auvpf train`` process pinned to one core (``taskset``), with periodic validation
of its actor on ``suite:val`` (``train.validate_every``; docs/agents.md). The bar
(issue 34): at least 49 of the 50 paths completed, mean 3D path-error RMS <= 1.0 m and
chattering <= 0.17 1/s. A seed's time to the bar is the trainer's wall clock (from the
start of Part I, compilation included, the validations' own time excluded) at its first
validation row that meets it. By default a seed is stopped once it meets the bar
(``--full`` trains to the end of its budget).

Writes ``<out>/time_to_quality.csv.gz`` (one row per validation: candidate, seed,
global step, wall clock, completed, RMS, chattering, whether it meets the bar), prints a
Markdown table (per candidate: median time over seeds, the spread, the seeds that never
reached it) and plots validation RMS against wall clock (``<out>/time_to_quality.png``).

Run by hand (not part of the tests)::

    python benchmarks/time_to_quality.py --candidates recipe n16 --seeds 0,1,2 \\
           --cores 0,1 --out runs/ttq
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: the quality bar: completed runs of suite:val's 50, mean RMS [m], chattering [1/s]
BAR = {"completed": 49, "rms_m": 1.0, "chattering": 0.17}

#: name -> (shipped config, --set overrides); "recipe" is today's trainer with the recipe
CANDIDATES: dict[str, tuple[str, list[str]]] = {
    "recipe": ("recipe", []),
    # 16 environments, one update per vector step (1/16 update per transition)
    "n16": ("recipe", ["train.num_envs=16", "train.validate_every=50000"]),
    # 16 environments, 4 updates per vector step (1/4 update per transition)
    "n16-u4": (
        "recipe",
        ["train.num_envs=16", "train.gradient_steps=4", "train.validate_every=50000"],
    ),
    # the same with FastTD3's per-environment noise and 3-step returns
    "n16-u4-fast": (
        "recipe",
        [
            "train.num_envs=16",
            "train.gradient_steps=4",
            "agent.exploration_noise=0.05",
            "agent.exploration_noise_max=0.4",
            "agent.n_step=3",
            "train.validate_every=50000",
        ],
    ),
    # the shipped candidate (src/auvpf/data/configs/fast.toml), validated as it learns
    "fast": ("fast", ["train.validate_every=50000"]),
    # SAC (agents/sac.py) with SAC's preset written out (the file gives no --algo), on the
    # n16-u4 collection; untuned
    "sac-n16-u4": (
        "recipe",
        [
            "agent.algo=sac",
            "agent.policy_delay=1",
            "agent.actor_lr=3e-4",
            "agent.critic_lr=3e-4",
            "agent.alpha_lr=3e-4",
            "agent.batch_size=256",
            "train.num_envs=16",
            "train.gradient_steps=4",
            "train.validate_every=50000",
        ],
    ),
    # PPO (agents/ppo.py) over 64 environments, 4,096 transitions a rollout; CAPS weights
    # scaled to its standardised advantages (about a tenth of the recipe's); untuned
    "ppo-n64": (
        "recipe",
        [
            "agent.algo=ppo",
            "agent.actor_lr=3e-4",
            "agent.critic_lr=3e-4",
            "agent.actor_hidden=[64, 64]",
            "agent.critic_hidden=[64, 64]",
            "agent.rollout_steps=64",
            "agent.n_epochs=10",
            "agent.n_minibatches=32",
            "agent.caps_temporal=0.15",
            "agent.caps_spatial=0.075",
            "train.num_envs=64",
            "train.chunk_steps=640",
            "train.validate_every=50000",
        ],
    ),
}
COLUMNS = ("candidate", "seed", "global_step", "wall_s", "completed", "runs", "rms_m",
           "chattering", "meets_bar")  # fmt: skip


def meets_bar(row: dict) -> bool:
    """Whether a validation row meets :data:`BAR`."""
    try:
        return (int(row["completed"]) >= BAR["completed"]
                and float(row["path_error_rms_m"]) <= BAR["rms_m"]
                and float(row["chattering_index"]) <= BAR["chattering"])  # fmt: skip
    except ValueError:  # an empty RMS: no run completed
        return False


def _read(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    text = path.read_text()
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a row being written
    return list(csv.DictReader(io.StringIO(text)))


def validation_rows(folder: Path) -> list[dict]:
    """The seed folder's Part II validation rows, each with ``wall_s``: the trainer's wall
    clock at its chunk (the last episode row at or before its step) less the time of the
    earlier validations."""
    vals = _read(folder / "part2" / "validation.csv")
    eps = _read(folder / "episodes.csv")
    out, spent = [], 0.0
    for v in vals:
        g = int(v["global_step"])
        walls = [float(e["wall_time_s"]) for e in eps if int(e["global_step"]) <= g]
        if not walls:
            continue
        out.append({**v, "wall_s": max(walls) - spent})
        spent += float(v["validation_s"])
    return out


def run_seed(name: str, seed: int, core: int, out: Path, full: bool, extra: list[str],
             max_wall_s: float) -> list[dict]:  # fmt: skip
    """Train one seed of one candidate on ``core``; its validation rows with the bar."""
    from auvpf.training.config import shipped_config

    cfg_name, sets = CANDIDATES[name]
    folder = out / name / f"seed_{seed}"
    cmd = ["taskset", "-c", str(core), sys.executable, "-m", "auvpf.cli", "train",
           "--config", str(shipped_config(cfg_name)), "--seed", str(seed), "--out", str(folder),
           "--quiet", "--set", "train.tensorboard=false"]  # fmt: skip
    for s in [*sets, *extra]:
        cmd += ["--set", s]
    env = dict(os.environ)  # the CLI sets its own XLA flags (auvpf.xla)
    log = open(out / f"{name}-seed{seed}.log", "w")  # closed below
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        while proc.poll() is None:
            time.sleep(5)
            rows = validation_rows(folder)
            if not full and any(meets_bar(r) for r in rows):
                break
            if time.perf_counter() - t0 > max_wall_s:
                break
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            proc.wait(60)
        log.close()
    return table_rows(name, seed, folder)


def table_rows(name: str, seed: int, folder: Path) -> list[dict]:
    """The rows of :data:`COLUMNS` of one trained seed folder."""
    return [
        {"candidate": name, "seed": seed, "global_step": int(r["global_step"]),
         "wall_s": round(float(r["wall_s"]), 1), "completed": int(r["completed"]),
         "runs": int(r["runs"]), "rms_m": r["path_error_rms_m"], "chattering":
         r["chattering_index"], "meets_bar": meets_bar(r)}
        for r in validation_rows(folder)
    ]  # fmt: skip


def summary(rows: list[dict], names: list[str], seeds: list[int] | None) -> str:
    """The Markdown table: per candidate, the time each seed first met the bar (``seeds``
    None: each candidate's seeds in ``rows``)."""
    lines = ["| candidate | seeds | time to bar per seed [s] | median [s] | spread [s] | never |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for name in names:
        times, never = {}, []
        mine = seeds if seeds is not None else sorted({r["seed"] for r in rows
                                                       if r["candidate"] == name})  # fmt: skip
        for s in mine:
            hit = [r for r in rows if r["candidate"] == name and r["seed"] == s and r["meets_bar"]]
            if hit:
                times[s] = min(float(r["wall_s"]) for r in hit)
            else:
                never.append(s)
        per = ", ".join(f"{s}: {t:.0f}" for s, t in times.items()) or "–"
        med = f"{statistics.median(times.values()):.0f}" if times else "–"
        spread = f"{min(times.values()):.0f}–{max(times.values()):.0f}" if times else "–"
        lines.append(f"| {name} | {len(mine)} | {per} | {med} | {spread} | "
                     f"{', '.join(map(str, never)) or '–'} |")  # fmt: skip
    return "\n".join(lines)


def plot(rows: list[dict], path: Path) -> None:
    """Validation RMS against wall clock, one line per candidate and seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    keys = sorted({(r["candidate"], r["seed"]) for r in rows})
    for name, seed in keys:
        rs = [r for r in rows if (r["candidate"], r["seed"]) == (name, seed) and r["rms_m"]]
        ax.plot([r["wall_s"] / 60 for r in rs], [float(r["rms_m"]) for r in rs], marker="o",
                ms=3, color=f"C{sorted({k[0] for k in keys}).index(name)}",
                label=name if seed == min(s for n, s in keys if n == name) else None)  # fmt: skip
    ax.axhline(BAR["rms_m"], color="k", lw=0.8, ls="--", label="bar (RMS)")
    ax.set(xlabel="wall clock [min] (one core)", ylabel="suite:val mean RMS [m]", yscale="log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--candidates", nargs="+", default=["recipe", "n16-u4-fast"],
                   choices=sorted(CANDIDATES))  # fmt: skip
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--cores", default="0,1", help="cores to pin runs to, one run per core")
    p.add_argument("--out", type=Path, default=Path("runs/ttq"))
    p.add_argument("--full", action="store_true", help="train to the end of each budget")
    p.add_argument("--max-wall-s", type=float, default=3600.0, help="stop a seed after this")
    p.add_argument("--set", action="append", default=[], help="an override for every run")
    p.add_argument(
        "--collect",
        nargs="+",
        type=Path,
        metavar="DIR",
        help="train nothing: tabulate the <candidate>/seed_<n> folders in DIRs",
    )
    a = p.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    cores = [int(c) for c in a.cores.split(",")]
    a.out.mkdir(parents=True, exist_ok=True)
    if a.collect:
        rows = []
        for d in a.collect:
            for folder in sorted(d.glob("*/seed_*")):
                rows += table_rows(folder.parent.name, int(folder.name[5:]), folder)
        return _write(rows, sorted({r["candidate"] for r in rows}), None, a.out)
    jobs = [(n, s) for n in a.candidates for s in seeds]
    rows: list[dict] = []
    from concurrent.futures import ThreadPoolExecutor

    free = list(cores)

    def one(job: tuple[str, int]) -> list[dict]:
        core = free.pop()
        try:
            return run_seed(job[0], job[1], core, a.out, a.full, a.set, a.max_wall_s)
        finally:
            free.append(core)

    with ThreadPoolExecutor(len(cores)) as pool:
        for got in pool.map(one, jobs):
            rows += got
    return _write(rows, a.candidates, seeds, a.out)


def _write(rows: list[dict], names: list[str], seeds: list[int] | None, out: Path) -> int:
    with gzip.open(out / "time_to_quality.csv.gz", "wt", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    print(summary(rows, names, seeds))
    if rows:
        plot(rows, out / "time_to_quality.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
