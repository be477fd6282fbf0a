"""Fault injection on ``auvpf train``: kills at every write point, a corrupt
checkpoint, concurrent writers and a full disk, each followed by ``--resume``, which must
end bit for bit where the uninterrupted run ends.

The kills are deterministic: ``AUVPF_FAULT="<point>=<n>"`` makes the n-th pass through a
write point kill the process with SIGKILL, in the middle of that write
(:mod:`auvpf.storage`). Every run here is a subprocess with the same environment
(single-threaded XLA, a shared compilation cache), so that their numbers can be
compared bit for bit.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvpf.training.logs import CSV_COLUMNS

TINY = [
    "--set", "agent.actor_hidden=[16]", "--set", "agent.critic_hidden=[16]",
    "--set", "agent.batch_size=16", "--set", "agent.buffer_size=2000",
    "--set", "train.learning_starts=100", "--set", "train.chunk_steps=100",
    "--set", "train.tensorboard=false", "--quiet",
]  # fmt: skip
#: 3,000 steps of Part I: 20 episodes of 150 steps, a checkpoint every 500 steps
BUDGET = ["--part", "1", "--total-steps", "3000", "--episodes", "1000", "--max-steps", "150",
          "--set", "train.checkpoint_every=500"]  # fmt: skip
#: the columns that do not depend on timing
KEEP = ("part", "episode", "global_step", "reward", "reward_avg", "length", "success",
        "critic_loss", "actor_loss")  # fmt: skip

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    cache = tmp_path_factory.mktemp("jax-cache")
    src = str(Path(__file__).resolve().parents[2] / "src")
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]),
        "JAX_COMPILATION_CACHE_DIR": str(cache),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
    }


def train(env, *args, fault=None, timeout=300):
    e = dict(env)
    e.pop("AUVPF_FAULT", None)
    if fault:
        e["AUVPF_FAULT"] = fault
    cmd = [sys.executable, "-m", "auvpf.cli", "train", *args]
    return subprocess.run(cmd, env=e, capture_output=True, text=True, timeout=timeout)


def new_run(env, out, fault=None):
    return train(env, "--out", str(out), *BUDGET, *TINY, fault=fault)


def resume(env, out, fault=None):
    return train(env, "--resume", str(out), "--quiet", fault=fault)


def killed(proc):
    assert proc.returncode == -signal.SIGKILL, (proc.returncode, proc.stderr[-2000:])


def ok(proc):
    assert proc.returncode == 0, proc.stderr[-3000:]


def arrays(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def rows(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        return [[r[k] for k in KEEP] for r in reader]


def ckpt_step(folder):
    return json.loads((folder / "checkpoint.json").read_text())["global_step"]


def assert_same_run(ref, run):
    a, b = arrays(ref / "policy.npz"), arrays(run / "policy.npz")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    ca = arrays(ref / json.loads((ref / "checkpoint.json").read_text())["arrays"])
    cb = arrays(run / json.loads((run / "checkpoint.json").read_text())["arrays"])
    assert ca.keys() == cb.keys() and len(ca) > 20  # networks, targets, optimizers, buffer...
    assert all(np.array_equal(ca[k], cb[k]) for k in ca)
    pa, pb = arrays(ref / "part1" / "policy.npz"), arrays(run / "part1" / "policy.npz")
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)
    assert rows(ref / "episodes.csv") == rows(run / "episodes.csv")
    assert len(rows(run / "episodes.csv")) == 20
    left = [p.name for p in run.rglob("*") if p.name.endswith((".tmp", ".auvpf-staging"))]
    assert left == []


@pytest.fixture(scope="module")
def reference(env, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "run"
    ok(new_run(env, out))
    return out


def test_kills_at_every_write_point_then_resume_end_where_the_uninterrupted_run_ends(
    env, reference, tmp_path
):
    run = tmp_path / "run"

    # 1. killed half-way through the .npz of the third checkpoint (step 1,500)
    killed(new_run(env, run, fault="checkpoint-npz-write=3"))
    assert ckpt_step(run) == 1000
    assert (run / "checkpoint-1500.npz.tmp").is_file()  # the half-written file

    # 2. resumed, then killed after the .npz of step 2,000 and before its checkpoint.json
    p = resume(env, run, fault="checkpoint-json-commit=2")
    killed(p)
    assert "resuming from global step 1000" in p.stderr
    assert "checkpoint-1500.npz.tmp" in p.stderr  # the left-over was removed, and said so
    assert ckpt_step(run) == 1500 and (run / "checkpoint.json.tmp").is_file()
    assert json.loads((run / "checkpoint.prev.json").read_text())["global_step"] == 1000
    assert (run / "checkpoint-2000.npz").is_file()  # complete, but not committed

    # 3. the newest checkpoint is damaged: resume falls back to the previous one (1,000);
    #    then killed in the middle of writing an episode row
    npz = run / json.loads((run / "checkpoint.json").read_text())["arrays"]
    blob = bytearray(npz.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    npz.write_bytes(bytes(blob))
    p = resume(env, run, fault="log-row=2")
    killed(p)
    assert "SHA-256 does not match" in p.stderr and "falling back" in p.stderr
    assert "resuming from global step 1000" in p.stderr
    text = (run / "episodes.csv").read_text()
    assert not text.endswith("\n")  # a partial last row

    # 4. resumed (the partial row dropped, the fallback again), runs to the end, and is
    #    killed after the final checkpoint, before the policy export (defect 4)
    p = resume(env, run, fault="export=1")
    killed(p)
    assert "dropped the partial last row" in p.stderr
    meta = json.loads((run / "checkpoint.json").read_text())
    assert meta["part_done"] and meta["global_step"] == 3000
    assert not (run / "policy.json").exists() and not (run / "part1" / "policy.json").exists()

    # 5. resumed: it completes the end of the part, and is killed between the policy's
    #    weights and its metadata
    killed(resume(env, run, fault="policy-json-commit=1"))
    assert (run / "part1" / "policy.npz").is_file()
    assert not (run / "part1" / "policy.json").exists()

    # 6. resumed without a fault: the exports are completed
    p = resume(env, run)
    ok(p)
    assert "completed the interrupted end of part 1" in p.stderr
    assert_same_run(reference, run)

    # 7. a resume of a complete run changes nothing and says so
    def files():
        skip = ("command.txt", ".auvpf.lock")
        return {f: f.read_bytes() for f in run.rglob("*") if f.is_file() and f.name not in skip}

    before = files()
    p = resume(env, run)
    ok(p)
    assert "the run is complete" in p.stderr
    assert files() == before


def test_a_kill_before_the_first_checkpoint_resumes_from_the_start(env, reference, tmp_path):
    run = tmp_path / "run"
    killed(new_run(env, run, fault="checkpoint-json-commit=1"))
    assert not (run / "checkpoint.json").exists() and (run / "run.json").is_file()
    p = resume(env, run)
    ok(p)
    assert "training again from the start" in p.stderr
    assert_same_run(reference, run)


def test_concurrent_writers_one_wins_the_other_is_refused(env, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "auvpf.cli", "train", "--out", str(out), *BUDGET, *TINY]
    a = subprocess.Popen([*cmd, "--seed", "1"], env=env, stderr=subprocess.PIPE, text=True)
    b = subprocess.Popen([*cmd, "--seed", "2"], env=env, stderr=subprocess.PIPE, text=True)
    ea, eb = a.communicate(timeout=300)[1], b.communicate(timeout=300)[1]
    codes = sorted([a.returncode, b.returncode])
    assert codes == [0, 2], (ea, eb)
    loser = ea if a.returncode else eb
    assert "another process is writing this run" in loser or "is a training run folder" in loser
    winner_seed = 1 if a.returncode == 0 else 2
    assert json.loads((out / "run.json").read_text())["seeds"] == [winner_seed]
    steps = [int(r[2]) for r in rows(out / "episodes.csv")]
    assert steps == list(range(150, 3001, 150))  # one run's rows, not two interleaved
    assert json.loads((out / "policy.json").read_text())["seed"] == winner_seed


def _mount_tmpfs(where, size):
    where.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a small tmpfs needs root")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)  # fmt: skip
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()}")


def test_a_full_disk_stops_with_one_line_and_resume_completes_the_run(env, reference, tmp_path):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "600k")  # room for two checkpoints (about 230 kB each), not three
    try:
        run = disk / "run"
        p = new_run(env, run)
        assert p.returncode == 2, p.stderr[-2000:]
        err = [line for line in p.stderr.splitlines() if line.startswith("auvpf train: error")]
        assert len(err) == 1 and "No space left on device" in err[0], p.stderr
        assert "Traceback" not in p.stderr
        assert "the last complete checkpoint (global step" in err[0] and "--resume" in err[0]
        assert not [f for f in run.rglob("*") if f.name.endswith(".tmp")]  # nothing left over
        step = ckpt_step(run)
        assert step >= 500
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        p = resume(env, run)
        ok(p)
        assert f"resuming from global step {step}" in p.stderr
        assert_same_run(reference, run)
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
