"""The per-run rows of docs/obstacles.md's tables (``runs.csv.gz``), from ``auvpf compare``
folders: one row per controller and run of each study::

    python docs/results/obstacles/export_runs.py val-grid=RUN_FOLDER test=RUN_FOLDER
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from auvpf.storage import write_csv_gz

HERE = Path(__file__).resolve().parent
COLUMNS = ("study", "controller", "run", "completed", "collided", "min_clearance_m",
           "path_error_rms_clear_m", "path_error_rms_m", "chattering_index")  # fmt: skip


def _short(v: object) -> object:
    return float(f"{v:.6g}") if isinstance(v, float) else v


def rows(study: str, folder: Path) -> list[dict]:
    doc = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    out = []
    for name, entry in doc["controllers"].items():
        for run, m in entry["runs"].items():
            base = {"study": study, "controller": name, "run": run}
            out.append({**base, **{k: _short(m.get(k)) for k in COLUMNS[3:]}})
    return out


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit("usage: export_runs.py STUDY=RUN_FOLDER ... (runs.csv.gz is rewritten)")
    out = []
    for pair in sys.argv[1:]:
        study, folder = pair.split("=", 1)
        out.extend(rows(study, Path(folder)))
    write_csv_gz(HERE / "runs.csv.gz", COLUMNS, out)
    print(f"wrote {len(out)} rows to {HERE / 'runs.csv.gz'}")
