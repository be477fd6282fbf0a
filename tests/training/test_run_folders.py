"""Run folders of ``auvpf train``: refused overwrites, locks, a resume that
repairs what a kill left, non-finite values and bad input as one clear line.

One small run is trained once (module fixture) and copied for each test that damages it;
resuming a complete run compiles nothing, so these tests are quick.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import load_policy
from auvpf.storage import LOCK_NAME, RunLock
from auvpf.training.logs import CSV_COLUMNS, EpisodeLog, LogError, read_episode_rows

TINY = [
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "agent.batch_size=16", "--set", "agent.buffer_size=1000",
    "--set", "train.learning_starts=100", "--set", "train.chunk_steps=100",
    "--set", "train.tensorboard=false", "--quiet",
]  # fmt: skip
BUDGET = ["--part", "1", "--total-steps", "600", "--episodes", "100", "--max-steps", "100",
          "--set", "train.checkpoint_every=200", "--set", "train.snapshot_every=300"]  # fmt: skip


def errors(err: str) -> list[str]:
    assert "Traceback" not in err, err
    return [ln for ln in err.splitlines() if ln.startswith("auvpf train: error:")]


@pytest.fixture(scope="module")
def done_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("done") / "run"
    assert main(["train", "--out", str(out), *BUDGET, *TINY]) == 0
    return out


@pytest.fixture
def run(done_run, tmp_path):
    """A copy of the complete run, to damage."""
    out = tmp_path / "run"
    shutil.copytree(done_run, out)
    return out


def arrays(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def files(folder):
    skip = ("command.txt", LOCK_NAME)
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file() and p.name not in skip}


def test_the_run_folder_and_its_snapshots(done_run):
    assert (done_run / "policy.json").is_file() and (done_run / "part1" / "policy.json").is_file()
    snaps = sorted(p.name for p in (done_run / "part1" / "snapshots").glob("*.json"))
    assert snaps == ["step_000000300.json", "step_000000600.json"]
    snap = load_policy(done_run / "part1" / "snapshots" / "step_000000600.json")
    final = load_policy(done_run)
    assert snap.meta["global_step"] == 600 and final.meta["global_step"] == 600
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(snap.layers, final.layers, strict=True))
    prev = json.loads((done_run / "checkpoint.prev.json").read_text())
    assert prev["global_step"] == 600 and not prev["part_done"]  # the fallback is kept
    assert json.loads((done_run / "checkpoint.json").read_text())["part_done"]


# ----------------------------------------------------------------------- defect 2
def test_train_out_refuses_an_existing_run_and_changes_nothing(run, capsys):
    before = files(run)
    assert main(["train", "--out", str(run), "--seed", "5", *BUDGET, *TINY]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert "is a training run folder" in err and f"--resume {run}" in err
    assert files(run) == before


def test_train_out_on_a_non_run_folder_needs_overwrite_and_never_clobbers(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "config.json").write_text('{"mine": true}')
    assert main(["train", "--out", str(out), *BUDGET, *TINY]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert "not empty" in err and "--overwrite" in err
    assert main(["train", "--out", str(out), "--overwrite", *BUDGET, *TINY]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert f"{out / 'config.json'}: exists" in err
    assert (out / "config.json").read_text() == '{"mine": true}'
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]


# ----------------------------------------------------------------------- defect 3
def test_a_second_writer_is_refused_naming_the_first(run, tmp_path, capsys):
    with RunLock(run, "the test"):
        assert main(["train", "--resume", str(run), "--quiet"]) == 2
        (err,) = errors(capsys.readouterr().err)
        assert "another process is writing this run" in err
        assert f"pid {os.getpid()} on host {socket.gethostname()}" in err
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    with RunLock(fresh, "the test"):
        assert main(["train", "--out", str(fresh), *BUDGET, *TINY]) == 2
        assert "another process is writing this run" in errors(capsys.readouterr().err)[0]
    assert sorted(p.name for p in fresh.iterdir()) == [LOCK_NAME]


def test_the_lock_of_a_dead_writer_is_taken_over_with_a_message(run, capsys):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (run / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"took over the lock of {run} from pid {dead.pid}" in err
    assert "no longer running" in err


# ----------------------------------------------------------------------- defect 4
def test_resume_completes_a_missing_policy_export(run, done_run, capsys):
    for f in ("policy.json", "policy.npz", "part1/policy.json"):
        (run / f).unlink()
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "completed the interrupted end of part 1" in err
    assert "part1/policy.json" in err and "policy.json" in err
    for where in ("", "part1"):
        a, b = arrays(done_run / where / "policy.npz"), arrays(run / where / "policy.npz")
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        assert load_policy(run / where).meta["global_step"] == 600


def test_a_policy_that_fails_its_checksum_is_rewritten(run, capsys):
    (run / "policy.npz").write_bytes(b"truncated")
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    assert load_policy(run).meta["global_step"] == 600
    assert "wrote policy.json" in capsys.readouterr().err


# ----------------------------------------------------------------------- defect 5
def test_a_partial_last_row_is_dropped_and_the_rest_kept(tmp_path):
    folder = tmp_path / "seed"
    folder.mkdir()
    header = ",".join(CSV_COLUMNS)
    good = ["1,1,100,-5,-5,100,0,nan,nan,900.0,1.00", "1,2,200,-7,-6,100,0,3.5,1.2,900.0,2.00"]
    (folder / "episodes.csv").write_text("\r\n".join([header, *good]) + "\r\n1,3,30")
    rows, note = read_episode_rows(folder / "episodes.csv")
    assert [r["episode"] for r in rows] == ["1", "2"] and "line 4" in note
    notes = []
    log = EpisodeLog(folder, 1, resume_step=200, tensorboard=False, episodes=2, note=notes.append)
    log.close()
    assert log.episode == 2 and list(log.window) == [-5.0, -7.0]
    assert (folder / "episodes.csv").read_text().splitlines()[1:] == good
    assert "dropped the partial last row" in notes[0]


def test_a_corrupt_row_inside_the_log_or_lost_rows_are_one_clear_error(tmp_path):
    folder = tmp_path / "seed"
    folder.mkdir()
    header = ",".join(CSV_COLUMNS)
    (folder / "episodes.csv").write_text(
        f"{header}\n1,1,100,-5,-5,100,0,nan,nan,900.0,1.00\n1,2,2x0\n1,3,300,-5,-5,100,0,1,1,9,3\n"
    )
    with pytest.raises(LogError, match=r"episodes\.csv: line 3 is not a complete row"):
        read_episode_rows(folder / "episodes.csv")
    (folder / "episodes.csv").write_text(f"{header}\n1,1,100,-5,-5,100,0,nan,nan,900.0,1.00\n")
    with pytest.raises(LogError, match=r"holds 1 episodes of part 1.*checkpoint counts 3"):
        EpisodeLog(folder, 1, resume_step=300, tensorboard=False, episodes=3)


# ----------------------------------------------------------------------- the checkpoint
def test_a_corrupt_newest_checkpoint_falls_back_to_the_previous_one(run, done_run, capsys):
    (run / "checkpoint.json").write_text('{"format": "auvpf-trainer-checkpoint", "vers')
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "corrupt checkpoint metadata" in err and "falling back" in err
    assert json.loads((run / "checkpoint.json").read_text())["part_done"]
    a, b = arrays(done_run / "policy.npz"), arrays(run / "policy.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_no_intact_checkpoint_is_one_clear_error(run, capsys):
    (run / "checkpoint.json").write_text("{")
    (run / "checkpoint.prev.json").unlink()
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert f"no intact checkpoint in {run}" in err and "checkpoint.json" in err


def test_a_corrupt_config_or_plan_is_one_clear_error(run, capsys):
    (run / "config.json").write_text('{"agent": ')
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert f"{run / 'config.json'}: corrupt, not valid JSON" in err
    (run / "run.json").write_text('{"seeds": "zero"}')
    assert main(["train", "--resume", str(run), "--quiet"]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert f"{run / 'run.json'}: corrupt plan" in err


# ----------------------------------------------------------------------- defects 6, 7
def test_training_stops_at_the_first_non_finite_loss_and_keeps_the_last_checkpoint(
    tmp_path, capsys
):
    out = tmp_path / "nan"
    # a surge scale of 1e-30 m/s (inside its range, (0, 10]) makes the observed surge
    # about 1e30: the critics' outputs and squared TD errors overflow float32, the critic
    # loss is inf and every parameter NaN after one update (a reward weight of 1e30 did
    # this before reward weights had ranges)
    rc = main(["train", "--out", str(out), "--part", "1", "--total-steps", "1000",
               "--max-steps", "100", "--set", "task.obs_max={\"u\": 1e-30}",
               "--set", "train.checkpoint_every=100", *TINY,
               "--set", "train.learning_starts=200"])  # fmt: skip
    assert rc == 2
    (err,) = errors(capsys.readouterr().err)
    assert "the critic loss became non-finite at global step 200" in err
    assert "the last complete checkpoint (global step 100) is kept" in err
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["global_step"] == 100
    ckpt = arrays(out / meta["arrays"])
    assert all(np.all(np.isfinite(v)) for v in ckpt.values() if v.dtype.kind == "f")
    assert not (out / "policy.json").exists()  # no NaN policy is shipped


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["agent.actor_lr=NaN", "agent.critic_lr=NaN"], "agent.actor_lr = nan is out of range"),
        (["agent.gamma=5"], "agent.gamma = 5.0 is out of range: must be in [0, 1]"),
        (["agent.actor_hidden=[0]"], "agent.actor_hidden = [0]"),
        (["train.learning_starts=-1"], "train.learning_starts = -1 is out of range"),
        (["task.current=[0,0,2]"], "vertical current of 2 m/s is outside the physical range"),
        (
            ["task.speed_range=[-100,-100]"],
            "task.speed_range = [-100.0, -100.0] is out of range: each item must be in [-1, 3] m/s",
        ),
    ],
)
def test_bad_hyperparameters_and_tasks_are_refused_before_any_folder_exists(
    tmp_path, capsys, sets, message
):
    out = tmp_path / "never"
    args = [w for s in sets for w in ("--set", s)]
    assert main(["train", "--out", str(out), *args, "--quiet"]) == 2
    (err,) = errors(capsys.readouterr().err)
    assert message in err
    assert not out.exists()


def test_the_policy_export_is_fsynced_and_atomic(tmp_path, monkeypatch):
    from auvpf.training.logs import export_policy

    synced = []
    real = os.fsync

    def spy(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc") else fd)
        real(fd)

    monkeypatch.setattr(os, "fsync", spy)
    layers = [(np.ones((10, 4), np.float32), np.zeros(4, np.float32)),
              (np.ones((4, 3), np.float32), np.zeros(3, np.float32))]  # fmt: skip
    export_policy(tmp_path / "policy", layers, {"algorithm": "td3"})
    assert load_policy(tmp_path).meta["algorithm"] == "td3"
    if os.path.exists("/proc"):
        # each file is written to <name>.tmp, synced, renamed over <name>, then the folder
        # is synced: weights first, so the metadata never names weights not on disk
        want = [tmp_path / "policy.npz.tmp", tmp_path, tmp_path / "policy.json.tmp", tmp_path]
        assert [str(s) for s in synced] == [str(p) for p in want]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.json", "policy.npz"]


def test_resume_removes_only_its_own_temporary_files(run, capsys):
    (run / "checkpoint-800.npz.tmp").write_bytes(b"half")
    (run / "part1" / "checkpoint.json.tmp").write_text("{")
    (run / "notes.tmp").write_text("the user's")
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "checkpoint-800.npz.tmp, left by an interrupted write" in err
    assert not (run / "checkpoint-800.npz.tmp").exists()
    assert not (run / "part1" / "checkpoint.json.tmp").exists()
    assert (run / "notes.tmp").read_text() == "the user's"
