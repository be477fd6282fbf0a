"""``auvpf sweep`` end to end with tiny real trainings: two worker processes sharing one
journal storage, results equal to an independent scoring, a rerun that reruns nothing, and a
sweep killed mid-trial that continues to its requested count."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from auvpf.cli import main

optuna = pytest.importorskip("optuna")

TINY = """
[set]
agent.actor_hidden = [16]
agent.critic_hidden = [16]
agent.batch_size = 16
agent.buffer_size = 1000
train.learning_starts = 100
train.chunk_steps = 100
train.tensorboard = false
part1.total_steps = 200
part1.episodes = 100
part1.max_steps = 100

[objective]
scenario = "part2"
paths = 2
max_time_s = 30
"""


def rows(out):
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def study_of(out, name):
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(out / "study.journal")))
    return optuna.load_study(study_name=name, storage=storage)


def tree(folder):
    return {p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_a_grid_on_two_workers_sharing_one_storage(tmp_path, capsys):
    from auvpf.evaluation.scoring import score_policies
    from auvpf.sweep.spec import objective_value
    from auvpf.training.ship import ship_scenario

    f = tmp_path / "grid.toml"
    f.write_text("[sweep]\nseeds = [0]\npart = 1\n[grid]\nagent.caps_temporal = [0.0, 2.0]\n"
                 "agent.tau = [0.005]\n" + TINY)  # fmt: skip
    out = tmp_path / "sweep"
    assert main(["sweep", str(f), "--out", str(out), "--workers", "2"]) == 0
    assert "2/2 trials complete" in capsys.readouterr().out

    trials = study_of(out, "grid").get_trials()
    assert len(trials) == 2 and all(t.state.name == "COMPLETE" for t in trials)
    workers = {t.user_attrs["worker"]["pid"] for t in trials}
    assert os.getpid() not in workers  # the trials ran in the worker processes
    got = rows(out)
    assert [r["number"] for r in got] == ["0", "1"]
    assert sorted(float(r["agent.caps_temporal"]) for r in got) == [0.0, 2.0]  # no point twice
    assert {r["agent.tau"] for r in got} == {"0.005"}
    scen = ship_scenario("part2", 2, 30.0)
    for r in got:
        folder = out / r["folder"] / "seed_0"
        assert r["folder"] == f"trials/{r['number']}" and (folder / "policy.json").is_file()
        # independent scoring, in this process: the trial scored in a worker, which runs XLA
        # on one thread (sweep's XLA_FLAGS), and a thread count may change the last float32
        # bits, so the scores agree to the learned-policy pins' tolerance (1e-3 relative)
        [s] = score_policies([str(folder)], scen, spectral=False)
        rms = sum(x["path_error_rms_m"] for x in s["per_run"].values()) / s["runs"]
        assert float(r["objective"]) == pytest.approx(objective_value(s["completion_rate"], rms),
                                                      rel=1e-3)  # fmt: skip
        assert float(r["completion_rate"]) == s["completion_rate"]
        assert float(r["path_error_rms_m"]) == pytest.approx(rms, rel=1e-3)
        assert float(r["wall_time_s"]) > 0
    # the trials differ in their parameter, so their policies (and scores) do
    assert got[0]["objective"] != got[1]["objective"]
    md = (out / "results.md").read_text()
    assert md.count("| COMPLETE |") == 2
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # rerun (and --resume): the study is complete, nothing trains again
    before = tree(out / "trials")
    assert main(["sweep", str(f), "--out", str(out), "--resume"]) == 0
    assert "already holds its 2 trials" in capsys.readouterr().err
    assert tree(out / "trials") == before
    assert len(study_of(out, "grid").get_trials()) == 2


@pytest.mark.slow
def test_a_search_killed_mid_trial_continues_to_its_count(tmp_path, capsys):
    f = tmp_path / "search.toml"
    f.write_text(
        "[sweep]\nseeds = [0]\npart = 1\nn_trials = 2\nsampler_seed = 7\n[search]\n"
        "agent.caps_temporal = { type = 'float', low = 0.0, high = 2.0 }\n" + TINY
    )
    out = tmp_path / "sweep"
    # the worker dies (SIGKILL) while the second trial trains: one trial done, one running
    env = {**os.environ, "AUVPF_FAULT": "sweep-trial=2"}
    proc = subprocess.run([sys.executable, "-m", "auvpf.cli", "sweep", str(f), "--out", str(out)],
                          env=env, capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == -9, proc.stderr
    states = [t.state.name for t in study_of(out, "search").get_trials()]
    assert states == ["COMPLETE", "RUNNING"]
    killed = study_of(out, "search").get_trials()[1]

    assert main(["sweep", str(f), "--out", str(out)]) == 0  # the same command continues
    cap = capsys.readouterr()
    assert "trial 1 was killed mid-run: marked failed, retried" in cap.err
    assert "2/2 trials complete" in cap.out
    trials = study_of(out, "search").get_trials()
    assert [t.state.name for t in trials] == ["COMPLETE", "FAIL", "COMPLETE"]
    assert trials[2].params == killed.params  # the retry runs the killed trial's values
    assert trials[2].system_attrs["failed_trial"] == 1
    got = rows(out)
    assert [(r["number"], r["state"], r["retry_of"]) for r in got] == [
        ("0", "COMPLETE", ""), ("1", "FAIL", ""), ("2", "COMPLETE", "1")]  # fmt: skip
    assert float(got[2]["agent.caps_temporal"]) == killed.params["agent.caps_temporal"]
    assert (out / "logs" / "trial_1.log").is_file()  # what the killed trial wrote is kept
    assert not (out / "trials" / "1" / "seed_0" / "policy.json").exists()  # it never finished
    assert (out / "trials" / "2" / "seed_0" / "policy.json").is_file()
