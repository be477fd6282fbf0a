"""Config: dataclass defaults, presets, files that only override, errors naming key and file."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from auvpf.agents import config as config_mod
from auvpf.agents.config import (
    AgentConfig,
    ConfigError,
    RunConfig,
    config_from_dict,
    config_to_dict,
    load_config,
    shipped_config,
)


def test_defaults_are_table_1():
    a = AgentConfig()
    assert (a.actor_lr, a.critic_lr, a.gamma, a.batch_size, a.buffer_size, a.policy_delay) == (
        1e-3,
        1e-3,
        0.99,
        128,
        100_000,
        2,
    )
    assert (a.actor_hidden, a.critic_hidden) == ((200, 100), (100, 100, 200))
    cfg = RunConfig()
    assert (cfg.part1.task, cfg.part1.episodes, cfg.part2.task, cfg.part2.episodes) == (
        "attitude",
        300,
        "path",
        700,
    )


def test_shipped_config_only_restates_the_defaults_for_both_algorithms():
    for algo in ("td3", "ddpg"):
        assert load_config(algo, shipped_config("paper")) == load_config(algo)


def test_file_overrides_and_command_line_overrides_it(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[agent]\nbatch_size = 64\n[part1]\nepisodes = 5\n")
    cfg = load_config("td3", f, {"part1": {"episodes": 7}})
    assert cfg.agent.batch_size == 64 and cfg.part1.episodes == 7
    assert cfg.agent.n_critics == 2
    y = tmp_path / "c.yaml"
    y.write_text("train:\n  chunk_steps: 10\n")
    assert load_config("ddpg", y).train.chunk_steps == 10


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[agent]\nbatch = 64\n", r"c\.toml: unknown key 'agent\.batch'"),
        ("[agnet]\nbatch_size = 64\n", r"c\.toml: unknown section 'agnet'"),
        ("[agent]\nbatch_size = 'big'\n", r"c\.toml: 'batch_size' must be an integer"),
        ("[task]\nmax_step = 3\n", r"c\.toml.*unknown key 'max_step'"),
    ],
)
def test_bad_files_name_the_key_and_the_file(tmp_path, text, match):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config("td3", f)


def test_round_trip_through_plain_data():
    cfg = load_config("ddpg", overrides={"task": {"max_steps": 50}})
    assert config_from_dict(config_to_dict(cfg)) == cfg


def test_every_config_field_has_a_docstring():
    for cls in (
        config_mod.AgentConfig,
        config_mod.TrainConfig,
        config_mod.PartConfig,
        config_mod.RunConfig,
    ):
        src = inspect.getsource(cls)
        for f in dataclasses.fields(cls):
            after = src.split(f"    {f.name}:", 1)[1].split("\n", 2)[1].strip()
            assert after.startswith('"""'), f"{cls.__name__}.{f.name} has no docstring"
