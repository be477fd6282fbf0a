"""Periodic validation inside training: the actor scored on a path suite as it learns.

With ``train.validate_every = N`` (environment steps), a path-following part
scores the current deterministic actor of every seed on
``train.validate_scenario`` (default ``suite:val``, the 50 validation paths)
with the rollout engine (:func:`auvpf.evaluation.score_policies`): at the chunk
that crosses each multiple of N, and once more at the end of the part. Each
score is a row of ``part<N>/validation.csv`` and a TensorBoard scalar
(``part<N>/val_*``), and the best actor so far, by the rule ``auvpf ship``
uses (higher completion rate, then lower mean path-error RMS;
:func:`score_key`, which ``auvpf ship`` ranks by too), is exported as
``part<N>/policy_best.{npz,json}`` (exported before its row is written).

The rows are a separate file, not columns of ``episodes.csv``: an episode row
is written for every episode and read by Fig. 6 and ``--resume``; a validation
row is written every N steps. On ``--resume`` the rows after the checkpoint are
dropped and written again by the resumed run (training and validation are
deterministic, so they come out the same).
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any

from auvpf.storage import atomic_write, crash, fault_point

__all__ = [
    "VAL_COLUMNS",
    "ValidationLog",
    "score_key",
    "summary_row",
    "validation_scenario",
    "validation_score_key",
]

#: columns of validation.csv, in order
VAL_COLUMNS = (
    "part",
    "global_step",
    "episode",
    "scenario",
    "runs",
    "completed",
    "completion_rate",
    "path_error_rms_m",
    "path_error_rms_median_m",
    "chattering_index",
    "caps_smoothness",
    "validation_s",
)


def score_key(score: dict[str, float]) -> tuple[float, float]:
    """Validation score as a sort key (smaller is better): completion rate, then mean RMS.

    The rule ``auvpf ship`` chooses by (:mod:`auvpf.training.ship` re-exports it) and
    the best-so-far actor of periodic validation is kept by.
    """
    return (-float(score["completion_rate"]), float(score["path_error_rms_m"]))


def validation_score_key(row: dict[str, Any]) -> tuple[float, float]:
    """:func:`score_key` of a row (written or not): smaller is better, completion rate
    (descending), then mean path-error RMS; a row without a finite RMS ranks last among
    its completion rate."""
    rms = float(row["path_error_rms_m"]) if row["path_error_rms_m"] not in ("", None) else math.inf
    return score_key({"completion_rate": row["completion_rate"],
                      "path_error_rms_m": rms if math.isfinite(rms) else math.inf})  # fmt: skip


def validation_scenario(train: Any) -> Any:
    """The scenario a run's periodic validation scores on (``train`` its TrainConfig).

    Raises ValueError naming ``train.validate_scenario`` when it cannot be built.
    """
    from auvpf.evaluation.scenarios import make_scenario

    try:
        vehicle = None if train.vehicle == "remus100" else train.vehicle
        return make_scenario(train.validate_scenario, seeds=train.validate_seeds or None,
                             max_time_s=train.validate_max_time_s, vehicle=vehicle)  # fmt: skip
    except (FileNotFoundError, ValueError) as exc:
        raise ValueError(f"train.validate_scenario = {train.validate_scenario!r}: {exc}") from None


def _text(values: list[Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf).writerow(values)
    return buf.getvalue()


def _fmt(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return f"{x:.6g}" if math.isfinite(x) else ""
    return str(x)


class ValidationLog:
    """``part<N>/validation.csv`` of one seed, and its best row so far.

    Parameters
    ----------
    folder : Path
        The part's folder (``<seed folder>/part<N>``).
    part : int
        The part number.
    resume_step : int, optional
        On ``--resume``, the checkpoint's global step: later rows are dropped.
    """

    def __init__(self, folder: Path, part: int, resume_step: int | None = None):
        self.folder = Path(folder)
        self.path = self.folder / "validation.csv"
        self.part = part
        rows: list[dict[str, str]] = []
        if self.path.is_file():
            rows = self._read()
            if resume_step is None:
                rows = []  # a fresh start of the part: its old rows are not its own
            else:
                rows = [r for r in rows if int(r["global_step"]) <= resume_step]
        self.rows = rows
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, _text(list(VAL_COLUMNS)) + "".join(
            _text([r[c] for c in VAL_COLUMNS]) for r in rows))  # fmt: skip
        self.best = min(rows, key=validation_score_key) if rows else None

    def _read(self) -> list[dict[str, str]]:
        text = self.path.read_bytes().decode("utf-8", errors="replace")
        lines = text.splitlines(keepends=True)
        if not lines:
            return []
        if tuple(next(csv.reader([lines[0]]))) != VAL_COLUMNS:
            raise ValueError(f"{self.path}: line 1 is not the header {','.join(VAL_COLUMNS)!r}")
        out = []
        for i, line in enumerate(lines[1:], start=2):
            fields = next(csv.reader([line]), [])
            if not line.endswith("\n") or len(fields) != len(VAL_COLUMNS):
                if i == len(lines):
                    break  # the partial last row of an interrupted write
                raise ValueError(f"{self.path}: line {i} is not a complete row")
            out.append(dict(zip(VAL_COLUMNS, fields, strict=True)))
        return out

    def done_at(self, global_step: int) -> bool:
        """Whether a row for this global step exists (the part's end after a resume)."""
        return any(int(r["global_step"]) == global_step for r in self.rows)

    def is_better(self, row: dict[str, Any]) -> bool:
        """Whether ``row`` beats the best row so far (ties keep the earlier one); compared as
        written (6 significant digits), so a resumed run decides as the first one did."""
        text = {c: _fmt(row.get(c)) for c in VAL_COLUMNS}
        return self.best is None or validation_score_key(text) < validation_score_key(self.best)

    def add(self, row: dict[str, Any]) -> None:
        """Append one row (durably) and update the best."""
        better = self.is_better(row)
        text = {c: _fmt(row.get(c)) for c in VAL_COLUMNS}
        if fault_point("validation-row"):  # a kill after the best policy, before its row
            crash()
        with open(self.path, "a", newline="") as fh:
            fh.write(_text([text[c] for c in VAL_COLUMNS]))
            fh.flush()
            os.fsync(fh.fileno())
        self.rows.append(text)
        if better:
            self.best = text


def summary_row(
    part: int, global_step: int, episode: int, score: dict[str, Any], seconds: float
) -> dict[str, Any]:
    """A validation.csv row from one :func:`~auvpf.evaluation.score_policies` summary."""
    import numpy as np

    rms = [r["path_error_rms_m"] for r in score["per_run"].values()]
    rms = [float(x) for x in rms if x is not None and math.isfinite(float(x))]
    return {
        "part": part,
        "global_step": global_step,
        "episode": episode,
        "scenario": score["scenario"],
        "runs": score["runs"],
        "completed": score["completed"],
        "completion_rate": float(score["completion_rate"]),
        "path_error_rms_m": score.get("path_error_rms_m"),
        "path_error_rms_median_m": float(np.median(rms)) if rms else None,
        "chattering_index": score.get("chattering_index"),
        "caps_smoothness": score.get("caps_smoothness"),
        "validation_s": float(seconds),
    }
