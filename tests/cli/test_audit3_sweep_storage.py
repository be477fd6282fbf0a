"""Third audit, defect 6: a sweep's ``--storage`` password is written to no file and no
message, and a start that fails (an unreachable server, an SQLite file that cannot be
written) leaves nothing that blocks the next command."""

from __future__ import annotations

import os

import pytest

from auvpf.cli import main

BASE = """
[sweep]
seeds = [0]
part = 1
[set]
agent.buffer_size = 1000
[grid]
agent.tau = [0.1]
"""


def _all_bytes(root) -> bytes:
    out = b""
    for dirpath, _, files in os.walk(root):
        for f in files:
            out += open(os.path.join(dirpath, f), "rb").read()
    return out


def test_public_url_takes_the_password_out():
    pytest.importorskip("optuna")
    from auvpf.sweep.engine import public_url

    assert public_url("postgresql://u:s3cr%40t@db:5432/x") == ("postgresql://u@db:5432/x", "s3cr@t")
    assert public_url("sqlite:///a/b.db") == ("sqlite:///a/b.db", None)
    with pytest.raises(ValueError, match="not a database URL") as exc:
        public_url("::nonsense:pw@")
    assert "pw" not in str(exc.value)


@pytest.mark.parametrize("kind", ["server", "sqlite"])
def test_a_failed_start_writes_no_password_and_blocks_no_retry(tmp_path, capsys, kind, monkeypatch):
    pytest.importorskip("optuna")
    monkeypatch.delenv("AUVPF_STORAGE_PASSWORD", raising=False)
    f = tmp_path / "s.toml"
    f.write_text(BASE)
    out = tmp_path / "work" / "s"
    if kind == "server":  # nothing listens on port 1 (or the driver is missing): fails fast
        url = "postgresql://u:hunter2secret@127.0.0.1:1/db"
    else:  # a folder that does not exist: SQLite cannot create its file
        url = f"sqlite:///{tmp_path / 'missing' / 'x.db'}"
    for _ in range(2):  # the retry fails the same way, not on what the first one left
        assert main(["sweep", str(f), "--out", str(out), "--storage", url]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        (line,) = [ln for ln in err.splitlines() if ln.startswith("auvpf sweep: error:")]
        assert "cannot open" in line
        assert "hunter2secret" not in err
        assert not (tmp_path / "work").exists()  # the folders it made are removed
    assert b"hunter2secret" not in _all_bytes(tmp_path)
    assert os.environ.get("AUVPF_STORAGE_PASSWORD") in (None, "hunter2secret")


def test_the_recorded_command_line_holds_the_url_without_its_password(monkeypatch):
    """What the lock file records (and the workers are started with) has no password; the
    password goes to the workers through the environment."""
    pytest.importorskip("optuna")
    import argparse
    import sys

    from auvpf.cli.sweep import _public_storage

    url = "postgresql://u:hunter2secret@db/x"
    monkeypatch.setattr(sys, "argv", ["auvpf", "sweep", "s.toml", "--storage", url])
    monkeypatch.delenv("AUVPF_STORAGE_PASSWORD", raising=False)
    args = argparse.Namespace(storage=url)
    assert _public_storage(args) == ["auvpf", "sweep", "s.toml", "--storage", "postgresql://u@db/x"]
    assert args.storage == "postgresql://u@db/x"
    assert os.environ["AUVPF_STORAGE_PASSWORD"] == "hunter2secret"
