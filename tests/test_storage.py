"""auvpf.storage: atomic writes, staged output folders, run locks."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import pytest

from auvpf.storage import (
    LOCK_NAME,
    MANIFEST_NAME,
    OutputError,
    RunLock,
    RunLockError,
    atomic_write,
    check_file_output,
    check_name,
    check_output,
    staged_output,
)


def test_atomic_write_replaces_whole_and_a_failed_write_leaves_nothing(tmp_path, monkeypatch):
    f = tmp_path / "a.json"
    atomic_write(f, "old")
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    atomic_write(f, "new")
    assert f.read_text() == "new" and len(synced) == 2  # the file, then its folder

    def boom(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError, match="No space"):
        atomic_write(f, "newer")
    assert f.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]  # no .tmp left


def test_staged_output_creates_a_new_folder_whole(tmp_path):
    out = tmp_path / "new"
    with staged_output(out) as stage:
        (stage / "a.csv").write_text("1")
        (stage / "sub").mkdir()
        (stage / "sub" / "b.csv").write_text("2")
        assert not out.exists()  # nothing appears before the block ends
    assert (out / "a.csv").read_text() == "1" and (out / "sub" / "b.csv").read_text() == "2"
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert sorted(manifest["files"]) == ["a.csv", "sub/b.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o755), (0o027, 0o750)])
def test_a_new_output_folder_follows_the_umask(tmp_path, umask, mode):
    """The staging folder is a ``mkdtemp`` (0700); the output renamed from it is not."""
    import stat

    old = os.umask(umask)
    try:
        with staged_output(tmp_path / "new") as stage:
            (stage / "a.csv").write_text("1")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new").stat().st_mode) == mode


def test_check_name_and_check_file_output_refuse_in_one_line(tmp_path):
    assert check_name("td3-paper.v2_1") == "td3-paper.v2_1"
    for bad in ("../v", "a/b", "", "/abs", "..", ".x", "-x", "a" * 101, "é"):
        with pytest.raises(OutputError, match="expected a plain name") as exc:
            check_name(bad, "shipped name")
        assert "\n" not in str(exc.value)
    f = tmp_path / "f.json"
    assert check_file_output(f) == f  # not there: fine
    f.write_text("mine")
    with pytest.raises(OutputError, match="the file exists; pass --overwrite"):
        check_file_output(f)
    assert check_file_output(f, overwrite=True) == f
    with pytest.raises(OutputError, match="is a folder"):
        check_file_output(tmp_path, overwrite=True)
    assert f.read_text() == "mine"


def test_existing_output_is_refused_and_overwrite_replaces_only_its_own_files(tmp_path, capsys):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "thesis.tex").write_text("my thesis")
    (out / "a.csv").write_text("old a")
    with pytest.raises(OutputError, match=r"thesis.*not empty.*--overwrite"):
        check_output(out)
    with pytest.raises(OutputError):
        with staged_output(out) as stage:
            raise AssertionError("not reached")
    with staged_output(out, overwrite=True) as stage:
        (stage / "a.csv").write_text("new a")
        (stage / "b.csv").write_text("b")
    assert (out / "thesis.tex").read_text() == "my thesis"  # never touched
    assert (out / "a.csv").read_text() == "new a" and (out / "b.csv").read_text() == "b"
    # a second output without b.csv: b.csv is not deleted (it may be the user's by now),
    # the manifest says what is current, and a note says what was left
    with staged_output(out, overwrite=True) as stage:
        (stage / "a.csv").write_text("newer a")
    assert (out / "b.csv").read_text() == "b"
    assert sorted(json.loads((out / MANIFEST_NAME).read_text())["files"]) == ["a.csv"]
    assert "b.csv" in capsys.readouterr().err
    leftovers = [p.name for p in out.iterdir() if "staging" in p.name]
    assert leftovers == []


def test_a_failure_inside_the_block_changes_nothing(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "a.csv").write_text("old")
    with pytest.raises(RuntimeError):
        with staged_output(out, overwrite=True) as stage:
            (stage / "a.csv").write_text("half")
            raise RuntimeError("computation failed")
    assert sorted(p.name for p in out.iterdir()) == ["a.csv"]
    assert (out / "a.csv").read_text() == "old"


def test_output_that_is_a_file_or_where_a_file_must_go_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output(f)
    out = tmp_path / "o"
    (out / "runs").mkdir(parents=True)
    with pytest.raises(OutputError, match="is a folder, where this command writes a file"):
        with staged_output(out, overwrite=True) as stage:
            (stage / "runs").write_text("x")
    assert list((out / "runs").iterdir()) == []


def test_the_current_folder_is_refused_without_overwrite(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("x")
    with pytest.raises(OutputError, match="not empty"):
        check_output(".")
    with staged_output(".", overwrite=True) as stage:
        (stage / "trajectory.csv").write_text("t")
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST_NAME, "mine.txt",
                                                          "trajectory.csv"]  # fmt: skip


def test_a_second_lock_holder_is_refused_naming_the_first(tmp_path):
    with RunLock(tmp_path, "auvpf train --out x") as lock:
        info = json.loads((tmp_path / LOCK_NAME).read_text())
        assert info["pid"] == os.getpid() and info["host"] == socket.gethostname()
        assert lock.took_over is None
        # another process tries
        code = (
            "import sys; from auvpf.storage import RunLock, RunLockError\n"
            f"try: RunLock({str(tmp_path)!r}).acquire()\n"
            "except RunLockError as e: print(e); sys.exit(3)\n"
        )
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})  # fmt: skip
        assert p.returncode == 3, p.stderr
        assert f"pid {os.getpid()} on host {socket.gethostname()}" in p.stdout
        assert "another process is writing this run" in p.stdout
    # released: free again, and the file says so (empty)
    assert (tmp_path / LOCK_NAME).read_text() == ""
    with RunLock(tmp_path) as again:
        assert again.took_over is None


def test_the_lock_of_a_dead_holder_is_taken_over_with_a_message(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(
        json.dumps({"pid": dead.pid, "host": socket.gethostname(), "since": "earlier"})
    )
    with RunLock(tmp_path) as lock:
        assert lock.took_over is not None
        assert f"pid {dead.pid}" in lock.took_over and "no longer running" in lock.took_over
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()


def test_a_lock_in_a_folder_that_cannot_be_written_is_one_clear_error(tmp_path):
    with pytest.raises(OutputError, match=r"cannot lock the run folder"):
        RunLock(tmp_path / "missing" / "run").acquire()


def test_the_same_process_cannot_take_a_lock_twice(tmp_path):
    with RunLock(tmp_path):
        with pytest.raises(RunLockError):
            RunLock(tmp_path).acquire()


def test_what_a_killed_command_left_is_removed_by_the_next_one(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = tmp_path / f".new.{dead.pid}.abcd1234.auvpf-staging"
    left.mkdir()
    (left / "half.csv").write_text("x")
    mine = tmp_path / ".new.notes"  # not a staging folder: never touched
    mine.write_text("keep")
    with staged_output(tmp_path / "new") as stage:
        (stage / "a.csv").write_text("1")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".new.notes", "new"]


def test_a_hold_point_waits_for_the_fifo_once_and_refuses_an_unknown_point(tmp_path, monkeypatch):
    import threading

    from auvpf import storage

    fifo = tmp_path / "hold"
    os.mkfifo(fifo)
    monkeypatch.setattr(storage, "_held", set())
    monkeypatch.setenv("AUVPF_HOLD", f"sweep-trial={fifo}")
    order: list[str] = []

    def worker():
        storage.hold_point("sweep-trial")
        order.append("passed")

    t = threading.Thread(target=worker)
    t.start()
    with open(fifo, "wb"):  # opens once the worker waits in hold_point
        order.append("released")
    t.join(timeout=600)
    # the worker went on only after the FIFO was closed
    assert order == ["released", "passed"]
    storage.hold_point("sweep-trial")  # the second pass does not wait
    storage.hold_point("chunk")  # nor a point the variable does not name
    storage.check_fault_spec()
    monkeypatch.setenv("AUVPF_HOLD", f"sweep-trail={fifo}")
    with pytest.raises(ValueError, match=r"AUVPF_HOLD.*'sweep-trail=.*POINT one of sweep-trial"):
        storage.check_fault_spec()
