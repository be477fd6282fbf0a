"""Config: dataclass defaults, presets, files that only override, errors naming key and file."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from auvpf.mapping import field_range
from auvpf.training import config as config_mod
from auvpf.training.config import (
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
        ("[agent]\nbatch_size = 'big'\n", r"c\.toml: agent\.batch_size must be an integer, got 'b"),
        ("[task]\nmax_step = 3\n", r"c\.toml: unknown key 'task\.max_step'"),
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


# every field has a range, checked at resolution; the error names the
# field, the value and the range (not the whole dataclass)
@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("agent", "actor_lr", float("nan"), "actor_lr = nan is out of range: must be in (0, 1]"),
        ("agent", "critic_lr", -1e-3, "critic_lr = -0.001 is out of range: must be in (0, 1]"),
        ("agent", "gamma", 5, "agent.gamma = 5.0 is out of range: must be in [0, 1]"),
        ("agent", "tau", 2, "agent.tau = 2.0 is out of range: must be in (0, 1]"),
        ("agent", "actor_hidden", [], "agent.actor_hidden = []: needs at least one hidden layer"),
        ("agent", "actor_hidden", [0], "actor_hidden = [0] is out of range: each item must be in"),
        ("agent", "critic_hidden", [64, -1], "critic_hidden = [64, -1] is out of range: each item"),
        ("agent", "n_critics", 0, "agent.n_critics = 0 is out of range: must be in [1, 16]"),
        ("agent", "policy_delay", 0, "agent.policy_delay = 0 is out of range"),
        ("agent", "batch_size", 0, "agent.batch_size = 0 is out of range"),
        ("agent", "target_noise", -0.1, "target_noise = -0.1 is out of range: must be in [0, 10]"),
        ("agent", "exploration_noise", float("inf"), "agent.exploration_noise = inf"),
        ("agent", "caps_sigma", -1, "agent.caps_sigma = -1.0 is out of range: must be in [0, 10]"),
        ("agent", "algo", "a2c", "agent.algo = 'a2c': expected 'td3' or 'ddpg' or 'sac' or 'ppo'"),
        ("agent", "weight_init", "xavier", "agent.weight_init = 'xavier': expected 'pytorch'"),
        ("train", "learning_starts", -1, "learning_starts = -1 is out of range: must be in [0, "),
        ("train", "train_freq", 0, "train.train_freq = 0 is out of range"),
        ("train", "gradient_steps", -1, "train.gradient_steps = -1 is out of range"),
        ("train", "chunk_steps", 0, "train.chunk_steps = 0 is out of range"),
        ("train", "checkpoint_every", 0, "train.checkpoint_every = 0 is out of range"),
        ("train", "snapshot_every", -5, "train.snapshot_every = -5 is out of range"),
        ("part1", "episodes", 0, "part1.episodes = 0 is out of range"),
        ("part2", "total_steps", -1, "part2.total_steps = -1 is out of range"),
        ("part2", "max_steps", 2**31, "part2.max_steps = 2147483648 is out of range"),
        ("part1", "task", "fixed", "part1.task = 'fixed': expected 'attitude' or 'path'"),
    ],
)  # fmt: skip
def test_out_of_range_values_name_field_value_and_range(section, key, value, message):
    with pytest.raises(ConfigError) as exc:
        load_config("td3", overrides={section: {key: value}})
    assert str(exc.value).startswith(f"command line: {section}.{key} = ")
    assert message in str(exc.value)
    assert "AgentConfig(" not in str(exc.value) and "TrainConfig(" not in str(exc.value)


def test_range_errors_in_a_file_name_the_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[agent]\ngamma = 1.5\n")
    with pytest.raises(ConfigError, match=r"c\.toml: agent\.gamma = 1\.5 is out of range"):
        load_config("td3", f)


def test_dependent_fields_and_non_integers_are_refused():
    with pytest.raises(ConfigError, match=r"agent\.buffer_size = 64 must be >= agent\.batch_size"):
        load_config("td3", overrides={"agent": {"buffer_size": 64}})
    with pytest.raises(
        ConfigError, match=r"agent\.actor_hidden must be a list of integers, got \[0"
    ):
        load_config("td3", overrides={"agent": {"actor_hidden": [0.5]}})
    with pytest.raises(ConfigError, match=r"train\.chunk_steps must be an integer, got nan"):
        load_config("td3", overrides={"train": {"chunk_steps": float("nan")}})


def test_every_field_has_a_range():
    for section, cls in (("agent", AgentConfig), ("train", config_mod.TrainConfig),
                         ("part1", config_mod.PartConfig)):  # fmt: skip
        ranged = {f.name for f in dataclasses.fields(cls) if field_range(f) is not None}
        rules = set(config_mod.FIELD_RANGES[section])
        assert ranged | rules == {f.name for f in dataclasses.fields(cls)}
        assert not ranged & rules  # one home for each field's allowed values
    for algo in ("td3", "ddpg", "sac", "ppo"):  # the defaults and presets are inside them
        load_config(algo)


def test_the_shipped_recipes_resolve_to_what_they_say():
    from auvpf.tasks.disturbances import GaussMarkovCurrent
    from auvpf.training.config import task_config

    recipe = load_config("td3", shipped_config("recipe"))
    dr = load_config("td3", shipped_config("recipe_dr"))
    for cfg in (recipe, dr):  # Part I 200 k + Part II 800 k = 1.0 M, the budget they state
        assert (cfg.part1.total_steps, cfg.part2.total_steps) == (200_000, 800_000)
        assert (cfg.agent.caps_temporal, cfg.agent.caps_spatial) == (2.0, 1.0)
        assert cfg.train.validate_every == 100_000
    part2 = task_config(recipe, recipe.part2)
    assert part2.observation == "invariant_tau" and part2.max_steps == 2000
    assert not part2.disturbance.active  # the recipe itself is nominal
    d = task_config(dr, dr.part1).disturbance  # randomised in both parts
    assert d == task_config(dr, dr.part2).disturbance
    assert isinstance(d.current, GaussMarkovCurrent) and d.current.speed == (0.0, 0.5)
    assert d.noise.scale == (0.0, 2.0) and d.actuator.lag == (0.0, 0.5)
    assert (d.mismatch.scale, d.mismatch.buoyancy_offset) == (0.3, 7.0)
    # apart from the disturbances, recipe_dr is the recipe
    same = dataclasses.replace(task_config(dr, dr.part2), disturbance=part2.disturbance)
    assert same == part2
