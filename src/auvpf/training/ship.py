"""``auvpf ship``: choose one trained policy among seeds and ship it in the package.

The rule (never the paper's test path): every candidate run's final policy is
evaluated on ``--validation`` Part II random paths (reset seeds 500, 501, ...,
disjoint from the evaluation seeds, which start at 1000), or with
``--scenario suite:val`` on the validation suite's multi-leg paths (reset seeds
2000-2049); the candidates are ranked by their mean 3D path-error RMS and the
median one is shipped (with an even number of candidates, the better of the two
middle ones). All candidates run in one batch of the rollout engine. The
choice, the scores and the command lines that trained the run are written into
the shipped policy's metadata under ``shipping``.

With ``--snapshots`` (the recipe's rule, docs/agents.md) each seed first
contributes its best checkpoint: among the actor snapshots of its last part
(``part<N>/snapshots/``, written every ``train.snapshot_every`` steps) and its
final policy, the one with the best validation score, i.e. the highest
completion rate and, among equal rates, the lowest mean 3D path-error RMS; the
seeds are then ranked by the same score and the median one is shipped.

With ``--guidance-change FIELD=VALUE`` (repeatable; the fields of
:data:`GUIDANCE_FIELDS`) every candidate is scored, and the chosen one shipped,
with that guidance setting in its task config instead of the one it was trained
with: a change of the guidance law around a trained network, without retraining
(docs/model.md; e.g. ``waypoint_switching=passing``). The change is recorded
under ``shipping.guidance_change``.

``auvpf ship td3-paper runs/paper/td3 --out-dir src/auvpf/data/policies``
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf import seeds
from auvpf.training.validation import score_key  # the ranking rule, shared with training

__all__ = [
    "GUIDANCE_FIELDS",
    "VALIDATION_SEED_START",
    "median_index",
    "parse_guidance_change",
    "retrain_command",
    "score_key",
    "ship_policy",
    "ship_scenario",
    "validation_scores",
    "with_guidance",
]

VALIDATION_SEED_START = seeds.SHIP_VALIDATION.start
_META_DROP = ("format", "version", "network", "weights", "sha256")

#: task fields ``--guidance-change`` may set on a trained policy: they change the
#: guidance around the network (switching, the integral gain, the speed schedule), not
#: the inputs it reads or their scaling
GUIDANCE_FIELDS = (
    "waypoint_switching", "guidance_gain", "turn_speed", "turn_angle", "turn_preview",
)  # fmt: skip


def parse_guidance_change(items: Sequence[str]) -> dict[str, Any]:
    """``["FIELD=VALUE", ...]`` as a mapping, each value read as JSON (a number, ``true``)
    or else as a plain string, and checked by the task config's own parser.

    Raises
    ------
    ValueError
        Naming the item: no ``=``, a field outside :data:`GUIDANCE_FIELDS`, a field given
        twice, or a value the task config refuses.
    """
    from auvpf.mapping import read_value
    from auvpf.tasks.config import ConfigError, from_mapping

    out: dict[str, Any] = {}
    for item in items:
        field, sep, text = item.partition("=")
        field = field.strip()
        if not sep or not field or not text.strip():
            raise ValueError(f"--guidance-change {item!r}: expected FIELD=VALUE")
        if field not in GUIDANCE_FIELDS:
            raise ValueError(
                f"--guidance-change {item!r}: {field!r} is not a guidance field "
                f"(one of: {', '.join(GUIDANCE_FIELDS)})"
            )
        if field in out:
            raise ValueError(f"--guidance-change {item!r}: {field} is given twice")
        value = read_value(text.strip())
        try:
            from_mapping({field: value}, "--guidance-change")
        except (ConfigError, TypeError, ValueError) as exc:
            raise ValueError(f"--guidance-change {item!r}: {exc}") from None
        out[field] = value
    return out


def with_guidance(policy: Any, change: dict[str, Any]) -> Any:
    """A copy of ``policy`` whose task config carries ``change`` (its weights shared);
    ``policy`` itself for an empty change."""
    from auvpf.control.policy import Policy

    if not change:
        return policy
    meta = json.loads(json.dumps(policy.meta))  # a deep copy of plain data
    task = meta.get("task")
    task = task if isinstance(task, dict) else {}
    cfg = task.get("config")
    task["config"] = {**(cfg if isinstance(cfg, dict) else {}), **change}
    meta["task"] = task
    out = Policy(policy.layers, meta)
    out.source = policy.source
    return out


def export_checkpoint_policy(seed_dir: str | Path) -> Path:
    """Write the actor of a seed folder's latest checkpoint as ``<seed_dir>/latest/policy``.

    For a run stopped before its final policy was written (a budget shorter
    than the protocol); returns the folder holding the exported policy.
    """
    from auvpf.training.checkpoint import read_checkpoint_meta
    from auvpf.training.config import config_from_dict
    from auvpf.training.run import export_actor, load_trainer_state, make_agent, make_part_core

    seed_dir = Path(seed_dir)
    cfg_file, run_file = _run_files(seed_dir)
    cfg = config_from_dict(json.loads(cfg_file.read_text()), str(cfg_file))
    meta = read_checkpoint_meta(seed_dir)
    part = int(meta["part"])
    core = make_part_core(cfg, part)
    carry, _ = load_trainer_state(seed_dir, make_agent(cfg), core, cfg.train.num_envs)
    export_actor(seed_dir / "latest", carry, cfg, core, part, _seed_of(seed_dir, run_file))
    return seed_dir / "latest"


def _run_files(seed_dir: Path) -> tuple[Path, Path]:
    """The ``config.json`` and ``run.json`` of a seed folder (its own or its parent's)."""
    found = []
    for name in ("config.json", "run.json"):
        f = seed_dir / name
        found.append(f if f.is_file() else seed_dir.parent / name)
    return found[0], found[1]


def _seed_of(seed_dir: Path, run_file: Path) -> int:
    if seed_dir.name.startswith("seed_"):
        return int(seed_dir.name.removeprefix("seed_"))
    return int(json.loads(run_file.read_text())["seeds"][0])


def retrain_command(seed_dir: str | Path, out: str | None = None) -> str:
    """The ``auvpf train`` command line that retrains one seed folder from scratch.

    Built from the folder's resolved ``config.json``: every value that differs
    from the algorithm preset becomes a ``--set`` override, so the command holds
    even where the run was started under other defaults or resumed by hand.
    """
    from auvpf.training.config import config_from_dict, config_to_dict, load_config
    from auvpf.training.distill import DISTILL_CONFIG
    from auvpf.training.distill import retrain_command as distill_command

    seed_dir = Path(seed_dir)
    if seed_dir.name == "latest":
        seed_dir = seed_dir.parent
    if (seed_dir / DISTILL_CONFIG).is_file():  # a policy distilled from the MPC
        return distill_command(seed_dir, out)
    cfg_file, run_file = _run_files(seed_dir)
    data = config_to_dict(config_from_dict(json.loads(cfg_file.read_text()), str(cfg_file)))
    algo = data["agent"]["algo"]
    base = config_to_dict(load_config(algo))
    plan = json.loads(run_file.read_text()) if run_file.is_file() else {}
    seed = _seed_of(seed_dir, run_file)
    words = ["auvpf", "train", "--algo", algo, "--seed", str(seed)]
    if plan.get("parts") and list(plan["parts"]) != [1, 2]:
        words += ["--part", str(plan["parts"][0])]
    if plan.get("init"):
        words += ["--init", str(plan["init"])]
    if plan.get("backend", "jax") != "jax":
        words += ["--backend", str(plan["backend"])]
    words += ["--out", out or str(Path("runs") / "retrain" / f"{algo}-seed{seed}")]
    for section, values in data.items():
        for key, value in values.items():
            if base.get(section, {}).get(key) != value:
                words += ["--set", shlex.quote(f"{section}.{key}={json.dumps(value)}")]
    return " ".join(words)


def _candidates(paths: list[str], from_checkpoint: bool = False) -> list[Path]:
    """Seed folders' policies: each path is a seed folder or holds ``seed_<n>/`` folders.

    A seed folder's final policy is used; with ``from_checkpoint`` its latest
    checkpoint's actor is exported and used instead.
    """
    out: list[Path] = []
    for text in paths:
        p = Path(text)
        marker = "checkpoint.json" if from_checkpoint else "policy.json"
        if (p / marker).is_file():
            seeds = [p]
        else:
            seeds = sorted(q for q in p.glob("seed_*") if (q / marker).is_file())
        if not seeds:
            raise FileNotFoundError(f"{p}: no {marker} here nor in seed_*/ (unfinished run?)")
        if not from_checkpoint:
            for q in seeds:
                _check_finished(q)
        out.extend(export_checkpoint_policy(q) if from_checkpoint else q for q in seeds)
    return out


def _check_finished(seed_dir: Path) -> None:
    """Refuse a seed folder whose final policy is from an earlier part than its plan's last.

    A run writes its policy at the end of each part, so a run stopped in Part II
    holds Part I's policy; shipping that by mistake is what this prevents.
    """
    _, run_file = _run_files(seed_dir)
    if not run_file.is_file():
        return
    parts = json.loads(run_file.read_text()).get("parts") or []
    part = json.loads((seed_dir / "policy.json").read_text()).get("part")
    if parts and part is not None and int(part) < max(parts):
        raise ValueError(
            f"{seed_dir / 'policy.json'}: the policy is from part {part} of a run planned as "
            f"parts {list(parts)}: the run is unfinished (continue it with auvpf train --resume, "
            "or ship its latest checkpoint with --from-checkpoint)"
        )


def ship_scenario(spec: str = "part2", n_paths: int | None = None,
                  max_time_s: float = 3000.0,
                  current: tuple[float, float, float] | None = None) -> Any:  # fmt: skip
    """The scenario ``auvpf ship`` validates on: ``part2`` (reset seeds 500, 501, ...;
    20 paths by default) or a validation suite (``suite:val``; all its paths by default),
    in a constant earth-frame ``current`` [m/s] if one is given.

    Raises
    ------
    ValueError
        For any other scenario (the paper's test path and ``suite:test`` are never
        used to choose) or a number of paths below 1.
    """
    from auvpf.evaluation.scenarios import SUITES, make_scenario

    if n_paths is not None and n_paths < 1:
        raise ValueError(f"--validation must be at least 1, got {n_paths}")
    if spec == "part2":
        return make_scenario("part2", seeds=20 if n_paths is None else n_paths,
                             seed_start=VALIDATION_SEED_START, max_time_s=max_time_s,
                             current=current)  # fmt: skip
    suites = [f"suite:{k}" for k in SUITES if k != "test"]
    if spec in suites:
        return make_scenario(spec, seeds=n_paths, max_time_s=max_time_s, current=current)
    body = spec.removeprefix("suite:").removesuffix("-displaced")
    if spec.startswith("suite:") and body.endswith("-val"):  # a family validation suite
        return make_scenario(spec, seeds=n_paths, max_time_s=max_time_s, current=current)
    raise ValueError(
        f"--scenario {spec!r}: ship validates on part2, {', '.join(suites)} or a family "
        "validation suite (suite:families-val[-displaced], suite:FAMILY-val) "
        "(never on the paper's test path or a test suite)"
    )


def _describe(scen: Any) -> str:
    seeds = [s for _, s, _ in scen.runs]
    what = "Part II" if scen.name == "part2" else scen.name
    text = f"{len(seeds)} {what} paths (reset seeds {seeds[0]}-{seeds[-1]})"
    current = getattr(scen, "current", None)
    if current is not None and any(current):
        text += f" in a current of ({', '.join(f'{v:g}' for v in current)}) m/s"
    if scen.parts:
        text += (f", {len(scen.parts)} families of {len(scen.parts[0].runs)}, the RMS the mean "
                 "of the families' means (each family weighted equally)")  # fmt: skip
    return text


def validation_scores(
    policy: Any, n_paths: int | None = None, max_time_s: float = 3000.0, scenario: str = "part2"
) -> dict[str, float]:
    """Mean path-error RMS and completion rate on the validation paths.

    The paths are those of :func:`ship_scenario`.
    """
    return _scores([policy], ship_scenario(scenario, n_paths, max_time_s))[0]


def _scores(policies: list[Any], scen: Any) -> list[dict[str, float]]:
    from auvpf.evaluation.scoring import score_policies

    out = []
    families = scen.run_families()
    for s in score_policies(policies, scen, spectral=False):
        runs = list(s["per_run"].values())
        rms = [r["path_error_rms_m"] for r in runs]
        score: dict[str, Any] = {
            "path_error_rms_m": float(np.mean(rms)),
            "completion_rate": s["completion_rate"],
        }
        if scen.parts:  # a family suite: scored per family, each family weighted equally
            per: dict[str, Any] = {}
            for fam in dict.fromkeys(families):
                mine = [r for r, f in zip(runs, families, strict=True) if f == fam]
                per[fam] = {
                    "path_error_rms_m": float(np.mean([r["path_error_rms_m"] for r in mine])),
                    "completion_rate": sum(bool(r["completed"]) for r in mine) / len(mine),
                }
            score = {
                "path_error_rms_m": float(np.mean([v["path_error_rms_m"] for v in per.values()])),
                "completion_rate": float(np.mean([v["completion_rate"] for v in per.values()])),
                "families": per,
            }
        out.append(score)
    return out


def snapshot_candidates(seed_dir: Path) -> list[Path]:
    """A finished seed folder's checkpoints to choose among: the snapshots of its last part
    (oldest first) and its final policy."""
    part = json.loads((seed_dir / "policy.json").read_text()).get("part", 2)
    snaps = sorted((seed_dir / f"part{part}" / "snapshots").glob("step_*.json"))
    return [*snaps, seed_dir / "policy.json"]


def median_index(scores: list[Any]) -> int:
    """Index of the median score (the better of the two middle ones for an even count)."""
    order = sorted(range(len(scores)), key=lambda i: scores[i])  # stable
    return int(order[(len(scores) - 1) // 2])


def ship_policy(
    name: str,
    runs: Sequence[str],
    out_dir: str | Path,
    *,
    validation: int | None = None,
    scenario: str = "part2",
    max_time: float = 3000.0,
    snapshots: bool = False,
    from_checkpoint: bool = False,
    command: str = "",
    say: Callable[[str], Any] = print,
    overwrite: bool = False,
    guidance_change: dict[str, Any] | None = None,
    current: tuple[float, float, float] | None = None,
) -> Path:
    """Choose one policy among ``runs`` by the module docstring's rule and save it as
    ``out_dir/name`` with the choice under ``shipping`` in its metadata; returns the
    written ``.json``. ``command`` is recorded as the shipping command line, ``say``
    gets one line per candidate and one for the result. ``name`` is a plain name
    (:func:`auvpf.storage.check_name`), and an existing ``name.json`` / ``name.npz`` is
    replaced only with ``overwrite``; both are checked before anything is scored.
    ``guidance_change`` (from :func:`parse_guidance_change`) is applied to every
    candidate before it is scored and to the shipped policy. ``current`` [m/s] scores
    every candidate in that constant current (:func:`ship_scenario`)."""
    from auvpf.control.policy import load_policy, save_policy
    from auvpf.storage import check_file_output, check_name, read_commands

    check_name(name, "shipped name")
    for ext in (".json", ".npz"):
        check_file_output(Path(out_dir) / f"{name}{ext}", overwrite)
    scen = ship_scenario(scenario, validation, max_time, current)
    if snapshots and from_checkpoint:
        raise ValueError("--snapshots chooses among a finished run's snapshots; it does not "
                         "combine with --from-checkpoint")  # fmt: skip
    change = dict(guidance_change or {})
    bad = sorted(set(change) - set(GUIDANCE_FIELDS))
    if bad:
        raise ValueError(f"guidance_change {bad}: only {', '.join(GUIDANCE_FIELDS)} may be set")

    def load(f: Any) -> Any:
        return with_guidance(load_policy(f), change)

    folders = _candidates(list(runs), from_checkpoint)
    table: list[dict[str, Any]] = []
    chosen_files: list[Path] = list(folders)
    if snapshots:
        cands = [snapshot_candidates(folder) for folder in folders]
        flat = [f for c in cands for f in c]
        all_scores = _scores([load(f) for f in flat], scen)
        scores, i = [], 0
        snapshot_tables = []
        for k, c in enumerate(cands):
            sc = all_scores[i : i + len(c)]
            i += len(c)
            best = min(range(len(c)), key=lambda j, sc=sc: score_key(sc[j]))
            chosen_files[k] = c[best]
            scores.append(sc[best])
            snapshot_tables.append([{"policy": str(f), **x} for f, x in zip(c, sc, strict=True)])
    else:
        scores = _scores([load(folder) for folder in folders], scen)
    for k, (folder, score) in enumerate(zip(folders, scores, strict=True)):
        commands = read_commands(folder, up=2)
        row = {"run": str(folder), "policy": str(chosen_files[k]), **score,
               "retrain": retrain_command(folder), "commands": commands}  # fmt: skip
        if snapshots:
            row["checkpoints"] = snapshot_tables[k]
        table.append(row)
        say(f"{folder}: path error RMS {score['path_error_rms_m']:.3f} m, "
              f"completed {score['completion_rate']:.0%} of {len(scen.runs)} paths")  # fmt: skip
    if snapshots:
        chosen = table[median_index([score_key(t) for t in table])]
        rule = (f"per seed the snapshot or final policy with the highest completion rate, then "
                f"the lowest mean 3D path-error RMS, on {_describe(scen)}; then the median of "
                f"{len(table)} seed(s) by the same score")  # fmt: skip
    else:
        chosen = table[median_index([t["path_error_rms_m"] for t in table])]
        rule = (f"median of {len(table)} candidate(s) by mean 3D path-error RMS on "
                f"{_describe(scen)}")  # fmt: skip
    policy = load(chosen["policy"])
    meta = {k: v for k, v in policy.meta.items() if k not in _META_DROP}
    meta["shipping"] = {
        "name": name,
        "rule": rule,
        "chosen": chosen["run"],
        "retrain": chosen["retrain"],
        "commands": chosen["commands"],
        "candidates": table,
        "command": command,
    }
    if change:
        meta["shipping"]["guidance_change"] = change
        rule += f", every candidate scored with {change} (the guidance change)"
        meta["shipping"]["rule"] = rule
    target = save_policy(Path(out_dir) / name, policy.layers, meta)
    say(f"shipped {chosen['run']} as {name}: {target}")
    return target
