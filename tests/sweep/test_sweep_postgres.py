"""``auvpf sweep --storage postgresql://...`` on a real PostgreSQL server, as two machines use it.

The test starts its own server from Debian's ``postgresql`` package (``initdb`` and ``pg_ctl``
in a temporary folder, listening on 127.0.0.1 only, run as a non-root user when the test runs
as root), then a coordinator (``auvpf sweep FILE --out A --storage URL``) and a second process
(``--worker-only --out B``) that stands for another machine: it runs in its own UTS namespace
with another host name where the system allows it, so that only the heartbeat can tell the
coordinator that it died. The second process dies by SIGKILL while it trains a trial; the
trial is failed, retried by the coordinator, and ``results.csv`` holds every trial once.

Nothing waits on the machine's speed: the coordinator holds inside its first trial (the hold
point ``sweep-trial``, ``$AUVPF_HOLD``, a FIFO the test writes) until the second process has
claimed a trial of its own and died in it (the fault point ``sweep-trial``, ``$AUVPF_FAULT``,
right after its training started), so the coordinator cannot finish the study first.
"""

from __future__ import annotations

import csv
import glob
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

#: tiny trials: a few seconds of training and scoring each
TINY = """
[sweep]
seeds = [0]
part = 1
n_trials = 3
sampler_seed = 3
name = "pg"

[search]
agent.caps_temporal = { type = "float", low = 0.0, high = 2.0 }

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
paths = 1
max_time_s = 20
"""
#: the longest the test waits for one step of the sweep (a bound, not a measured time)
WAIT_S = 900


def _pg_bin() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def _missing(why: str) -> None:
    if os.environ.get("CI"):  # .ci/run installs postgresql and psycopg: never skipped there
        pytest.fail(f"{why} (.ci/run installs it)")
    pytest.skip(why)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url():
    """A PostgreSQL server of the test's own on 127.0.0.1; yields its URL, then stops it."""
    bindir = _pg_bin()
    if bindir is None:
        _missing("no PostgreSQL binaries (apt-get install postgresql)")
    try:
        import psycopg
    except ImportError:
        _missing('no psycopg (pip install "auvpf[sweep]")')
    root = Path(tempfile.mkdtemp(prefix="auvpf-pg-"))
    prefix: list[str] = []
    if os.geteuid() == 0:  # postgres refuses to run as root: a system user owns the folder
        user = next(u for u in ("postgres", "nobody") if _user_exists(u))
        pw = pwd.getpwnam(user)
        os.chown(root, pw.pw_uid, pw.pw_gid)
        prefix = ["runuser", "-u", user, "--"]
    data, port = root / "data", _free_port()
    subprocess.run([*prefix, str(bindir / "initdb"), "-D", str(data), "-U", "auvpf",
                    "--auth=trust", "--no-sync"], check=True, capture_output=True)  # fmt: skip
    subprocess.run(
        [*prefix, str(bindir / "pg_ctl"), "-D", str(data), "-l", str(root / "server.log"),
         "-w", "-t", "120", "start",
         "-o", f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"],
        check=True, capture_output=True,
    )  # fmt: skip
    try:
        with psycopg.connect(host="127.0.0.1", port=port, user="auvpf", dbname="postgres",
                             autocommit=True) as conn:  # fmt: skip
            conn.execute("CREATE DATABASE sweeps")
        yield f"postgresql://auvpf@127.0.0.1:{port}/sweeps"
    finally:
        subprocess.run([*prefix, str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate",
                        "-w", "stop"], capture_output=True)  # fmt: skip
        shutil.rmtree(root, ignore_errors=True)


def _user_exists(name: str) -> bool:
    try:
        pwd.getpwnam(name)
    except KeyError:
        return False
    return True


def _other_machine() -> list[str]:
    """A prefix that runs a command under another host name (a UTS namespace), if allowed."""
    probe = ["unshare", "--uts", "sh", "-c", "hostname auvpf-machine-b && hostname"]
    try:
        ok = subprocess.run(probe, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return []
    if ok.returncode != 0 or ok.stdout.strip() != "auvpf-machine-b":
        return []
    return ["unshare", "--uts", "sh", "-c", 'hostname auvpf-machine-b && exec "$@"', "sh"]


def _study(url):
    storage = optuna.storages.RDBStorage(url)
    return optuna.load_study(study_name="pg", storage=storage)


def _wait_for(cond, what, procs):
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        if cond():
            return
        for p in procs:
            if p.poll() is not None and p.returncode != 0:
                raise AssertionError(f"{what}: a sweep process exited {p.returncode}")
        time.sleep(0.5)
    raise AssertionError(f"{what}: not within {WAIT_S} s")


@pytest.mark.slow
def test_two_machines_share_a_postgres_study_and_a_killed_worker_loses_nothing(
    postgres_url, tmp_path
):
    f = tmp_path / "pg.toml"
    f.write_text(TINY)
    a, b = tmp_path / "machine-a", tmp_path / "machine-b"
    cmd = [sys.executable, "-m", "auvpf.cli", "sweep", str(f), "--storage", postgres_url,
           "--heartbeat", "2"]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    for k in ("AUVPF_FAULT", "AUVPF_HOLD"):
        env.pop(k, None)
    hold = tmp_path / "hold"
    os.mkfifo(hold)
    logs = {k: open(tmp_path / f"{k}.txt", "w") for k in ("out", "err", "w_out", "w_err")}
    # the coordinator creates the study and holds in its first trial; the other machine
    # joins once the study exists
    held = {**env, "AUVPF_HOLD": f"sweep-trial={hold}"}
    coord = subprocess.Popen([*cmd, "--out", str(a)], env=held, stdout=logs["out"],
                             stderr=logs["err"])  # fmt: skip
    procs = [coord]

    def study_exists():
        import psycopg

        try:
            with psycopg.connect(postgres_url) as conn:
                rows = conn.execute("SELECT study_name FROM studies").fetchall()
                return ("pg",) in rows
        except psycopg.Error:  # the coordinator has not made the tables yet
            return False

    _wait_for(study_exists, "the coordinator's study", procs)
    other = _other_machine()
    # the machine dies mid-trial: SIGKILL at the fault point, its training just started
    worker = subprocess.Popen([*other, *cmd, "--out", str(b), "--worker-only"],
                              env={**env, "AUVPF_FAULT": "sweep-trial=1"},
                              stdout=logs["w_out"], stderr=logs["w_err"])  # fmt: skip
    try:
        worker.wait(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the second machine did not die within {WAIT_S} s") from None
    w_err = (tmp_path / "w_err.txt").read_text()
    assert worker.returncode == -signal.SIGKILL, w_err[-3000:]
    killed = next(t for t in _study(postgres_url).get_trials()
                  if t.state.name == "RUNNING"
                  and (t.user_attrs.get("worker") or {}).get("pid") == worker.pid)  # fmt: skip
    assert (b / "logs" / f"trial_{killed.number}.log").is_file()
    if other:
        assert killed.user_attrs["worker"]["host"] == "auvpf-machine-b"
    # the coordinator goes on: it opens the FIFO at its hold point, the test writes it
    release = threading.Thread(target=lambda: open(hold, "wb").close(), daemon=True)
    release.start()
    release.join(timeout=WAIT_S)
    if release.is_alive():
        os.close(os.open(hold, os.O_RDONLY | os.O_NONBLOCK))  # let the thread end
        coord.kill()
        raise AssertionError(f"the coordinator did not reach its hold point within {WAIT_S} s")

    coord.wait(timeout=4 * WAIT_S)  # its three trials and the retry: one bound each
    for fh in logs.values():
        fh.close()
    out, err = ((tmp_path / f"{k}.txt").read_text() for k in ("out", "err"))
    assert coord.returncode == 0, err[-3000:]
    # the coordinator waited for the other machine's trial, saw its heartbeat stop, and ran
    # the retry with the killed trial's parameters
    trials = _study(postgres_url).get_trials()
    states = [t.state.name for t in trials]
    assert states.count("COMPLETE") == 3 and states.count("FAIL") == 1, states
    assert "RUNNING" not in states and "WAITING" not in states
    failed = next(t for t in trials if t.state.name == "FAIL")
    assert failed.number == killed.number
    retry = next(t for t in trials if t.system_attrs.get("failed_trial") == killed.number)
    assert retry.state.name == "COMPLETE" and retry.params == killed.params

    with open(a / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    numbers = [int(r["number"]) for r in rows]
    assert sorted(numbers) == [t.number for t in trials]  # every trial, once
    assert len(set(numbers)) == len(numbers)
    done = [r for r in rows if r["state"] == "COMPLETE"]
    assert len(done) == 3 and all(r["objective"] for r in done)
    assert len({r["agent.caps_temporal"] for r in done}) == 3  # three distinct trials
    (lost,) = [r for r in rows if r["state"] == "FAIL"]
    assert int(lost["number"]) == killed.number
    assert [int(r["retry_of"]) for r in rows if r["retry_of"]] == [killed.number]
    # the trials live where they were trained: the retry on machine A, the killed trial's
    # partial output on machine B, kept
    assert (a / retry.user_attrs["folder"] / "seed_0" / "policy.json").is_file()
    assert (b / "logs" / f"trial_{killed.number}.log").is_file()
    assert not (b / killed.user_attrs["folder"] / "seed_0" / "policy.json").exists()
    # the coordinator said what happened on stderr and where it wrote
    assert f"trial {retry.number} started" in err
    assert "3/3 trials done, 0 running, 0 failed (1 killed and retried)" in err
    assert "best so far: trial" in err
    assert f"wrote {a / 'results.csv'}" in out

    # machine B, started again, finds the study full and writes the same results
    again = subprocess.run([*cmd, "--out", str(b), "--worker-only"], env=env,
                           capture_output=True, text=True, timeout=WAIT_S)  # fmt: skip
    assert again.returncode == 0, again.stderr[-3000:]
    assert (b / "results.csv").read_text() == (a / "results.csv").read_text()
