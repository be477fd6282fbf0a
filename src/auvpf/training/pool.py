"""A core-pinned process pool: several seeds' trainings, one process per core.

``auvpf train --seeds 0,1,2`` (``--parallel processes``, the default) runs each
seed as its own ``auvpf train`` process with a run folder of its own
(``seed_<n>/``): at most one per core, each pinned to its core and with XLA
told to use one thread, so the seeds do not slow one another down. A child
knows it is one by ``AUVPF_TRAIN_CHILD`` in its environment (the parent says
where the seeds' files are).
"""

from __future__ import annotations

import os
import subprocess
import time

__all__ = ["CHILD_ENV", "cores", "is_child", "spawn"]

#: set in a child's environment: the parent prints where the seeds' files are
CHILD_ENV = "AUVPF_TRAIN_CHILD"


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
            running[core] = subprocess.Popen(
                pending.pop(0), env=env, preexec_fn=lambda c=core: os.sched_setaffinity(0, {c})
            )
        for core, proc in list(running.items()):
            if proc.poll() is not None:
                rc = rc or proc.returncode
                del running[core]
        time.sleep(0.2)
    return rc
