"""auvpf's XLA flags (auvpf.xla): how they join a user's XLA_FLAGS, where they are set,
and that a training gives the same floats with them as without."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import pytest

from auvpf.xla import DEFAULT_FLAGS, ONE_THREAD, flags_env, use_default_flags, with_flags

REGION = "--xla_cpu_copy_insertion_use_region_analysis=true"


def test_the_flags_go_first_and_a_flag_the_user_set_is_kept():
    assert DEFAULT_FLAGS == (REGION,)
    assert with_flags("", DEFAULT_FLAGS) == REGION
    # XLA stops at the first item that is not a flag: ours go before the user's
    assert with_flags("--xla_dump_to=/tmp/d junk=1", DEFAULT_FLAGS) == (
        f"{REGION} --xla_dump_to=/tmp/d junk=1"
    )
    user = "--xla_cpu_copy_insertion_use_region_analysis=false"
    assert with_flags(user, DEFAULT_FLAGS) == user
    once = with_flags("--a=1", DEFAULT_FLAGS + ONE_THREAD)
    assert once == f"{REGION} --xla_cpu_multi_thread_eigen=false --a=1"
    assert with_flags(once, DEFAULT_FLAGS + ONE_THREAD) == once  # adding again changes nothing


def test_a_child_environment_and_this_process(monkeypatch):
    env = flags_env({"PATH": "/bin", "XLA_FLAGS": "--a=1"}, one_thread=True)
    assert env == {
        "PATH": "/bin",
        "XLA_FLAGS": f"{REGION} --xla_cpu_multi_thread_eigen=false --a=1",
    }
    assert flags_env({})["XLA_FLAGS"] == REGION
    monkeypatch.setenv("XLA_FLAGS", "--b=2")
    use_default_flags()
    assert os.environ["XLA_FLAGS"] == f"{REGION} --b=2"
    monkeypatch.delenv("XLA_FLAGS")
    use_default_flags()
    assert os.environ["XLA_FLAGS"] == REGION


def test_the_command_line_and_the_seed_pool_set_them(monkeypatch):
    from auvpf.cli import main
    from auvpf.training import pool

    monkeypatch.setenv("XLA_FLAGS", "--c=3")
    assert main([]) == 2  # no command: the help, after the flags are set
    assert os.environ["XLA_FLAGS"] == f"{REGION} --c=3"
    seen = []

    class Proc:
        returncode = 0

        def poll(self):
            return 0

    def popen(cmd, env, preexec_fn):
        seen.append(env)
        return Proc()

    monkeypatch.setattr(pool.subprocess, "Popen", popen)
    assert pool.spawn([["true"]]) == 0
    # this process's flags (REGION, from main) and one thread, the user's --c=3 last
    assert seen[0]["XLA_FLAGS"] == f"--xla_cpu_multi_thread_eigen=false {REGION} --c=3"
    assert seen[0][pool.CHILD_ENV] == "1"


# two vmapped seeds (the case the flag is for: the update's cond is a select there) and one
# seed alone, a few hundred steps with updates; every float of the agents, hashed
WORKER = r"""
import dataclasses, hashlib, json
import jax, numpy as np
from auvpf.agents.td3 import TD3
from auvpf.training.config import load_config
from auvpf.training.loop import init_carry, make_chunk
from auvpf.training.run import make_part_core

cfg = load_config("td3", overrides={"train": {"learning_starts": 40, "chunk_steps": 60}})
core = make_part_core(cfg, 1)
agent = TD3(dataclasses.replace(cfg.agent, actor_hidden=(16,), critic_hidden=(16,),
                                batch_size=16, buffer_size=300), core.obs_size, 3)
out = {}
for n in (0, 2):
    chunk = make_chunk(agent, core, cfg.train, episodes=10**6, n_seeds=n)
    if n:
        keys = jax.random.split(jax.random.PRNGKey(3), n)
        carry = jax.vmap(lambda k: init_carry(agent, core, k, 300))(keys)
    else:
        carry = init_carry(agent, core, jax.random.PRNGKey(3), 300)
    for _ in range(4):
        carry, _ = chunk(carry)
    h = hashlib.sha256()
    for leaf in jax.tree.leaves((carry.agent, carry.buffer)):
        h.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    out[str(n)] = [h.hexdigest(), int(np.asarray(carry.agent.n_updates).max())]
print(json.dumps(out))
"""


def _train(flags: str) -> dict:
    env = {**os.environ, "XLA_FLAGS": flags}
    proc = subprocess.run([sys.executable, "-c", WORKER], env=env, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_training_gives_the_same_floats_with_the_flags_as_without():
    base = with_flags("", ONE_THREAD)
    ours = with_flags("", DEFAULT_FLAGS + ONE_THREAD)
    a, b = _train(base), _train(ours)
    assert a["0"][1] == 4 * 60 - 40 + 1 and a["2"][1] == a["0"][1]  # updates were made
    assert a == b
    assert a["0"][0] != hashlib.sha256(b"").hexdigest()
