"""A learned controller distilled from the MPC: DAgger on the path families.

The MPC (:mod:`auvpf.control.mpc`) is the project's optimal-control bound: it is the
most accurate controller on every path family, but it plans 48 candidate rollouts of
12 s through the vehicle model at every step, and it needs the true state and the
whole path. Distillation turns it into a policy that sees only an observation
(:mod:`auvpf.tasks.observations`) and costs one small MLP per step, the paper's kind of
controller (Fig. 5), written as an ordinary policy file that ``evaluate``, ``compare``,
``ship`` and ``export`` take unchanged.

DAgger (Ross, Gordon and Bagnell 2011, "A reduction of imitation learning and
structured prediction to no-regret online learning"):

1. **Rollouts.** ``lanes`` episodes of the training task (the ``families`` mixture by
   default; half of them started on the path, half displaced) run in one jitted,
   vmapped scan. At each step the MPC computes its action from the true state; the
   episode applies either that action (the *expert* lanes: every lane in iteration 0,
   a fraction ``beta ** i`` later) or the current policy's (the *learner* lanes), so
   that later datasets hold the states the policy itself visits.
2. **Labels.** Every recorded step is the policy's observation and the MPC's action
   in the policy's output units: the action itself (end to end, ``residual = 0``), or
   in residual mode (:attr:`TaskConfig.residual`: the policy corrects the base PID)
   the MPC's offset from the base PID divided by the bound, clipped to [-1, 1].
   Each step is also stored mirrored about the path's vertical plane
   (:attr:`Observation.mirror`, :data:`ACTION_MIRROR`): the task is symmetric.
3. **Fit.** The policy MLP (ReLU hidden, tanh out) is regressed onto the labels of
   every dataset so far (mean squared error, Adam), continuing from the previous
   iteration's weights.

Every draw comes from ``seed`` (training keys split from it, disjoint in use from the
suites' reset seeds, :mod:`auvpf.seeds`); the same seed gives the same policy on the
same machine. Each iteration's policy is written as a snapshot
(``part2/snapshots/step_NNNNNNNNN.json``, the step being the labelled transitions so
far) and the last as ``policy.json``, so ``auvpf ship --snapshots`` chooses among
them on validation suites only.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from auvpf.mapping import check_ranges, ranged
from auvpf.mlp import forward

__all__ = [
    "CHECKPOINTS", "DISTILL_CONFIG", "DistillConfig", "distill", "fit", "label_rollouts",
    "retrain_command",
]  # fmt: skip

#: the resolved options of a distill run folder (what marks a folder as one)
DISTILL_CONFIG = "distill.json"

#: task fields that distill sets from its own options (task field -> option)
OWN_TASK_FIELDS = {
    "observation": "observation", "residual": "residual", "residual_gate": "residual_gate",
    "turn_angle": "turn_angle", "turn_preview": "turn_preview", "max_steps": "steps",
    "paths": "generator",
}  # fmt: skip


@dataclass(frozen=True)
class DistillConfig:
    """Options of :func:`distill` (each number's range declared on its field)."""

    residual: float = ranged(0.3, 0.0, 2.0, unit="action units")
    """Bound of the policy's correction of the base PID [action units]; 0: end to end."""
    residual_gate: float | None = ranged(None, 0.0, 1.0, why="the straight-leg floor γ, or unset")
    """The bound's straight-leg gate (:attr:`TaskConfig.residual_gate`): ``None`` = none;
    γ = the correction fades to γ times its bound where the turn demand is 0."""
    turn_angle: float = ranged(1.0, 0.0, math.pi, unit="rad", lo_open=True)
    """χ_0 of the gate's turn demand (:attr:`TaskConfig.turn_angle`); only with a gate."""
    turn_preview: float = ranged(0.0, 0.0, 1000.0, unit="m")
    """D of the gate's turn demand (:attr:`TaskConfig.turn_preview`); only with a gate."""
    observation: str = "invariant_tau_uqr_next"
    """The policy's observation (a registered variant; the next-leg preview by default:
    the MPC anticipates turns, so the policy needs to see them coming)."""
    generator: str = "families"
    """Path generator of the training episodes."""
    on_path: float = ranged(0.5, 0.0, 1.0)
    """Fraction of each iteration's lanes started on the path (the rest displaced)."""
    lanes: int = ranged(32, 1, 4096)
    """Episodes per iteration."""
    steps: int = ranged(1500, 10, 100_000)
    """Control steps per episode (0.1 s each)."""
    iterations: int = ranged(5, 1, 100)
    """DAgger iterations (the first is driven by the MPC alone)."""
    beta: float = ranged(0.5, 0.0, 1.0)
    """Iteration i > 0 lets the MPC drive a fraction ``beta ** i`` of its lanes."""
    hidden: tuple[int, ...] = ranged((200, 100), 1, 65_536)
    """Hidden layer sizes of the policy MLP."""
    epochs: int = ranged(30, 1, 10_000)
    """Passes over the aggregated data per iteration."""
    batch_size: int = ranged(512, 1, 1 << 20)
    """Samples per gradient step."""
    learning_rate: float = ranged(1e-3, 0.0, 1.0, lo_open=True)
    """Adam's step size."""
    mirror: bool = True
    """Also store every step mirrored about the path's vertical plane."""
    seed: int = ranged(0, 0, 2**31 - 1)
    """Seed of the episodes, the MPC's noise and the network."""
    mpc: dict[str, Any] = field(default_factory=dict)
    """Options of the expert MPC (:class:`~auvpf.control.mpc.MpcConfig` fields)."""
    task: dict[str, Any] = field(default_factory=dict)
    """Further :class:`~auvpf.tasks.config.TaskConfig` fields of the training episodes,
    the policy's and the expert's alike: e.g. ``guidance = "ilos"`` with its
    ``guidance_gain`` (the base PID under integral LOS), or a ``disturbance`` table (a
    randomised current, which the expert knows). The fields that have options of their
    own here (:data:`OWN_TASK_FIELDS`) are refused."""

    def __post_init__(self) -> None:
        check_ranges(self, "distill options", "distill")
        if not self.hidden:
            raise ValueError("distill options: distill.hidden = []: needs a hidden layer")
        own = sorted(set(self.task) & set(OWN_TASK_FIELDS))
        if own:
            name = own[0]
            raise ValueError(f"distill options: distill.task.{name}: set by distill's own "
                             f"option (distill.{OWN_TASK_FIELDS[name]}), not in task")  # fmt: skip
        self.task_config("path")  # a bad task field is refused here, naming it

    @property
    def gated(self) -> bool:
        """Whether the residual correction's bound is gated off straight legs."""
        return self.residual > 0 and self.residual_gate is not None

    def task_config(self, start_heading: str) -> Any:
        """The policy's task: the ``task`` fields (plain LOS guidance by default), the
        residual bound and its gate, the observation, the episode length and paths."""
        from auvpf.tasks.config import from_mapping

        own = {
            "observation": self.observation,
            "residual": self.residual,
            "residual_gate": self.residual_gate,
            "turn_angle": self.turn_angle,
            "turn_preview": self.turn_preview,
            "max_steps": self.steps,
            "paths": {"generator": self.generator, "start_heading": start_heading},
        }
        return from_mapping({**self.task, **own}, "distill options", table="distill.task")


def _cores(cfg: DistillConfig, start_heading: str) -> tuple[Any, Any]:
    """(the policy's core, the MPC's core: the same task without residual control)."""
    from auvpf.tasks.core import make_core

    task = cfg.task_config(start_heading)
    off: dict[str, Any] = {"residual": 0.0, "residual_gate": None}
    if task.turn_speed is None:  # the gate's demand shape has no use without the gate
        off.update(turn_angle=1.0, turn_preview=0.0)
    plant = dataclasses.replace(task, **off)
    return make_core("path", task), make_core("path", plant)


def _freeze(done: Any, old: Any, new: Any) -> Any:
    return jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), old, new)


def label_rollouts(
    cfg: DistillConfig, start_heading: str, layers: list, key: Any, expert: Any
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Run one batch of episodes (module docstring, step 1) and label every step.

    ``expert`` is a (lanes,) bool array: which lanes the MPC drives (the rest: the
    policy of ``layers``). Returns ``(obs (n, d), labels (n, 3), weights (n, 3), stats)``
    of the steps taken before each episode ended, and the path-error RMS over the driven
    steps. A weight is the step's gate on each channel (1 without a gate): a label's
    error costs its gate times as much torque.
    """
    run = _rollout_fn(cfg, start_heading)
    params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in layers]
    keys = jax.random.split(key, len(expert))
    o, lab, wt, alive, err = (np.asarray(x) for x in run(params, keys, jnp.asarray(expert)))
    n_alive = alive.sum(axis=1)
    stats = {
        "steps": int(alive.sum()),
        "ran_to_the_end": float(np.mean(n_alive == cfg.steps)),
        "path_error_rms_m": float(np.sqrt(np.sum(err**2 * alive) / max(1, alive.sum()))),
    }
    return o[alive], lab[alive], wt[alive], stats


_ROLLOUTS: dict[tuple, Any] = {}


def _rollout_fn(cfg: DistillConfig, start_heading: str) -> Any:
    """The jitted, vmapped episode of ``label_rollouts`` (cached per task and MPC)."""
    from auvpf.control.mpc import MpcConfig, MpcPolicy

    cache_key = (cfg.residual, cfg.residual_gate, cfg.turn_angle, cfg.turn_preview,
                 json.dumps(cfg.task, sort_keys=True), cfg.observation, cfg.generator, cfg.steps,
                 json.dumps(cfg.mpc, sort_keys=True), start_heading)  # fmt: skip
    if cache_key in _ROLLOUTS:
        return _ROLLOUTS[cache_key]
    core, plant = _cores(cfg, start_heading)
    mpc_fn, mpc_params = MpcPolicy(MpcConfig(**cfg.mpc), core.config.dt).functional()
    bound = jnp.float32(cfg.residual)
    on_path = start_heading == "path"

    def lane(params: Any, k: Any, drive_expert: Any) -> tuple[Any, ...]:
        k_reset, k_mpc = jax.random.split(k)
        nan = jnp.float32(jnp.nan)
        ov = jnp.asarray([nan, nan, 0.2, nan] if on_path else [nan] * 4, jnp.float32)
        s, obs = core.reset(k_reset, ov)
        ms = mpc_fn.init(mpc_params)
        ms = (k_mpc, *ms[1:])

        def body(carry: Any, _: Any) -> tuple[Any, Any]:
            s, obs, ms, done = carry
            env = s._replace(base=None) if cfg.residual > 0 else s
            a_mpc, ms2 = mpc_fn.apply(mpc_params, obs, ms, env, plant)
            if cfg.residual > 0:  # in units of the (gated) bound; the gate weighs the fit
                weight = s.base[2] if cfg.gated else jnp.ones(3, jnp.float32)
                scale = bound * jnp.maximum(weight, 1e-6)
                label = jnp.clip((a_mpc - s.base[1]) / scale, -1.0, 1.0)
            else:
                label, weight = a_mpc, jnp.ones(3, jnp.float32)
            mine = forward(params, obs, xp=jnp)
            action = jnp.where(drive_expert, label, mine)
            ns, nobs, _, term, trunc, info = core.step(s, action)
            out = (obs, label, weight, ~done, jnp.where(done, 0.0, info["path_error"]))
            carry2 = _freeze(done, (s, obs, ms), (ns, nobs, ms2))
            return (*carry2, done | term | trunc), out

        init = (s, obs, ms, jnp.asarray(False))
        _, outs = jax.lax.scan(body, init, None, length=cfg.steps)
        return outs

    fn = jax.jit(jax.vmap(lane, in_axes=(None, 0, 0)))
    _ROLLOUTS[cache_key] = fn
    return fn


def _mirror(cfg: DistillConfig, obs: np.ndarray, lab: np.ndarray) -> tuple[Any, Any]:
    from auvpf.tasks.observations import ACTION_MIRROR, get_observation

    m = np.asarray(get_observation(cfg.observation).mirror, np.float32)
    return np.concatenate([obs, obs * m]), np.concatenate([lab, lab * np.asarray(ACTION_MIRROR)])


def init_layers(sizes: list[int], key: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """PyTorch-style uniform(±1/√fan_in) layers of the sizes ``[in, h..., out]``."""
    layers = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        kw, kb = jax.random.split(jax.random.fold_in(key, i))
        lim = 1.0 / math.sqrt(a)
        w = jax.random.uniform(kw, (a, b), jnp.float32, -lim, lim)
        bias = jax.random.uniform(kb, (b,), jnp.float32, -lim, lim)
        layers.append((np.asarray(w), np.asarray(bias)))
    return layers


def fit(
    layers: list, obs: np.ndarray, lab: np.ndarray, cfg: DistillConfig, key: Any,
    opt_state: Any = None, weights: np.ndarray | None = None,
) -> tuple[list, Any, float]:  # fmt: skip
    """``cfg.epochs`` passes of Adam on the mean squared error of ``forward(obs)`` against
    ``lab`` (each entry's error times its ``weights`` entry, where given); returns
    ``(layers, optimiser state, last epoch's mean loss)``."""
    opt = optax.adam(cfg.learning_rate)
    params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in layers]
    opt_state = opt.init(params) if opt_state is None else opt_state
    n = obs.shape[0]
    bs = min(cfg.batch_size, n)
    n_batches = n // bs
    x_all, y_all = jnp.asarray(obs), jnp.asarray(lab)
    w_all = None if weights is None else jnp.asarray(weights, jnp.float32)

    def loss_fn(p: Any, x: Any, y: Any, w: Any) -> Any:
        err = forward(p, x, xp=jnp) - y
        return jnp.mean(err**2 if w is None else (w * err) ** 2)

    @jax.jit
    def epoch(p: Any, st: Any, k: Any) -> tuple[Any, Any, Any]:
        idx = jax.random.permutation(k, n)[: n_batches * bs].reshape(n_batches, bs)

        def step(c: Any, i: Any) -> tuple[Any, Any]:
            p, st = c
            w = None if w_all is None else w_all[i]
            loss, g = jax.value_and_grad(loss_fn)(p, x_all[i], y_all[i], w)
            upd, st = opt.update(g, st, p)
            return (optax.apply_updates(p, upd), st), loss

        (p, st), losses = jax.lax.scan(step, (p, st), idx)
        return p, st, jnp.mean(losses)

    loss = jnp.float32(jnp.nan)
    for e in range(cfg.epochs):
        params, opt_state, loss = epoch(params, opt_state, jax.random.fold_in(key, e))
    out = [(np.asarray(w), np.asarray(b)) for w, b in params]
    return out, opt_state, float(loss)


#: where each iteration's data, weights and optimiser state are kept (``--resume``)
CHECKPOINTS = Path("part2") / "dagger"


def _checkpoint(out: Path, it: int) -> Path:
    return out / CHECKPOINTS / f"iteration_{it:03d}.npz"


def _save_iteration(out: Path, it: int, data: tuple, layers: list, opt_state: Any) -> None:
    """The iteration's labelled steps (obs, labels, weights), the policy after its fit and
    Adam's state, as one plain ``.npz`` written atomically (fault points
    ``distill-iteration-write``, ``distill-iteration-commit``)."""
    import io

    from auvpf.storage import atomic_write

    arrays = {"obs": data[0], "labels": data[1], "weights": data[2]}
    for k, (w, b) in enumerate(layers):
        arrays[f"layer{k}_w"], arrays[f"layer{k}_b"] = np.asarray(w), np.asarray(b)
    for k, leaf in enumerate(jax.tree_util.tree_leaves(opt_state)):
        arrays[f"adam{k}"] = np.asarray(leaf)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write(_checkpoint(out, it), buf.getvalue(), fault="distill-iteration")


def _load_iterations(cfg: DistillConfig, out: Path, layers: list) -> tuple[Any, ...]:
    """What a killed run left (``--resume``): ``(rows, data lists, layers, opt_state)`` of
    every iteration whose checkpoint and log row were both written, or ``None``."""
    log_path = out / "distill.jsonl"
    rows = [json.loads(r) for r in log_path.read_text().splitlines()] if log_path.is_file() else []
    done = 0
    while done < len(rows) and _checkpoint(out, done).is_file():
        done += 1
    if done == 0:
        return None
    data: tuple[list, list, list] = ([], [], [])
    for it in range(done):
        with np.load(_checkpoint(out, it)) as z:
            for lst, key in zip(data, ("obs", "labels", "weights"), strict=True):
                lst.append(z[key])
            if it == done - 1:
                layers = [(z[f"layer{k}_w"], z[f"layer{k}_b"]) for k in range(len(layers))]
                template = optax.adam(cfg.learning_rate).init(
                    [(jnp.asarray(w), jnp.asarray(b)) for w, b in layers]
                )
                leaves, tree = jax.tree_util.tree_flatten(template)
                got = [jnp.asarray(z[f"adam{k}"]) for k in range(len(leaves))]
                opt_state = jax.tree_util.tree_unflatten(tree, got)
    return rows[:done], data, layers, opt_state


def _write_rows(out: Path, rows: list[dict[str, Any]]) -> None:
    from auvpf.storage import atomic_write

    atomic_write(out / "distill.jsonl", "".join(json.dumps(r) + "\n" for r in rows))


def distill(cfg: DistillConfig, out: str | Path, log: Any = print, resume: bool = False) -> Path:
    """Train a policy by DAgger from the MPC (module docstring) into the run folder
    ``out``; returns the final ``policy.json``.

    The options are written first (``distill.json``); after each iteration its labelled
    steps, the fitted weights and Adam's state (``part2/dagger/iteration_NNN.npz``), its
    snapshot and its log row. With ``resume`` a killed run goes on after its last
    complete iteration: every later draw is keyed by the seed and the iteration, so the
    result is the uninterrupted run's on the same machine.
    """
    from auvpf.storage import atomic_write
    from auvpf.training.logs import export_policy, policy_metadata

    out = Path(out)
    (out / CHECKPOINTS).mkdir(parents=True, exist_ok=True)
    (out / "part2" / "snapshots").mkdir(parents=True, exist_ok=True)
    if not resume:
        text = json.dumps(_jsonable(dataclasses.asdict(cfg)), indent=1)
        atomic_write(out / DISTILL_CONFIG, text)
    root = jax.random.PRNGKey(cfg.seed)
    core, _ = _cores(cfg, "path")
    sizes = [core.obs_size, *cfg.hidden, 3]
    layers = init_layers(sizes, jax.random.fold_in(root, 10_000))
    data: tuple[list, list, list] = ([], [], [])
    opt_state = None
    rows: list[dict[str, Any]] = []
    n_on = round(cfg.lanes * cfg.on_path)
    left = _load_iterations(cfg, out, layers) if resume else None
    if left is not None:
        rows, data, layers, opt_state = left
        log(f"resuming after DAgger iteration {len(rows) - 1}")
    t0 = time.perf_counter() - (rows[-1]["wall_s"] if rows else 0.0)
    total = rows[-1]["labelled_steps"] if rows else 0
    final = out / "policy.json"

    def meta(steps: int) -> dict[str, Any]:
        return policy_metadata("distill-mpc", "jax", core, "path", {
            "part": 2, "seed": cfg.seed, "global_step": steps,
            "hyperparameters": _jsonable(dataclasses.asdict(cfg)),
        })  # fmt: skip

    for it in range(len(rows), cfg.iterations):
        frac = 1.0 if it == 0 else cfg.beta**it
        k_it = jax.random.fold_in(root, it)
        stats_it = []
        new: tuple[list, list, list] = ([], [], [])
        for j, (heading, n) in enumerate((("path", n_on), ("drawn", cfg.lanes - n_on))):
            if n == 0:
                continue
            sub = dataclasses.replace(cfg, lanes=n)
            kd, ke = jax.random.split(jax.random.fold_in(k_it, j))
            expert = np.asarray(jax.random.uniform(ke, (n,)) < frac) if it else np.ones(n, bool)
            o, lab, wt, st = label_rollouts(sub, heading, layers, kd, expert)
            stats_it.append((heading, st))
            if cfg.mirror:  # the gate is the same on both sides
                o, lab = _mirror(cfg, o, lab)
                wt = np.concatenate([wt, wt])
            for lst, arr in zip(new, (o, lab, wt), strict=True):
                lst.append(arr)
            total += st["steps"]
        step_data = tuple(np.concatenate(lst) for lst in new)
        for lst, arr in zip(data, step_data, strict=True):
            lst.append(arr)
        obs, lab = np.concatenate(data[0]), np.concatenate(data[1])
        wts = np.concatenate(data[2]) if cfg.gated else None
        layers, opt_state, loss = fit(layers, obs, lab, cfg, jax.random.fold_in(k_it, 99),
                                      opt_state, wts)  # fmt: skip
        _save_iteration(out, it, step_data, layers, opt_state)
        export_policy(out / "part2" / "snapshots" / f"step_{total:09d}", layers, meta(total))
        row = {"iteration": it, "labelled_steps": total, "samples": int(obs.shape[0]),
               "loss": loss, "wall_s": round(time.perf_counter() - t0, 1),
               **{f"{h}_{k}": v for h, st in stats_it for k, v in st.items()}}  # fmt: skip
        rows.append(row)
        _write_rows(out, rows)
        log(json.dumps(row))
    export_policy(final.with_suffix(""), layers, meta(total))
    return final


def retrain_command(folder: str | Path, out: str | None = None) -> str:
    """The ``auvpf distill`` command line that reruns the distill run ``folder``."""
    import shlex

    data = json.loads((Path(folder) / DISTILL_CONFIG).read_text())
    base = _jsonable(dataclasses.asdict(DistillConfig()))
    seed = int(data.get("seed", 0))
    words = ["auvpf", "distill", "--seed", str(seed),
             "--out", out or str(Path("runs") / "retrain" / f"distill-seed{seed}")]  # fmt: skip
    for key, value in data.items():
        if key != "seed" and base.get(key) != value:
            words += ["--set", shlex.quote(f"{key}={json.dumps(value)}")]
    return " ".join(words)


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
