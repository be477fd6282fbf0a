"""Short Part I runs learn: each algorithm and backend clearly beats its untrained policy.

Episodes are shortened to 250 steps (25 s) and runs to 40 episodes (10,000 steps;
TD3's delayed actor needs about that many), 30 for the SB3 run of DDPG. Both
policies are scored deterministically on the same 32 seeded initial conditions.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from auvpf.agents.td3 import TD3
from auvpf.control.policy import load_policy
from auvpf.training.config import load_config
from auvpf.training.logs import actor_layers
from auvpf.training.loop import init_carry
from auvpf.training.quick_eval import episode_returns
from auvpf.training.run import make_part_core, train_seeds

SHORT = {
    "part1": {"episodes": 40, "max_steps": 250},
    "train": {"learning_starts": 1000, "chunk_steps": 500, "tensorboard": False, "progress": False},
}


def clearly_better(trained: np.ndarray, untrained: np.ndarray) -> None:
    gain = trained - untrained  # paired: the same initial conditions
    assert trained.mean() > untrained.mean() + 0.25 * abs(untrained.mean()), (
        trained.mean(),
        untrained.mean(),
    )
    assert (gain > 0).mean() >= 0.75, gain


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_short_part_one_run_beats_the_untrained_policy(algo, tmp_path):
    cfg = load_config(algo, overrides=SHORT)
    core = make_part_core(cfg, 1)
    agent = TD3(cfg.agent, 10, 3)
    start = init_carry(agent, core, jax.random.PRNGKey(0)).agent.actor
    final = train_seeds(cfg, [tmp_path], [0], [1], quiet=True)[0]
    trained = episode_returns(actor_layers(final.agent.actor), core, 32)
    untrained = episode_returns(actor_layers(start), core, 32)
    clearly_better(trained, untrained)
    # the exported policy is the trained actor
    np.testing.assert_array_equal(
        load_policy(tmp_path).layers[0][0], actor_layers(final.agent.actor)[0][0]
    )


@pytest.mark.slow
def test_short_sb3_run_beats_the_untrained_policy(tmp_path):
    pytest.importorskip("stable_baselines3")
    from auvpf.training.sb3 import make_env, make_sb3_model, sb3_actor_layers, train_sb3

    cfg = load_config("ddpg", overrides={**SHORT, "part1": {"episodes": 30, "max_steps": 250}})
    core = make_part_core(cfg, 1)
    untrained = episode_returns(
        sb3_actor_layers(make_sb3_model(cfg, make_env(cfg, 1), 0)), core, 32
    )
    train_sb3(cfg, tmp_path, 0, [1])
    trained = episode_returns(load_policy(tmp_path).layers, core, 32)
    clearly_better(trained, untrained)
