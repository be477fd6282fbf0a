"""Fig. 6: episode rewards and their moving average per training part.

A training run folder holds ``episodes.csv`` (columns ``part, episode,
reward``, …) or, for several seeds, ``seed_<n>/episodes.csv``. Each run
folder given is one curve (one colour); with several seeds the line is the
mean over seeds of the moving average and the band spans the seeds' minimum
to maximum (seeds of unequal length: over the seeds that reached each
episode). With one seed the raw episode rewards are drawn faintly behind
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
    "load_validation_run",
    "moving_average",
    "plot_training",
    "plot_validation",
    "read_episodes",
    "read_validation",
    "save_training_figure",
    "save_validation_figure",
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
    try:
        return _read_episodes(path)
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None


def _read_episodes(path: Path) -> dict[str, dict[str, np.ndarray]]:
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
    """All seeds of a run folder: ``episodes.csv`` itself or every ``seed_*/episodes.csv``.

    ``folder`` may also be several folders joined by commas (the seeds of one
    configuration trained into separate run folders); their seeds are pooled.
    """
    if isinstance(folder, str) and "," in folder:
        return [t for f in folder.split(",") if f for t in load_training_run(f)]
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"training run {folder}: no such folder")
    if (folder / "episodes.csv").is_file():
        return [read_episodes(folder / "episodes.csv")]
    seeds = sorted(folder.glob("seed_*/episodes.csv"))
    if not seeds:
        raise FileNotFoundError(f"training run {folder}: no episodes.csv nor seed_*/episodes.csv")
    return [read_episodes(p) for p in seeds]


def _seed_stack(curves: Sequence[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Curves of unequal length as a ``(seeds, n)`` array padded with NaN, and the count per column.

    Seeds trained for fewer episodes (a shorter budget) end early; the mean
    and the band at each episode are over the seeds that reached it.
    """
    out = np.full((len(curves), n), np.nan)
    for i, c in enumerate(curves):
        out[i, : len(c)] = c[:n]
    return out, np.sum(np.isfinite(out), axis=0)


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
    from auvpf.plotting.colors import controller_colors

    colors = controller_colors(runs)
    with mpl.rc_context(STYLE):
        fig = Figure(figsize=(WIDTH, 3.0), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, len(parts), squeeze=False)[0])
        for ax, part in zip(axes, parts, strict=True):
            for label, seeds in runs.items():
                c = colors[label]
                tabs = [t[part] for t in seeds if part in t]
                if not tabs:
                    continue
                n = max(len(t["reward"]) for t in tabs)
                ep = next(t["episode"] for t in tabs if len(t["reward"]) == n)
                avg, count = _seed_stack([moving_average(t["reward"], window) for t in tabs], n)
                if len(tabs) == 1:
                    ax.plot(ep, tabs[0]["reward"], color=c, alpha=0.3, lw=0.6,
                            label=f"{label} episode reward")  # fmt: skip
                else:
                    band = count >= 2
                    lo = np.where(band, np.nanmin(avg, axis=0), np.nan)
                    hi = np.where(band, np.nanmax(avg, axis=0), np.nan)
                    ax.fill_between(ep, lo, hi, where=band, color=c, alpha=0.2, lw=0)
                seeds_text = f", {len(tabs)} seeds" if len(tabs) > 1 else ""
                if len(tabs) > 1 and count[-1] < len(tabs):
                    last_all = int(np.argmax(count < len(tabs))) - 1
                    seeds_text += f" to ep. {ep[last_all]:g}, {int(count[-1])} after"
                ax.plot(ep, np.nanmean(avg, axis=0), color=c,
                        label=f"{label} average ({window} ep.){seeds_text}")  # fmt: skip
            ax.set_title(_part_title(part))
            ax.set_xlabel("episode")
        axes[0].set_ylabel("episode reward")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=min(2, len(labels)))
    return fig


def save_training_figure(
    runs: Mapping[str, Sequence[Any]],
    folder: str | Path,
    window: int = 20,
    formats: Sequence[str] = ("png",),
) -> list[Path]:
    """Draw Fig. 6 and write ``fig6_training_rewards.<format>`` into ``folder``."""
    return save_figure(plot_training(runs, window), folder, "fig6_training_rewards",
                       formats=formats)  # fmt: skip


# ------------------------------------------------------- periodic validation curves
VALIDATION_REQUIRED = ("part", "global_step", "completion_rate", "path_error_rms_m")


def read_validation(path: str | Path) -> dict[str, np.ndarray]:
    """Read one ``part<N>/validation.csv`` (``auvpf.training.validation``) as columns:
    ``global_step``, ``completion_rate``, ``path_error_rms_m`` (NaN where empty), in order.

    Raises
    ------
    ValueError
        For a missing column or a non-numeric value (with the row).
    """
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in VALIDATION_REQUIRED if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
        cols: dict[str, list[float]] = {k: [] for k in VALIDATION_REQUIRED[1:]}
        for i, row in enumerate(reader, start=2):
            try:
                for k in cols:
                    cols[k].append(float(row[k]) if row[k] != "" else np.nan)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: row {i} has a non-numeric value") from None
    return {k: np.asarray(v) for k, v in cols.items()}


def load_validation_run(folder: str | Path) -> list[dict[str, np.ndarray]]:
    """The validation rows of every seed of a run folder (comma-joined folders pool their
    seeds, as :func:`load_training_run`); a seed without ``validation.csv`` gives none."""
    if isinstance(folder, str) and "," in folder:
        return [v for f in folder.split(",") if f for v in load_validation_run(f)]
    folder = Path(folder)
    seed_dirs = [folder] if (folder / "episodes.csv").is_file() else sorted(
        p.parent for p in folder.glob("seed_*/episodes.csv"))  # fmt: skip
    out = []
    for d in seed_dirs:
        files = sorted(d.glob("part*/validation.csv"))
        if files:
            tabs = [read_validation(f) for f in files]
            out.append({k: np.concatenate([t[k] for t in tabs]) for k in tabs[0]})
    return out


def plot_validation(runs: Mapping[str, Sequence[dict[str, np.ndarray]]]) -> Any:
    """Completion rate and mean 3D path-error RMS on the validation scenario against the
    training step: one colour per run, a thin line per seed and the seeds' mean bold."""
    import matplotlib.pyplot as plt

    from auvpf.plotting.colors import controller_colors

    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(WIDTH, 2.9), layout="constrained")
        colors = controller_colors(runs)
        for label, seeds in runs.items():
            c = colors[label]
            for key, ax, scale in (("completion_rate", axes[0], 100.0),
                                   ("path_error_rms_m", axes[1], 1.0)):  # fmt: skip
                for s in seeds:
                    ax.plot(s["global_step"] / 1e6, s[key] * scale, color=c, lw=0.6, alpha=0.45)
                steps = sorted({float(x) for s in seeds for x in s["global_step"]})
                mean = [np.nanmean([s[key][s["global_step"] == x][0] * scale for s in seeds
                                    if np.any(s["global_step"] == x)]) for x in steps]  # fmt: skip
                ax.plot(
                    np.asarray(steps) / 1e6,
                    mean,
                    color=c,
                    lw=1.6,
                    label=f"{label} ({len(seeds)} seed{'s' if len(seeds) != 1 else ''})",
                )
        axes[0].set_ylabel("validation paths completed [%]")
        axes[0].set_ylim(-3, 103)
        axes[1].set_ylabel("mean 3D path-error RMS [m]")
        axes[1].set_yscale("log")
        for ax in axes:
            ax.set_xlabel("environment steps [M]")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=min(3, len(labels)))
    return fig


def save_validation_figure(runs: Mapping[str, Sequence[Any]], folder: str | Path,
                           formats: Sequence[str] = ("png",)) -> list[Path]:  # fmt: skip
    """Draw the validation curves and write ``fig6_validation.<format>`` into ``folder``."""
    return save_figure(plot_validation(runs), folder, "fig6_validation", formats=formats)
