"""``auvpf train`` on real task cores: run folders, parts, --init, seeds, SIGKILL and --resume."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import load_policy
from auvpf.training.logs import CSV_COLUMNS

# tiny networks and short episodes: these tests check the machinery, not learning
TINY = [
    "--set",
    "agent.actor_hidden=[16]",
    "--set",
    "agent.critic_hidden=[16]",
    "--set",
    "agent.batch_size=16",
    "--set",
    "agent.buffer_size=2000",
    "--set",
    "train.learning_starts=100",
    "--set",
    "train.chunk_steps=100",
    "--set",
    "train.tensorboard=false",
    "--quiet",
]


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        return list(reader)


def test_two_part_run_writes_the_documented_folder(tmp_path):
    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "--algo",
            "ddpg",
            "--out",
            str(out),
            "--episodes",
            "3",
            "--max-steps",
            "60",
            "--seed",
            "1",
            *TINY,
        ]
    )
    assert rc == 0
    for name in (
        "config.json",
        "run.json",
        "command.txt",
        "episodes.csv",
        "checkpoint.json",
        "policy.npz",
        "policy.json",
        "part1/policy.json",
        "part1/checkpoint.json",
        "part2/policy.json",
        "part2/checkpoint.json",
    ):
        assert (out / name).is_file(), name
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["agent"]["n_critics"] == 1 and cfg["part2"]["max_steps"] == 60
    assert "--algo ddpg" in (out / "command.txt").read_text()
    r = rows(out / "episodes.csv")
    assert [(int(x["part"]), int(x["episode"])) for x in r] == [
        (1, 1),
        (1, 2),
        (1, 3),
        (2, 1),
        (2, 2),
        (2, 3),
    ]
    steps = [int(x["global_step"]) for x in r]
    assert steps == sorted(steps) and steps[2] == 180  # Part I episodes run to the limit
    rewards = [float(x["reward"]) for x in r[:3]]
    assert float(r[2]["reward_avg"]) == pytest.approx(np.mean(rewards), rel=1e-4)
    final, p1 = load_policy(out), load_policy(out / "part1")
    assert final.algorithm == "ddpg" and final.meta["task"]["kind"] == "path"
    assert p1.meta["task"]["kind"] == "attitude"
    assert not np.array_equal(final.layers[0][0], p1.layers[0][0])  # Part II trained on

    # Part II alone, from Part I's networks of that run
    out2 = tmp_path / "p2"
    assert (
        main(
            [
                "train",
                "--algo",
                "ddpg",
                "--part",
                "2",
                "--init",
                str(out),
                "--out",
                str(out2),
                "--episodes",
                "1",
                "--max-steps",
                "60",
                *TINY,
            ]
        )
        == 0
    )
    r2 = rows(out2 / "episodes.csv")
    assert len(r2) == 1 and r2[0]["part"] == "2"
    assert int(r2[0]["global_step"]) == 180 + 60  # global step continues from Part I


def test_unknown_config_key_is_an_error_naming_key_and_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[train]\nchunk_step = 5\n")
    assert main(["train", "--config", str(f), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "train.chunk_step" in err


@pytest.mark.slow
def test_several_seeds_in_one_process_get_one_folder_each(tmp_path):
    out = tmp_path / "seeds"
    assert (
        main(
            [
                "train",
                "--part",
                "1",
                "--seeds",
                "0,1",
                "--parallel",
                "vmap",
                "--out",
                str(out),
                "--episodes",
                "2",
                "--max-steps",
                "50",
                *TINY,
            ]
        )
        == 0
    )
    a, b = load_policy(out / "seed_0"), load_policy(out / "seed_1")
    assert (a.meta["seed"], b.meta["seed"]) == (0, 1)
    assert not np.array_equal(a.layers[0][0], b.layers[0][0])
    assert len(rows(out / "seed_0" / "episodes.csv")) == 2
    assert json.loads((out / "run.json").read_text())["seeds"] == [0, 1]


def _cmd(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "auvpf.cli",
        "train",
        "--part",
        "1",
        "--out",
        str(out),
        "--total-steps",
        "6000",
        "--episodes",
        "1000",
        "--max-steps",
        "150",
        "--set",
        "train.checkpoint_every=1000",
        *TINY,
    ]


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


@pytest.mark.slow
def test_sigkill_then_resume_ends_bitwise_where_the_uninterrupted_run_ends(tmp_path):
    env = {
        **os.environ,
        "JAX_COMPILATION_CACHE_DIR": str(tmp_path / "jax-cache"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
    }
    env.pop("AUVPF_FAULT", None)
    full, cut = tmp_path / "full", tmp_path / "cut"
    ref = subprocess.Popen(_cmd(full), env=env)
    # the kill is a named fault point (auvpf.storage), not a moment caught by polling: the
    # 25th pass between two chunks of 100 steps, at step 2,500, half-way between the
    # checkpoints of steps 2,000 and 3,000 and while no file is being written
    victim = subprocess.run(_cmd(cut), env={**env, "AUVPF_FAULT": "chunk=25"},
                            capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert victim.returncode == -signal.SIGKILL, victim.stderr[-2000:]
    at = json.loads((cut / "checkpoint.json").read_text())["global_step"]
    assert at == 2000 and not (cut / "policy.json").exists()
    logged = [int(r["global_step"]) for r in rows(cut / "episodes.csv")]
    assert max(logged) > at  # episodes after the checkpoint were logged, then lost to the kill

    resumed = subprocess.run(
        [sys.executable, "-m", "auvpf.cli", "train", "--resume", str(cut), "--quiet"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming from global step {at}" in resumed.stderr
    assert ref.wait(timeout=300) == 0

    a, b = _arrays(full / "policy.npz"), _arrays(cut / "policy.npz")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    ca = _arrays(full / json.loads((full / "checkpoint.json").read_text())["arrays"])
    cb = _arrays(cut / json.loads((cut / "checkpoint.json").read_text())["arrays"])
    assert ca.keys() == cb.keys() and len(ca) > 20  # networks, targets, optimizers, buffer...
    assert all(np.array_equal(ca[k], cb[k]) for k in ca)
    keep = ("part", "episode", "global_step", "reward", "reward_avg", "length", "critic_loss")
    ra, rb = rows(full / "episodes.csv"), rows(cut / "episodes.csv")
    assert [[x[k] for k in keep] for x in ra] == [[x[k] for k in keep] for x in rb]
    assert "--resume" in (cut / "command.txt").read_text()


PLUGIN = """
from auvpf.tasks.observations import OBSERVATIONS, Observation, register_observation

inv = OBSERVATIONS["invariant"]
register_observation(Observation("plug_obs", (*inv.names, "depth"), (*inv.units, "m"),
                                 lambda core, s, *e: __import__("jax").numpy.concatenate(
                                     [inv.fn(core, s, *e), s.eta[2:3]]),
                                 scale=(*inv.scale, 100.0)))
"""


@pytest.mark.slow
def test_a_plugin_variant_reaches_the_spawned_seeds_and_a_fresh_evaluation(tmp_path):
    """docs/extending.md: a variant registered by a module of ``task.plugins`` is known
    to the seeds' own processes (``--parallel processes``) and to a later ``auvpf
    evaluate`` of their policy in a fresh process, neither of which imports it itself."""
    (tmp_path / "plug_mod.py").write_text(PLUGIN, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")]).strip(os.pathsep)}  # fmt: skip
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "auvpf.cli", "train", "--part", "1", "--seeds", "0,1",
           "--parallel", "processes", "--out", str(out), "--episodes", "2",
           "--max-steps", "50", *TINY, "--set", 'task.plugins=["plug_mod"]',
           "--set", 'task.observation="plug_obs"']  # fmt: skip
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    for seed in (0, 1):
        meta = json.loads((out / f"seed_{seed}" / "policy.json").read_text())
        assert meta["obs_names"][-1] == "depth" and meta["seed"] == seed
        assert meta["task"]["config"]["plugins"] == ["plug_mod"]
    ev = [
        sys.executable,
        "-m",
        "auvpf.cli",
        "evaluate",
        "--policy",
        str(out / "seed_0"),
        "--scenario",
        "part2",
        "--seeds",
        "1",
        "--out",
        str(tmp_path / "ev"),
        "--no-figures",
        "--save-trajectories",
    ]
    done = subprocess.run(ev, env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    # the evaluation ran that policy (its plugin observation) on part2, and its numbers are
    # the metrics of the trajectory it saved, recomputed here
    from auvpf.evaluation.metrics import compute_metrics
    from auvpf.trajectory import load_run

    metrics = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert metrics["scenario"]["name"] == "part2" and len(metrics["scenario"]["runs"]) == 1
    ((name, entry),) = metrics["controllers"].items()
    (run,) = (tmp_path / "ev" / "runs" / name).iterdir()
    tr = load_run(run)
    assert entry["steps"] == len(tr) > 0
    want = compute_metrics(tr.columns, tr.waypoints)
    for k in ("path_error_rms_m", "path_error_max_m", "completed", "effort_tau_q"):
        assert entry[k] == pytest.approx(want[k], rel=1e-6), k
