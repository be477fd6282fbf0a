"""A core-pinned process pool: several seeds' trainings, one process per core.

``auvpf train --seeds 0,1,2`` (``--parallel processes``, the default) runs each
seed as its own ``auvpf train`` process with a run folder of its own
(``seed_<n>/``): at most one per core, each pinned to its core and with XLA
told to use one thread, so the seeds do not slow one another down. A child
knows it is one by ``AUVPF_TRAIN_CHILD`` in its environment (the parent says
where the seeds' files are).

Every child dies with its parent (:func:`launch_command`: Linux's
``PR_SET_PDEATHSIG``), so a killed ``auvpf train`` leaves no orphan trainer holding
its seeds' run locks.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

__all__ = ["CHILD_ENV", "cores", "is_child", "launch_command", "spawn"]

#: set in a child's environment: the parent prints where the seeds' files are
CHILD_ENV = "AUVPF_TRAIN_CHILD"


#: runs ``auvpf ARGS`` in a child that dies with its parent (Linux ``PR_SET_PDEATHSIG``,
#: option 1 of ``prctl``, with SIGKILL), pinned to a core if one is given; set in the
#: child itself, not by a ``preexec_fn`` (which is unsafe in a multithreaded parent such
#: as one that has imported JAX). argv: parent pid, core (or ``-``), the auvpf arguments
_LAUNCH = (
    "import ctypes, os, signal, sys\n"
    "try:\n"
    "    ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGKILL)\n"
    "except Exception:\n"
    "    pass\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    sys.exit(137)  # the parent died before the line above\n"
    "if sys.argv[2] != '-':\n"
    "    os.sched_setaffinity(0, {int(sys.argv[2])})\n"
    "sys.argv = ['auvpf', *sys.argv[3:]]  # as 'auvpf ARGS' would have it\n"
    "from auvpf.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def launch_command(args: list[str], core: int | None = None) -> list[str]:
    """The command line of a child that runs ``auvpf *args`` and dies with this process
    (and runs on ``core`` alone, if given)."""
    where = "-" if core is None else str(int(core))
    return [sys.executable, "-c", _LAUNCH, str(os.getpid()), where, *args]


def _auvpf_args(command: list[str]) -> list[str] | None:
    """The auvpf arguments of ``[python, -m, auvpf.cli, ...]`` (None for another command)."""
    if len(command) >= 3 and command[1:3] == ["-m", "auvpf.cli"]:
        return command[3:]
    return None


def cores() -> list[int]:
    """The CPU cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def is_child() -> bool:
    """Whether this process is one of a pool's children."""
    return bool(os.environ.get(CHILD_ENV))


def spawn(commands: list[list[str]]) -> int:
    """Run ``commands``, at most one per core, each pinned to its own core; returns the
    first non-zero exit status (0 when every one succeeded)."""
    from auvpf.xla import flags_env

    free, running, rc = cores(), {}, 0
    # one XLA thread per child (it has a core of its own), and auvpf's XLA flags
    env = {**flags_env(one_thread=True), CHILD_ENV: "1"}
    pending = list(commands)
    while pending or running:
        while pending and len(running) < len(free):
            core = next(c for c in free if c not in running)
            command = pending.pop(0)
            args = _auvpf_args(command)
            if args is not None:  # pinned, and dies with this process
                running[core] = subprocess.Popen(launch_command(args, core), env=env)
            else:
                running[core] = subprocess.Popen(
                    command, env=env, preexec_fn=lambda c=core: os.sched_setaffinity(0, {c})
                )
        for core, proc in list(running.items()):
            if proc.poll() is not None:
                rc = rc or proc.returncode
                del running[core]
        time.sleep(0.2)
    return rc
