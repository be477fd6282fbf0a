"""``--vehicle FILE`` end to end: ``train``, ``simulate``, ``evaluate``, ``compare`` and
``tune-pid`` run the given vehicle, the PID takes its limits, a policy trained for others
is refused."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from auvpf.cli import main

SHIPPED = (
    Path(__file__).resolve().parents[2] / "src" / "auvpf" / "vehicle" / "data" / "remus100.toml"
)


@pytest.fixture
def weak_vehicle(tmp_path):
    """The shipped REMUS 100 with tau_u <= 6 N and |tau_q|, |tau_r| <= 3 N m."""
    text = SHIPPED.read_text()
    for old, new in (
        ("tau_u_max = 10.0", "tau_u_max = 6.0"),
        ("tau_q_min = -5.0", "tau_q_min = -3.0"),
        ("tau_q_max = 5.0", "tau_q_max = 3.0"),
        ("tau_r_min = -5.0", "tau_r_min = -3.0"),
        ("tau_r_max = 5.0", "tau_r_max = 3.0"),
    ):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "weak.toml"
    path.write_text(text)
    return path


def _column(path, name):
    with open(path, newline="") as fh:
        return np.array([float(r[name]) for r in csv.DictReader(fh)])


def test_simulate_applies_the_vehicle_files_torque_limit(tmp_path, weak_vehicle):
    out = tmp_path / "sim"
    args = ["simulate", "--controller", "constant", "--action", "1,0,1", "--steps", "20"]
    assert main([*args, "--out", str(out), "--vehicle", str(weak_vehicle)]) == 0
    np.testing.assert_allclose(_column(out / "trajectory.csv", "tau_u"), 6.0)
    tau_r = _column(out / "trajectory.csv", "tau_r")  # filtered (eq. 13): it tends to the limit
    assert tau_r.max() <= 3.0 + 1e-6 and tau_r[-1] == pytest.approx(3.0, abs=2e-3)
    assert main([*args, "--out", str(tmp_path / "nominal")]) == 0  # the shipped limits
    np.testing.assert_allclose(_column(tmp_path / "nominal" / "trajectory.csv", "tau_u"), 10.0)


def test_evaluate_runs_the_pid_within_the_vehicles_limits(tmp_path, weak_vehicle):
    out = tmp_path / "ev"
    rc = main(["evaluate", "--policy", "pid", "--scenario", "paper", "--max-time", "40",
               "--vehicle", str(weak_vehicle), "--no-figures", "--save-trajectories",
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["vehicle"] == str(weak_vehicle)
    (traj,) = sorted(out.glob("runs/**/trajectory.csv"))
    tau_u, tau_r = _column(traj, "tau_u"), _column(traj, "tau_r")
    assert tau_u.max() <= 6.0 + 1e-5 and np.abs(tau_r).max() <= 3.0 + 1e-5
    assert tau_u.max() == pytest.approx(6.0, abs=1e-4)  # it accelerates at the new limit


def test_compare_refuses_a_policy_trained_for_other_limits(tmp_path, weak_vehicle, capsys):
    out = str(tmp_path / "c")
    rc = main(["compare", "pid", "td3=td3-paper", "--scenario", "paper", "--max-time", "10",
               "--vehicle", str(weak_vehicle), "--no-figures", "--out", out])  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "controller td3: trained for tau_min" in err and "retrain it for this vehicle" in err


def test_tune_pid_prices_the_gains_on_the_given_vehicle(tmp_path, weak_vehicle, capsys):
    base = ["tune-pid", "--paths", "1", "--random", "0", "--rounds", "0", "--max-time", "30"]
    assert main([*base, "--vehicle", str(weak_vehicle), "--out", str(tmp_path / "g.json")]) == 0
    weak = json.loads((tmp_path / "g.json").read_text())
    assert weak["settings"]["vehicle"] == str(weak_vehicle)
    capsys.readouterr()
    assert main(base) == 0
    nominal = json.loads(capsys.readouterr().out)
    assert "vehicle" not in nominal["settings"]
    assert weak["start_cost"] != pytest.approx(nominal["start_cost"], rel=1e-6)


def test_train_runs_the_vehicle_records_its_limits_and_resumes_with_it(
    tmp_path, weak_vehicle, capsys
):
    tiny = ["--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
            "--set", "agent.batch_size=16", "--set", "agent.buffer_size=2000",
            "--set", "train.learning_starts=50", "--set", "train.chunk_steps=50",
            "--set", "train.tensorboard=false", "--quiet"]  # fmt: skip
    out = tmp_path / "run"
    rc = main(["train", "--algo", "ddpg", "--episodes", "1", "--max-steps", "60",
               "--vehicle", str(weak_vehicle), "--out", str(out), *tiny])  # fmt: skip
    assert rc == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["train"]["vehicle"] == str(weak_vehicle.resolve())
    meta = json.loads((out / "policy.json").read_text())
    assert meta["action_limits"] == {"tau_min": [0.0, -3.0, -3.0], "tau_max": [6.0, 3.0, 3.0]}
    with open(out / "episodes.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 2  # one episode of each part
    # the policy runs on its own vehicle, and is refused on the default one
    rc = main(["compare", f"mine={out}", "--scenario", "paper", "--max-time", "5", "--vehicle",
               str(weak_vehicle), "--no-figures", "--out", str(tmp_path / "c1")])  # fmt: skip
    assert rc == 0
    rc = main(["compare", f"mine={out}", "--scenario", "paper", "--max-time", "5",
               "--no-figures", "--out", str(tmp_path / "c2")])  # fmt: skip
    assert rc == 2 and "controller mine: trained for tau_min" in capsys.readouterr().err
    # a bad vehicle stops the command before anything is written
    rc = main(["train", "--vehicle", str(tmp_path / "none.toml"), "--out", str(tmp_path / "r2"),
               *tiny])  # fmt: skip
    assert rc == 2 and not (tmp_path / "r2").exists()
    assert "none.toml" in capsys.readouterr().err
