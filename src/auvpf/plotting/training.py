"""Fig. 6: episode rewards and their moving average per training part.

A training run folder holds ``episodes.csv`` (columns ``part, episode,
reward``, …) or, for several seeds, ``seed_<n>/episodes.csv``. Each run
folder given is one curve (one colour); with several seeds the line is the
mean over seeds of the moving average and the band spans the seeds' minimum
to maximum. With one seed the raw episode rewards are drawn faintly behind
the moving average, as in the paper.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.plotting.figures import STYLE, WIDTH, save_figure

__all__ = [
    "load_training_run",
    "moving_average",
    "plot_training",
    "read_episodes",
    "save_training_figure",
]

REQUIRED = ("part", "episode", "reward")


def moving_average(x: Any, window: int) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start)."""
    a = np.asarray(x, dtype=float)
    if window < 1:
        raise ValueError(f"moving-average window must be >= 1, got {window}")
    c = np.concatenate([[0.0], np.cumsum(a)])
    idx = np.arange(1, a.size + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def read_episodes(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Read one ``episodes.csv``: ``{part: {"episode": ..., "reward": ...}}`` in file order.

    Raises
    ------
    FileNotFoundError, ValueError
        For a missing file, a missing column or a non-numeric value (with the row).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        fields = reader.fieldnames or []
        missing = [c for c in REQUIRED if c not in fields]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
        parts: dict[str, dict[str, list[float]]] = {}
        for i, row in enumerate(reader, start=2):
            try:
                ep, rew = float(row["episode"]), float(row["reward"])
            except (TypeError, ValueError):
                raise ValueError(f"{path}: row {i} has a non-numeric episode or reward") from None
            d = parts.setdefault(str(row["part"]).strip(), {"episode": [], "reward": []})
            d["episode"].append(ep)
            d["reward"].append(rew)
    if not parts:
        raise ValueError(f"{path}: no episodes")
    return {p: {k: np.asarray(v) for k, v in d.items()} for p, d in parts.items()}


def load_training_run(folder: str | Path) -> list[dict[str, dict[str, np.ndarray]]]:
    """All seeds of a run folder: ``episodes.csv`` itself or every ``seed_*/episodes.csv``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"training run {folder}: no such folder")
    if (folder / "episodes.csv").is_file():
        return [read_episodes(folder / "episodes.csv")]
    seeds = sorted(folder.glob("seed_*/episodes.csv"))
    if not seeds:
        raise FileNotFoundError(f"training run {folder}: no episodes.csv nor seed_*/episodes.csv")
    return [read_episodes(p) for p in seeds]


def _part_title(part: str) -> str:
    names = {"1": "Part I", "2": "Part II", "i": "Part I", "ii": "Part II",
             "attitude": "Part I (attitude)", "path": "Part II (path)"}  # fmt: skip
    return names.get(part.lower(), f"Part {part}")


def plot_training(runs: Mapping[str, Sequence[dict[str, dict[str, np.ndarray]]]],
                  window: int = 20) -> Any:  # fmt: skip
    """Fig. 6 for ``{label: [seed tables]}`` (see :func:`load_training_run`).

    One panel per training part (in order of appearance); x is the episode
    number within the part's rows, y the episode reward.
    """
    import matplotlib as mpl
    from matplotlib.figure import Figure

    parts: list[str] = []
    for seeds in runs.values():
        for table in seeds:
            parts.extend(p for p in table if p not in parts)
    colors = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange")
    with mpl.rc_context(STYLE):
        fig = Figure(figsize=(WIDTH, 2.6), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, len(parts), squeeze=False)[0])
        for ax, part in zip(axes, parts, strict=True):
            for i, (label, seeds) in enumerate(runs.items()):
                c = colors[i % len(colors)]
                tabs = [t[part] for t in seeds if part in t]
                if not tabs:
                    continue
                n = min(len(t["reward"]) for t in tabs)
                ep = tabs[0]["episode"][:n]
                raw = np.stack([t["reward"][:n] for t in tabs])
                avg = np.stack([moving_average(r, window) for r in raw])
                if len(tabs) == 1:
                    ax.plot(ep, raw[0], color=c, alpha=0.3, lw=0.6, label=f"{label} episode reward")
                else:
                    ax.fill_between(ep, avg.min(0), avg.max(0), color=c, alpha=0.2, lw=0)
                ax.plot(ep, avg.mean(0), color=c,
                        label=f"{label} average ({window} ep.)" + (
                            f", {len(tabs)} seeds" if len(tabs) > 1 else ""))  # fmt: skip
            ax.set_title(_part_title(part))
            ax.set_xlabel("episode")
        axes[0].set_ylabel("episode reward")
        axes[0].legend(loc="lower right")
    return fig


def save_training_figure(runs: Mapping[str, Sequence[Any]], folder: str | Path,
                         window: int = 20) -> list[Path]:  # fmt: skip
    """Draw Fig. 6 and write ``fig6_training_rewards.png`` / ``.pdf`` into ``folder``."""
    return save_figure(plot_training(runs, window), folder, "fig6_training_rewards")
