"""Typed configuration of a training run: the trainer, the two-part curriculum, and the
agent's section (:class:`auvpf.agents.config.AgentConfig`) with the task's.

The dataclasses hold the defaults (the paper's Table 1 and docs/model.md); a config
file only overrides them. Resolution order, each step overriding the one
before::

    dataclass defaults -> algorithm preset (ALGO_PRESETS) -> config file -> command line

A config file (TOML or YAML) has up to four sections, ``[agent]``, ``[train]``,
``[part1]`` and ``[part2]``, whose keys are the fields below. An unknown
section or key is an error that names the key and the file.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auvpf.agents.config import AGENT_RANGES, ALGO_PRESETS, INT_MAX, AgentConfig
from auvpf.mapping import (  # one error class for every config
    ConfigError,
    check_ranges,
    dataclass_from_mapping,
    ranged,
)

__all__ = [
    "ConfigError",
    "PartConfig",
    "RunConfig",
    "TrainConfig",
    "config_from_dict",
    "config_to_dict",
    "load_config",
    "shipped_config",
    "task_config",
]


@dataclass(frozen=True)
class TrainConfig:
    """How the trainer collects, updates, logs and checkpoints."""

    learning_starts: int = ranged(10_000, 0, INT_MAX)
    """Warm-up: uniformly random actions and no updates while the buffer holds fewer transitions."""
    num_envs: int = ranged(1, 1, 65_536)
    """Environments of one seed stepping together (a vector step) and sharing its replay
    buffer; each vector step stores ``num_envs`` transitions. 1 = the paper's single
    environment. Step counts (``total_steps``, ``learning_starts``, the periods below and
    ``global_step``) count transitions, ``num_envs`` per vector step."""
    train_freq: int = ranged(1, 1, INT_MAX)
    """Gradient updates happen every ``train_freq`` vector steps (environment steps with
    ``num_envs = 1``)."""
    gradient_steps: int = ranged(1, 0, 10_000)
    """Gradient updates each time they happen: ``gradient_steps / train_freq`` updates per
    vector step (1 with train_freq 1 and one environment = the paper's one per step)."""
    chunk_steps: int = ranged(1_000, 1, INT_MAX)
    """Vector steps per jitted chunk (``lax.scan``); logging happens between chunks."""
    checkpoint_every: int = ranged(50_000, 1, INT_MAX)
    """A checkpoint is written after the chunk that crosses each multiple of this many steps."""
    keep_buffer: bool = True
    """Part II starts with Part I's replay buffer (True) or an empty one that warms up again."""
    tensorboard: bool = True
    """Write TensorBoard events when ``tensorboardX`` is installed."""
    progress: bool = True
    """Show a tqdm progress bar (steps/s, episode, average reward, time left)."""
    snapshot_every: int = ranged(0, 0, INT_MAX)
    """Every this many environment steps (at the chunk that crosses each multiple) the
    actor is also exported to ``part<N>/snapshots/step_<global step>.{npz,json}``, for
    choosing a checkpoint on validation paths afterwards; 0 = no snapshots."""
    validate_every: int = ranged(0, 0, INT_MAX)
    """Every this many environment steps (at the chunk that crosses each multiple) and at
    the end of a path-following part, the actor is scored on ``validate_scenario`` with
    the rollout engine: ``part<N>/validation.csv``, TensorBoard ``part<N>/val_*`` and the
    best actor so far in ``part<N>/policy_best`` (:mod:`auvpf.training.validation`);
    0 = no validation."""
    validate_scenario: str = "suite:val"
    """Where the periodic validation scores the actor: a scenario name or file
    (:func:`auvpf.evaluation.make_scenario`); never a test suite."""
    validate_seeds: int = ranged(0, 0, 100_000)
    """Runs of a named validation scenario that takes a count (0 = its default)."""
    validate_max_time_s: float = ranged(3000.0, 0.0, 1e6, unit="s", lo_open=True)
    """Time limit of each validation run [s] (the test protocol's 3,000 s by default)."""
    vehicle: str = "remus100"
    """The vehicle both parts and the validation run: a shipped name or a parameter TOML
    (``auvpf train --vehicle``; a file is recorded by its absolute path)."""
    mirror: float = ranged(0.0, 0.0, 1.0, why="a probability")
    """Probability that each sampled transition of an update is replaced by its mirror
    image about the path's vertical plane (v, r, ψ_e, τ_r and the lateral action change
    sign; :mod:`auvpf.tasks.observations`), so that the learner sees the task's
    port-starboard symmetry in every batch; 0 = off. Needs a mirror-symmetric
    observation (not ``paper``, which holds the absolute heading)."""

    def __post_init__(self) -> None:
        check_ranges(self, "", "train")


@dataclass(frozen=True)
class PartConfig:
    """One part of the curriculum: which task core and how long."""

    task: str = "attitude"
    """Task core (:func:`auvpf.tasks.make_core`): ``"attitude"`` (Part I) or ``"path"``."""
    episodes: int = ranged(300, 1, INT_MAX)
    """Episodes in this part (Part I 300, Part II 700)."""
    total_steps: int = ranged(0, 0, INT_MAX)
    """Optional budget of environment steps for this part; 0 = no limit beyond ``episodes``."""
    max_steps: int = ranged(0, 0, INT_MAX)
    """Episode step limit (truncation); 0 = the core's default (3500 = T_end 350 s at 0.1 s)."""
    overrides: dict[str, Any] = field(default_factory=dict)
    """Task fields for this part only, on top of ``[task]`` (top-level keys replace whole
    values), e.g. ``terminate_at_surface = true`` for Part II alone. The controller's
    fields (observation, guidance) are the same in both parts and cannot be set here."""

    def __post_init__(self) -> None:
        check_ranges(self, "", "part")


def _part2() -> PartConfig:
    return PartConfig(task="path", episodes=700)


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run needs, resolved."""

    agent: AgentConfig = field(default_factory=AgentConfig)
    """Agent hyperparameters."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Trainer settings."""
    part1: PartConfig = field(default_factory=PartConfig)
    """Part I: attitude and speed tracking."""
    part2: PartConfig = field(default_factory=_part2)
    """Part II: path following, starting from Part I's networks."""
    task: dict[str, Any] = field(default_factory=dict)
    """Overrides of :class:`auvpf.tasks.TaskConfig` for both parts (e.g. ``reward``, ``dt``)."""


_SECTIONS = {"agent": AgentConfig, "train": TrainConfig, "part1": PartConfig, "part2": PartConfig}
_ALL_SECTIONS = [*_SECTIONS, "task"]


class _Text:
    """Allowed values of a free text field: a non-empty string."""

    def __contains__(self, value: Any) -> bool:
        return isinstance(value, str) and bool(value.strip())

    def __str__(self) -> str:
        return "a non-empty string (a scenario name such as 'suite:val', or a file)"


class _Table:
    """Allowed values of a part's ``overrides``: a table (its keys are checked as task fields)."""

    def __contains__(self, value: Any) -> bool:
        return isinstance(value, dict)

    def __str__(self) -> str:
        return "a table of task fields"


_PART_RANGES = {"task": ("attitude", "path", "paper"), "overrides": _Table()}
#: section -> field -> allowed values of the fields that are not numbers (a tuple of
#: choices, or a rule); every number's range is declared on its field
#: (:func:`auvpf.mapping.ranged`), so that every field has one
FIELD_RANGES: dict[str, dict[str, Any]] = {
    "agent": AGENT_RANGES,
    "train": {
        "keep_buffer": (True, False),
        "tensorboard": (True, False),
        "progress": (True, False),
        "validate_scenario": _Text(),
        "vehicle": _Text(),
    },
    "part1": _PART_RANGES,
    "part2": _PART_RANGES,
}


def _check_field(section: str, name: str, value: Any, where: str | None = None) -> None:
    """Raise ConfigError naming ``section.name`` and its value if it is not one of its
    allowed values (:data:`FIELD_RANGES`; a number's range is checked with its dataclass)."""
    allowed = FIELD_RANGES[section].get(name)
    at = f"{where}: " if where else ""
    if allowed is None:
        return
    if isinstance(allowed, tuple):
        if value not in allowed or (isinstance(value, bool) != isinstance(allowed[0], bool)):
            choices = " or ".join(repr(c) for c in allowed)
            raise ConfigError(f"{at}{section}.{name} = {value!r}: expected {choices}")
        return
    if value not in allowed:
        raise ConfigError(f"{at}{section}.{name} = {value!r} is out of range: must be {allowed}")


def _apply(cfg: RunConfig, overrides: dict[str, Any], where: str) -> RunConfig:
    for section, values in overrides.items():
        if section not in _ALL_SECTIONS:
            raise ConfigError(
                f"{where}: unknown section '{section}' (expected one of {sorted(_ALL_SECTIONS)})"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: section '{section}' must be a table of keys")
        if section == "task":
            from auvpf.tasks import from_mapping

            merged = {**cfg.task, **values}
            try:
                from_mapping(merged, where=where, table="task")
            except (TypeError, ValueError) as exc:
                raise ConfigError(str(exc)) from exc
            cfg = dataclasses.replace(cfg, task=json.loads(json.dumps(merged)))
            continue
        current = getattr(cfg, section)
        merged = {f.name: getattr(current, f.name) for f in dataclasses.fields(current)}
        merged.update(values)  # an unknown key stays in, and the parser refuses it
        try:
            parsed = dataclass_from_mapping(_SECTIONS[section], merged, where, table=section)
        except ConfigError as exc:  # a rule of the dataclass's own: name the source too
            text = str(exc)
            raise ConfigError(text if text.startswith(where) else f"{where}: {text}") from None
        for k in values:
            _check_field(section, k, getattr(parsed, k), where)
        cfg = dataclasses.replace(cfg, **{section: parsed})
    return cfg


def _read_file(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    text = path.read_text()
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            one_line = " ".join(str(exc).split())  # PyYAML's message runs to several lines
            raise ConfigError(f"{path}: not valid YAML: {one_line}") from exc
    elif path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConfigError(f"{path}: not valid JSON: {exc}") from exc
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level")
    return data


def shipped_config(name: str = "paper") -> Path:
    """Path of a config file shipped in ``auvpf/data/configs/`` (``"paper"`` = Table 1)."""
    path = Path(__file__).resolve().parent.parent / "data" / "configs" / f"{name}.toml"
    if not path.is_file():
        names = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise FileNotFoundError(f"no shipped config '{name}' (available: {names})")
    return path


def load_config(
    algo: str = "td3",
    path: str | Path | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
) -> RunConfig:
    """Resolve a :class:`RunConfig`: defaults, then the algorithm preset, file and overrides.

    Parameters
    ----------
    algo : {"td3", "ddpg", "sac", "ppo"}
        Algorithm preset applied on top of the defaults.
    path : str or Path, optional
        TOML (``.toml``) or YAML (``.yaml``/``.yml``) file of overrides.
    overrides : dict, optional
        ``{section: {key: value}}`` applied last (the command line).

    Returns
    -------
    RunConfig

    Raises
    ------
    ConfigError
        On an unknown algorithm, section or key (naming the key and the file).
    """
    if algo not in ALGO_PRESETS:
        raise ConfigError(f"unknown algorithm '{algo}' (expected one of {sorted(ALGO_PRESETS)})")
    cfg = _apply(RunConfig(), {"agent": ALGO_PRESETS[algo]}, f"preset '{algo}'")
    if path is not None:
        cfg = _apply(cfg, _read_file(Path(path)), str(path))
    if overrides:
        cfg = _apply(cfg, overrides, "command line")
    _validate(cfg)
    return cfg


def _validate(cfg: RunConfig) -> None:
    """Every field in its range (:data:`FIELD_RANGES`), and the fields that depend on each
    other consistent; the error names the field, its value and what is allowed."""
    for section, fields in FIELD_RANGES.items():
        sub = getattr(cfg, section)
        for name in fields:
            _check_field(section, name, getattr(sub, name))
    from auvpf.tasks.config import CONTROLLER_FIELDS
    from auvpf.tasks.observations import get_observation

    for name in ("part1", "part2"):
        part = getattr(cfg, name)
        fixed = sorted(set(part.overrides) & set(CONTROLLER_FIELDS))
        if fixed:
            raise ConfigError(
                f"{name}.overrides.{fixed[0]}: the controller's fields "
                f"({', '.join(CONTROLLER_FIELDS)}) are set in [task] for both parts"
            )
        try:
            task_config(cfg, part, where=f"[{name}.overrides]")
        except (TypeError, ValueError) as exc:
            raise ConfigError(str(exc)) from exc
    if cfg.train.mirror > 0:
        obs = get_observation(cfg.task.get("observation", "paper"))
        if obs.mirror is None:
            raise ConfigError(
                f"train.mirror = {cfg.train.mirror}: observation {obs.name!r} is not "
                "mirror-symmetric (it holds the absolute heading); use e.g. 'invariant_tau'"
            )
    a = cfg.agent
    if a.buffer_size < a.batch_size:
        raise ConfigError(
            f"agent.buffer_size = {a.buffer_size} must be >= agent.batch_size = {a.batch_size}"
        )
    n = cfg.train.num_envs
    if a.buffer_size < a.n_step * n:
        raise ConfigError(
            f"agent.buffer_size = {a.buffer_size} must be >= agent.n_step * train.num_envs "
            f"= {a.n_step * n}"
        )
    if a.exploration_noise_max and n == 1:
        raise ConfigError(
            f"agent.exploration_noise_max = {a.exploration_noise_max}: a spread of noise "
            "stds over environments needs train.num_envs > 1"
        )
    if a.exploration_noise_max and a.exploration_noise_max < a.exploration_noise:
        raise ConfigError(
            f"agent.exploration_noise_max = {a.exploration_noise_max} must be 0 (off) or >= "
            f"agent.exploration_noise = {a.exploration_noise}"
        )
    if a.algo == "ppo":
        _validate_ppo(cfg)


def _validate_ppo(cfg: RunConfig) -> None:
    """PPO's own consistency: whole minibatches, and no option of the replay trainer."""
    a, t = cfg.agent, cfg.train
    rollout = a.rollout_steps * t.num_envs
    if rollout % a.n_minibatches:
        raise ConfigError(
            f"agent.n_minibatches = {a.n_minibatches} must divide agent.rollout_steps * "
            f"train.num_envs = {rollout}"
        )
    if t.mirror > 0 or a.n_step > 1:
        what = f"train.mirror = {t.mirror}" if t.mirror > 0 else f"agent.n_step = {a.n_step}"
        raise ConfigError(f"{what}: PPO learns from its rollouts, not a replay buffer (set 0/1)")


def config_to_dict(cfg: RunConfig) -> dict[str, Any]:
    """Plain-data (JSON-ready) form of a :class:`RunConfig`."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def config_from_dict(data: dict[str, Any], where: str = "config") -> RunConfig:
    """Inverse of :func:`config_to_dict` (validated like a file)."""
    cfg = _apply(RunConfig(), data, where)
    _validate(cfg)
    return cfg


def task_config(cfg: RunConfig, part: PartConfig, where: str = "task config") -> Any:
    """The :class:`auvpf.tasks.TaskConfig` of one part: ``cfg.task``, then the part's
    ``overrides`` and its max_steps."""
    from auvpf.tasks import from_mapping

    data = {**cfg.task, **part.overrides}
    if part.max_steps:
        data["max_steps"] = part.max_steps
    return from_mapping(data, where=where)
