"""Third audit, defect 2: ``--resume`` refuses a ``config.json`` edited since the run's
checkpoints were written (each checkpoint records the config), in one line naming the
file, the field and both values; nothing of the run is changed."""

from __future__ import annotations

import json

import pytest

from auvpf.cli import main
from auvpf.training.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    check_recorded_config,
    config_difference,
)
from auvpf.training.config import RunConfig, config_from_dict, config_to_dict

TINY = [
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "agent.batch_size=16", "--set", "agent.buffer_size=1000",
    "--set", "train.learning_starts=100", "--set", "train.chunk_steps=100",
    "--set", "train.tensorboard=false", "--quiet",
]  # fmt: skip
BUDGET = ["--total-steps", "200", "--episodes", "100", "--max-steps", "100",
          "--set", "train.checkpoint_every=100", "--part", "1"]  # fmt: skip


def _normalize(data):
    return config_to_dict(config_from_dict(data, "recorded"))


def test_config_difference_names_the_first_differing_dotted_field():
    a = {"agent": {"gamma": 0.99, "tau": 0.005}, "task": {"guidance": "los"}}
    assert config_difference(a, json.loads(json.dumps(a))) is None
    b = {"agent": {"gamma": 0.99, "tau": 0.005}, "task": {"guidance": "ilos"}}
    assert config_difference(a, b) == ("task.guidance", "los", "ilos")
    assert config_difference(a, {**a, "task": {}}) == ("task.guidance", "los", None)


def test_a_checkpoint_written_under_another_config_refuses_the_resume(tmp_path):
    written = config_to_dict(RunConfig())
    meta = {"format": CHECKPOINT_FORMAT, "version": 1, "arrays": "x.npz", "sha256": "0",
            "global_step": 100, "part": 1, "config": written}  # fmt: skip
    (tmp_path / "part1").mkdir()
    (tmp_path / "part1" / "checkpoint.json").write_text(json.dumps(meta))
    check_recorded_config(tmp_path, written, _normalize, "r/config.json")  # the same: fine
    edited = json.loads(json.dumps(written))
    edited["agent"]["gamma"] = 0.5
    with pytest.raises(CheckpointError) as exc:
        check_recorded_config(tmp_path, edited, _normalize, "r/config.json")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("r/config.json: agent.gamma = 0.5 differs from agent.gamma = 0.99")
    assert str(tmp_path / "part1" / "checkpoint.json") in msg


@pytest.mark.slow  # trains a tiny one-part run (one compilation)
def test_resume_refuses_an_edited_config_json(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["train", "--out", str(out), *BUDGET, *TINY]) == 0
    assert main(["train", "--resume", str(out), "--quiet"]) == 0  # its own config: resumed
    cfg = json.loads((out / "config.json").read_text())
    cfg["task"]["guidance"] = "ilos"
    cfg["task"]["guidance_gain"] = 0.1
    text = json.dumps(cfg, indent=1) + "\n"
    (out / "config.json").write_text(text)
    policy = (out / "part1" / "policy.json").read_bytes()
    capsys.readouterr()
    assert main(["train", "--resume", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("auvpf train: error:")]
    assert f"{out / 'config.json'}: task.guidance = 'ilos' differs from" in line
    assert (out / "config.json").read_text() == text
    assert (out / "part1" / "policy.json").read_bytes() == policy
