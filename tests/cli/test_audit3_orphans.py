"""Third audit, defect 8: a pool's child processes die with their parent (Linux
``PR_SET_PDEATHSIG``), so a killed ``auvpf train --seeds ...`` (or sweep) leaves no orphan
that holds its run locks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_launch_command_runs_auvpf_and_pins_the_core():
    from auvpf.training.pool import launch_command

    cmd = launch_command(["--version"], core=sorted(os.sched_getaffinity(0))[0])
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "auvpf" in proc.stdout + proc.stderr


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_pools_children_die_with_their_parent(tmp_path, sig):
    out = tmp_path / "o"
    parent_code = (
        "import sys\n"
        "from auvpf.training.pool import spawn\n"
        f"spawn([[sys.executable, '-m', 'auvpf.cli', 'simulate', '--steps', '1000000', "
        f"'--out', {str(out)!r}]])\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", parent_code])
    child = None
    try:
        for _ in range(600):  # until the child has started (at most a minute)
            kids = _children(parent.pid)
            if kids:
                child = kids[0]
                break
            time.sleep(0.1)
        assert child is not None
        time.sleep(1.0)  # the child is past its start (its death signal is set)
        os.kill(parent.pid, sig)
        parent.wait()
        for _ in range(600):  # the kernel kills the child at once; wait up to a minute
            if not _alive(child):
                break
            time.sleep(0.1)
        assert not _alive(child), "the child outlived its parent"
    finally:
        if child is not None and _alive(child):
            os.kill(child, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()
