"""The XLA CPU flags auvpf's own processes run with (``XLA_FLAGS``).

XLA reads ``XLA_FLAGS`` once, when JAX starts its CPU backend (the first
computation, not the import), so these are set at the start of the command line
(:func:`use_default_flags`) and in the environment of every child process it
starts (:func:`flags_env`). A flag the user's own ``XLA_FLAGS`` already names is
left as the user set it.

:data:`DEFAULT_FLAGS`
    ``--xla_cpu_copy_insertion_use_region_analysis=true``: XLA's copy insertion
    analyses conditionals and loops region by region. Without it, XLA copied the
    whole replay buffer (about 10 MB) every environment step of a trainer whose
    minibatch is gathered outside a ``lax.cond`` branch, which is what ``vmap``
    makes of the update's cond: ``--parallel vmap`` trained at half the speed it
    does with the flag (docs/agents.md, *Several seeds*). Measured to give the
    same floats, bit for bit (``tests/training/test_xla_flags.py``).
:data:`ONE_THREAD`
    Eigen single-threaded, for a process that has one core of its own.

XLA stops reading ``XLA_FLAGS`` at the first item that is not a ``--flag``: so
these go first, before the user's.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping

__all__ = ["DEFAULT_FLAGS", "ONE_THREAD", "flags_env", "use_default_flags", "with_flags"]

DEFAULT_FLAGS: tuple[str, ...] = ("--xla_cpu_copy_insertion_use_region_analysis=true",)
ONE_THREAD: tuple[str, ...] = ("--xla_cpu_multi_thread_eigen=false",)


def _name(item: str) -> str:
    return item.split("=", 1)[0]


def with_flags(current: str, flags: Iterable[str]) -> str:
    """An ``XLA_FLAGS`` value: each of ``flags`` whose name ``current`` does not set, then
    ``current`` unchanged (XLA reads the flags in order and stops at a non-flag item)."""
    have = {_name(item) for item in current.split()}
    add = [f for f in flags if _name(f) not in have]
    return " ".join([*add, *current.split()])


def flags_env(env: Mapping[str, str] | None = None, one_thread: bool = False) -> dict[str, str]:
    """A copy of ``env`` (default: this process's) whose ``XLA_FLAGS`` holds
    :data:`DEFAULT_FLAGS` (and :data:`ONE_THREAD` with ``one_thread``), for a child process."""
    out = dict(os.environ if env is None else env)
    flags = DEFAULT_FLAGS + (ONE_THREAD if one_thread else ())
    out["XLA_FLAGS"] = with_flags(out.get("XLA_FLAGS", ""), flags)
    return out


def use_default_flags() -> None:
    """Add :data:`DEFAULT_FLAGS` to this process's ``XLA_FLAGS`` (in effect only if JAX has
    not started its backend yet: call it before the first computation)."""
    os.environ["XLA_FLAGS"] = with_flags(os.environ.get("XLA_FLAGS", ""), DEFAULT_FLAGS)
