"""Third audit, defect 5 and the tau-limit minor case: ``task.dt`` and the actuator
limits have declared physical ranges, and ``train`` refuses what lies outside them
before anything is written (one line naming the field and the value)."""

from __future__ import annotations

import pytest

from auvpf.cli import main
from auvpf.tasks.config import DT_RANGE, ConfigError, TaskConfig
from auvpf.vehicle.params import VehicleParamsError, load_vehicle


@pytest.mark.parametrize("dt", [1e9, 1e-9, 0.6, 0.009])
def test_a_time_step_outside_its_range_is_refused(dt):
    with pytest.raises(
        ConfigError, match=rf"dt = {dt!r} is out of range: must be in \[0\.01, 0\.5\] s"
    ):
        TaskConfig(dt=dt)


def test_the_range_holds_the_papers_step_and_its_ends():
    assert DT_RANGE[0] <= 0.1 <= DT_RANGE[1]
    for dt in DT_RANGE:
        assert TaskConfig(dt=dt).dt == dt


def test_train_refuses_a_time_step_of_1e9_before_writing(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["train", "--set", "task.dt=1e9", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("auvpf train: error:")]
    assert line.endswith(
        "command line: task.dt = 1000000000.0 is out of range: must be in "
        "[0.01, 0.5] s (a control step; the paper's is 0.1 s, Table 1)"
    )
    assert not out.exists()


@pytest.mark.parametrize(("field", "value"), [("tau_u_max", 1e6), ("tau_q_min", -400.0)])
def test_an_actuator_limit_above_the_vehicles_weight_is_refused(tmp_path, field, value):
    from importlib import resources

    text = resources.files("auvpf.vehicle").joinpath("data", "remus100.toml").read_text()
    lines = [f"{field} = {value!r}" if ln.split("=")[0].strip() == field else ln
             for ln in text.splitlines()]  # fmt: skip
    f = tmp_path / "v.toml"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(VehicleParamsError) as exc:
        load_vehicle(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}: field limits.{field} = {value!r} is beyond the physical range")
    assert "±299" in msg


def test_train_refuses_a_step_its_validation_scenario_would_refuse(tmp_path, capsys):
    """A run validated periodically on a scenario of Δt 0.1 s cannot be at 0.05 s: the
    first validation would refuse its policy after training had started."""
    out = tmp_path / "r"
    code = main(["train", "--set", "task.dt=0.05", "--set", "train.validate_every=100",
                 "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("auvpf train: error:")]
    assert "task.dt = 0.05: train.validate_every = 100 scores the policy" in line
    assert not out.exists()
