"""Real runs with many environments per learner (``train.num_envs = 4``): a kill and
``--resume`` end bit for bit where the uninterrupted run ends, the episode log holds
every environment's episodes, and a short Part I run learns."""

from __future__ import annotations

import json
import signal

import jax
import numpy as np
import pytest

from auvpf.agents.td3 import TD3
from auvpf.training.config import load_config
from auvpf.training.logs import actor_layers
from auvpf.training.loop import init_carry
from auvpf.training.quick_eval import episode_returns
from auvpf.training.run import make_part_core, train_seeds

pytestmark = pytest.mark.slow  # real runs: compilations of the task core

TINY = [
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "agent.batch_size=16", "--set", "agent.buffer_size=2000",
    "--set", "train.learning_starts=100", "--set", "train.chunk_steps=50",
    "--set", "train.tensorboard=false", "--set", "train.num_envs=4",
    "--set", "agent.n_step=3", "--set", "agent.exploration_noise_max=0.3", "--quiet",
]  # fmt: skip
#: 3,200 transitions of Part I (800 vector steps of 4): episodes of 150 steps, a
#: checkpoint every 400 transitions (each chunk of 50 vector steps = 200 transitions)
BUDGET = ["--part", "1", "--total-steps", "3200", "--episodes", "1000", "--max-steps", "150",
          "--set", "train.checkpoint_every=400"]  # fmt: skip
KEEP = ("part", "episode", "global_step", "reward", "reward_avg", "length", "success",
        "critic_loss", "actor_loss")  # fmt: skip


def test_four_envs_resume_after_a_kill_bit_for_bit_and_log_every_env_episode(tmp_path, train_cli):
    ref, run = tmp_path / "ref", tmp_path / "run"
    p = train_cli.run("--out", str(ref), *BUDGET, *TINY)
    assert p.returncode == 0, p.stderr[-3000:]
    p = train_cli.run("--out", str(run), *BUDGET, *TINY, fault="checkpoint-npz-write=4")
    assert p.returncode == -signal.SIGKILL, p.stderr[-3000:]
    assert json.loads((run / "checkpoint.json").read_text())["global_step"] == 1200
    p = train_cli.run("--resume", str(run), "--quiet")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "resuming from global step 1200" in p.stderr
    meta = json.loads((ref / "checkpoint.json").read_text())
    a, b = train_cli.arrays(ref / meta["arrays"]), train_cli.arrays(run / meta["arrays"])
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert a[".obs"].shape[0] == 4 and a[".buffer.ends"].shape == (2000,)
    rows = train_cli.rows(run / "episodes.csv", KEEP)
    assert rows == train_cli.rows(ref / "episodes.csv", KEEP)
    # every environment's finished episodes: as many rows as the checkpoint counts, whose
    # lengths with the unfinished ones make up all 4 x 800 transitions
    assert len(rows) == meta["episode"] > 4 * (800 // 150) - 4
    unfinished = a[".ep_length"]
    assert sum(int(r[KEEP.index("length")]) for r in rows) + int(unfinished.sum()) == 3200
    assert {int(r[KEEP.index("length")]) for r in rows} <= set(range(1, 151))


def test_a_short_four_env_part_one_run_beats_the_untrained_policy(tmp_path):
    # 10,000 transitions as 2,500 vector steps of 4, two updates per vector step: half the
    # updates of the single-environment run of test_learning
    cfg = load_config("td3", overrides={
        "part1": {"episodes": 1000, "total_steps": 10_000, "max_steps": 250},
        "train": {"learning_starts": 1000, "chunk_steps": 125, "tensorboard": False,
                  "progress": False, "num_envs": 4, "gradient_steps": 2},
    })  # fmt: skip
    core = make_part_core(cfg, 1)
    agent = TD3(cfg.agent, 10, 3)
    start = init_carry(agent, core, jax.random.PRNGKey(0), num_envs=4).agent.actor
    final = train_seeds(cfg, [tmp_path], [0], [1], quiet=True)[0]
    assert int(final.agent.n_updates) == 2 * (2500 - 1000 // 4 + 1)
    trained = episode_returns(actor_layers(final.agent.actor), core, 32)
    untrained = episode_returns(actor_layers(start), core, 32)
    gain = trained - untrained  # paired: the same initial conditions
    assert trained.mean() > untrained.mean() + 0.25 * abs(untrained.mean())
    assert (gain > 0).mean() >= 0.75, gain
