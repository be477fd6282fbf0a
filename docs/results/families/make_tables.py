"""The per-family tables of docs/results/families/README.md, from the committed runs.

``runs.csv.gz`` holds one row per run of every study on this page (study, controller,
family, run, seed, completed, 3D RMS, completion time, chattering, straight-leg
median), exported from each study's ``metrics.json`` by ``--export``; the tables are
rebuilt from it alone::

    python docs/results/families/make_tables.py --export STUDY=RUN_FOLDER ...   # once
    python docs/results/families/make_tables.py                                  # tables

Each table is :func:`auvpf.evaluation.families.families_table` of the study's runs, paired
against the study's reference controller (``pid``, or ``pid-ilos`` in a current).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
RUNS = HERE / "runs.csv.gz"
COLUMNS = ("study", "controller", "family", "run", "seed", "completed", "path_error_rms_m",
           "completion_time_s", "chattering_index", "straight_leg_median_error_m")  # fmt: skip
#: study -> (title, reference controller of the paired differences)
STUDIES = {
    "val": ("`suite:families-val`, started on the path (nominal)", "pid"),
    "val-current": ("`suite:families-val` in a (0.2, 0.2, 0) m/s current", "pid-ilos"),
    "val-displaced": ("`suite:families-val-displaced` (the start attitude drawn)", "pid"),
    "test": ("`suite:families-test`, started on the path (nominal)", "pid"),
    "test-current": ("`suite:families-test` in a (0.2, 0.2, 0) m/s current", "pid-ilos"),
    "val-mpc": ("`suite:families-val`: the MPC bound against the PID", "pid"),
    "val-mpc-current": (
        "`suite:families-val`, first 2 paths per family, in the current: the MPC bound",
        "pid-ilos",
    ),
    "fa-val": ("Round FA on `suite:families-val` (nominal)", "pid"),
    "fa-val-current": ("Round FA on `suite:families-val` in the current", "pid-ilos"),
    "dagger-val": ("Round DA/DE on `suite:families-val` (nominal)", "pid"),
    "dagger-val-current": ("Round DA/DE on `suite:families-val` in the current", "pid-ilos"),
    "dagger-test": ("Round DA/DE on `suite:families-test` (nominal; reported)", "pid"),
    "dagger-test-current": (
        "Round DA/DE on `suite:families-test` in the current (reported)",
        "pid-ilos",
    ),
    "db-val": ("Round DB on `suite:families-val` (nominal)", "pid"),
    "db-val-current": ("Round DB on `suite:families-val` in the current", "pid-ilos"),
    "db-test": ("Round DB on `suite:families-test` (nominal; reported)", "pid"),
    "db-test-current": ("Round DB on `suite:families-test` in the current (reported)", "pid-ilos"),
    "db-val-144k": (
        "Round DB at round DA's budget (144 k labelled steps) on `suite:families-val`",
        "pid",
    ),
    "dc-val": ("Round DC on `suite:families-val` (nominal; 2 of 3 seeds)", "pid"),
    "dc-val-current": (
        "Round DC on `suite:families-val` in the current (2 of 3 seeds)",
        "pid-ilos",
    ),
}


def export(pairs: list[str], controllers: set[str] | None = None) -> None:
    """Append (or replace) the studies ``STUDY=RUN_FOLDER[,RUN_FOLDER...]`` in
    ``runs.csv.gz`` (only the ``controllers`` named, if given: the rows of the others are
    in earlier studies of the same paths)."""
    from auvpf.storage import write_csv_gz

    rows = [r for r in read_rows() if r["study"] not in {p.split("=", 1)[0] for p in pairs}]
    for pair in pairs:
        study, folders = pair.split("=", 1)
        if study not in STUDIES:
            raise SystemExit(f"unknown study {study!r} (known: {', '.join(STUDIES)})")
        for folder in folders.split(","):  # a study may be several runs (one per family)
            rows.extend(r for r in _rows(study, Path(folder))
                        if controllers is None or r["controller"] in controllers)  # fmt: skip
    write_csv_gz(RUNS, COLUMNS, rows)


def _rows(study: str, folder: Path) -> list[dict[str, Any]]:
    """One study's rows from one ``auvpf compare`` folder's ``metrics.json``."""
    doc = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    seeds = dict(zip(doc["scenario"]["runs"], doc["scenario"]["seeds"], strict=True))
    rows = []
    for name, entry in doc["controllers"].items():
        for run, m in entry["runs"].items():
            path = run.split("-", 1)[1] if run[:1] == "s" and run[1:2].isdigit() else run
            rows.append({"study": study, "controller": name,
                         "family": path.rsplit("-seed_", 1)[0], "run": run,
                         "seed": seeds.get(path, ""),
                         **{k: _short(m.get(k)) for k in COLUMNS[5:]}})  # fmt: skip
    return rows


def _short(v: Any) -> Any:
    """A float to 6 significant digits (the tables print 3 decimals; the file stays small)."""
    return float(f"{v:.6g}") if isinstance(v, float) else v


def read_rows() -> list[dict[str, Any]]:
    """The rows of ``runs.csv.gz`` (numbers as floats, ``completed`` as a bool)."""
    if not RUNS.is_file():
        return []
    text = gzip.decompress(RUNS.read_bytes()).decode("utf-8")
    out = []
    for r in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = dict(r)
        row["completed"] = r["completed"] == "True"
        for k in COLUMNS[6:]:
            row[k] = float(r[k]) if r[k] not in ("", "nan") else None
        out.append(row)
    return out


def tables() -> str:
    """Every study's per-family table, in :data:`STUDIES` order."""
    from auvpf.evaluation.families import families_section, families_table

    rows = read_rows()
    parts = []
    for study, (title, ref) in STUDIES.items():
        mine = [r for r in rows if r["study"] == study]
        if not mine:
            continue
        runs: dict[str, dict[str, Any]] = {}
        family_of = {}
        for r in mine:
            runs.setdefault(r["controller"], {})[r["run"]] = r
            path = r["run"].split("-", 1)[1] if r["run"][:1] == "s" and r["run"][1:2].isdigit() \
                else r["run"]  # fmt: skip
            family_of[path] = r["family"]
        section = families_section(runs, family_of, reference=ref if ref in runs else None)
        parts.append(f"### {title}\n\nΔ against `{ref}`.\n\n{families_table(section)}\n")
    return "\n".join(parts)


def compact(study: str) -> str:
    """One study as a narrow table: each controller's mean 3D RMS [m] per family (with its
    completions where it lost a run), the family's best in bold."""
    rows = [r for r in read_rows() if r["study"] == study]
    names = list(dict.fromkeys(r["controller"] for r in rows))
    fams = list(dict.fromkeys(r["family"] for r in rows))
    lines = ["| family | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|" + "---|" * len(names)]  # fmt: skip
    for fam in fams:
        cells = {}
        for n in names:
            mine = [r for r in rows if r["family"] == fam and r["controller"] == n]
            rms = [r["path_error_rms_m"] for r in mine if r["path_error_rms_m"] is not None]
            done = sum(r["completed"] for r in mine)
            cells[n] = (sum(rms) / len(rms) if rms else float("nan"), done, len(mine))
        best = min(v[0] for v in cells.values())
        out = []
        for n in names:
            mean, done, runs = cells[n]
            text = f"{mean:.3f}" if mean < 100 else f"{mean:,.0f}"
            text = f"**{text}**" if mean == best else text
            out.append(text + ("" if done == runs else f" ({done}/{runs})"))
        lines.append(f"| {fam} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--export", nargs="+", metavar="STUDY=RUN_FOLDER")
    ap.add_argument(
        "--controllers", metavar="A,B,...", help="export only these controllers (with --export)"
    )
    ap.add_argument("--compact", metavar="STUDY", help="one study's narrow table")
    args = ap.parse_args()
    if args.export:
        export(args.export, set(args.controllers.split(",")) if args.controllers else None)
    print(compact(args.compact) if args.compact else tables())


if __name__ == "__main__":
    main()
