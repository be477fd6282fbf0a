"""Every number of every config has a range declared on its field (``auvpf.mapping.ranged``),
the defaults lie inside them, and ``auvpf train`` refuses a value outside one in one line
naming the source, the field, the value and the range."""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass

import pytest

from auvpf.agents.config import AgentConfig
from auvpf.cli import main
from auvpf.control.avoid import AvoidConfig
from auvpf.control.mpc import MpcConfig
from auvpf.mapping import ConfigError, check_ranges, field_range
from auvpf.sweep.spec import _ObjectiveTable, _SweepTable
from auvpf.tasks.config import TaskConfig
from auvpf.tasks.pid_law import PidGains
from auvpf.training.config import PartConfig, RunConfig, TrainConfig
from auvpf.vehicle.params import VehicleParams, available_vehicles, load_vehicle

#: the configs a user sets (files, --set, options files); nested ones are walked into
ROOTS = (TaskConfig, VehicleParams, AgentConfig, TrainConfig, PartConfig, RunConfig,
         _SweepTable, _ObjectiveTable, MpcConfig, PidGains, AvoidConfig)  # fmt: skip


def _leaves(tp: typing.Any) -> list[typing.Any]:
    """The types an annotation is made of (``tuple[float, ...]`` -> float, ``X | None`` -> X)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType, tuple):
        return [t for a in typing.get_args(tp) if a is not Ellipsis for t in _leaves(a)]
    return [tp]


def walk(cls: type, name: str = "") -> tuple[list[str], list[tuple[str, typing.Any, type]]]:
    """(numeric fields without a range, (name, field, class) of every ranged field), through
    every nested dataclass."""
    missing: list[str] = []
    ranged: list[tuple[str, typing.Any, type]] = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        qual = f"{name or cls.__name__}.{f.name}"
        leaves = _leaves(hints[f.name])
        for sub in (t for t in leaves if dataclasses.is_dataclass(t)):
            m, r = walk(sub, f"{name or cls.__name__}.{f.name}")
            missing += m
            ranged += r
        if any(t in (int, float) for t in leaves):  # bool is its own type, not a number here
            if field_range(f) is None:
                missing.append(qual)
            else:
                ranged.append((qual, f, cls))
    return missing, ranged


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    on: bool = False


@dataclass(frozen=True)
class Outer:
    widths: tuple[int, ...] = (1,)
    inner: Inner | None = None
    label: str = ""


def test_the_walk_finds_a_number_without_a_range():
    assert sorted(walk(Outer)[0]) == ["Outer.inner.gain", "Outer.widths"]


@pytest.mark.parametrize("cls", ROOTS, ids=lambda c: c.__name__)
def test_every_number_of_every_config_has_a_range(cls):
    missing, ranged = walk(cls)
    assert missing == []
    assert ranged  # the walk sees the fields (a config without numbers would be suspicious)


@pytest.mark.parametrize("cls", ROOTS, ids=lambda c: c.__name__)
def test_the_defaults_lie_inside_their_ranges(cls):
    objects = [load_vehicle(v) for v in available_vehicles()] if cls is VehicleParams else [cls()]
    for obj in objects:
        for qual, f, _owner in walk(cls)[1]:
            value = obj
            for part in qual.split(".")[1:]:
                value = getattr(value, part) if value is not None else None
            if value is None:  # an optional field (or a model that is off by default)
                continue
            rng = field_range(f)
            for v in value if isinstance(value, tuple) else (value,):
                assert not isinstance(v, bool) and math.isfinite(v) and v in rng, (qual, v, rng)
    if cls is not VehicleParams:  # the shipped vehicles are checked above
        check_ranges(cls(), "defaults")


def test_the_disturbance_models_defaults_lie_inside_their_ranges():
    from auvpf.tasks.disturbances import _MODELS

    for name, model in _MODELS.items():
        model().check("defaults", f"disturbance.{name}")


def test_train_refuses_a_time_step_of_1e6_in_one_line_naming_field_value_and_range(
    tmp_path, capsys
):
    out = tmp_path / "r"
    assert main(["train", "--set", "task.dt=1e6", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [
        "auvpf train: error: command line: task.dt = 1000000.0 is out of range: must be in "
        "[0.01, 0.5] s (a control step; the paper's is 0.1 s, Table 1)"
    ]
    assert not out.exists()


def test_a_config_file_out_of_range_is_named_by_its_path(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[task.paths]\nturn_max_deg = 270.0\n")
    out = tmp_path / "r"
    assert main(["train", "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert line == (
        f"auvpf train: error: {cfg}: task.paths.turn_max_deg = 270.0 is out of range: "
        "must be in [0, 180] deg"
    )
    assert not out.exists()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("task.substeps", "2.5", "task.substeps must be an integer, got 2.5"),
        ("task.max_pitch", "1.5707963267948966", "task.max_pitch = 1.5707963267948966 is out of "
                                                 "range: must be in (0, 1.5708) rad"),
        ("task.floor_depth", "20000", "task.floor_depth = 20000.0 is out of range: must be in "
                                      "[0, 11000] m (0 = no floor)"),
        ("agent.gamma", "true", "agent.gamma must be a number, got True"),
        ("train.mirror", "NaN", "train.mirror = nan is out of range: must be in [0, 1] "
                                "(a probability)"),
    ],
)  # fmt: skip
def test_a_value_set_on_the_command_line_is_refused_naming_it(field, value, message):
    from auvpf.mapping import read_value
    from auvpf.training.config import load_config

    section, _, key = field.partition(".")
    with pytest.raises(ConfigError) as exc:
        load_config("td3", overrides={section: {key: read_value(value)}})
    assert str(exc.value) == f"command line: {message}"


def test_a_valid_config_is_unchanged_by_the_ranges():
    """The bounds are inclusive where the physics allows it: the ends of the task's step
    range and a zero filter are accepted."""
    assert TaskConfig(dt=0.01).dt == 0.01 and TaskConfig(dt=0.5).dt == 0.5
    assert TaskConfig(filter_time_constant=0.0).filter_alpha == 1.0
    assert RunConfig().agent == AgentConfig()
