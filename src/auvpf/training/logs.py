"""Per-seed episode log (CSV), TensorBoard events and policy export of a run folder."""

from __future__ import annotations

import csv
import io
import os
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.storage import atomic_write, crash, fault_point

__all__ = [
    "CSV_COLUMNS",
    "EpisodeLog",
    "LogError",
    "actor_layers",
    "check_part_rows",
    "export_policy",
    "policy_metadata",
    "read_episode_rows",
]

#: columns of episodes.csv, in order (the evaluation code reads this file for Fig. 6)
CSV_COLUMNS = (
    "part",
    "episode",
    "global_step",
    "reward",
    "reward_avg",
    "length",
    "success",
    "critic_loss",
    "actor_loss",
    "steps_per_s",
    "wall_time_s",
)
#: reward_avg is the moving average over this many episodes of the same part (Fig. 6)
AVG_WINDOW = 10


class LogError(ValueError):
    """An ``episodes.csv`` that cannot be continued (foreign header, a corrupt row)."""


def _parse_row(fields: list[str]) -> dict[str, str] | None:
    """The row as ``{column: text}`` if it is complete and every value parses, else None."""
    if len(fields) != len(CSV_COLUMNS):
        return None
    row = dict(zip(CSV_COLUMNS, fields, strict=True))
    try:
        for c in ("part", "episode", "global_step", "length", "success"):
            int(row[c])
        for c in CSV_COLUMNS[3:]:
            float(row[c])
    except ValueError:
        return None
    return row


def read_episode_rows(path: Path) -> tuple[list[dict[str, str]], str | None]:
    """The rows of an ``episodes.csv``, and a note if a partial last row was dropped.

    A last row that is incomplete (a kill in the middle of writing it: no line end,
    too few fields or a cut number) is dropped; it lies after the last checkpoint,
    so the resumed run writes it again. Any other bad row is a :class:`LogError`
    naming the file and the line.
    """
    text = path.read_bytes().decode("utf-8", errors="replace")
    lines = text.splitlines(keepends=True)
    if not lines:
        return [], None
    header = next(csv.reader([lines[0]]))
    if tuple(header) != CSV_COLUMNS:
        raise LogError(f"{path}: line 1 is not the header {','.join(CSV_COLUMNS)!r}")
    rows: list[dict[str, str]] = []
    note = None
    for i, line in enumerate(lines[1:], start=2):
        last = i == len(lines)
        fields = next(csv.reader([line]), [])
        row = _parse_row(fields) if line.endswith("\n") else None
        if row is None:
            if last:
                note = f"{path}: dropped the partial last row (line {i}) of an interrupted write"
                break
            raise LogError(f"{path}: line {i} is not a complete row: {line.strip()!r}")
        rows.append(row)
    return rows, note


def check_part_rows(path: Path, counts: dict[int, int]) -> None:
    """Refuse (:class:`LogError`, one line) an ``episodes.csv`` whose rows of a part are
    not as many as that part's checkpoint counts (``counts``: part -> episodes).

    A resume continues the log of every part, not only the current one: a log cut or
    deleted after an earlier part finished would otherwise lose that part's rows.
    """
    rows = read_episode_rows(path)[0] if path.is_file() else []
    for part, n in sorted(counts.items()):
        have = sum(1 for r in rows if int(r["part"]) == part)
        if have != n:
            what = "is missing" if not path.is_file() else f"holds {have} episodes of part {part}"
            raise LogError(
                f"{path}: {what}, but the part {part} checkpoint counts {n}; the log lost "
                "or gained rows (it is made durable before every checkpoint, so it was edited "
                "or damaged)"
            )


def _row_text(values: list[Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf).writerow(values)
    return buf.getvalue()


class EpisodeLog:
    """Appends episode rows to ``episodes.csv`` (and TensorBoard) for one seed.

    On resume, rows written after the checkpoint (``global_step`` beyond it) and a
    partial last row are dropped, and the moving-average window is rebuilt from the
    rows kept. The file is rewritten atomically; :meth:`sync` makes every row
    written so far durable (the trainer calls it before each checkpoint, so the
    rows up to a checkpoint are never lost).
    """

    def __init__(
        self,
        folder: Path,
        part: int,
        resume_step: int | None = None,
        tensorboard: bool = True,
        window: list[float] | None = None,
        episodes: int | None = None,
        note: Any = None,
    ):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / "episodes.csv"
        self.part = part
        self.window: deque[float] = deque(maxlen=AVG_WINDOW)
        self.episode = 0
        rows, dropped = read_episode_rows(self.path) if self.path.is_file() else ([], None)
        if dropped and note is not None:
            note(dropped)
        if resume_step is not None:
            rows = [r for r in rows if int(r["global_step"]) <= resume_step]
        elif rows:
            rows = [r for r in rows if int(r["part"]) < part]
        mine = [r for r in rows if int(r["part"]) == part]
        if episodes is not None and len(mine) != episodes:
            raise LogError(
                f"{self.path}: holds {len(mine)} episodes of part {part} up to global step "
                f"{resume_step}, but the checkpoint counts {episodes}; the log lost rows "
                "(it is made durable before every checkpoint, so it was edited or damaged)"
            )
        text = _row_text(list(CSV_COLUMNS)) + "".join(
            _row_text([r[c] for c in CSV_COLUMNS]) for r in rows
        )
        atomic_write(self.path, text)
        for r in mine:
            self.window.append(float(r["reward"]))
            self.episode = int(r["episode"])
        if window is not None:  # full precision, from the checkpoint
            self.window = deque(window, maxlen=AVG_WINDOW)
        self._fh = open(self.path, "a", newline="")
        self._tb = None
        if tensorboard:
            try:
                from tensorboardX import SummaryWriter
            except ImportError:
                self._tb = None
            else:
                self._tb = SummaryWriter(str(self.folder / "tb"), purge_step=resume_step)

    @property
    def reward_avg(self) -> float:
        return float(np.mean(self.window)) if self.window else float("nan")

    def add(
        self,
        global_step: int,
        reward: float,
        length: int,
        success: bool,
        critic_loss: float,
        actor_loss: float,
        steps_per_s: float,
        wall: float,
    ) -> None:
        """Log one finished episode."""
        self.episode += 1
        self.window.append(reward)
        row = [
            self.part,
            self.episode,
            global_step,
            f"{reward:.6g}",
            f"{self.reward_avg:.6g}",
            length,
            int(success),
            f"{critic_loss:.6g}",
            f"{actor_loss:.6g}",
            f"{steps_per_s:.1f}",
            f"{wall:.2f}",
        ]
        text = _row_text(row)
        if fault_point("log-row"):  # a kill in the middle of the row
            self._fh.write(text[: len(text) // 2])
            self._fh.flush()
            crash()
        self._fh.write(text)
        if self._tb is not None:
            for name, value in (
                ("reward", reward),
                ("reward_avg", self.reward_avg),
                ("length", length),
                ("success", float(success)),
                ("critic_loss", critic_loss),
                ("actor_loss", actor_loss),
                ("steps_per_s", steps_per_s),
            ):
                if np.isnan(value):
                    continue  # no update yet (warm-up) or no actor update this episode
                self._tb.add_scalar(f"part{self.part}/{name}", value, global_step)

    def scalars(self, values: dict[str, Any], global_step: int) -> None:
        """TensorBoard scalars ``part<N>/<name>`` at ``global_step`` (None/NaN skipped)."""
        if self._tb is None:
            return
        for name, value in values.items():
            if value is None or not np.isfinite(value):
                continue
            self._tb.add_scalar(f"part{self.part}/{name}", float(value), global_step)

    def flush(self) -> None:
        self._fh.flush()
        if self._tb is not None:
            self._tb.flush()

    def sync(self) -> None:
        """Flush and ``fsync``: every row written so far survives a crash."""
        self.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()
        if self._tb is not None:
            self._tb.close()


def actor_layers(actor_params: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """(kernel, bias) of each layer of :class:`~auvpf.agents.networks.Actor` parameters
    (:func:`auvpf.agents.networks.actor_layers`)."""
    from auvpf.agents.networks import actor_layers as layers

    return layers(actor_params)


def policy_metadata(
    algo: str, backend: str, core: Any, task_kind: str, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The JSON metadata of an exported policy (see :mod:`auvpf.control.policy`)."""
    import dataclasses

    from auvpf import __version__

    cfg = core.config
    return {
        "algorithm": algo,
        "backend": backend,
        "package": "auvpf",
        "package_version": __version__,
        "observation": cfg.observation,
        "obs_names": list(core.obs_names),
        "obs_max": dataclasses.asdict(cfg.obs_max),
        "action_names": ["tau_u", "tau_q", "tau_r"],
        "action_limits": {
            "tau_min": list(core.vehicle.tau_min),
            "tau_max": list(core.vehicle.tau_max),
        },
        "task": {"kind": task_kind, "config": cfg.to_dict()},
        **(extra or {}),
    }


def export_policy(stem: str | Path, layers: Any, meta: dict[str, Any]) -> Path:
    """:func:`auvpf.control.policy.save_policy` with the run's fault points; returns the
    ``.json`` path.

    Both files are written by :func:`auvpf.storage.atomic_write` (``fsync``'ed and
    renamed into place, weights first; the folder is ``fsync``'ed after each). A kill in
    between leaves a ``.json`` whose checksum does not match the new weights, which
    :func:`~auvpf.control.policy.load_policy` refuses and ``--resume`` rewrites; a kill
    during a write leaves a ``<file>.tmp`` that ``--resume`` removes. Fault points:
    ``policy-npz-write``, ``policy-npz-commit``, ``policy-json-write``, ``policy-json-commit``.
    """
    from auvpf.control.policy import save_policy

    return save_policy(stem, layers, meta, fault="policy")
