"""Bad input to every command is one line (exit status 2) naming the file, the field and
the value, refused before anything is computed or written: names that would point
elsewhere, files a command did not create, counts without a bound, non-finite or
malformed policies, impossible paths."""

from __future__ import annotations

import hashlib
import io
import json

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import PolicyError, load_policy, save_policy

LAYERS = [(np.full((10, 4), 0.1, np.float32), np.zeros(4, np.float32)),
          (np.full((4, 3), 0.2, np.float32), np.zeros(3, np.float32))]  # fmt: skip


def one_error(err: str, command: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith(f"auvpf {command}: error:")]
    assert len(lines) == 1, err
    return lines[0]


def argparse_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


def policy(tmp_path, name="p", arrays=None, meta=None) -> str:
    """A small policy; ``arrays``/``meta`` change its files (the checksum kept valid)."""
    js = save_policy(tmp_path / name / "policy", LAYERS, {"algorithm": "td3"})
    npz = js.with_suffix(".npz")
    data = dict(np.load(npz))
    if arrays:
        arrays(data)
        buf = io.BytesIO()
        np.savez(buf, **data)
        npz.write_bytes(buf.getvalue())
    m = json.loads(js.read_text())
    m["sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    if meta:
        meta(m)
    js.write_text(json.dumps(m))
    return str(js)


# ------------------------------------------------------------------- ship
@pytest.mark.parametrize("name", ["../victim", "a/b", "", "/tmp/abs", "..", ".hidden", "x y"])
def test_ship_refuses_a_name_that_is_not_a_plain_name(tmp_path, monkeypatch, capsys, name):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "victim.json").write_text("mine")
    (tmp_path / "od").mkdir()
    assert main(["ship", name, "nowhere", "--out-dir", "od"]) == 2
    err = one_error(capsys.readouterr().err, "ship")
    assert f"shipped name {name!r}: expected a plain name" in err
    assert (tmp_path / "victim.json").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["od", "victim.json"]
    assert list((tmp_path / "od").iterdir()) == []


def test_ship_refuses_to_replace_a_shipped_policy_without_overwrite(tmp_path, capsys):
    out = tmp_path / "od"
    out.mkdir()
    (out / "mine.npz").write_bytes(b"theirs")
    assert main(["ship", "mine", "nowhere", "--out-dir", str(out)]) == 2
    err = one_error(capsys.readouterr().err, "ship")
    assert f"output {out / 'mine.npz'}: the file exists; pass --overwrite" in err
    assert (out / "mine.npz").read_bytes() == b"theirs"
    # with --overwrite the name check passes and the next check (the runs) speaks
    assert main(["ship", "mine", str(tmp_path / "nowhere"), "--out-dir", str(out),
                 "--overwrite"]) == 2  # fmt: skip
    assert "nowhere" in one_error(capsys.readouterr().err, "ship")


@pytest.mark.parametrize("item, msg", [
    ("waypoint_switching=bogus", "waypoint_switching"),
    ("observation=paper", "'observation' is not a guidance field"),
    ("turn_speed", "expected FIELD=VALUE"),
])  # fmt: skip
def test_ship_refuses_a_bad_guidance_change_before_anything_is_read(tmp_path, capsys, item, msg):
    out = tmp_path / "od"
    assert main(["ship", "mine", str(tmp_path / "nowhere"), "--out-dir", str(out),
                 "--guidance-change", item]) == 2  # fmt: skip
    err = one_error(capsys.readouterr().err, "ship")
    assert "--guidance-change" in err and msg in err
    assert not out.exists()


# ------------------------------------------------------------------- tune-pid
def test_tune_pid_refuses_to_replace_its_out_file_before_the_search(tmp_path, capsys):
    out = tmp_path / "gains.json"
    out.write_text("mine")
    assert main(["tune-pid", "--paths", "1", "--out", str(out)]) == 2
    err = one_error(capsys.readouterr().err, "tune-pid")
    assert f"output {out}: the file exists; pass --overwrite to replace it" in err
    assert out.read_text() == "mine"
    assert main(["tune-pid", "--out", str(tmp_path)]) == 2
    assert "is a folder" in one_error(capsys.readouterr().err, "tune-pid")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["tune-pid", "--random", "-1"], "argument --random: -1 is outside [0, 10000]"),
        (["tune-pid", "--paths", "501"], "argument --paths: 501 is outside [1, 500]"),
        (["tune-pid", "--rounds", "x"], "argument --rounds: not an integer: 'x'"),
        (["tune-pid", "--max-time", "nan"], "argument --max-time: 'nan': must be at least 0.1"),
        (["evaluate", "--policy", "pid", "--scenario", "part2", "--seeds", "10000000",
          "--out", "o"], "argument --seeds: 10000000 is outside [1, 10000] (runs)"),
        (["evaluate", "--policy", "pid", "--scenario", "part2", "--seed-start", "-5",
          "--out", "o"], "argument --seed-start: -5 is outside [0, "),
        (["evaluate", "--policy", "pid", "--scenario", "paper", "--max-time", "1e9",
          "--out", "o"], "'1e9': must be at least 0.1 s (one control step) and at most 100000 s"),
        (["train", "--seed", "-1", "--out", "o"], "argument --seed: -1 is outside [0, 2147483647]"),
        (["ship", "x", "r", "--validation", "0"], "argument --validation: 0 is outside [1, 10000]"),
        (["simulate", "--steps", "0"], "argument --steps: 0 is outside [1, 1000000]"),
        (["robustness", "--policy", "pid", "--paths", "100000", "--out", "o"],
         "'100000': must be from 1 to 10000"),
        (["plot-training", "r", "--window", "0", "--out", "o"], "--window: 0 is outside [1, "),
    ],
)  # fmt: skip
def test_every_count_and_time_has_a_stated_bound(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert message in argparse_error(capsys, argv)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- train
@pytest.mark.parametrize(
    ("seeds", "message"),
    [
        ("0,0", "--seeds '0,0': seed 0 appears twice"),
        ("0,,1", "--seeds '0,,1': an empty item"),
        ("0,x", "--seeds '0,x': 'x' is not an integer seed"),
        ("-1", "--seeds '-1': seed -1 is outside [0, 2147483647]"),
        ("", "--seeds '': an empty item"),
    ],
)
def test_train_refuses_bad_seed_lists_before_anything_runs(tmp_path, capsys, seeds, message):
    out = tmp_path / "run"
    assert main(["train", "--seeds", seeds, "--out", str(out), "--quiet"]) == 2
    assert message in one_error(capsys.readouterr().err, "train")
    assert not out.exists()


@pytest.mark.parametrize(
    "extra",
    [["--set", "agent.gamma=0.5"], ["--algo", "ddpg"], ["--seed", "3"], ["--seed", "0"],
     ["--total-steps", "10"]],
)  # fmt: skip
def test_resume_refuses_options_it_would_ignore(tmp_path, capsys, extra):
    assert main(["train", "--resume", str(tmp_path), *extra]) == 2
    err = one_error(capsys.readouterr().err, "train")
    assert f"--resume continues {tmp_path} with its own config.json and run.json" in err
    assert f"it does not take {extra[0]}" in err


# ------------------------------------------------------------------- policies
@pytest.mark.parametrize(
    ("arrays", "meta", "message"),
    [
        (lambda d: d["layer0/kernel"].__setitem__((0, 0), np.nan), None,
         "layer0/kernel holds 1 non-finite value(s) (NaN or inf)"),
        (lambda d: d.__setitem__("layer1/bias", np.array([np.inf, 0, 0], np.float32)), None,
         "layer1/bias holds 1 non-finite value(s)"),
        (lambda d: d.__setitem__("layer0/kernel", d["layer0/kernel"].astype(np.complex64)),
         None, "layer0/kernel has dtype complex64; a policy's weights are real floats"),
        (None, lambda m: m.__setitem__("weights", 5), "weights = 5: expected the name of a .npz"),
        (None, lambda m: m.__setitem__("weights", "../x.npz"), "weights = '../x.npz'"),
        (None, lambda m: m.__setitem__("network", "mlp"),
         "network = 'mlp': expected a table with layer_sizes"),
        (None, lambda m: m["network"].__setitem__("layer_sizes", [10, "4", 3]),
         "expected a table with layer_sizes"),
        (None, lambda m: m.__setitem__("task", 7), "task = 7: expected a table"),
    ],
)  # fmt: skip
def test_a_malformed_or_non_finite_policy_is_refused_naming_its_file(tmp_path, arrays, meta,
                                                                     message):  # fmt: skip
    js = policy(tmp_path, arrays=arrays, meta=meta)
    with pytest.raises(PolicyError) as exc:
        load_policy(js)
    assert message in str(exc.value)
    assert str(tmp_path / "p" / "policy") in str(exc.value)


def test_an_unknown_observation_is_refused_not_ignored(tmp_path):
    pol = load_policy(policy(tmp_path, meta=lambda m: m.__setitem__("observation", "sonar")))
    known = r"policy\.json: observation = 'sonar' is not an observation auvpf knows \(known: "
    with pytest.raises(PolicyError, match=known):
        pol.task_overrides  # noqa: B018
    task = {"kind": "path", "config": {"observation": "paper"}}
    js = policy(tmp_path, name="q", meta=lambda m: m.update(observation="invariant", task=task))
    with pytest.raises(PolicyError, match=r"disagrees with task\.config\.observation = 'paper'"):
        load_policy(js).task_overrides  # noqa: B018


def test_evaluate_and_export_refuse_a_non_finite_policy(tmp_path, capsys):
    js = policy(tmp_path, arrays=lambda d: d["layer0/kernel"].__setitem__((1, 1), np.nan))
    out = tmp_path / "x.onnx"
    assert main(["export", js, "--out", str(out)]) == 2
    err = one_error(capsys.readouterr().err, "export")
    assert f"{tmp_path / 'p' / 'policy.npz'}: layer0/kernel holds 1 non-finite" in err
    assert not out.exists()
    assert main(["evaluate", "--policy", js, "--scenario", "paper", "--no-figures",
                 "--out", str(tmp_path / "ev")]) == 2  # fmt: skip
    assert "policy.npz: layer0/kernel holds 1 non-finite" in one_error(
        capsys.readouterr().err, "evaluate"
    )
    assert not (tmp_path / "ev").exists()


def test_save_policy_writes_nothing_non_finite(tmp_path):
    bad = [(np.full((10, 3), np.nan, np.float32), np.zeros(3, np.float32))]
    with pytest.raises(PolicyError, match="layer0/kernel holds non-finite values"):
        save_policy(tmp_path / "policy", bad, {"algorithm": "td3"})
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- path files
def test_a_path_above_the_sea_surface_is_refused_naming_the_file_and_row(tmp_path, capsys):
    f = tmp_path / "climb.csv"
    f.write_text("x,y,z\n0,0,20\n100,0,0\n200,0,-40\n")
    assert main(["evaluate", "--policy", "pid", "--scenario", str(f), "--no-figures",
                 "--out", str(tmp_path / "o")]) == 2  # fmt: skip
    err = one_error(capsys.readouterr().err, "evaluate")
    assert f"{f}: row 3 has z = -40 m, above the sea surface" in err
    assert not (tmp_path / "o").exists()


def test_path_file_errors_are_one_line_naming_the_file(tmp_path, capsys):
    from auvpf.evaluation.scenarios import make_scenario

    with pytest.raises(ValueError, match=r"is a folder, not a path file"):
        make_scenario(str(tmp_path))
    yml = tmp_path / "p.yaml"
    yml.write_text("waypoints:\n  - [0, 0, 20\n  - [1, 2, 3]\n")
    assert main(["evaluate", "--policy", "pid", "--scenario", str(yml),
                 "--out", str(tmp_path / "o")]) == 2  # fmt: skip
    err = one_error(capsys.readouterr().err, "evaluate")
    assert f"{yml}: not valid YAML:" in err
    short = tmp_path / "short.csv"
    short.write_text("x,y,z\n0,0,20\n1,0,20\n")
    with pytest.raises(ValueError, match=rf"{short}: every waypoint is within 5 m of the start"):
        make_scenario(short)
    from auvpf.guidance.path import PathFileError, load_waypoints

    with pytest.raises(PathFileError, match=r"is a folder, not a file"):
        load_waypoints(tmp_path)


def test_plot_training_names_a_non_utf8_log(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "episodes.csv").write_bytes(b"part,episode,reward\n1,1,\xff\n")
    assert main(["plot-training", str(run), "--out", str(tmp_path / "o")]) == 2
    err = one_error(capsys.readouterr().err, "plot-training")
    assert f"{run / 'episodes.csv'}: not UTF-8 text (byte 0xff" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--policy", "pid", "--name", "../../escaped"],
         "--name '../../escaped': expected a plain name"),
        (["compare", "..=pid", "b=pid"], "controller name '..': expected a plain name"),
        (["robustness", "--policy", "a/b=pid"], "controller name 'a/b': expected a plain name"),
    ],
)  # fmt: skip
def test_a_controller_name_stays_inside_the_output(tmp_path, monkeypatch, capsys, argv, message):
    """A controller's name is a folder of the output (``runs/<name>/``): a plain name."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    rest = ["--scenario", "paper", "--no-figures"] if argv[0] != "robustness" else []
    assert main([*argv, *rest, "--out", "o"]) == 2
    assert message in one_error(capsys.readouterr().err, argv[0])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["work"]
