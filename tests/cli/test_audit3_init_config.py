"""Third audit, defect 4: ``--part 2 --init RUN`` refuses a Part I checkpoint trained
under other controller settings (its observation, Δt, filter, ...) than this run's, in
one line, before anything is written."""

from __future__ import annotations

import hashlib
import json

from auvpf.cli import main
from auvpf.training.checkpoint import CHECKPOINT_FORMAT
from auvpf.training.config import RunConfig, config_to_dict


def _part1_run(root, task: dict) -> None:
    """A run folder holding an intact Part I checkpoint recorded under ``task``."""
    cfg = config_to_dict(RunConfig())
    cfg["task"] = dict(task)
    folder = root / "part1"
    folder.mkdir(parents=True)
    blob = b"not read: the config is refused first"
    (folder / "checkpoint-100.npz").write_bytes(blob)
    meta = {"format": CHECKPOINT_FORMAT, "version": 1, "arrays": "checkpoint-100.npz",
            "sha256": hashlib.sha256(blob).hexdigest(), "global_step": 100, "part": 1,
            "part_done": True, "config": cfg}  # fmt: skip
    (folder / "checkpoint.json").write_text(json.dumps(meta))


def test_init_from_a_part1_under_another_observation_is_refused(tmp_path, capsys):
    a = tmp_path / "a"
    _part1_run(a, {"observation": "invariant"})
    out = tmp_path / "b"
    assert main(["train", "--part", "2", "--init", str(a), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("auvpf train: error:")]
    assert "was trained with task.observation = 'invariant', but this run has " in line
    assert "task.observation = 'paper'" in line
    assert not out.exists()


def test_init_from_a_part1_at_another_time_step_is_refused(tmp_path, capsys):
    a = tmp_path / "a"
    _part1_run(a, {"dt": 0.05})
    out = tmp_path / "b"
    assert main(["train", "--part", "2", "--init", str(a), "--out", str(out), "--quiet"]) == 2
    assert "task.dt = 0.05, but this run has task.dt = 0.1" in capsys.readouterr().err
    assert not out.exists()


def test_a_checkpoint_of_another_input_size_is_one_plain_line(tmp_path):
    import io

    import numpy as np
    import pytest

    from auvpf.training.checkpoint import CheckpointError, StoredCheckpoint, restore_checkpoint

    buf = io.BytesIO()
    np.savez(buf, **{"['kernel']": np.zeros((13, 4), np.float32)})
    ckpt = StoredCheckpoint(tmp_path / "checkpoint.json", {"arrays": "c.npz"}, buf.getvalue())
    with pytest.raises(CheckpointError) as exc:
        restore_checkpoint(ckpt, {"kernel": np.zeros((10, 4), np.float32)})
    msg = str(exc.value)
    assert "\n" not in msg
    assert "its array ['kernel'] is 13x4 float32, where this run's config makes 10x4" in msg
