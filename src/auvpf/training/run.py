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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.agents.td3 import TD3
from auvpf.storage import crash, describe_os_error, fault_point
from auvpf.training.checkpoint import (
    META_NAME,
    CheckpointError,
    StoredCheckpoint,
    find_checkpoints,
    load_checkpoint,
    restore_checkpoint,
    save_checkpoint,
)
from auvpf.training.config import RunConfig, config_to_dict, task_config
from auvpf.training.logs import (
    EpisodeLog,
    actor_layers,
    check_part_rows,
    export_policy,
    policy_metadata,
)
from auvpf.training.loop import (
    NONFINITE,
    Carry,
    part_finished,
)
from auvpf.training.validation import ValidationLog, summary_row, validation_scenario

__all__ = [
    "TrainingError",
    "make_agent",
    "make_part_core",
    "shipped_layers",
    "train_seeds",
    "trainer_of",
]


class TrainingError(ValueError):
    """Training stopped: a value became non-finite, or a write failed.

    The message names what happened and where the last complete checkpoint is;
    nothing written before it is lost.
    """


def _say(msg: str) -> None:
    print(f"auvpf train: {msg}", file=sys.stderr)


def make_part_core(cfg: RunConfig, part: int) -> Any:
    """The task core of Part ``part`` (1 or 2) under ``cfg``."""
    from auvpf.tasks import make_core

    pcfg = cfg.part1 if part == 1 else cfg.part2
    return make_core(pcfg.task, task_config(cfg, pcfg), vehicle=cfg.train.vehicle)


def make_agent(cfg: RunConfig) -> Any:
    """The agent of a run (TD3/DDPG, SAC or PPO by ``agent.algo``), sized by its task's
    observation (both parts share it)."""
    core = make_part_core(cfg, 1)
    if make_part_core(cfg, 2).obs_size != core.obs_size:
        raise ValueError("part1 and part2 have different observation sizes")
    if cfg.agent.algo == "sac":
        from auvpf.agents.sac import SAC

        return SAC(cfg.agent, core.obs_size, core.action_size)
    if cfg.agent.algo == "ppo":
        from auvpf.agents.ppo import PPO

        return PPO(cfg.agent, core.obs_size, core.action_size)
    return TD3(cfg.agent, core.obs_size, core.action_size)


def _slice(tree: Any, i: int | None) -> Any:
    return tree if i is None else jax.tree.map(lambda x: x[i], tree)


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def trainer_of(agent: Any) -> Any:
    """The trainer module of ``agent``: :mod:`auvpf.training.ppo_loop` for PPO, else the
    off-policy :mod:`auvpf.training.loop` (both give ``init_carry``, ``next_part_carry`` and
    ``make_chunk``)."""
    if agent.config.algo == "ppo":
        from auvpf.training import ppo_loop

        return ppo_loop
    from auvpf.training import loop

    return loop


def shipped_layers(agent_state: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """The policy layers of an agent state: its actor's, or what the state itself ships
    (PPO: the actor with its observation standardisation folded in)."""
    if hasattr(agent_state, "policy_layers"):
        return agent_state.policy_layers()
    return actor_layers(jax.device_get(agent_state.actor))


def _template(agent: TD3, core: Any, num_envs: int = 1) -> Carry:
    init = trainer_of(agent).init_carry
    return jax.eval_shape(lambda k: init(agent, core, k, num_envs=num_envs),
                          jax.random.PRNGKey(0))  # fmt: skip


def _zeros(agent: TD3, core: Any, num_envs: int = 1) -> Carry:
    return jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), _template(agent, core, num_envs))


def load_trainer_state(
    folder: Path, agent: TD3, core: Any, num_envs: int = 1
) -> tuple[Carry, dict[str, Any]]:
    """The trainer state (Carry) and metadata of ``folder``'s latest checkpoint (a run of
    ``train.num_envs`` environments)."""
    return load_checkpoint(folder, _zeros(agent, core, num_envs))


def _policy_meta(carry: Carry, cfg: RunConfig, core: Any, part: int, seed: int) -> dict:
    return policy_metadata(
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


def export_actor(
    folder: Path, carry: Carry, cfg: RunConfig, core: Any, part: int, seed: int,
    stem: str = "policy",
) -> None:  # fmt: skip
    """Write the actor of ``carry`` as the policy ``folder/stem`` (with its metadata)."""
    meta = _policy_meta(carry, cfg, core, part, seed)
    export_policy(folder / stem, shipped_layers(carry.agent), meta)


def _policy_matches(folder: Path, part: int, seed: int, global_step: int) -> bool:
    """Whether ``folder/policy.json`` is an intact policy of this part, seed and step."""
    from auvpf.control.policy import load_policy

    try:
        meta = load_policy(folder / "policy.json").meta
    except Exception:  # missing, truncated, corrupt: all mean "write it again"
        return False
    return (meta.get("part"), meta.get("seed"), meta.get("global_step")) == (
        part, seed, global_step,
    )  # fmt: skip


def _choose_checkpoints(seed_dirs: list[Path]) -> list[StoredCheckpoint] | None:
    """The checkpoint to resume each seed from (None: no seed has one yet).

    The newest intact checkpoint, falling back to the previous one when the newest
    fails its checks; with several seeds in one process, the newest step that every
    seed has intact.
    """
    found = [find_checkpoints(d) for d in seed_dirs]
    for good, problems in found:
        if good and problems and good[0].path.name != META_NAME:
            _say(f"{problems[0]}; falling back to the previous checkpoint (global step "
                 f"{good[0].global_step}, {good[0].path})")  # fmt: skip
    if all(not good and not problems for good, problems in found):
        return None
    never = [d for d, (good, problems) in zip(seed_dirs, found, strict=True)
             if not good and not problems]  # fmt: skip
    if never:  # killed during the first checkpoint of several seeds: all start again
        _say(f"{never[0]} has no checkpoint yet, so every seed starts again")
        return None
    for d, (good, problems) in zip(seed_dirs, found, strict=True):
        if not good:
            why = "; ".join(problems) or "checkpoint.json is missing"
            raise CheckpointError(f"no intact checkpoint in {d}: {why}")
    common = set.intersection(*({c.global_step for c in good} for good, _ in found))
    if not common:
        raise CheckpointError(
            "the seeds' checkpoints are at different global steps: "
            + ", ".join(f"{d}: {[c.global_step for c in g]}" for d, (g, _) in
                        zip(seed_dirs, found, strict=True))
        )  # fmt: skip
    step = max(common)
    for d, (good, _) in zip(seed_dirs, found, strict=True):
        if good[0].global_step != step:
            _say(f"{d}: resuming from global step {step}, the newest every seed has")
    return [next(c for c in good if c.global_step == step) for good, _ in found]


class _Seeds(NamedTuple):
    """What every part of a run shares: its config and agent, the seeds and their folders."""

    cfg: RunConfig
    agent: TD3
    dirs: list[Path]
    seeds: list[int]
    quiet: bool

    def slice(self, tree: Any, i: int) -> Any:
        """Seed ``i``'s part of ``tree`` (a batched carry with several seeds)."""
        return _slice(tree, i if len(self.dirs) > 1 else None)


class _Resumed(NamedTuple):
    """Where a resumed run goes on: the checkpoints' part and each seed's carry."""

    part: int
    done: bool
    """Whether that part had finished (its end is then completed, not trained again)."""
    carries: list[Carry]
    metas: list[dict[str, Any]]
    wall0: float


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
        Continue from each seed folder's newest intact checkpoint (or its previous
        one), completing whatever an interruption left undone: the rows of
        ``episodes.csv`` after the checkpoint are dropped and written again, and the
        end of a finished part (its checkpoint copy and policy exports) is redone if
        it is missing. A run interrupted before its first checkpoint starts again.
    quiet : bool
        No progress bar.

    Raises
    ------
    TrainingError
        A value became non-finite, or a write failed; the last checkpoint is kept.
    """
    run = _Seeds(cfg, make_agent(cfg), [Path(d) for d in seed_dirs], list(seeds), quiet)
    state = _resume_state(run, parts) if resume else None
    carries = None if state is None else state.carries
    wall0 = 0.0 if state is None else state.wall0
    for part in parts:
        if state is not None and part < state.part:
            continue
        core = make_part_core(cfg, part)
        resume_metas = None
        if state is not None and part == state.part:
            if state.done:
                _complete_part(run, core, part, state.carries, state.metas, part == parts[-1])
                continue
            resume_metas = state.metas
        else:
            carries = _first_carries(run, core, part, carries, init)
        carries, wall0 = _run_part(run, core, part, carries, resume_metas, wall0)
    return carries or []


def _first_carries(
    run: _Seeds, core: Any, part: int, carries: list[Carry] | None, init: Sequence[Path] | None
) -> list[Carry]:
    """The carries a part starts from: the previous part's, ``init``'s Part I checkpoints,
    or new ones from the seeds."""
    keep, n_envs = run.cfg.train.keep_buffer, run.cfg.train.num_envs
    lp = trainer_of(run.agent)
    if carries is not None:
        return [lp.next_part_carry(c, core, keep) for c in carries]
    if init:
        prev = make_part_core(run.cfg, 1 if part == 2 else 2)
        return [
            lp.next_part_carry(load_trainer_state(Path(d), run.agent, prev, n_envs)[0], core, keep)
            for d in init
        ]
    return [lp.init_carry(run.agent, core, jax.random.PRNGKey(s), num_envs=n_envs)
            for s in run.seeds]  # fmt: skip


def _resume_state(run: _Seeds, parts: Sequence[int]) -> _Resumed | None:
    """Where each seed goes on from (its chosen checkpoint), with the rows of
    ``episodes.csv`` checked against it; None when no seed has a checkpoint yet."""
    chosen = _choose_checkpoints(run.dirs)
    if chosen is None:
        _say("no checkpoint yet: training again from the start")
        return None
    metas = [c.meta for c in chosen]
    start_part, done = int(metas[0]["part"]), bool(metas[0]["part_done"])
    if any(int(m["part"]) != start_part or m["part_done"] != done for m in metas):
        raise CheckpointError("the seeds' checkpoints are from different parts")
    if start_part not in parts:
        raise CheckpointError(
            f"the checkpoint is from part {start_part}, the run's plan has parts {list(parts)}"
        )
    zeros = _zeros(run.agent, make_part_core(run.cfg, start_part), run.cfg.train.num_envs)
    carries = [restore_checkpoint(c, zeros) for c in chosen]
    wall0 = float(metas[0].get("wall_time_s", 0.0))
    for d, m in zip(run.dirs, metas, strict=True):
        _say(
            f"resuming from global step {m['global_step']} (part "
            f"{m['part']}{', done' if m['part_done'] else ''}) in {d}"
        )
    counts = _finished_parts(run, [p for p in parts if p < start_part])
    for d, c, m in zip(run.dirs, counts, metas, strict=True):
        if done:
            c[start_part] = int(m["episode"])
        check_part_rows(d / "episodes.csv", c)
    return _Resumed(start_part, done, carries, metas, wall0)


def _finished_parts(run: _Seeds, finished: Sequence[int]) -> list[dict[int, int]]:
    """Per seed, the episode count of each finished earlier part (from ``part<N>/``'s
    checkpoint), writing a part's policy again from that checkpoint where it is missing
    or damaged (a truncated ``part1/policy.npz`` of a run in Part II)."""
    counts: list[dict[int, int]] = [{} for _ in run.dirs]
    for part in finished:
        core = make_part_core(run.cfg, part)
        for i, (d, s) in enumerate(zip(run.dirs, run.seeds, strict=True)):
            folder = d / f"part{part}"
            good, problems = find_checkpoints(folder)
            done = [k for k in good if k.meta.get("part_done") and int(k.meta["part"]) == part]
            if not done:
                why = "; ".join(problems) or "checkpoint.json is missing"
                raise CheckpointError(f"{folder}: no intact checkpoint of finished part {part}: "
                                      f"{why}")  # fmt: skip
            counts[i][part] = int(done[0].meta["episode"])
            if not _policy_matches(folder, part, int(s), done[0].global_step):
                carry = restore_checkpoint(done[0], _zeros(run.agent, core,
                                                           run.cfg.train.num_envs))  # fmt: skip
                export_actor(folder, carry, run.cfg, core, part, int(s))
                _say(f"{folder}: its policy was missing or damaged; wrote it again from its "
                     "checkpoint")  # fmt: skip
    return counts


def _complete_part(
    run: _Seeds,
    core: Any,
    part: int,
    carries: list[Carry],
    metas: list[dict[str, Any]],
    last: bool,
) -> None:
    """Redo what the end of a finished part left undone (a kill after its checkpoint)."""
    cfg = run.cfg
    for d, c, m, s in zip(run.dirs, carries, metas, run.seeds, strict=True):
        step = int(m["global_step"])
        done: list[str] = []
        try:
            pmeta = find_checkpoints(d / f"part{part}")[0]
        except OSError:
            pmeta = []
        if not any(k.global_step == step and k.meta.get("part_done") for k in pmeta):
            save_checkpoint(d / f"part{part}", jax.device_get(c), m)
            done.append(f"part{part}/checkpoint.json")
        if not _policy_matches(d / f"part{part}", part, int(s), step):
            export_actor(d / f"part{part}", c, cfg, core, part, int(s))
            done.append(f"part{part}/policy.json")
        if last and not _policy_matches(d, part, int(s), step):
            export_actor(d, c, cfg, core, part, int(s))
            done.append("policy.json")
        if cfg.train.validate_every and core.kind != "attitude":
            vlog = ValidationLog(d / f"part{part}", part, step)
            if not vlog.done_at(step):
                scen = validation_scenario(cfg.train)
                _validate(cfg, core, part, scen, [(d, int(s), jax.device_get(c), vlog, None)],
                          quiet=True)  # fmt: skip
                done.append(f"part{part}/validation.csv")
        if done:
            _say(f"completed the interrupted end of part {part} in {d}: wrote {', '.join(done)}")
        elif last:
            _say(f"{d}: the run is complete (part {part} finished at global step {step})")


def _validate(
    cfg: RunConfig,
    core: Any,
    part: int,
    scenario: Any,
    items: Sequence[tuple[Path, int, Carry, ValidationLog, EpisodeLog | None]],
    quiet: bool,
    final: bool = False,
) -> None:
    """Score each seed's actor on the validation scenario (:mod:`auvpf.training.validation`).

    ``items`` holds (seed folder, seed, host carry, its validation log, its episode log
    for TensorBoard or None). With ``final``, a seed whose log already has a row at its
    global step (the end of a part validated before a kill) is skipped.
    """
    from auvpf.control.policy import policy_from_layers
    from auvpf.evaluation.scoring import score_policies

    todo = [it for it in items if not (final and it[3].done_at(int(it[2].global_step)))]
    if not todo:
        return
    pols = [
        policy_from_layers(shipped_layers(c.agent), _policy_meta(c, cfg, core, part, seed))
        for _, seed, c, _, _ in todo
    ]
    t0 = time.perf_counter()
    scores = score_policies(pols, scenario)
    secs = (time.perf_counter() - t0) / len(todo)
    for (d, seed, c, vlog, elog), score in zip(todo, scores, strict=True):
        row = summary_row(part, int(c.global_step), int(c.episode), score, secs)
        if vlog.is_better(row):  # the policy first: a kill leaves no best row without it
            export_actor(d / f"part{part}", c, cfg, core, part, seed, "policy_best")
        vlog.add(row)
        if elog is not None:
            elog.scalars({
                "val_completion_rate": row["completion_rate"],
                "val_path_error_rms_m": row["path_error_rms_m"],
                "val_chattering_index": row["chattering_index"],
                "val_caps_smoothness": row["caps_smoothness"],
            }, int(c.global_step))  # fmt: skip
        if not quiet:
            rms = row["path_error_rms_m"]
            _say(f"seed {seed} part {part} step {row['global_step']}: validation "
                 f"{row['completed']}/{row['runs']} completed, path-error RMS "
                 f"{'–' if rms is None else f'{rms:.3f} m'}, chattering "
                 f"{row['chattering_index']:.3f} 1/s ({secs:.1f} s)")  # fmt: skip


def _warn_no_update(carry: Carry, cfg: RunConfig, part: int, total_steps: int, n: int) -> None:
    """Warn (stderr) when the step budget ends before the buffer holds the transitions
    that updates wait for (``train.learning_starts``, at least a batch): no network
    update would run, and the losses in ``episodes.csv`` would stay NaN."""
    if total_steps <= 0 or carry.buffer is None:  # PPO keeps no buffer
        return
    start = max(cfg.train.learning_starts, cfg.agent.batch_size)
    size = int(np.max(np.asarray(jax.device_get(carry.buffer.size)).reshape(n)))
    left = total_steps - int(np.min(np.asarray(jax.device_get(carry.step)).reshape(n)))
    if min(size + max(left, 0), cfg.agent.buffer_size) < start:
        _say(f"warning: part {part}: the step budget ({total_steps} steps) ends before the "
             f"buffer holds the {start} transitions updates wait for (train.learning_starts = "
             f"{cfg.train.learning_starts}); no network update will run and the losses stay "
             "NaN (lower train.learning_starts or raise the budget)")  # fmt: skip


def _first_nonfinite(out: Any, n: int) -> tuple[int, int, int] | None:
    """(seed index, step index, code) of the first non-finite step of a chunk."""
    codes = np.asarray(out.nonfinite).reshape(n, -1)
    first = None
    for i in range(n):
        hits = np.flatnonzero(codes[i])
        if hits.size and (first is None or hits[0] < first[1]):
            first = (i, int(hits[0]), int(codes[i, hits[0]]))
    return first


@jax.jit
def _finite_leaves(tree: Any) -> Any:
    return jax.tree.map(lambda x: jnp.all(jnp.isfinite(x)), tree)


def _nonfinite_parameter(agent_state: Any) -> str | None:
    """The pytree path of the first agent array (networks, targets, optimizers) with a
    non-finite entry, or None."""
    flags = jax.device_get(_finite_leaves(agent_state))
    for path, ok in jax.tree_util.tree_flatten_with_path(flags)[0]:
        if not bool(ok):
            return "agent" + jax.tree_util.keystr(path)
    return None


def _run_part(
    run: _Seeds,
    core: Any,
    part: int,
    carries: list[Carry],
    resume_metas: list[dict[str, Any]] | None,
    wall0: float,
) -> tuple[list[Carry], float]:
    """Train one part to its end, chunk by chunk; returns each seed's final carry and the
    run's wall time so far.

    After each chunk: the non-finite checks, the episode rows, then the hooks whose
    period (in global steps) the chunk crossed: actor snapshots, validation and the
    checkpoint. At the end: the part's checkpoint copy, the checkpoint marked done (the
    commit point), the policy exports and a last validation.
    """
    room = _PartRoom(run, core, part, carries, resume_metas, wall0)
    try:
        while not room.finished():
            out, steps, rates, wall = room.run_chunk()
            room.check_finite(out, steps)
            room.log(out, steps, rates, wall)
            if room.due("snapshot", steps):
                room.snapshot()
            if room.due("validation", steps):
                room.validate()
            if room.due("checkpoint", steps):
                room.checkpoint(wall)
            if fault_point("chunk"):  # tests: a kill between two chunks, no write under way
                crash()
        host, wall = room.end()
    finally:
        room.close()
    finals = [run.slice(host, i) for i in range(len(carries))]
    return [jax.tree.map(jnp.asarray, c) for c in finals], wall


class _PartRoom:
    """One part's training of every seed (vmapped when several): the jitted chunk, the
    carry, the episode and validation logs, the progress bar and the named hooks that
    :func:`_run_part` calls between chunks."""

    def __init__(
        self,
        run: _Seeds,
        core: Any,
        part: int,
        carries: list[Carry],
        resume_metas: list[dict[str, Any]] | None,
        wall0: float,
    ) -> None:
        from tqdm import tqdm

        self.run, self.core, self.part, self.wall0 = run, core, part, wall0
        self.n = n = len(carries)
        tcfg = run.cfg.train
        pcfg = run.cfg.part1 if part == 1 else run.cfg.part2
        self.episodes, self.total_steps = pcfg.episodes, pcfg.total_steps
        at: list[dict[str, Any] | None] = list(resume_metas) if resume_metas else [None] * n
        self.logs = [_episode_log(d, part, tcfg.tensorboard, m)
                     for d, m in zip(run.dirs, at, strict=True)]  # fmt: skip
        make_chunk = trainer_of(run.agent).make_chunk
        self.chunk = make_chunk(run.agent, core, tcfg, self.episodes, self.total_steps,
                                n_seeds=n if n > 1 else 0)  # fmt: skip
        carry = _stack(carries) if n > 1 else carries[0]
        # the donated buffers must be owned by this object alone
        self.carry = jax.tree.map(lambda x: jnp.array(x, copy=True), carry)
        _warn_no_update(self.carry, run.cfg, part, self.total_steps, n)
        # the bar counts what ends the part: the step budget when one is set, else episodes
        self.by_steps = self.total_steps > 0
        self.bar = tqdm(
            total=(self.total_steps if self.by_steps else self.episodes) * n,
            initial=self._done_so_far(),
            desc=f"part {part}",
            unit="step" if self.by_steps else "ep",
            disable=run.quiet or not tcfg.progress,
            leave=False,
        )
        self.first_chunk = True
        self.t_start = time.perf_counter()
        step0 = int(np.max(jax.device_get(self.carry.global_step)))
        val_every = tcfg.validate_every if core.kind != "attitude" else 0
        self.every = {"checkpoint": tcfg.checkpoint_every, "snapshot": tcfg.snapshot_every,
                      "validation": val_every}  # fmt: skip
        self.last = {k: step0 // e if e else 0 for k, e in self.every.items()}
        self.vlogs: list[ValidationLog] = []
        self.val_scenario = None
        if val_every:
            self.val_scenario = validation_scenario(tcfg)
            self.vlogs = [
                ValidationLog(d / f"part{part}", part, None if m is None else int(m["global_step"]))
                for d, m in zip(run.dirs, at, strict=True)
            ]

    # -- the loop -------------------------------------------------------------------------

    def finished(self) -> bool:
        """Whether every seed has reached the part's episode count or step budget."""
        done = part_finished(self.carry, self.episodes, self.total_steps)
        return bool(np.all(jax.device_get(done)))

    def run_chunk(self) -> tuple[Any, np.ndarray, np.ndarray, float]:
        """One jitted chunk: its per-step output, each seed's global step after it, each
        seed's steps per second and the run's wall time."""
        n = self.n
        steps_before = np.asarray(jax.device_get(self.carry.global_step)).reshape(n)
        if self.first_chunk and not self.run.quiet:
            _say(f"part {self.part}: compiling the training step (the first chunk waits for "
                 "it, typically 20 s to a few minutes)")  # fmt: skip
        self.first_chunk = False
        t0 = time.perf_counter()
        self.carry, out = self.chunk(self.carry)
        out = jax.device_get(out)
        dt = time.perf_counter() - t0
        wall = self.wall0 + time.perf_counter() - self.t_start
        steps = np.asarray(jax.device_get(self.carry.global_step)).reshape(n)
        return out, steps, (steps - steps_before) / dt, wall

    def due(self, hook: str, steps: np.ndarray) -> bool:
        """Whether the chunk crossed the next multiple of ``hook``'s period (once each)."""
        every = self.every[hook]
        if not every or int(steps.max()) // every <= self.last[hook]:
            return False
        self.last[hook] = int(steps.max()) // every
        return True

    # -- the hooks ------------------------------------------------------------------------

    def check_finite(self, out: Any, steps: np.ndarray) -> None:
        """Stop at the first non-finite value of the chunk, then of the parameters."""
        seeds, n = self.run.seeds, self.n
        bad = _first_nonfinite(out, n)
        if bad is not None:
            i, j, code = bad
            what = next(name for bit, name in NONFINITE.items() if code & bit)
            step = int(np.asarray(out.global_step).reshape(n, -1)[i, j])
            raise self._stopped(f"seed {seeds[i]}: {what} became non-finite at global step {step}")
        for i in range(n):
            param = _nonfinite_parameter(self.run.slice(self.carry.agent, i))
            if param is not None:
                raise self._stopped(f"seed {seeds[i]}: the parameter {param} became non-finite "
                                    f"by global step {int(steps[i])}")  # fmt: skip

    def log(self, out: Any, steps: np.ndarray, rates: np.ndarray, wall: float) -> None:
        """The chunk's finished episodes as rows of each seed's ``episodes.csv``; the bar."""
        per_seed = jax.tree.map(lambda x: np.asarray(x).reshape(self.n, -1), out)

        def rows() -> None:
            for i, log in enumerate(self.logs):
                o = jax.tree.map(lambda x, i=i: x[i], per_seed)
                for j in np.nonzero(o.done)[0]:
                    log.add(int(o.global_step[j]), float(o.ep_return[j]), int(o.ep_length[j]),
                            bool(o.success[j]), float(o.critic_loss[j]), float(o.actor_loss[j]),
                            float(rates[i]), wall)  # fmt: skip
                log.flush()

        self._guarded(rows)
        self.bar.n = self._done_so_far()
        first = self.logs[0]
        self.bar.set_postfix(steps_s=f"{rates.sum():.0f}", ep=first.episode,
                             avg=f"{first.reward_avg:.1f}", step=int(steps.max()))  # fmt: skip

    def snapshot(self) -> None:
        """Each seed's actor as ``part<N>/snapshots/step_<global step>``."""
        host = jax.device_get(self.carry)

        def snapshots() -> None:
            for i, d in enumerate(self.run.dirs):
                ci = self.run.slice(host, i)
                self._export(d / f"part{self.part}" / "snapshots", ci, i,
                             f"step_{int(ci.global_step):09d}")  # fmt: skip

        self._guarded(snapshots)

    def validate(self, host: Any = None, final: bool = False) -> None:
        """Score each seed's actor on the validation scenario (``host``: the carry, fetched
        when None); with ``final``, a seed already scored at its step is skipped."""
        host = jax.device_get(self.carry) if host is None else host
        items = [(i, self.run.slice(host, i)) for i in range(self.n)]
        run = self.run
        self._guarded(lambda: _validate(
            run.cfg, self.core, self.part, self.val_scenario,
            [(run.dirs[i], int(run.seeds[i]), ci, self.vlogs[i], self.logs[i]) for i, ci in items],
            run.quiet, final,
        ))  # fmt: skip

    def checkpoint(self, wall: float, host: Any = None, done: bool = False,
                   where: str | None = None) -> None:  # fmt: skip
        """Each seed's trainer state as a checkpoint of its folder (or of ``where`` in
        it), after every episode row up to it is durable."""
        host = jax.device_get(self.carry) if host is None else host

        def save() -> None:
            for log in self.logs:
                log.sync()  # every row up to this checkpoint is durable before it commits
            for i, d in enumerate(self.run.dirs):
                ci = self.run.slice(host, i)
                save_checkpoint(d / where if where else d, ci, self._meta(i, ci, done, wall))

        self._guarded(save)

    def end(self) -> tuple[Any, float]:
        """The end of the part: its own checkpoint copy, the checkpoint marked done (the
        commit point), then the policies and a last validation (``--resume`` redoes
        whatever a kill left out); returns the host carry and the wall time."""
        self.bar.close()
        wall = self.wall0 + time.perf_counter() - self.t_start
        host = jax.device_get(self.carry)
        self.checkpoint(wall, host, done=True, where=f"part{self.part}")
        self.checkpoint(wall, host, done=True)
        if fault_point("export"):
            crash()

        def exports() -> None:
            for i, d in enumerate(self.run.dirs):
                ci = self.run.slice(host, i)
                self._export(d / f"part{self.part}", ci, i)
                self._export(d, ci, i)

        self._guarded(exports)
        if self.every["validation"]:
            self.validate(host, final=True)
        return host, wall

    def close(self) -> None:
        self.bar.close()
        for log in self.logs:
            log.close()

    # -- helpers --------------------------------------------------------------------------

    def _done_so_far(self) -> int:
        if self.by_steps:
            return int(np.sum(np.asarray(jax.device_get(self.carry.step)).reshape(self.n)))
        return sum(log.episode for log in self.logs)

    def _export(self, folder: Path, carry: Carry, i: int, stem: str = "policy") -> None:
        export_actor(folder, carry, self.run.cfg, self.core, self.part, int(self.run.seeds[i]),
                     stem)  # fmt: skip

    def _meta(self, i: int, c: Carry, done: bool, wall: float) -> dict[str, Any]:
        return {
            "part": self.part,
            "part_done": done,
            "seed": int(self.run.seeds[i]),
            "global_step": int(c.global_step),
            "step": int(c.step),
            "episode": int(c.episode),
            "wall_time_s": wall,
            "reward_window": list(self.logs[i].window),
            "config": config_to_dict(self.run.cfg),
        }

    def _stopped(self, why: str) -> TrainingError:
        try:
            good = find_checkpoints(self.run.dirs[0])[0]
        except OSError:
            good = []
        if not good:
            kept = "no checkpoint was written yet"
        else:
            kept = (f"the last complete checkpoint (global step {good[0].global_step}) is "
                    f"kept; 'auvpf train --resume' continues from it")  # fmt: skip
        return TrainingError(f"part {self.part}: {why}; training stopped, {kept}")

    def _guarded(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except OSError as exc:
            raise self._stopped(describe_os_error(exc)) from None


def _episode_log(folder: Path, part: int, tensorboard: bool, meta: dict | None) -> EpisodeLog:
    """The episode log of a seed's part: new, or continued at a checkpoint's ``meta``."""
    if meta is None:
        return EpisodeLog(folder, part, tensorboard=tensorboard, note=_say)
    return EpisodeLog(folder, part, int(meta["global_step"]), tensorboard,
                      meta.get("reward_window"), episodes=int(meta["episode"]),
                      note=_say)  # fmt: skip
