"""``auvpf.mapping.dataclass_from_mapping``: the one parser of the dataclass configs, and the
parsers that use it (task, disturbance, training sections, sweep tables, vehicle files)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields

import pytest

from auvpf.mapping import (
    ConfigError,
    Range,
    check_ranges,
    dataclass_from_mapping,
    field_range,
    ranged,
)


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    on: bool = False


@dataclass(frozen=True)
class Outer:
    count: int = 3
    ratio: float = 0.5
    label: str = "x"
    widths: tuple[int, ...] = (64, 64)
    span: tuple[float, float] = (0.0, 1.0)
    inner: Inner = field(default_factory=Inner)
    extra: Inner | None = None


@dataclass(frozen=True)
class Needs:
    size: int
    inner: Inner


def test_unknown_key_names_where_the_key_and_the_known_keys():
    with pytest.raises(ConfigError) as exc:
        dataclass_from_mapping(Outer, {"cuont": 3}, "f.toml")
    msg = str(exc.value)
    assert msg.startswith("f.toml: unknown key 'cuont' (known keys: count, ratio, label,")
    assert "\n" not in msg
    with pytest.raises(ConfigError, match=r"^f\.toml: unknown key 'outer\.cuont' \(known keys:"):
        dataclass_from_mapping(Outer, {"cuont": 3}, "f.toml", table="outer")


def test_lists_become_tuples_and_numbers_their_field_type():
    got = dataclass_from_mapping(Outer, {"widths": [16, 32.0], "span": [0, 2], "ratio": 1}, "w")
    assert got.widths == (16, 32) and all(type(v) is int for v in got.widths)
    assert got.span == (0.0, 2.0) and all(type(v) is float for v in got.span)
    assert type(got.ratio) is float and got.ratio == 1.0
    assert got.inner == Inner() and got.count == 3  # the rest keep their defaults
    with pytest.raises(
        ConfigError, match=r"^w: span must be a list of 2 numbers, got \[0, 1, 2\]$"
    ):
        dataclass_from_mapping(Outer, {"span": [0, 1, 2]}, "w")
    with pytest.raises(ConfigError, match=r"^w: widths must be a list of integers, got \[1\.5\]$"):
        dataclass_from_mapping(Outer, {"widths": [1.5]}, "w")


def test_a_nested_table_is_parsed_and_its_errors_name_the_dotted_key():
    got = dataclass_from_mapping(Outer, {"inner": {"gain": 2}, "extra": {"on": True}}, "w")
    assert got.inner == Inner(gain=2.0) and got.extra == Inner(on=True)
    assert dataclass_from_mapping(Outer, {"extra": None}, "w").extra is None
    with pytest.raises(
        ConfigError, match=r"^w: unknown key 'inner\.gian' \(known keys: gain, on\)$"
    ):
        dataclass_from_mapping(Outer, {"inner": {"gian": 2}}, "w")
    with pytest.raises(ConfigError, match=r"^w: inner\.gain must be a number, got 'big'$"):
        dataclass_from_mapping(Outer, {"inner": {"gain": "big"}}, "w")
    with pytest.raises(ConfigError, match=r"^w: inner must be a table, got 5$"):
        dataclass_from_mapping(Outer, {"inner": 5}, "w")
    with pytest.raises(ConfigError, match=r"^w: expected a table, got \[1\]$"):
        dataclass_from_mapping(Outer, [1], "w")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("count", "3", "count must be an integer, got '3'"),
        ("count", 2.5, "count must be an integer, got 2.5"),
        ("count", float("nan"), "count must be an integer, got nan"),
        ("ratio", "0.5", "ratio must be a number, got '0.5'"),
        ("label", 7, "label must be a string, got 7"),
        ("widths", 64, "widths must be a list of integers, got 64"),
        ("extra", "yes", "extra must be a table or none, got 'yes'"),
    ],
)
def test_a_value_of_the_wrong_type_names_where_the_field_and_the_value(key, value, message):
    with pytest.raises(ConfigError) as exc:
        dataclass_from_mapping(Outer, {key: value}, "cfg.toml")
    assert str(exc.value) == f"cfg.toml: {message}"


def test_bool_is_not_an_int_or_a_number_and_an_int_is_not_a_bool():
    for key in ("count", "ratio"):
        with pytest.raises(ConfigError, match=rf"^w: {key} must be .*, got True$"):
            dataclass_from_mapping(Outer, {key: True}, "w")
    with pytest.raises(ConfigError, match=r"^w: widths must be a list of integers, got \[True\]$"):
        dataclass_from_mapping(Outer, {"widths": [True]}, "w")
    with pytest.raises(ConfigError, match=r"^w: inner\.on must be true or false, got 1$"):
        dataclass_from_mapping(Outer, {"inner": {"on": 1}}, "w")


def test_an_instance_passes_through_at_the_top_and_nested():
    inner = Inner(gain=4.0)
    outer = Outer(count=9)
    assert dataclass_from_mapping(Outer, outer, "w") is outer
    assert dataclass_from_mapping(Outer, {"inner": inner}, "w").inner is inner


def test_a_missing_required_key_or_table_is_named():
    with pytest.raises(ConfigError, match=r"^w: missing key 'size'$"):
        dataclass_from_mapping(Needs, {"inner": {}}, "w")
    with pytest.raises(ConfigError, match=r"^w: missing table 'inner'$"):
        dataclass_from_mapping(Needs, {"size": 1}, "w")
    assert dataclass_from_mapping(Needs, {"size": 1, "inner": {}}, "w") == Needs(1, Inner())


def test_there_is_one_config_error_class():
    from auvpf.tasks import ConfigError as task_error
    from auvpf.training.config import ConfigError as train_error
    from auvpf.vehicle import VehicleParamsError

    assert task_error is ConfigError and train_error is ConfigError
    assert issubclass(VehicleParamsError, ConfigError)


# ------------------------------------------------------------ each parser names the location
def test_task_and_disturbance_keys_in_a_training_file_name_the_file(tmp_path):
    from auvpf.training.config import load_config

    f = tmp_path / "run.toml"
    f.write_text("[task.disturbance.current]\nspeedd = [0.0, 0.5]\n")
    with pytest.raises(ConfigError) as exc:
        load_config("td3", f)
    msg = str(exc.value)
    assert str(f) in msg and "unknown key 'task.disturbance.current.speedd'" in msg
    assert "known keys: speed, direction_deg" in msg
    f.write_text("[task.reward]\nk1 = 'ten'\n")
    with pytest.raises(ConfigError, match=re.escape(f"{f}: task.reward.k1 must be a number")):
        load_config("td3", f)
    f.write_text("[train]\nprogress = 1\n")
    with pytest.raises(ConfigError, match=re.escape(f"{f}: train.progress must be true or false")):
        load_config("td3", f)


def test_disturbance_from_mapping_names_the_model_table():
    from auvpf.tasks.disturbances import DisturbanceConfig, disturbance_from_mapping

    dc = disturbance_from_mapping({"actuator": {"lag": [0.1, 0.2]}})
    assert dc.actuator is not None and dc.actuator.lag == (0.1, 0.2)
    assert disturbance_from_mapping(dc) is dc and isinstance(dc, DisturbanceConfig)
    with pytest.raises(ConfigError, match=r"^task config: unknown key 'disturbance\.actuator\.lg'"):
        disturbance_from_mapping({"actuator": {"lg": 1.0}})


SWEEP = "[sweep]\nseeds = [0]\npart = 1\n{extra}[grid]\nagent.tau = [0.1]\n"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("sedes = [1]\n", "unknown key 'sweep.sedes' (known keys: algo, config, seeds,"),
        ("name = 3\n", "sweep.name must be a string or none, got 3"),
        ("[objective]\npath = 3\n", "unknown key 'objective.path' (known keys: scenario, paths,"),
        ("[objective]\nmax_time_s = true\n", "objective.max_time_s must be a number, got True"),
    ],
)
def test_a_bad_key_in_a_sweep_table_names_the_file(tmp_path, extra, message):
    from auvpf.sweep.spec import read_sweep

    f = tmp_path / "s.toml"
    if extra.startswith("[objective]"):
        f.write_text(SWEEP.format(extra="") + extra)
    else:
        f.write_text(SWEEP.format(extra=extra))
    with pytest.raises(ConfigError) as exc:
        read_sweep(f)
    assert str(exc.value).startswith(f"{f}: {message}")


def test_a_bad_vehicle_file_names_the_file_and_the_key(tmp_path):
    from auvpf.vehicle import VehicleParamsError, load_vehicle
    from auvpf.vehicle.params import SECTIONS

    data = load_vehicle("remus100").to_dict()
    lines = ['name = "v"', "[limit]", "tau_q_max = 4.0"]
    for section in SECTIONS:
        lines.append(f"[{section}]")
        lines += [f"{k} = {v}" for k, v in data[section].items()]
    f = tmp_path / "v.toml"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(VehicleParamsError, match=re.escape(f"{f}: unknown key 'limit' (known")):
        load_vehicle(f)
    f.write_text("\n".join(lines[:1] + lines[3:]).replace("tau_q_max = 5.0", "tau_q_max = '5'"))
    with pytest.raises(VehicleParamsError, match=re.escape(f"{f}: limits.tau_q_max must be a")):
        load_vehicle(f)


# ------------------------------------------------------------ ranges declared on the fields
@dataclass(frozen=True)
class Ranged:
    step: float = ranged(0.1, 0.0, 1.0, unit="s", lo_open=True)
    count: int = ranged(3, 1, 10)
    pair: tuple[float, float] = ranged((0.0, 1.0), -2.0, 2.0, unit="m", hi_open=True)
    maybe: float | None = ranged(None, 0.0, 1.0, why="or unset")
    free: float = 1.0

    def __post_init__(self) -> None:
        check_ranges(self, "ranged config", "r")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"step": 0.0}, "f.toml: step = 0.0 is out of range: must be in (0, 1] s"),
        ({"step": 1.5}, "f.toml: step = 1.5 is out of range: must be in (0, 1] s"),
        ({"step": float("nan")}, "f.toml: step = nan is out of range: must be in (0, 1] s"),
        ({"step": float("inf")}, "f.toml: step = inf is out of range: must be in (0, 1] s"),
        ({"count": 11}, "f.toml: count = 11 is out of range: must be in [1, 10]"),
        ({"pair": [0.0, 2.0]}, "f.toml: pair = [0.0, 2.0] is out of range: each item must be in "
                               "[-2, 2) m"),
        ({"maybe": -0.5}, "f.toml: maybe = -0.5 is out of range: must be in [0, 1] (or unset)"),
    ],
)  # fmt: skip
def test_a_value_outside_its_declared_range_is_one_line_naming_file_field_value_and_range(
    data, message
):
    with pytest.raises(ConfigError) as exc:
        dataclass_from_mapping(Ranged, data, "f.toml")
    assert str(exc.value) == message


def test_the_ends_of_a_range_are_open_or_closed_as_declared_and_none_passes_an_optional():
    got = dataclass_from_mapping(Ranged, {"step": 1.0, "count": 1, "pair": [-2.0, 1.99]}, "f")
    assert (got.step, got.count, got.pair, got.maybe) == (1.0, 1, (-2.0, 1.99), None)
    assert dataclass_from_mapping(Ranged, {"count": 10.0}, "f").count == 10  # integral float
    assert Ranged(maybe=1.0).maybe == 1.0 and Ranged(free=-1e9).free == -1e9  # no range


def test_an_instance_built_in_code_is_checked_with_its_table_name_and_types():
    with pytest.raises(ConfigError, match=r"^ranged config: r\.step = 2\.0 is out of range"):
        Ranged(step=2.0)
    # a boolean is not a number; an int field takes integers only; a string is refused
    with pytest.raises(ConfigError, match=r"^ranged config: r\.step = True must be a number in "):
        Ranged(step=True)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^ranged config: r\.count = 2\.5 must be an integer in"):
        Ranged(count=2.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^ranged config: r\.pair = \[0\.0, 'x'\] must be numb"):
        Ranged(pair=(0.0, "x"))  # type: ignore[arg-type]


def test_a_range_reads_as_written_and_its_membership_refuses_non_finite_numbers():
    assert str(Range(0, 1, lo_open=True)) == "in (0, 1]"
    assert str(Range(0)) == ">= 0" and str(Range(0, lo_open=True)) == "> 0"
    assert str(Range(hi=5, hi_open=True, unit="m")) == "< 5 m"
    assert str(Range(-1e8, 1e8)) == "in [-1e+08, 1e+08]"  # short where exact ...
    assert str(Range(0, 2**31 - 1)) == "in [0, 2147483647]"  # ... and exact where not
    assert str(Range()) == "finite"
    assert 0.5 in Range(0, 1) and 1 not in Range(0, 1, hi_open=True)
    assert math.nan not in Range() and math.inf not in Range() and -math.inf not in Range()
    assert field_range(next(f for f in fields(Ranged) if f.name == "count")) == Range(1, 10)
    assert field_range(next(f for f in fields(Ranged) if f.name == "free")) is None
