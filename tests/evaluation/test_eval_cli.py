"""The evaluate, compare and plot-training commands on real files."""

from __future__ import annotations

import json

import pytest

from auvpf.cli import main

KEYS = ("completed", "completion_time_s", "path_error_rms_m", "path_error_max_m",
        "cross_track_rms_m", "vertical_track_rms_m", "chattering_index", "effort")  # fmt: skip


def test_evaluate_pid_on_a_path_file_writes_trajectories_metrics_and_figures(
    short_path_file, tmp_path
):
    out = tmp_path / "eval"
    rc = main(["evaluate", "--policy", "pid", "--scenario", str(short_path_file),
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    pid = metrics["controllers"]["pid"]
    for k in KEYS:
        assert k in pid, k
    assert pid["completed"] is True
    assert set(pid["effort"]) == {"tau_u", "tau_q", "tau_r"}
    assert metrics["scenario"]["path_file"] == str(short_path_file)
    run = out / "runs" / "pid" / "short"
    header = (run / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert {"time", "x", "tau_q", "action_r", "psi_d", "u_e", "path_error",
            "waypoint_index", "reward_smoothing"} <= set(header)  # fmt: skip
    assert (run / "waypoints.csv").read_text().startswith("x,y,z\n0,0,20")
    for stem in ("fig7_path_3d", "fig8_path_errors", "fig9_control_inputs",
                 "fig10_kinematic_errors"):  # fmt: skip
        assert (out / "figures" / f"{stem}.png").stat().st_size > 5000
        assert not (out / "figures" / f"{stem}.pdf").exists()  # PDFs only with --pdf
    assert "figures/fig7_path_3d.png" in (out / "report.md").read_text()


def test_compare_two_controllers_over_seeds_gives_runs_and_aggregate(short_path_file, tmp_path):
    gains = tmp_path / "soft.json"
    gains.write_text(json.dumps({"heading_kp": 2.0, "heading_kd": 2.0}))
    out = tmp_path / "cmp"
    rc = main(["compare", "tuned=pid", f"soft=pid:{gains}", "--scenario", str(short_path_file),
               "--seeds", "2", "--no-figures", "--out", str(out)])  # fmt: skip
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["controllers"]) == ["tuned", "soft"]
    for entry in metrics["controllers"].values():
        assert list(entry["runs"]) == ["seed_1000", "seed_1001"]
        agg = entry["aggregate"]["path_error_rms_m"]
        values = [r["path_error_rms_m"] for r in entry["runs"].values()]
        assert agg["mean"] == pytest.approx(sum(values) / 2)
        assert min(values) <= agg["ci95"][0] <= agg["ci95"][1] <= max(values)
        assert entry["path_error_rms_m"] == pytest.approx(agg["mean"])
    report = (out / "report.md").read_text()
    assert "| metric | tuned | soft |" in report
    assert not (out / "figures").exists()


def test_compare_pools_a_comma_group_into_one_entry_across_members_and_runs(
    short_path_file, tmp_path
):
    gains = tmp_path / "soft.json"
    gains.write_text(json.dumps({"heading_kp": 2.0, "heading_kd": 2.0}))
    out = tmp_path / "cmp"
    rc = main(["compare", f"both=pid,pid:{gains}", "tuned=pid", f"soft=pid:{gains}",
               "--scenario", str(short_path_file), "--seeds", "2", "--no-figures",
               "--save-trajectories", "--out", str(out)])  # fmt: skip
    assert rc == 0
    ctrl = json.loads((out / "metrics.json").read_text())["controllers"]
    both = ctrl["both"]
    assert list(both["runs"]) == ["s0-seed_1000", "s0-seed_1001", "s1-seed_1000", "s1-seed_1001"]
    assert both["members"] == {"s0": "pid", "s1": f"pid:{gains}"}
    # the pooled runs are the members' own runs (same seeds, deterministic); they are other
    # lanes of the batch, where XLA's CPU code may differ in the last float32 bits, so they
    # agree to the PID regression pins' tolerance (1e-6 relative), not to the bit
    for member, single in (("s0", "tuned"), ("s1", "soft")):
        for run in ("seed_1000", "seed_1001"):
            assert both["runs"][f"{member}-{run}"]["path_error_rms_m"] == pytest.approx(
                ctrl[single]["runs"][run]["path_error_rms_m"], rel=1e-6
            )
    values = [r["path_error_rms_m"] for r in both["runs"].values()]
    assert both["aggregate"]["path_error_rms_m"]["n"] == 4
    assert both["path_error_rms_m"] == pytest.approx(sum(values) / 4)
    assert (out / "runs" / "both" / "s1-seed_1001" / "trajectory.csv").is_file()
    assert main(["compare", "bad=pid,,pid", "--scenario", str(short_path_file),
                 "--out", str(tmp_path / "x")]) == 2  # fmt: skip


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "missing_policy.npz", "--scenario", "paper"], "missing_policy"),
        (["--policy", "pid", "--scenario", "nowhere.csv"], "no such path file"),
        (["--policy", "pid", "--scenario", "BAD"], "row 2"),
        (["--policy", "pid", "--scenario", "paper", "--current", "1,x,0"], "VX,VY,VZ"),
        (["--policy", "pid", "--scenario", "paper", "--seeds", "2"], "deterministic"),
    ],
)
def test_evaluate_errors_are_clear_and_write_nothing(tmp_path, capsys, args, message):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n0,0,0\n5,5\n")
    args = [str(bad) if a == "BAD" else a for a in args]
    out = tmp_path / "out"
    assert main(["evaluate", *args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]


def test_malformed_policy_file_is_refused(tmp_path, capsys):
    f = tmp_path / "policy.json"
    f.write_text("{not json")
    assert main(["compare", f"a={f}", "--scenario", "paper", "--out", str(tmp_path / "o")]) == 2
    assert "policy" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_non_empty_output_needs_overwrite(short_path_file, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    args = ["evaluate", "--policy", "pid", "--scenario", str(short_path_file), "--no-figures",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert main([*args, "--overwrite"]) == 0
    # --overwrite replaces only this command's files: the user's keep.txt stays;
    # no figures and no --save-trajectories: no trajectory is written
    assert sorted(p.name for p in out.iterdir()) == [".auvpf-output.json", "keep.txt",
                                                     "metrics.json", "report.md"]  # fmt: skip
    assert (out / "keep.txt").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.csv"]  # no temp left


def write_episodes(folder, rewards_by_part):
    folder.mkdir(parents=True)
    lines = ["part,episode,global_step,reward,reward_avg,length,success,critic_loss,"
             "actor_loss,steps_per_s,wall_time_s"]  # fmt: skip
    for part, rewards in rewards_by_part.items():
        for i, r in enumerate(rewards):
            lines.append(f"{part},{i},{i * 100},{r},{r},100,0,0.1,0.2,500,{i}")
    (folder / "episodes.csv").write_text("\n".join(lines) + "\n")


def test_plot_training_draws_fig6_from_seed_folders(tmp_path):
    run = tmp_path / "td3"
    for s in (0, 1):
        write_episodes(run / f"seed_{s}", {1: [-500 + 10 * i + s for i in range(30)],
                                           2: [-300 + 5 * i for i in range(40)]})  # fmt: skip
    single = tmp_path / "ddpg"
    write_episodes(single, {1: list(range(30)), 2: list(range(40))})
    out = tmp_path / "fig6"
    assert main(["plot-training", str(run), f"DDPG={single}", "--out", str(out), "--pdf"]) == 0
    assert (out / "fig6_training_rewards.png").stat().st_size > 5000
    assert (out / "fig6_training_rewards.pdf").read_bytes()[:4] == b"%PDF"


def test_plot_training_errors(tmp_path, capsys):
    assert main(["plot-training", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "no such folder" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "episodes.csv").write_text("part,episode\n1,0\n")
    assert main(["plot-training", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "missing column(s) reward" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_compare_runs_a_saved_mlp_policy_beside_the_pid(short_path_file, tmp_path):
    import numpy as np

    from auvpf.control.policy import save_policy

    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.1, (10, 8)), np.zeros(8)), (rng.normal(0, 0.1, (8, 3)), np.zeros(3))]
    saved = save_policy(tmp_path / "tiny" / "policy", layers, {"algorithm": "td3"})
    out = tmp_path / "cmp"
    rc = main(["compare", f"tiny={saved}", "pid=pid", "--scenario", str(short_path_file),
               "--max-time", "20", "--no-figures", "--save-trajectories",
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    tiny = metrics["controllers"]["tiny"]
    assert tiny["completed"] is False  # the path is ~100 m: nothing finishes it in 20 s
    assert tiny["duration_s"] == pytest.approx(20.0, abs=0.05)
    rows = (out / "runs" / "tiny" / "short" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 200


def test_policy_trained_with_other_observation_maxima_is_refused(short_path_file, tmp_path, capsys):
    import numpy as np

    from auvpf.control.policy import save_policy

    layers = [(np.zeros((10, 4)), np.zeros(4)), (np.zeros((4, 3)), np.zeros(3))]
    saved = save_policy(tmp_path / "p", layers, {"algorithm": "td3", "obs_max": {"u": 3.0}})
    out = tmp_path / "o"
    rc = main(["evaluate", "--policy", str(saved), "--scenario", str(short_path_file),
               "--out", str(out)])  # fmt: skip
    assert rc == 2
    assert "obs_max.u = 3.0" in capsys.readouterr().err
    assert not out.exists()


def test_compare_says_why_each_run_ended(short_path_file, tmp_path):
    # the PID completes the short path in about two minutes; 30 s is a time limit
    out = tmp_path / "cmp"
    rc = main(["compare", "pid=pid", "--scenario", str(short_path_file), "--seeds", "2",
               "--max-time", "30", "--no-figures", "--out", str(out)])  # fmt: skip
    assert rc == 0
    entry = json.loads((out / "metrics.json").read_text())["controllers"]["pid"]
    assert [r["ended"] for r in entry["runs"].values()] == ["time limit", "time limit"]
    assert entry["ended"] == {"time limit": 2}
    assert "| how runs ended | time limit 2 |" in (out / "report.md").read_text()
    out2 = tmp_path / "cmp2"
    assert main(["compare", "pid=pid", "--scenario", str(short_path_file),
                 "--no-figures", "--out", str(out2)]) == 0  # fmt: skip
    entry = json.loads((out2 / "metrics.json").read_text())["controllers"]["pid"]
    assert entry["completed"] is True and entry["ended"] == {"completed": 1}
    assert entry["runs"]["short"]["ended"] == "completed"


def test_compare_in_float32_records_its_precision_and_stays_within_float32_rounding(
    short_path_file, tmp_path
):
    """``--precision float32``: recorded in metrics.json; a tiny MLP's 20 s run within the
    stated tolerance of float64's (docs/evaluation.md, Precision); the default is float64."""
    import numpy as np

    from auvpf.control.policy import save_policy

    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.1, (10, 8)), np.zeros(8)), (rng.normal(0, 0.1, (8, 3)), np.zeros(3))]
    saved = save_policy(tmp_path / "tiny" / "policy", layers, {"algorithm": "td3"})
    got = {}
    for prec in ("float64", "float32"):
        out = tmp_path / prec
        extra = ["--precision", prec] if prec == "float32" else []
        rc = main(["compare", f"tiny={saved}", "--scenario", str(short_path_file),
                   "--max-time", "20", "--no-figures", "--out", str(out), *extra])  # fmt: skip
        assert rc == 0
        got[prec] = json.loads((out / "metrics.json").read_text())
        assert got[prec]["precision"] == prec
    a, b = (got[p]["controllers"]["tiny"] for p in ("float64", "float32"))
    assert b["path_error_rms_m"] == pytest.approx(a["path_error_rms_m"], rel=0.02)
