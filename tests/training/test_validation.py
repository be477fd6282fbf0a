"""Periodic validation inside training (``train.validate_every``): rows that equal an
independent scoring of the same actor, the best actor by the shipping rule, resume."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import load_policy
from auvpf.evaluation.scoring import score_policies
from auvpf.training.ship import score_key
from auvpf.training.validation import VAL_COLUMNS, ValidationLog, validation_score_key

TRAIN = [
    "train", "--part", "2", "--total-steps", "600", "--max-steps", "200",
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "agent.batch_size=16", "--set", "agent.buffer_size=1000",
    "--set", "train.learning_starts=100", "--set", "train.chunk_steps=200",
    "--set", "train.checkpoint_every=200", "--set", "train.tensorboard=false",
    "--set", "train.validate_every=200", "--set", "train.snapshot_every=200",
    "--set", 'train.validate_scenario="part2"', "--set", "train.validate_seeds=2",
    "--set", "train.validate_max_time_s=30", "--quiet",
]  # fmt: skip


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("val") / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    return out


def test_a_row_per_multiple_and_at_the_end_equal_to_scoring_the_snapshot(run):
    got = rows(run / "part2" / "validation.csv")
    # every multiple of 200 and the end (600, also a multiple: validated once)
    assert [int(r["global_step"]) for r in got] == [200, 400, 600]
    snaps = [run / "part2" / "snapshots" / f"step_{s:09d}.json" for s in (200, 400, 600)]
    scores = score_policies(snaps, "part2", seeds=2, max_time_s=30.0)
    for row, score in zip(got, scores, strict=True):
        assert row["scenario"] == "part2" and int(row["runs"]) == 2
        assert int(row["completed"]) == score["completed"]
        assert float(row["path_error_rms_m"]) == pytest.approx(score["path_error_rms_m"], 1e-5)
        med = np.median([r["path_error_rms_m"] for r in score["per_run"].values()])
        assert float(row["path_error_rms_median_m"]) == pytest.approx(med, rel=1e-5)
        assert float(row["chattering_index"]) == pytest.approx(score["chattering_index"], 1e-5)
        assert float(row["caps_smoothness"]) == pytest.approx(score["caps_smoothness"], 1e-5)
    # the three actors differ, so the choice of the best is not vacuous
    assert len({r["path_error_rms_m"] for r in got}) == 3


def test_policy_best_is_the_best_row_by_the_shipping_rule(run):
    got = rows(run / "part2" / "validation.csv")
    best = min(got, key=validation_score_key)
    ranked = sorted(got, key=lambda r: score_key(
        {"completion_rate": r["completion_rate"], "path_error_rms_m": r["path_error_rms_m"]}
    ))  # fmt: skip
    assert ranked[0] is best
    pol = load_policy(run / "part2" / "policy_best.json")
    assert pol.meta["global_step"] == int(best["global_step"])
    snap = load_policy(run / "part2" / "snapshots" / f"step_{int(best['global_step']):09d}.json")
    for (w1, b1), (w2, b2) in zip(pol.layers, snap.layers, strict=True):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)


class Killed(Exception):
    pass


def test_a_kill_before_a_row_then_resume_gives_the_same_rows_and_best(run, tmp_path, monkeypatch):
    """Killed at the third validation (step 600: its best policy exported, its row not
    written, the last checkpoint at 400), the resumed run ends as the uninterrupted one."""
    import auvpf.storage as storage
    import auvpf.training.validation as validation

    def die():
        raise Killed

    cut = tmp_path / "cut"
    monkeypatch.setattr(validation, "crash", die)
    monkeypatch.setattr(storage, "_fault_hits", {})
    monkeypatch.setenv("AUVPF_FAULT", "validation-row=3")
    with pytest.raises(Killed):
        main([*TRAIN, "--out", str(cut)])
    assert [int(r["global_step"]) for r in rows(cut / "part2" / "validation.csv")] == [200, 400]
    assert json.loads((cut / "checkpoint.json").read_text())["global_step"] == 400
    monkeypatch.delenv("AUVPF_FAULT")
    assert main(["train", "--resume", str(cut), "--quiet"]) == 0

    def values(folder):
        return [{k: v for k, v in r.items() if k != "validation_s"}
                for r in rows(folder / "part2" / "validation.csv")]  # fmt: skip

    assert values(cut) == values(run)
    a = load_policy(cut / "part2" / "policy_best.json")
    b = load_policy(run / "part2" / "policy_best.json")
    assert a.meta["global_step"] == b.meta["global_step"]
    for (w1, _), (w2, _) in zip(a.layers, b.layers, strict=True):
        np.testing.assert_array_equal(w1, w2)


def test_the_attitude_part_is_not_validated(tmp_path):
    out = tmp_path / "p1"
    args = [a if a != "2" else "1" for a in TRAIN[:3]] + TRAIN[3:]
    assert main([*args, "--out", str(out)]) == 0
    assert not (out / "part1" / "validation.csv").exists()
    assert not (out / "part1" / "policy_best.json").exists()


def test_the_log_drops_rows_after_the_resume_step_and_a_partial_last_row(tmp_path):
    folder = tmp_path / "part2"
    log = ValidationLog(folder, 2)
    base = {"part": 2, "episode": 1, "scenario": "suite:val", "runs": 50, "completed": 40,
            "path_error_rms_m": 3.0, "path_error_rms_median_m": 1.0, "chattering_index": 0.2,
            "caps_smoothness": 1e-4, "validation_s": 2.0}  # fmt: skip
    log.add({**base, "global_step": 100, "completion_rate": 0.8})
    log.add({**base, "global_step": 200, "completion_rate": 1.0, "path_error_rms_m": 2.0})
    log.add({**base, "global_step": 300, "completion_rate": 1.0, "path_error_rms_m": 1.5})
    assert int(log.best["global_step"]) == 300
    with open(folder / "validation.csv", "a") as fh:
        fh.write("2,400,1,suite:val,50")  # a kill in the middle of a row
    again = ValidationLog(folder, 2, resume_step=250)
    assert [int(r["global_step"]) for r in again.rows] == [100, 200]
    assert int(again.best["global_step"]) == 200
    assert not again.is_better({**base, "completion_rate": 1.0, "path_error_rms_m": 2.0})  # tie
    assert again.is_better({**base, "completion_rate": 1.0, "path_error_rms_m": 1.99})
    text = (folder / "validation.csv").read_text().splitlines()
    assert text[0] == ",".join(VAL_COLUMNS) and len(text) == 3
    (folder / "validation.csv").write_text("a,b\n")
    with pytest.raises(ValueError, match=r"validation\.csv: line 1 is not the header"):
        ValidationLog(folder, 2, resume_step=0)


def test_a_bad_validation_scenario_stops_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "bad"
    args = [a.replace('"part2"', '"nope.csv"') for a in TRAIN]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "train.validate_scenario = 'nope.csv'" in err and "Traceback" not in err
    assert not out.exists()
