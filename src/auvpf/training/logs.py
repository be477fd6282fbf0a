"""Per-seed episode log (CSV), TensorBoard events and policy export of a run folder."""

from __future__ import annotations

import csv
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CSV_COLUMNS", "EpisodeLog", "actor_layers", "policy_metadata"]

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


class EpisodeLog:
    """Appends episode rows to ``episodes.csv`` (and TensorBoard) for one seed.

    On resume, rows written after the checkpoint (``global_step`` beyond it) are
    dropped and the moving-average window is rebuilt from the rows kept.
    """

    def __init__(
        self,
        folder: Path,
        part: int,
        resume_step: int | None = None,
        tensorboard: bool = True,
        window: list[float] | None = None,
    ):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / "episodes.csv"
        self.part = part
        self.window: deque[float] = deque(maxlen=AVG_WINDOW)
        self.episode = 0
        rows = self._read() if self.path.is_file() else []
        if resume_step is not None:
            rows = [r for r in rows if int(r["global_step"]) <= resume_step]
        elif rows:
            rows = [r for r in rows if int(r["part"]) < part]
        with open(self.path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for r in rows:
                w.writerow([r[c] for c in CSV_COLUMNS])
        for r in rows:
            if int(r["part"]) == part:
                self.window.append(float(r["reward"]))
                self.episode = int(r["episode"])
        if window is not None:  # full precision, from the checkpoint
            self.window = deque(window, maxlen=AVG_WINDOW)
        self._fh = open(self.path, "a", newline="")
        self._csv = csv.writer(self._fh)
        self._tb = None
        if tensorboard:
            try:
                from tensorboardX import SummaryWriter
            except ImportError:
                self._tb = None
            else:
                self._tb = SummaryWriter(str(self.folder / "tb"), purge_step=resume_step)

    def _read(self) -> list[dict[str, str]]:
        with open(self.path, newline="") as fh:
            return list(csv.DictReader(fh))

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
        self._csv.writerow(row)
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

    def flush(self) -> None:
        self._fh.flush()
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        self._fh.close()
        if self._tb is not None:
            self._tb.close()


def actor_layers(actor_params: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """(kernel, bias) of each Dense layer of a flax :class:`~auvpf.agents.networks.Actor`."""
    p = actor_params["params"]
    names = sorted(p, key=lambda n: int(n.split("_")[-1]))
    return [(np.asarray(p[n]["kernel"]), np.asarray(p[n]["bias"])) for n in names]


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
