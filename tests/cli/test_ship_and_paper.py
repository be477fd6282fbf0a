"""``auvpf ship`` (median-seed rule on Part II validation paths) and ``auvpf paper``."""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import available_policies, load_policy
from auvpf.tasks.config import TaskConfig
from auvpf.training.ship import (
    median_index,
    parse_guidance_change,
    score_key,
    validation_scores,
    with_guidance,
)


def test_median_index_picks_the_middle_and_the_better_of_two_middles():
    assert median_index([3.0, 1.0, 2.0]) == 2
    assert median_index([0.9]) == 0
    assert median_index([4.0, 1.0, 3.0, 2.0]) == 3  # sorted 1,2,3,4: the better middle is 2.0


def test_ship_exports_a_checkpoint_and_records_the_rule(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--part", "1", "--total-steps", "600",
                 "--max-steps", "200", "--set", "train.learning_starts=200",
                 "--set", "train.checkpoint_every=300", "--set", "train.chunk_steps=300",
                 "--out", str(run), "--quiet"]) == 0  # fmt: skip
    out = tmp_path / "policies"
    assert main(["ship", "mine", str(run), "--validation", "2", "--max-time", "20",
                 "--from-checkpoint", "--out-dir", str(out)]) == 0  # fmt: skip
    shipped = load_policy(out / "mine.json")
    exported = load_policy(run / "latest")
    for (w1, b1), (w2, b2) in zip(shipped.layers, exported.layers, strict=True):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)
    meta = json.loads((out / "mine.json").read_text())
    assert meta["weights"] == "mine.npz" and meta["global_step"] == 600
    ship = meta["shipping"]
    assert ship["chosen"] == str(run / "latest")
    assert "median of 1 candidate(s)" in ship["rule"] and "seeds 500-501" in ship["rule"]
    assert any("auvpf train" in c for c in ship["commands"])
    assert ship["candidates"][0]["completion_rate"] == 0.0  # 20 s cannot finish a Part II path

    # the recorded retrain command, run from scratch, gives the same config and the same weights
    retrain = shlex.split(ship["retrain"])
    assert retrain[:6] == ["auvpf", "train", "--algo", "td3", "--seed", "0"]
    assert "part1.total_steps=600" in retrain and "train.learning_starts=200" in retrain
    again = tmp_path / "again"
    retrain[retrain.index("--out") + 1] = str(again)
    assert main([*retrain[1:], "--quiet"]) == 0
    assert json.loads((again / "config.json").read_text()) == json.loads(
        (run / "config.json").read_text()
    )
    for (w1, b1), (w2, b2) in zip(load_policy(again).layers, load_policy(run).layers, strict=True):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)

    # a run that stopped before its last part holds an earlier part's policy: refused
    plan = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**plan, "parts": [1, 2]}))
    assert main(["ship", "again", str(run), "--validation", "1", "--out-dir", str(out)]) == 2
    assert "from part 1 of a run planned as parts [1, 2]" in capsys.readouterr().err
    assert not (out / "again.json").exists()


def test_ship_snapshots_chooses_each_seeds_best_checkpoint_on_validation(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--part", "1", "--total-steps", "600",
                 "--max-steps", "200", "--set", "train.learning_starts=200",
                 "--set", "train.snapshot_every=200", "--set", "train.chunk_steps=200",
                 "--out", str(run), "--quiet"]) == 0  # fmt: skip
    snaps = sorted((run / "part1" / "snapshots").glob("step_*.json"))
    assert [p.stem for p in snaps] == ["step_000000200", "step_000000400", "step_000000600"]
    out = tmp_path / "policies"
    assert main(["ship", "mine", str(run), "--snapshots", "--validation", "2",
                 "--max-time", "30", "--out-dir", str(out)]) == 0  # fmt: skip
    ship = json.loads((out / "mine.json").read_text())["shipping"]
    cand = ship["candidates"][0]
    checkpoints = cand["checkpoints"]
    assert [c["policy"] for c in checkpoints] == [*map(str, snaps), str(run / "policy.json")]
    scores = {c["policy"]: c["path_error_rms_m"] for c in checkpoints}
    assert len(set(scores.values())) > 1  # the checkpoints differ, so the choice matters
    best = min(checkpoints, key=score_key)
    assert cand["policy"] == best["policy"] and cand["path_error_rms_m"] == best["path_error_rms_m"]
    for (w1, _), (w2, _) in zip(load_policy(out / "mine.json").layers,
                                load_policy(best["policy"]).layers, strict=True):  # fmt: skip
        np.testing.assert_array_equal(w1, w2)
    assert ship["rule"].startswith("per seed the snapshot or final policy")
    assert main(["ship", "x", str(run), "--snapshots", "--from-checkpoint",
                 "--out-dir", str(out)]) == 2  # fmt: skip
    assert "does not combine" in capsys.readouterr().err


def test_ship_guidance_change_scores_and_ships_every_candidate_under_the_change(tmp_path):
    run = tmp_path / "run"
    assert main(["train", "--algo", "td3", "--part", "1", "--total-steps", "400",
                 "--max-steps", "200", "--set", "train.learning_starts=200",
                 "--set", "train.chunk_steps=200", "--out", str(run), "--quiet"]) == 0  # fmt: skip
    out = tmp_path / "policies"
    assert main(["ship", "mine", str(run), "--validation", "2", "--max-time", "40",
                 "--guidance-change", "waypoint_switching=passing",
                 "--guidance-change", "turn_speed=0.3", "--out-dir", str(out)]) == 0  # fmt: skip
    meta = json.loads((out / "mine.json").read_text())
    change = {"waypoint_switching": "passing", "turn_speed": 0.3}
    assert meta["shipping"]["guidance_change"] == change
    assert "scored with" in meta["shipping"]["rule"]
    shipped = load_policy(out / "mine.json")
    assert shipped.task_overrides["waypoint_switching"] == "passing"
    assert shipped.task_overrides["turn_speed"] == 0.3
    trained = load_policy(run)
    # the run folder is left as it was
    assert trained.task_overrides["turn_speed"] is None  # no speed schedule
    assert trained.task_overrides["waypoint_switching"] == "sphere"
    for (w1, b1), (w2, b2) in zip(shipped.layers, trained.layers, strict=True):
        np.testing.assert_array_equal(w1, w2)
        np.testing.assert_array_equal(b1, b2)
    # the recorded score is the changed policy's (the same computation, so exact), and the
    # 0.3 speed factor in turns changes what the untrained actor does on these paths
    recorded = meta["shipping"]["candidates"][0]["path_error_rms_m"]
    changed = validation_scores(with_guidance(trained, change), 2, 40.0)["path_error_rms_m"]
    plain = validation_scores(trained, 2, 40.0)["path_error_rms_m"]
    assert recorded == changed
    assert abs(changed - plain) > 1e-6


def test_parse_guidance_change_reads_values_and_refuses_by_name():
    assert parse_guidance_change(["waypoint_switching=passing", "guidance_gain=0.2"]) == {
        "waypoint_switching": "passing", "guidance_gain": 0.2,
    }  # fmt: skip
    assert parse_guidance_change([]) == {}
    for item, msg in [
        ("waypoint_switching", "expected FIELD=VALUE"),
        ("observation=paper", "'observation' is not a guidance field"),
        ("waypoint_switching=bogus", "bogus"),
        ("turn_speed=fast", "turn_speed"),
    ]:
        with pytest.raises(ValueError, match=msg):
            parse_guidance_change([item])
    with pytest.raises(ValueError, match="given twice"):
        parse_guidance_change(["turn_speed=0.5", "turn_speed=0.4"])
    policy = load_policy("td3")
    before = json.dumps(policy.meta, sort_keys=True)
    changed = with_guidance(policy, {"waypoint_switching": "passing"})
    assert changed.task_overrides["waypoint_switching"] == "passing"
    assert json.dumps(policy.meta, sort_keys=True) == before  # the original is not touched
    assert with_guidance(policy, {}) is policy


def test_score_key_ranks_completion_before_rms():
    a = {"completion_rate": 1.0, "path_error_rms_m": 2.0}
    b = {"completion_rate": 0.9, "path_error_rms_m": 0.5}
    c = {"completion_rate": 1.0, "path_error_rms_m": 1.0}
    assert sorted([a, b, c], key=score_key) == [c, a, b]
    assert median_index([score_key(x) for x in (a, b, c)]) == 0


def test_ship_refuses_a_folder_without_a_policy(tmp_path, capsys):
    assert main(["ship", "x", str(tmp_path), "--out-dir", str(tmp_path / "o")]) == 2
    assert "no policy.json" in capsys.readouterr().err


@pytest.mark.parametrize("name, algo", [("td3-paper", "td3"), ("ddpg-paper", "ddpg")])
def test_shipped_policies_are_the_median_validation_seed_of_finished_runs(name, algo):
    assert name in available_policies()
    policy = load_policy(name)
    meta = policy.meta
    assert meta["algorithm"] == algo and meta["part"] == 2 and meta["task"]["kind"] == "path"
    ship = meta["shipping"]
    assert ship["name"] == name
    cands = ship["candidates"]
    assert len(cands) >= 3  # at least three seeds
    assert ship["chosen"] == cands[median_index([c["path_error_rms_m"] for c in cands])]["run"]
    assert "seeds 500-" in ship["rule"]  # validation paths, never the test path
    assert ship["retrain"].startswith(f"auvpf train --algo {algo} --seed {meta['seed']} ")
    # the shipped weights steer the right way: at cruise (u = 1.5 m/s, all else 0), a
    # heading error ψ_e = ψ_d − ψ of ±36° (±0.2 normalised by π) asks for yaw torque of its
    # sign, a pitch error θ_e of ±36° for pitch torque of its sign (a network that did not
    # learn to steer fails this half the time)
    names = meta["obs_names"]
    cruise = np.zeros(10, dtype=np.float32)
    cruise[names.index("u")] = 1.5 / meta["obs_max"]["u"]
    for err, channel in (("psi_e", 2), ("theta_e", 1)):
        for value in (-0.2, 0.2):
            obs = cruise.copy()
            obs[names.index(err)] = value
            action, _ = policy.predict(obs, deterministic=True)
            assert np.sign(action[channel]) == np.sign(value), (err, value, action)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """``auvpf paper`` once: its output folder and the metrics of each controller."""
    out = tmp_path_factory.mktemp("paper") / "paper"
    assert main(["paper", "--out", str(out)]) == 0
    return out, json.loads((out / "metrics.json").read_text())["controllers"]


def test_paper_command_evaluates_the_shipped_policies_and_the_pid(paper_run):
    out, metrics = paper_run
    optional = ("td3", "ddpg", "td3-residual", "ddpg-residual")
    recipe = {n for n in optional if n in available_policies()}
    assert set(metrics) == {"td3-paper", "ddpg-paper", "pid", "pid-slow", "pid-ilos", *recipe}
    assert metrics["pid"]["completed"] is True
    assert metrics["pid"]["path_error_rms_m"] < 1.0
    for name in ("td3-paper", "ddpg-paper", *recipe):
        # the learned entries are the shipped policies' own trajectories
        header = (out / "runs" / name / "paper" / "trajectory.csv").read_text().split("\n")[0]
        assert header.startswith("time,x,y,z")
        assert metrics[name]["steps"] > 1000
    report = (out / "report.md").read_text()
    from auvpf.cli.paper import PAPER_CONTROLLERS

    shown = [n for n in PAPER_CONTROLLERS if n in metrics]  # the command's order
    assert "| " + " | ".join(shown) + " |" in report
    for stem in ("fig7_path_3d", "fig8_path_errors", "fig9_control_inputs",
                 "fig10_kinematic_errors"):  # fmt: skip
        assert (out / "figures" / f"{stem}.png").stat().st_size > 5000


# The target: the shipped policies complete the paper's test path. They do
# not (README, "Results"): chosen by the median-validation-seed rule, the shipped
# TD3 loses the path after waypoint 5 and the shipped DDPG after waypoint 1. The
# marker is strict, so a shipped policy that completes the path fails this test
# until the marker is removed.
@pytest.mark.xfail(
    strict=True, reason="known miss: the shipped td3-paper and ddpg-paper lose the paper test path"
)
@pytest.mark.parametrize("name", ["td3-paper", "ddpg-paper"])
def test_shipped_learned_policies_complete_the_paper_test_path(paper_run, name):
    _, metrics = paper_run
    assert metrics[name]["completed"] is True
    assert metrics[name]["path_error_rms_m"] < 3.0


@pytest.mark.parametrize("name", ["td3", "ddpg"])
def test_shipped_recipe_policies_complete_the_paper_test_path(paper_run, name):
    """The recipe's target on the test path (README Results): chosen on suite:val only."""
    _, metrics = paper_run
    assert metrics[name]["completed"] is True
    assert metrics[name]["path_error_rms_m"] < 3.0


@pytest.mark.parametrize("name", ["td3", "ddpg"])
def test_shipped_recipe_policies_record_their_observation_and_the_snapshot_rule(name):
    policy = load_policy(name)
    assert policy.algorithm == name
    assert policy.obs_size == 13 and policy.meta["observation"] == "invariant_tau"
    overrides = policy.task_overrides
    assert {k: overrides.pop(k) for k in ("observation", "theta_d_max")} == {
        "observation": "invariant_tau", "theta_d_max": 0.5236,
    }  # fmt: skip
    # the rest of the controller's fields (filter, scales, lookahead) are the defaults
    defaults = TaskConfig().to_dict()
    assert overrides == {k: defaults[k] for k in overrides}
    assert set(overrides) == {"lookahead", "filter_time_constant", "filter_surge", "obs_max"}
    ship = policy.meta["shipping"]
    assert "suite:val" in ship["rule"] and "snapshot" in ship["rule"]
    assert "test" not in ship["rule"]
    cands = ship["candidates"]
    assert len(cands) == 3
    chosen = cands[median_index([score_key(c) for c in cands])]
    assert ship["chosen"] == chosen["run"]
    for c in cands:  # each seed's checkpoint is its best on validation
        assert score_key(c) == min(score_key(k) for k in c["checkpoints"])
    assert ship["retrain"].startswith(f"auvpf train --algo {name} --seed ")
    assert "--set agent.caps_temporal=2.0" in ship["retrain"]  # the recipe, not the paper
