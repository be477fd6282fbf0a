"""The two-part curriculum in one process: Part I (attitude) then Part II (path).

Layout of a seed's folder (the run folder itself for one seed, ``seed_<n>/``
inside it for several)::

    episodes.csv                 one row per episode, both parts (column ``part``)
    checkpoint.json + .npz       latest whole trainer state (atomic, every N steps)
    part1/checkpoint.json + .npz trainer state at the end of Part I (``--init`` reads it)
    part1/policy.npz + .json     actor at the end of Part I
    part2/...                    the same for Part II
    policy.npz + .json           the final policy (the last part run)
    tb/                          TensorBoard events (if tensorboardX is installed)

Several seeds in one process run as ``vmap`` over a seed axis of the carry;
their folders are written from slices of the batched state.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.agents.config import RunConfig, config_to_dict, task_config
from auvpf.agents.td3 import TD3
from auvpf.control.policy import save_policy
from auvpf.training.checkpoint import (
    CheckpointError,
    load_checkpoint,
    read_checkpoint_meta,
    save_checkpoint,
)
from auvpf.training.logs import EpisodeLog, actor_layers, policy_metadata
from auvpf.training.loop import Carry, init_carry, make_chunk, next_part_carry, part_finished

__all__ = ["make_agent", "make_part_core", "train_seeds"]


def make_part_core(cfg: RunConfig, part: int) -> Any:
    """The task core of Part ``part`` (1 or 2) under ``cfg``."""
    from auvpf.tasks import make_core

    pcfg = cfg.part1 if part == 1 else cfg.part2
    return make_core(pcfg.task, task_config(cfg, pcfg))


def make_agent(cfg: RunConfig) -> TD3:
    """The agent of a run, sized by its task's observation (both parts share it)."""
    core = make_part_core(cfg, 1)
    if make_part_core(cfg, 2).obs_size != core.obs_size:
        raise ValueError("part1 and part2 have different observation sizes")
    return TD3(cfg.agent, core.obs_size, core.action_size)


def _slice(tree: Any, i: int | None) -> Any:
    return tree if i is None else jax.tree.map(lambda x: x[i], tree)


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _template(agent: TD3, core: Any) -> Carry:
    return jax.eval_shape(lambda k: init_carry(agent, core, k), jax.random.PRNGKey(0))


def _load(folder: Path, agent: TD3, core: Any) -> tuple[Carry, dict[str, Any]]:
    tmpl = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), _template(agent, core))
    return load_checkpoint(folder, tmpl)


def _export(
    folder: Path, carry: Carry, cfg: RunConfig, core: Any, part: int, seed: int,
    stem: str = "policy",
) -> None:  # fmt: skip
    meta = policy_metadata(
        cfg.agent.algo,
        "jax",
        core,
        core.kind,
        {
            "part": part,
            "seed": seed,
            "global_step": int(carry.global_step),
            "hyperparameters": config_to_dict(cfg)["agent"],
        },
    )
    save_policy(folder / stem, actor_layers(jax.device_get(carry.agent.actor)), meta)


def train_seeds(
    cfg: RunConfig,
    seed_dirs: Sequence[Path],
    seeds: Sequence[int],
    parts: Sequence[int],
    init: Sequence[Path] | None = None,
    resume: bool = False,
    quiet: bool = False,
) -> list[Carry]:
    """Train ``seeds`` (vmapped when more than one) through ``parts``; returns final carries.

    Parameters
    ----------
    cfg : RunConfig
        Resolved configuration.
    seed_dirs : sequence of Path
        One output folder per seed.
    seeds : sequence of int
        The seeds (``jax.random.PRNGKey(seed)``).
    parts : sequence of int
        Parts to run, in order (``[1, 2]``, ``[1]`` or ``[2]``).
    init : sequence of Path, optional
        Per seed, a folder holding a trainer checkpoint whose agent (and buffer, if
        ``train.keep_buffer``) the first part starts from (Part I's ``part1/``).
    resume : bool
        Continue from each seed folder's ``checkpoint.json``.
    quiet : bool
        No progress bar.
    """
    agent = make_agent(cfg)
    seed_dirs = [Path(d) for d in seed_dirs]
    carries: list[Carry] | None = None
    start_part, done_flag, wall0 = parts[0], False, 0.0
    if resume:
        metas = [read_checkpoint_meta(d) for d in seed_dirs]
        start_part, done_flag = int(metas[0]["part"]), bool(metas[0]["part_done"])
        if any(int(m["part"]) != start_part or m["part_done"] != done_flag for m in metas):
            raise CheckpointError("the seeds' checkpoints are from different parts")
        core = make_part_core(cfg, start_part)
        loaded = [_load(d, agent, core) for d in seed_dirs]
        carries = [c for c, _ in loaded]
        wall0 = float(metas[0].get("wall_time_s", 0.0))
        for d, m in zip(seed_dirs, metas, strict=True):
            print(
                f"auvpf train: resuming from global step {m['global_step']} (part "
                f"{m['part']}{', done' if m['part_done'] else ''}) in {d}",
                file=sys.stderr,
            )
    for part in parts:
        if resume and part < start_part:
            continue
        core = make_part_core(cfg, part)
        pcfg = cfg.part1 if part == 1 else cfg.part2
        resume_step = None
        if resume and part == start_part:
            if done_flag:
                continue
            resume_step = metas
        elif carries is not None:
            carries = [next_part_carry(c, core, cfg.train.keep_buffer) for c in carries]
        elif init:
            prev = make_part_core(cfg, 1 if part == 2 else 2)
            carries = [
                next_part_carry(_load(Path(d), agent, prev)[0], core, cfg.train.keep_buffer)
                for d in init
            ]
        else:
            carries = [init_carry(agent, core, jax.random.PRNGKey(s)) for s in seeds]
        carries, wall0 = _run_part(
            agent,
            core,
            cfg,
            part,
            pcfg.episodes,
            pcfg.total_steps,
            carries,
            seed_dirs,
            seeds,
            resume_step,
            wall0,
            quiet,
        )
    return carries or []


def _run_part(
    agent: TD3,
    core: Any,
    cfg: RunConfig,
    part: int,
    episodes: int,
    total_steps: int,
    carries: list[Carry],
    seed_dirs: list[Path],
    seeds: Sequence[int],
    resume_step: list[dict[str, Any]] | None,
    wall0: float,
    quiet: bool,
) -> tuple[list[Carry], float]:
    from tqdm import tqdm

    n = len(carries)
    tcfg = cfg.train
    logs = [
        EpisodeLog(d, part, tensorboard=tcfg.tensorboard)
        if resume_step is None
        else EpisodeLog(
            d,
            part,
            int(resume_step[i]["global_step"]),
            tcfg.tensorboard,
            resume_step[i].get("reward_window"),
        )
        for i, d in enumerate(seed_dirs)
    ]
    chunk = make_chunk(agent, core, tcfg, episodes, total_steps, n_seeds=n if n > 1 else 0)
    carry = _stack(carries) if n > 1 else carries[0]
    # the donated buffers must be owned by this function alone
    carry = jax.tree.map(lambda x: jnp.array(x, copy=True), carry)
    bar = tqdm(
        total=episodes * n,
        initial=sum(lg.episode for lg in logs),
        desc=f"part {part}",
        unit="ep",
        disable=quiet or not tcfg.progress,
        leave=False,
    )
    t_start = time.perf_counter()
    last_ckpt = int(np.max(jax.device_get(carry.global_step))) // tcfg.checkpoint_every
    snap_every = tcfg.snapshot_every
    last_snap = int(np.max(jax.device_get(carry.global_step))) // snap_every if snap_every else 0

    def meta(i: int, c: Carry, done: bool, wall: float) -> dict[str, Any]:
        return {
            "part": part,
            "part_done": done,
            "seed": int(seeds[i]),
            "global_step": int(c.global_step),
            "step": int(c.step),
            "episode": int(c.episode),
            "wall_time_s": wall,
            "reward_window": list(logs[i].window),
            "config": config_to_dict(cfg),
        }

    def checkpoint(c_all: Carry, done: bool, wall: float, where: str | None = None) -> None:
        host = jax.device_get(c_all)
        for i, d in enumerate(seed_dirs):
            ci = _slice(host, i if n > 1 else None)
            save_checkpoint(d / where if where else d, ci, meta(i, ci, done, wall))

    while True:
        if bool(np.all(jax.device_get(part_finished(carry, episodes, total_steps)))):
            break
        steps_before = np.asarray(jax.device_get(carry.global_step)).reshape(n)
        t0 = time.perf_counter()
        carry, out = chunk(carry)
        out = jax.device_get(out)
        dt = time.perf_counter() - t0
        wall = wall0 + time.perf_counter() - t_start
        steps_after = np.asarray(jax.device_get(carry.global_step)).reshape(n)
        rates = (steps_after - steps_before) / dt
        per_seed = jax.tree.map(lambda x: np.asarray(x).reshape(n, -1), out)
        for i in range(n):
            o = jax.tree.map(lambda x, i=i: x[i], per_seed)
            for j in np.nonzero(o.done)[0]:
                logs[i].add(
                    int(o.global_step[j]),
                    float(o.ep_return[j]),
                    int(o.ep_length[j]),
                    bool(o.success[j]),
                    float(o.critic_loss[j]),
                    float(o.actor_loss[j]),
                    float(rates[i]),
                    wall,
                )
            logs[i].flush()
        bar.n = sum(lg.episode for lg in logs)
        bar.set_postfix(
            steps_s=f"{rates.sum():.0f}",
            ep=logs[0].episode,
            avg=f"{logs[0].reward_avg:.1f}",
            step=int(steps_after.max()),
        )
        if snap_every and int(steps_after.max()) // snap_every > last_snap:
            last_snap = int(steps_after.max()) // snap_every
            host = jax.device_get(carry)
            for i, d in enumerate(seed_dirs):
                ci = _slice(host, i if n > 1 else None)
                name = f"step_{int(ci.global_step):09d}"
                _export(d / f"part{part}" / "snapshots", ci, cfg, core, part, int(seeds[i]), name)
        mark = int(steps_after.max()) // tcfg.checkpoint_every
        if mark > last_ckpt:
            last_ckpt = mark
            checkpoint(carry, False, wall)
    bar.close()
    wall = wall0 + time.perf_counter() - t_start
    host = jax.device_get(carry)
    checkpoint(host, True, wall, where=f"part{part}")
    checkpoint(host, True, wall)
    for i, d in enumerate(seed_dirs):
        ci = _slice(host, i if n > 1 else None)
        _export(d / f"part{part}", ci, cfg, core, part, int(seeds[i]))
        _export(d, ci, cfg, core, part, int(seeds[i]))
        logs[i].close()
    finals = [_slice(host, i if n > 1 else None) for i in range(n)]
    return [jax.tree.map(jnp.asarray, c) for c in finals], wall
