"""The sweep file (TOML): what ``auvpf sweep`` trains, over which values, and how it scores.

::

    [sweep]
    algo = "td3"                      # the preset of every trial (auvpf train --algo)
    config = "recipe"                 # base config: a shipped name or a file (relative to here)
    seeds = [0, 1, 2]                 # seeds of every trial (one seed_<s>/ folder each)
    part = 0                          # 0 = both parts; 1 or 2 = auvpf train --part
    n_trials = 20                     # search only (a grid runs every point once)
    sampler_seed = 0                  # TPE's seed (search)
    name = "caps"                     # study name (default: the file's stem)

    [set]                             # fixed overrides, as auvpf train --set SECTION.KEY=VALUE
    part2.total_steps = 400000

    [grid]                            # a grid: every combination of these lists ...
    agent.caps_temporal = [0.0, 1.0, 2.0]

    [search]                          # ... or a search space (Optuna distributions)
    agent.actor_lr = { type = "float", low = 1e-4, high = 1e-2, log = true }
    agent.batch_size = { type = "int", low = 64, high = 256, step = 64 }
    agent.weight_init = { type = "categorical", choices = ["pytorch", "flax"] }

    [objective]                       # the trained policies' validation score
    scenario = "suite:val"            # or "part2" (never a test scenario)
    paths = 0                         # number of paths (0 = the scenario's default)
    max_time_s = 3000.0

Every key is a ``SECTION.KEY`` that ``auvpf train --set`` accepts; every value
(each grid value, each categorical choice, each range's ends) is checked with
the trainer's own config rules before anything runs, and a bad one is an error
naming the file, the key and the value.
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from auvpf.mapping import dataclass_from_mapping, ranged
from auvpf.training.config import ConfigError, load_config, shipped_config

__all__ = ["COMPLETION_WEIGHT", "Param", "SweepSpec", "objective_value", "read_sweep"]

#: objective = (1 - completion rate) * COMPLETION_WEIGHT + mean path-error RMS [m]
COMPLETION_WEIGHT = 1e6
#: the most grid combinations a sweep file may describe (each is a training run)
MAX_GRID = 10_000
#: the largest seed (a 32-bit signed integer, as ``auvpf train --seed``)
MAX_SEED = 2**31 - 1

_TOP = {"sweep", "set", "grid", "search", "objective"}
_DIST_KEYS = {
    "float": {"type", "low", "high", "log", "step"},
    "int": {"type", "low", "high", "log", "step"},
    "categorical": {"type", "choices"},
}


@dataclass(frozen=True)
class _SweepTable:
    """The ``[sweep]`` table as written (the numbers' ranges here; the rest in read_sweep)."""

    algo: str = "td3"
    config: str | None = None
    seeds: tuple[int, ...] = ranged((0,), 0, MAX_SEED)
    part: int = ranged(0, 0, 2, why="0 = both parts, 1 or 2 = that part")
    n_trials: int | None = ranged(None, 1, MAX_GRID, why="each is a training run")
    sampler_seed: int = ranged(0, 0, MAX_SEED)
    name: str | None = None


@dataclass(frozen=True)
class _ObjectiveTable:
    """The ``[objective]`` table as written."""

    scenario: str = "suite:val"
    paths: int = ranged(0, 0, 100_000, why="0 = the scenario's default")
    max_time_s: float = ranged(3000.0, 0.0, 1e6, unit="s", lo_open=True)


def objective_value(completion_rate: float, mean_rms: float) -> float:
    """One number to minimise that ranks as ``auvpf.training.ship.score_key`` does.

    A higher completion rate always wins (one more completed path among N changes
    the value by ``COMPLETION_WEIGHT / N``, far more than any RMS difference); among
    equal rates the lower mean path-error RMS wins.
    """
    return (1.0 - float(completion_rate)) * COMPLETION_WEIGHT + float(mean_rms)


def _primitive(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


@dataclass(frozen=True)
class Param:
    """One swept ``SECTION.KEY``: a grid list, or an Optuna distribution."""

    key: str
    kind: str  # "grid", "float", "int", "categorical"
    choices: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None

    @property
    def encoded(self) -> bool:
        """Whether the choices go to Optuna as JSON text (lists, tables)."""
        return not all(_primitive(c) for c in self.choices)

    def optuna_choices(self) -> list[Any]:
        return [json.dumps(c) for c in self.choices] if self.encoded else list(self.choices)

    def decode(self, value: Any) -> Any:
        """The config value of an Optuna parameter value."""
        return json.loads(value) if self.encoded and isinstance(value, str) else value

    def suggest(self, trial: Any) -> Any:
        if self.kind in ("grid", "categorical"):
            return self.decode(trial.suggest_categorical(self.key, self.optuna_choices()))
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high),
                                     step=int(self.step or 1), log=self.log)  # fmt: skip
        return trial.suggest_float(self.key, self.low, self.high, step=self.step, log=self.log)


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file."""

    path: Path
    name: str
    algo: str
    config: Path | None
    seeds: tuple[int, ...]
    part: int
    fixed: dict[str, dict[str, Any]]
    mode: str  # "grid" or "search"
    params: tuple[Param, ...]
    n_trials: int
    sampler_seed: int
    scenario: str = "suite:val"
    paths: int = 0
    max_time_s: float = 3000.0
    raw: dict[str, Any] = field(default_factory=dict)

    def overrides(self, values: dict[str, Any]) -> dict[str, dict[str, Any]]:
        """The ``--set`` overrides of one trial: the fixed ones, then the trial's values."""
        ov = {s: dict(v) for s, v in self.fixed.items()}
        for key, value in values.items():
            section, _, name = key.partition(".")
            ov.setdefault(section, {})[name] = value
        return ov

    def grid(self) -> dict[str, list[Any]]:
        """Optuna GridSampler's search space (parameter -> its Optuna values)."""
        return {p.key: p.optuna_choices() for p in self.params}

    def grid_size(self) -> int:
        return math.prod(len(p.choices) for p in self.params)

    def describe(self) -> dict[str, Any]:
        """What makes two runs of a sweep the same sweep (kept in ``sweep.json``)."""
        return {
            "name": self.name,
            "algo": self.algo,
            "config": str(self.config) if self.config else None,
            "seeds": list(self.seeds),
            "part": self.part,
            "fixed": self.fixed,
            "mode": self.mode,
            "params": [{**vars(p), "choices": list(p.choices)} for p in self.params],
            "n_trials": self.n_trials,
            "sampler_seed": self.sampler_seed,
            "objective": {
                "scenario": self.scenario,
                "paths": self.paths,
                "max_time_s": self.max_time_s,
            },
        }


class _Err:
    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: {msg}")


def _flat(table: Any, where: str, err: _Err, leaf: Any = None) -> dict[str, Any]:
    """``{section: {key: v}}`` (TOML dotted keys) -> ``{"section.key": v}``."""
    if not isinstance(table, dict):
        raise err(f"[{where}] must be a table of SECTION.KEY entries")
    out: dict[str, Any] = {}
    for section, keys in table.items():
        if not isinstance(keys, dict):
            raise err(f"[{where}] {section} = {keys!r}: expected SECTION.KEY = value "
                      "(e.g. agent.batch_size)")  # fmt: skip
        for key, value in keys.items():
            out[f"{section}.{key}"] = value
    return out


def _int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check(algo: str, config: Path | None, overrides: dict[str, dict[str, Any]],
           err: _Err, what: str) -> None:  # fmt: skip
    try:
        load_config(algo, config, overrides)
    except ConfigError as exc:
        text = str(exc).removeprefix("command line: ")
        raise err(f"{what}: {text}") from None


def _config_path(text: Any, base: Path, err: _Err) -> Path | None:
    if text is None:
        return None
    if not isinstance(text, str) or not text.strip():
        raise err(f"sweep.config = {text!r}: expected a config file or a shipped config name")
    p = Path(text)
    if not p.is_absolute():
        p = base / p
    if p.is_file():
        return p.resolve()
    if "/" not in text and not Path(text).suffix:
        try:
            return shipped_config(text)
        except FileNotFoundError as exc:
            raise err(f"sweep.config = {text!r}: no such file ({exc})") from None
    raise err(f"sweep.config = {text!r}: no such file ({p})")


def _param(key: str, value: Any, mode: str, err: _Err) -> Param:
    if mode == "grid":
        if not isinstance(value, list) or not value:
            raise err(f"grid {key} = {value!r}: expected a non-empty list of values")
        if len({json.dumps(v, sort_keys=True) for v in value}) != len(value):
            raise err(f"grid {key} = {value!r}: a value appears twice")
        return Param(key, "grid", tuple(value))
    if not isinstance(value, dict):
        raise err(f"search {key} = {value!r}: expected {{ type = \"float\"|\"int\"|"
                  "\"categorical\", ... }}")  # fmt: skip
    kind = value.get("type")
    if kind not in _DIST_KEYS:
        raise err(f"search {key}.type = {kind!r}: expected 'float', 'int' or 'categorical'")
    extra = sorted(set(value) - _DIST_KEYS[kind])
    if extra:
        raise err(f"search {key}.{extra[0]}: unknown for type {kind!r} "
                  f"(known: {sorted(_DIST_KEYS[kind])})")  # fmt: skip
    if kind == "categorical":
        choices = value.get("choices")
        if not isinstance(choices, list) or not choices:
            raise err(f"search {key}.choices = {choices!r}: expected a non-empty list")
        return Param(key, "categorical", tuple(choices))
    for end in ("low", "high"):
        v = value.get(end)
        ok = _int(v) if kind == "int" else isinstance(v, int | float) and not isinstance(v, bool)
        if not ok or not math.isfinite(v):
            what = "an integer" if kind == "int" else "a number"
            raise err(f"search {key}.{end} = {v!r}: expected {what}")
    low, high = value["low"], value["high"]
    if low > high:
        raise err(f"search {key}: low = {low!r} is above high = {high!r}")
    log = value.get("log", False)
    if not isinstance(log, bool):
        raise err(f"search {key}.log = {log!r}: expected true or false")
    step = value.get("step")
    if step is not None:
        if (
            (kind == "int" and not _int(step))
            or isinstance(step, bool)
            or not (isinstance(step, int | float) and step > 0)
        ):
            raise err(f"search {key}.step = {step!r}: expected a positive number")
        if log:
            raise err(f"search {key}: step = {step!r} and log = true do not combine (Optuna)")
    if log and low <= 0:
        raise err(f"search {key}.low = {low!r}: a log range needs low > 0")
    return Param(key, kind, (), float(low) if kind == "float" else int(low),
                 float(high) if kind == "float" else int(high), log, step)  # fmt: skip


def read_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file; every error names the file, the key and the value.

    Raises
    ------
    FileNotFoundError
        No such file.
    ConfigError
        Anything wrong in it (unknown key, a value the trainer refuses, ...).
    """
    path = Path(path)
    err = _Err(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise err(f"not valid TOML: {exc}") from None
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise err(f"unknown table [{unknown[0]}] (expected {sorted(_TOP)})")
    # the two plain tables: unknown keys and value types (one line naming the file and key)
    head = dataclass_from_mapping(_SweepTable, data.get("sweep", {}), str(path), table="sweep")
    obj = dataclass_from_mapping(
        _ObjectiveTable, data.get("objective", {}), str(path), table="objective"
    )
    algo = head.algo
    if algo not in ("td3", "ddpg"):
        raise err(f"sweep.algo = {algo!r}: expected 'td3' or 'ddpg'")
    config = _config_path(head.config, path.parent, err)
    seeds = list(head.seeds)
    if not seeds:
        raise err(f"sweep.seeds = {seeds!r}: expected a non-empty list of integers >= 0")
    if len(set(seeds)) != len(seeds):
        raise err(f"sweep.seeds = {seeds!r}: a seed appears twice")
    part = head.part
    name = head.name if head.name is not None else path.stem
    if not name.strip():
        raise err(f"sweep.name = {name!r}: expected a non-empty string")
    sampler_seed = head.sampler_seed

    fixed_flat = _flat(data.get("set", {}), "set", err)
    fixed: dict[str, dict[str, Any]] = {}
    for key, value in fixed_flat.items():
        section, _, name_ = key.partition(".")
        fixed.setdefault(section, {})[name_] = value
    _check(algo, config, fixed, err, "[set]")

    if ("grid" in data) == ("search" in data):
        raise err("expected exactly one of [grid] (every combination) or [search] "
                  "(a sampled search space)")  # fmt: skip
    mode = "grid" if "grid" in data else "search"
    params = tuple(_param(k, v, mode, err) for k, v in _flat(data[mode], mode, err).items())
    if not params:
        raise err(f"[{mode}] is empty: name at least one SECTION.KEY to sweep")
    for p in params:
        if p.key in fixed_flat:
            raise err(f"{p.key} is both in [set] and in [{mode}]")
        section, _, key = p.key.partition(".")
        values = list(p.choices) if p.choices else [p.low, p.high]
        for v in values:  # every value alone, on top of the fixed overrides
            ov = {**fixed, section: {**fixed.get(section, {}), key: v}}
            _check(algo, config, ov, err, f"[{mode}] {p.key} = {v!r}")

    if mode == "grid":
        size = math.prod(len(p.choices) for p in params)
        if size > MAX_GRID:
            raise err(f"[grid] has {size} combinations (at most {MAX_GRID})")
        for combo in itertools.product(*(p.choices for p in params)):  # values that clash
            values = dict(zip((p.key for p in params), combo, strict=True))
            ov = {s: dict(v) for s, v in fixed.items()}
            for k, v in values.items():
                s, _, n = k.partition(".")
                ov.setdefault(s, {})[n] = v
            _check(algo, config, ov, err, f"[grid] combination {values}")
        n_trials = head.n_trials if head.n_trials is not None else size
        if n_trials != size:
            raise err(f"sweep.n_trials = {n_trials!r}: a grid runs its {size} combinations "
                      "once (leave n_trials out)")  # fmt: skip
    else:
        n_trials = head.n_trials
        if n_trials is None:
            raise err(f"sweep.n_trials = {n_trials!r}: a search needs n_trials, an integer >= 1")

    scenario, paths, max_time = obj.scenario, obj.paths, obj.max_time_s
    from auvpf.training.ship import ship_scenario

    try:
        ship_scenario(scenario, paths or None, float(max_time))
    except (ValueError, FileNotFoundError) as exc:
        raise err(f"objective.scenario = {scenario!r}: {exc}") from None
    return SweepSpec(
        path=path, name=name, algo=algo, config=config, seeds=tuple(seeds), part=part,
        fixed=fixed, mode=mode, params=params, n_trials=int(n_trials),
        sampler_seed=int(sampler_seed), scenario=scenario, paths=int(paths),
        max_time_s=float(max_time), raw=data,
    )  # fmt: skip
