"""Real SAC and PPO runs: a kill and ``--resume`` end bit for bit where the uninterrupted
run ends, the written policy is the trained mean action (PPO's with its observation
standardisation folded in), and short Part I runs learn."""

from __future__ import annotations

import json
import signal

import jax
import numpy as np
import pytest

from auvpf.control.policy import load_policy
from auvpf.training.config import load_config
from auvpf.training.quick_eval import episode_returns
from auvpf.training.run import make_agent, make_part_core, shipped_layers, train_seeds, trainer_of

pytestmark = pytest.mark.slow  # real runs: compilations of the task core

COMMON = [
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "train.chunk_steps=32", "--set", "train.tensorboard=false",
    "--set", "train.num_envs=4", "--quiet",
]  # fmt: skip
TINY = {
    "sac": ["--algo", "sac", "--set", "agent.batch_size=16", "--set", "agent.buffer_size=2000",
            "--set", "train.learning_starts=100", "--set", "agent.n_step=3",
            "--set", "agent.caps_temporal=0.1"],
    "ppo": ["--algo", "ppo", "--set", "agent.rollout_steps=16", "--set", "agent.n_minibatches=4",
            "--set", "agent.caps_spatial=0.1"],
}  # fmt: skip
#: 2,048 transitions of Part I (512 vector steps of 4): episodes of 150 steps, a
#: checkpoint every 256 transitions (each chunk of 32 vector steps = 128 transitions)
BUDGET = ["--part", "1", "--total-steps", "2048", "--episodes", "1000", "--max-steps", "150",
          "--set", "train.checkpoint_every=256"]  # fmt: skip
KEEP = ("part", "episode", "global_step", "reward", "length", "success", "critic_loss",
        "actor_loss")  # fmt: skip


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_resume_after_a_kill_is_bit_for_bit(algo, tmp_path, train_cli):
    ref, run = tmp_path / "ref", tmp_path / "run"
    args = [*BUDGET, *COMMON, *TINY[algo]]
    p = train_cli.run("--out", str(ref), *args)
    assert p.returncode == 0, p.stderr[-3000:]
    p = train_cli.run("--out", str(run), *args, fault="checkpoint-npz-write=4")
    assert p.returncode == -signal.SIGKILL, p.stderr[-3000:]
    assert json.loads((run / "checkpoint.json").read_text())["global_step"] == 768
    p = train_cli.run("--resume", str(run), "--quiet")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "resuming from global step 768" in p.stderr
    meta = json.loads((ref / "checkpoint.json").read_text())
    assert meta["global_step"] == 2048
    a, b = train_cli.arrays(ref / meta["arrays"]), train_cli.arrays(run / meta["arrays"])
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert a[".obs"].shape == (4, 10)
    rows = train_cli.rows(run / "episodes.csv", KEEP)
    assert rows == train_cli.rows(ref / "episodes.csv", KEEP)
    assert len(rows) == meta["episode"] >= 4 * (512 // 150)
    assert sum(int(r[KEEP.index("length")]) for r in rows) + int(a[".ep_length"].sum()) == 2048
    assert all(np.isfinite(float(r[KEEP.index("critic_loss")])) for r in rows)
    # both runs wrote the same policy, the algorithm named in its metadata
    pa, pb = load_policy(ref), load_policy(run)
    assert pa.meta["algorithm"] == algo
    for (wa, ba), (wb, bb) in zip(pa.layers, pb.layers, strict=True):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)


def _untrained(cfg, core) -> list:
    agent = make_agent(cfg)
    carry = trainer_of(agent).init_carry(agent, core, jax.random.PRNGKey(0),
                                    num_envs=cfg.train.num_envs)  # fmt: skip
    return shipped_layers(carry.agent)


def _check_learned(cfg, tmp_path) -> None:
    core = make_part_core(cfg, 1)
    untrained = episode_returns(_untrained(cfg, core), core, 32)
    final = train_seeds(cfg, [tmp_path], [0], [1], quiet=True)[0]
    layers = shipped_layers(final.agent)
    trained = episode_returns(layers, core, 32)
    gain = trained - untrained  # paired: the same initial conditions
    assert trained.mean() > untrained.mean() + 0.25 * abs(untrained.mean()), (
        trained.mean(), untrained.mean(),
    )  # fmt: skip
    assert (gain > 0).mean() >= 0.75, gain
    # the written policy is the shipped one
    for (w, b), (w2, b2) in zip(load_policy(tmp_path).layers, layers, strict=True):
        np.testing.assert_array_equal(w, w2)
        np.testing.assert_array_equal(b, b2)


SHORT_TRAIN = {"chunk_steps": 500, "tensorboard": False, "progress": False}


def test_short_sac_part_one_run_beats_the_untrained_policy(tmp_path):
    # the budget of test_learning's TD3 run: 40 episodes of 250 steps
    cfg = load_config("sac", overrides={
        "part1": {"episodes": 40, "max_steps": 250},
        "train": {**SHORT_TRAIN, "learning_starts": 1000},
    })  # fmt: skip
    _check_learned(cfg, tmp_path)


def test_short_ppo_part_one_run_beats_the_untrained_policy(tmp_path):
    cfg = load_config("ppo", overrides={
        "part1": {"episodes": 100_000, "total_steps": PPO_STEPS, "max_steps": 250},
        "train": {**SHORT_TRAIN, "num_envs": 16},
        "agent": PPO_AGENT,
    })  # fmt: skip
    _check_learned(cfg, tmp_path)


#: PPO's short run: transitions and options (16 environments x 64 steps a rollout)
PPO_STEPS = 100_000
PPO_AGENT = {"rollout_steps": 64, "n_epochs": 10, "n_minibatches": 16}
