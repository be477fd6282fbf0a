"""The compact form of a study's run artefacts under docs/results, and the way back.

A study (``ablation/``, ``controller/``, ``recipe/``) keeps, instead of one large
``metrics.json`` per evaluation and one folder per training run:

``runs.csv.gz``
    one row per evaluated run of every evaluation (``auvpf compare`` / ``auvpf paper``
    ``metrics.json``, and ``recipe/``'s first snapshot scores): ``source`` (the
    evaluation, e.g. ``suite_test_metrics_M``), ``controller``, ``run`` (the run id,
    ``s1-seed_3000`` for member s1 of a pooled controller), then each run's metrics
    (docs/evaluation.md), each as the shortest text that gives the number back exactly
    (a column whose every value is a float32, such as the times, as a float32's:
    ``evaluations.json`` names each column's type); an empty cell is a metric the run
    did not have.
``evaluations.json``
    each evaluation's command line, scenario (its reset seeds) and pooled members, the
    column types of ``runs.csv.gz``, and the controllers in their order. A controller
    whose runs are another's, value for value, names it (``same_runs_as``) and has no
    rows of its own; a column equal to another in every run of the study (``same_as``:
    the errors after convergence) is left out.
``training.csv.gz`` / ``validation.csv.gz``
    every training run's ``episodes.csv`` and ``part2/validation.csv`` rows, the run
    folder's name (``m-s0``) in front.
``training.json.gz``
    (JSON, gzip-compressed) every training run's command lines (``command.txt``),
    resolved config (``config.json``), plan (``run.json``) and its logs' line ends.
``robustness_runs.csv.gz``
    (``controller/``) every ``auvpf robustness`` ``runs.csv`` of the study, its file
    name in front (``source``).

``python docs/results/compact.py pack STUDY`` adds the ``*metrics*.json`` and run folders
lying in ``STUDY`` to its packed form (then they may go); ``pack-robustness STUDY`` its
``*_runs.csv``.

Every gzip member is written with mtime 0 and no file name, so the bytes depend on
the rows alone. An evaluation's aggregate (mean, 95 % bootstrap interval, IQM) is
computed again from its rows, in their order, by ``auvpf.evaluation.stats.aggregate_runs``,
as ``auvpf compare`` computes it::

    python docs/results/compact.py unpack-training docs/results/recipe /tmp/recipe
    auvpf plot-training td3=/tmp/recipe/td3-s0,/tmp/recipe/td3-s1 --out /tmp/fig6

writes the run folders back (their ``episodes.csv``, ``part2/validation.csv``,
``config.json``, ``run.json`` and ``command.txt``, byte for byte as they were).
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import os
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

RUNS = "runs.csv.gz"
EVALUATIONS = "evaluations.json"
TRAINING = "training.csv.gz"
VALIDATION = "validation.csv.gz"
TRAINING_META = "training.json.gz"
ROBUSTNESS = "robustness_runs.csv.gz"
_HEAD = ("source", "controller", "run")


def write_csv_gz(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write ``rows`` under ``header`` as gzip-compressed CSV, deterministically and atomically.

    Parameters
    ----------
    path : Path
        The file to write (replaced whole: a temporary beside it, then renamed).
    header : sequence of str
        The column names.
    rows : iterable of sequences
        One sequence of cells per row, already text (or numbers written with ``str``).
    """
    text = io.StringIO()
    w = csv.writer(text, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    _write_atomic(path, _gzip(text.getvalue().encode("utf-8")))


def _gzip(data: bytes) -> bytes:
    """``data`` as one gzip member with mtime 0 and no file name: the same bytes each time."""
    raw = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=9, mtime=0) as gz:
        gz.write(data)
    return raw.getvalue()


def _read_json_gz(path: Path) -> Any:
    with gzip.open(path, "rt", encoding="utf-8") as fh:
        return json.load(fh)


def read_csv_gz(path: Path) -> tuple[list[str], list[list[str]]]:
    """The header and the rows (lists of text cells) of a file of :func:`write_csv_gz`."""
    with gzip.open(path, "rt", encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty (no header)")
    return rows[0], rows[1:]


def _dumps(obj: Any) -> str:
    """JSON with an indent of 1 and each list of numbers on one line."""
    flat = lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]"  # noqa: E731
    return re.sub(r"\[\s*([-+0-9.eE,\s]+?)\s*\]", flat, json.dumps(obj, indent=1))


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _type(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float32" if float(np.float32(value)) == value else "float"
    if isinstance(value, str):
        return "str"
    raise TypeError(f"a per-run value {value!r} is not a number, a bool or a label")


def _cell(value: Any, kind: str) -> str:
    if value is None:
        return ""
    if kind == "float32":  # the shortest text that gives the float32 back
        return str(np.float32(value))
    if kind == "float":  # the shortest text that gives the float64 back
        return repr(float(value))
    return str(value)


def _parse(text: str, kind: str, where: str) -> Any:
    if text == "":
        return None
    if kind == "bool":
        if text not in ("True", "False"):
            raise ValueError(f"{where}: {text!r} is not True or False")
        return text == "True"
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    if kind == "float32":
        return float(np.float32(text))
    return text


# -- evaluations ---------------------------------------------------------------------------


def _evaluation_files(study: Path) -> list[Path]:
    return sorted(p for p in study.rglob("*metrics*.json") if p.is_file())


#: columns left out of ``runs.csv.gz`` where, in every run of the study, they equal
#: another (the error after the convergence time, when that time is the first step)
SAME_AS = {"path_error_rms_converged_m": "path_error_rms_m",
           "path_error_max_converged_m": "path_error_max_m"}  # fmt: skip


def pack_evaluations(study: Path) -> tuple[Path, Path]:
    """Write ``runs.csv.gz`` and ``evaluations.json`` of ``study`` afresh from its
    ``*metrics*.json`` (and ``validation_round1.json``, where there is one)."""
    files = _unpacked_evaluations(study)
    if not files:
        raise FileNotFoundError(f"{study}: no *metrics*.json to pack")
    return _write_packed(study, {k: _read_file(p) for k, p in files.items()})


def _unpacked_evaluations(study: Path) -> dict[str, Path]:
    files = {p.relative_to(study).with_suffix("").as_posix(): p for p in _evaluation_files(study)}
    if (study / "validation_round1.json").is_file():
        files["validation_round1"] = study / "validation_round1.json"
    return files


def add_evaluations(study: Path, files: dict[str, Path]) -> tuple[Path, Path]:
    """Add each ``metrics.json`` of ``auvpf compare`` (``{source: path}``) to the packed runs
    of ``study`` (an evaluation of the same ``source`` is replaced); returns the paths of
    ``runs.csv.gz`` and ``evaluations.json``."""
    evals = _read_packed(study) if (study / EVALUATIONS).is_file() else {}
    evals = {k: v for k, v in evals.items() if k not in files}
    return _write_packed(study, {**evals, **{k: _read_file(p) for k, p in files.items()}})


def _read_file(path: Path) -> dict[str, Any]:
    """An evaluation of a ``metrics.json`` (or a list of ``score_policies`` results):
    its command, scenario and controllers' members and runs (no ``effort``, no None)."""
    data = json.loads(path.read_text())
    if isinstance(data, list):  # ``auvpf.evaluation.scoring`` output: one entry a policy
        return {"kind": "score", "command": "auvpf.evaluation.scoring.score_policies",
                "scenario": {"name": data[0]["scenario"]},
                "controllers": {e["policy"]: {"members": None, "runs": _runs(e["per_run"], path)}
                                for e in data}}  # fmt: skip
    scenario = {k: v for k, v in data["scenario"].items() if k != "runs"}
    ev: dict[str, Any] = {"kind": "compare", "command": data["command"], "scenario": scenario}
    for key in ("definitions", "precision"):
        if key in data:
            ev[key] = data[key]
    ev["controllers"] = {name: {"members": e.get("members"), "runs": _runs(e["runs"], path)}
                         for name, e in data["controllers"].items()}  # fmt: skip
    return ev


def _runs(runs: dict[str, dict[str, Any]], path: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for run_id, metrics in runs.items():
        effort = metrics.get("effort")  # the same numbers as effort_tau_u/q/r
        if effort is not None and effort != {k: metrics.get(f"effort_{k}") for k in effort}:
            raise ValueError(f"{path}: run {run_id}: effort differs from effort_tau_*")
        out[run_id] = {k: v for k, v in metrics.items() if k != "effort" and v is not None}
    return out


def _write_packed(study: Path, evals: dict[str, dict[str, Any]]) -> tuple[Path, Path]:
    columns: dict[str, str] = {}
    for source, ev in evals.items():
        for entry in ev["controllers"].values():
            for run_id, run in entry["runs"].items():
                for key, value in run.items():
                    kind, known = _type(value), columns.setdefault(key, _type(value))
                    if {known, kind} == {"float", "float32"}:  # a float32 among float64s
                        columns[key] = "float"
                    elif known != kind:
                        raise ValueError(f"{source}: {key} is {kind} in run {run_id}, "
                                         f"{known} elsewhere")  # fmt: skip
    runs = [r for ev in evals.values() for e in ev["controllers"].values()
            for r in e["runs"].values()]  # fmt: skip
    same = {k: v for k, v in SAME_AS.items()
            if k in columns and all(r.get(k) == r.get(v) for r in runs)}  # fmt: skip
    header = [*_HEAD, *(k for k in columns if k not in same)]
    rows, seen, meta_evals = [], {}, {}
    for source, ev in evals.items():
        ctrl = {}
        for name, entry in ev["controllers"].items():
            ctrl[name] = {"members": entry["members"]}
            key = json.dumps([ev["scenario"], entry["runs"]])
            if key in seen:  # the same runs as another controller's: stored once
                ctrl[name]["same_runs_as"] = seen[key]
                continue
            seen[key] = [source, name]
            for run_id, run in entry["runs"].items():
                ids = {"source": source, "controller": name, "run": run_id}
                rows.append([ids[k] if k in ids else _cell(run.get(k), columns[k]) for k in header])
        meta_evals[source] = {**{k: v for k, v in ev.items() if k != "controllers"},
                              "controllers": ctrl}  # fmt: skip
    write_csv_gz(study / RUNS, header, rows)
    meta = {"columns": columns, "same_as": same, "evaluations": meta_evals}
    _write_atomic(study / EVALUATIONS, (_dumps(meta) + "\n").encode())
    return study / RUNS, study / EVALUATIONS


def _read_packed(study: Path) -> dict[str, dict[str, Any]]:
    """The evaluations of ``study`` as :func:`_read_file` gives them, from the packed runs."""
    meta = json.loads((study / EVALUATIONS).read_text())
    kinds, same = meta["columns"], meta.get("same_as", {})
    header, rows = read_csv_gz(study / RUNS)
    if tuple(header[:3]) != _HEAD or any(k not in kinds for k in header[3:]):
        raise ValueError(f"{study / RUNS}: header {header[:4]}... is not {_HEAD} + known columns")
    out: dict[str, dict[str, Any]] = {}
    for source, ev in meta["evaluations"].items():
        ctrl = {n: {"members": c["members"], "runs": {}} for n, c in ev["controllers"].items()}
        out[source] = {**{k: v for k, v in ev.items() if k != "controllers"}, "controllers": ctrl}
    order = [k for k in kinds if k not in ("source", "controller", "run")]
    for i, cells in enumerate(rows, start=2):
        if len(cells) != len(header):
            raise ValueError(f"{study / RUNS}: line {i} has {len(cells)} cells, not {len(header)}")
        source, name, run_id = cells[:3]
        got = {}
        for key, text in zip(header[3:], cells[3:], strict=True):
            value = _parse(text, kinds[key], f"{study / RUNS}: line {i}, {key}")
            if value is not None:
                got[key] = value
        for key, twin in same.items():
            if twin in got:
                got[key] = got[twin]
        run = {k: got[k] for k in order if k in got}  # the metrics in their first order
        out[source]["controllers"][name]["runs"][run_id] = run
    for source, ev in meta["evaluations"].items():
        for name, c in ev["controllers"].items():
            if "same_runs_as" in c:
                src, other = c["same_runs_as"]
                out[source]["controllers"][name]["runs"] = out[src]["controllers"][other]["runs"]
    return out


def load_evaluations(study: Path, keys: Sequence[str] | None = None) -> dict[str, dict[str, Any]]:
    """Every evaluation of ``study`` as its ``metrics.json`` holds it, less the per-controller
    means.

    Parameters
    ----------
    study : Path
        The study's folder (``runs.csv.gz`` and ``evaluations.json``).
    keys : sequence of str, optional
        The metrics to aggregate (all by default): each key's interval is drawn with its
        own generator (seed 0), so a subset gives the same numbers, sooner.

    Returns
    -------
    dict
        ``{source: {"kind", "command", "scenario", "controllers": {name: {"runs",
        "members", "aggregate"}}}}``; ``aggregate`` (a controller of more than one run, as
        ``auvpf compare`` writes it) is computed from the runs in their order.
    """
    from auvpf.evaluation.stats import aggregate_runs

    out = _read_packed(study)
    for ev in out.values():
        for entry in ev["controllers"].values():
            if ev["kind"] == "compare" and len(entry["runs"]) > 1:
                runs = list(entry["runs"].values())
                if keys is not None:
                    runs = [{k: r[k] for k in keys if k in r} for r in runs]
                entry["aggregate"] = aggregate_runs(runs)
    return out


# -- training runs -------------------------------------------------------------------------

_LOGS = {TRAINING: "episodes.csv", VALIDATION: "part2/validation.csv"}


def _run_folders(study: Path) -> list[Path]:
    return sorted(p.parent for p in study.glob("*/episodes.csv"))


def pack_training(study: Path, folders: Sequence[Path] | None = None) -> list[Path]:
    """Write ``training.csv.gz``, ``validation.csv.gz`` and ``training.json`` of ``study``
    from its run folders (``<name>/episodes.csv`` ...), or add ``folders`` (run folders
    elsewhere) to them, replacing a run of the same name; returns the paths written."""
    meta: dict[str, Any] = {}
    kept: dict[str, tuple[list[str], list[list[str]]]] = {}
    if folders is None:
        folders = _run_folders(study)
        if not folders:
            raise FileNotFoundError(f"{study}: no run folder (<name>/episodes.csv) to pack")
    elif (study / TRAINING_META).is_file():
        names = {f.name for f in folders}
        meta = {k: v for k, v in _read_json_gz(study / TRAINING_META).items()
                if k not in names}  # fmt: skip
        for packed in _LOGS:
            if (study / packed).is_file():
                head, body = read_csv_gz(study / packed)
                kept[packed] = (head[1:], [r for r in body if r[0] not in names])
    ends: dict[str, dict[str, str]] = {}  # the line ends of each log (csv writes \r\n)
    written = []
    for packed, rel in _LOGS.items():
        header, rows = kept.get(packed, (None, []))
        for folder in folders:
            if not (folder / rel).is_file():
                continue
            text = (folder / rel).read_bytes().decode("utf-8")
            head, *body = list(csv.reader(io.StringIO(text, newline="")))
            ends.setdefault(folder.name, {})[rel] = "\r\n" if "\r\n" in text else "\n"
            if header not in (None, head):
                raise ValueError(f"{folder / rel}: header {head} differs from {header}")
            header = head
            rows += [[folder.name, *r] for r in body]
        if header is not None:
            write_csv_gz(study / packed, ["run", *header], rows)
            written.append(study / packed)
    for folder in folders:
        entry: dict[str, Any] = {}
        if (folder / "command.txt").is_file():
            entry["command"] = (folder / "command.txt").read_text().splitlines()
        for key, name in (("config", "config.json"), ("plan", "run.json")):
            if (folder / name).is_file():
                entry[key] = json.loads((folder / name).read_text())
        entry["line_ends"] = ends.get(folder.name, {})
        meta[folder.name] = entry
    _write_atomic(study / TRAINING_META, _gzip((json.dumps(meta, indent=1) + "\n").encode()))
    return [*written, study / TRAINING_META]


def unpack_training(study: Path, dest: Path) -> list[Path]:
    """Write every training run of ``study`` back as a run folder under ``dest``
    (``dest/<name>/episodes.csv`` ...); returns the folders. Refuses an existing file."""
    meta = _read_json_gz(study / TRAINING_META)
    files: dict[Path, str] = {}
    for name, entry in meta.items():
        folder = dest / name
        if "command" in entry:
            files[folder / "command.txt"] = "".join(f"{c}\n" for c in entry["command"])
        for key, fname in (("config", "config.json"), ("plan", "run.json")):
            if key in entry:
                files[folder / fname] = json.dumps(entry[key], indent=1) + "\n"
    for packed, rel in _LOGS.items():
        if not (study / packed).is_file():
            continue
        header, rows = read_csv_gz(study / packed)
        by_run: dict[str, list[list[str]]] = {}
        for r in rows:
            by_run.setdefault(r[0], []).append(r[1:])
        for name, body in by_run.items():
            text = io.StringIO()
            end = meta[name]["line_ends"][rel]
            csv.writer(text, lineterminator=end).writerows([header[1:], *body])
            files[dest / name / rel] = text.getvalue()
    clash = [p for p in files if p.exists()]
    if clash:
        raise FileExistsError(f"{clash[0]}: exists; unpack into an empty folder")
    for path, text in sorted(files.items()):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text.encode("utf-8"))
    return sorted(dest / n for n in meta)


# -- robustness runs -----------------------------------------------------------------------


def pack_robustness(study: Path, pattern: str = "*_runs.csv") -> Path:
    """Add the ``auvpf robustness`` runs files of ``study`` matching ``pattern`` to its
    ``robustness_runs.csv.gz`` (a packed file of the same name replaced, the others kept;
    one header for all: a file with another is refused)."""
    files = sorted(study.glob(pattern))
    if not files:
        raise FileNotFoundError(f"{study}: no file matches {pattern}")
    header: list[str] | None = None
    rows: list[list[str]] = []
    if (study / ROBUSTNESS).is_file():
        head, old = read_csv_gz(study / ROBUSTNESS)
        header, stems = head[1:], {p.stem for p in files}
        rows = [r for r in old if r[0] not in stems]
    for path in files:
        with open(path, newline="", encoding="utf-8") as fh:
            head, *body = list(csv.reader(fh))
        if header not in (None, head):
            raise ValueError(f"{path}: header {head} differs from {header}")
        header = head
        rows += [[path.stem, *r] for r in body]
    write_csv_gz(study / ROBUSTNESS, ["source", *(header or [])], rows)
    return study / ROBUSTNESS


def load_robustness(study: Path) -> dict[str, list[dict[str, str]]]:
    """Each packed runs file's rows (``{source: [row, ...]}``, the cells as the file had
    them; ``source`` is the file's name less ``.csv``)."""
    header, rows = read_csv_gz(study / ROBUSTNESS)
    out: dict[str, list[dict[str, str]]] = {}
    for cells in rows:
        out.setdefault(cells[0], []).append(dict(zip(header[1:], cells[1:], strict=True)))
    return out


def main(argv: list[str]) -> int:
    usage = "usage: compact.py pack STUDY | pack-robustness STUDY | unpack-training STUDY DEST"
    # pack: the study's *metrics*.json and run folders into its packed runs (an evaluation
    # or a run of the same name replaced, the others kept); the unpacked files stay
    if len(argv) < 2:
        print(usage, file=sys.stderr)
        return 2
    what, study = argv[0], Path(argv[1])
    if what == "pack":  # add what lies unpacked in the study to its packed form
        files, folders = _unpacked_evaluations(study), _run_folders(study)
        if not files and not folders:
            print(f"{study}: no *metrics*.json and no run folder to pack", file=sys.stderr)
            return 2
        written = [*add_evaluations(study, files)] if files else []
        written += pack_training(study, folders) if folders else []
        for p in written:
            print(f"wrote {p}")
    elif what == "pack-robustness":
        print(f"wrote {pack_robustness(study)}")
    elif what == "unpack-training" and len(argv) == 3:
        for p in unpack_training(study, Path(argv[2])):
            print(f"wrote {p}")
    else:
        print(usage, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
