"""``auvpf sweep``: the sweep file's checks, the objective's ranking, the folder rules and the
retry of a trial whose worker died (no training here; quick)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import pytest

from auvpf.cli import main
from auvpf.sweep.spec import objective_value, read_sweep
from auvpf.training.ship import score_key

BASE = """
[sweep]
seeds = [0]
part = 1
[set]
agent.buffer_size = 1000
"""


def write(tmp_path, text, name="s.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def one_error(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("auvpf sweep: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    "body, words",
    [
        ("[grid]\nagent.caps_temporal = [0.0, -1.0]\n",
         ["agent.caps_temporal = -1.0", "out of range", "in [0, 10000]"]),
        ("[grid]\nagent.nope = [1]\n", ["agent.nope"]),
        ("[grid]\nagent.batch_size = [16, 4000]\n",
         ["agent.buffer_size = 1000 must be >= agent.batch_size = 4000"]),
        ("[grid]\nagent.weight_init = ['pytorch', 'torch']\n", ["agent.weight_init = 'torch'"]),
        ("[grid]\nagent.tau = 0.1\n", ["grid agent.tau = 0.1", "non-empty list"]),
        ("[search]\nagent.actor_lr = { type = 'float', low = 0.0, high = 0.1, log = true }\n"
         "[sweep]\n", ["agent.actor_lr.low = 0.0", "log range"]),
        ("[search]\nagent.actor_lr = { type = 'float', low = 1e-4, high = 2.0 }\n",
         ["agent.actor_lr = 2.0", "out of range"]),
        ("[search]\nagent.batch_size = { type = 'int', low = 8.5, high = 64 }\n",
         ["agent.batch_size.low = 8.5"]),
        ("[search]\nagent.gamma = { type = 'beta', low = 0, high = 1 }\n",
         ["agent.gamma.type = 'beta'"]),
        ("[grid]\nagent.tau = [0.1]\n[objective]\nscenario = 'suite:test'\n",
         ["objective.scenario = 'suite:test'", "never"]),
        ("[grid]\nagent.buffer_size = [16]\n", ["agent.buffer_size is both"]),
        ("[grid]\nagent.tau = [0.1, 0.1]\n", ["appears twice"]),
    ],
)  # fmt: skip
def test_a_bad_sweep_file_is_one_line_naming_file_key_and_value(tmp_path, capsys, body, words):
    if "[sweep]\n" in body:  # a search needs n_trials
        body = body.replace("[sweep]\n", "")
        text = BASE.replace("part = 1\n", "part = 1\nn_trials = 2\n") + body
    else:
        text = BASE.replace("part = 1\n", "part = 1\nn_trials = 2\n") if "search" in body else BASE
        text += body
    f = write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--out", str(out)]) == 2
    line = one_error(capsys)
    assert str(f) in line
    for w in words:
        assert w in line, line
    assert not out.exists()  # nothing ran, nothing was written


def test_bad_sweep_table_keys(tmp_path, capsys):
    f = write(tmp_path, BASE.replace("part = 1", "part = 3") + "[grid]\nagent.tau = [0.1]\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "sweep.part = 3" in one_error(capsys)
    f = write(tmp_path, BASE + "[grid]\nagent.tau = [0.1]\n[search]\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "exactly one of [grid]" in one_error(capsys)
    f = write(tmp_path, BASE + "[search]\nagent.tau = {type='float', low=0.1, high=0.2}\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "sweep.n_trials = None" in one_error(capsys)
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "missing.toml" in one_error(capsys)


def test_a_grid_and_a_search_space_read_back(tmp_path):
    f = write(tmp_path, BASE + "[grid]\nagent.caps_temporal = [0.0, 2.0]\n"
              "agent.actor_hidden = [[16], [16, 16]]\n")  # fmt: skip
    spec = read_sweep(f)
    assert spec.mode == "grid" and spec.n_trials == 4 and spec.name == "s"
    hidden = next(p for p in spec.params if p.key == "agent.actor_hidden")
    assert hidden.optuna_choices() == ["[16]", "[16, 16]"]  # lists go to Optuna as JSON text
    assert hidden.decode("[16, 16]") == [16, 16]
    assert spec.overrides({"agent.caps_temporal": 2.0})["agent"] == {
        "buffer_size": 1000, "caps_temporal": 2.0}  # fmt: skip
    f = write(
        tmp_path,
        BASE.replace("part = 1", "part = 1\nn_trials = 5\nsampler_seed = 3")
        + "[search]\nagent.actor_lr = {type='float', low=1e-4, high=1e-2, log=true}\n"
        "agent.weight_init = {type='categorical', choices=['pytorch', 'flax']}\n",
    )
    spec = read_sweep(f)
    assert spec.mode == "search" and spec.n_trials == 5 and spec.sampler_seed == 3
    lr = spec.params[0]
    assert (lr.kind, lr.low, lr.high, lr.log) == ("float", 1e-4, 1e-2, True)


def test_the_shipped_sample_sweep_reads():
    from auvpf.training.config import shipped_config

    spec = read_sweep(shipped_config("recipe").parent.parent / "sweeps" / "sweep_caps.toml")
    assert spec.mode == "grid" and spec.seeds == (0, 1, 2)
    assert spec.config is not None and spec.config.name == "recipe.toml"
    assert {p.key for p in spec.params} == {"agent.caps_temporal", "agent.caps_spatial"}
    assert spec.n_trials == 9 and spec.scenario == "suite:val"


def test_the_objective_ranks_as_the_ship_rule():
    scores = [
        {"completion_rate": 1.0, "path_error_rms_m": 2.0},
        {"completion_rate": 0.98, "path_error_rms_m": 0.1},
        {"completion_rate": 1.0, "path_error_rms_m": 1.0},
        {"completion_rate": 0.0, "path_error_rms_m": 900.0},
        {"completion_rate": 0.02, "path_error_rms_m": 5000.0},
    ]
    by_ship = sorted(range(len(scores)), key=lambda i: score_key(scores[i]))
    by_obj = sorted(range(len(scores)), key=lambda i: objective_value(
        scores[i]["completion_rate"], scores[i]["path_error_rms_m"]))  # fmt: skip
    assert by_ship == by_obj == [2, 0, 1, 4, 3]
    assert objective_value(1.0, 1.5) == 1.5


def test_an_existing_folder_that_is_not_a_sweep_is_refused(tmp_path, capsys):
    pytest.importorskip("optuna")
    f = write(tmp_path, BASE + "[grid]\nagent.tau = [0.1]\n")
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    assert main(["sweep", str(f), "--out", str(out)]) == 2
    assert "is not a sweep folder" in one_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert main(["sweep", str(f), "--out", str(tmp_path / "new"), "--resume"]) == 2
    assert "nothing to resume" in one_error(capsys)
    # a sweep folder of another sweep file: refused, untouched
    other = tmp_path / "other"
    other.mkdir()
    (other / "sweep.json").write_text(json.dumps({"sweep": {"name": "x"}, "storage": None}))
    assert main(["sweep", str(f), "--out", str(other)]) == 2
    assert "holds another sweep" in one_error(capsys)
    assert sorted(p.name for p in other.iterdir()) == ["sweep.json"]
    # the same sweep, but its study is elsewhere: refused, not a second study
    (other / "sweep.json").write_text(
        json.dumps({"sweep": read_sweep(f).describe(), "storage": "sqlite:///elsewhere.db"})
    )
    # (without --storage a rerun uses the recorded one)
    url = f"sqlite:///{tmp_path / 'another.db'}"
    assert main(["sweep", str(f), "--out", str(other), "--storage", url]) == 2
    assert f"its study is in sqlite:///elsewhere.db, not {url}" in one_error(capsys)
    assert sorted(p.name for p in other.iterdir()) == ["sweep.json"]


@pytest.mark.filterwarnings("ignore:Heartbeat of storage is supposed to be used")
def test_a_trial_whose_worker_died_is_failed_and_retried_with_its_params(tmp_path):
    optuna = pytest.importorskip("optuna")
    from auvpf.sweep import engine

    f = write(tmp_path, BASE + "[grid]\nagent.caps_temporal = [0.0, 2.0]\n")
    spec = read_sweep(f)
    for url in (None, f"sqlite:///{tmp_path / 'study.db'}"):  # journal file, and an RDB
        out = tmp_path / ("journal" if url is None else "rdb")
        out.mkdir()
        storage = engine.make_storage(out, url)
        study = engine.open_study(spec, storage, create=True)
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True, check=True)  # fmt: skip
        t = study.ask()
        t.suggest_categorical("agent.caps_temporal", [0.0, 2.0])
        t.set_user_attr("worker", {"host": socket.gethostname(), "pid": int(dead.stdout)})
        alive = study.ask()
        alive.suggest_categorical("agent.caps_temporal", [0.0, 2.0])
        alive.set_user_attr("worker", {"host": socket.gethostname(), "pid": os.getpid()})
        assert engine.fail_dead_trials(study) == [t.number]
        trials = study.get_trials()
        states = [x.state for x in trials]
        S = optuna.trial.TrialState
        assert states == [S.FAIL, S.RUNNING, S.WAITING]
        assert trials[2].params == trials[0].params
        assert trials[2].system_attrs["failed_trial"] == t.number
        assert engine.count_budget(study) == 2  # the failed one counts through its retry
        assert engine.fail_dead_trials(study) == []
