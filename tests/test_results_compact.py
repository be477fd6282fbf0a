"""docs/results stays small, and its tables rebuild from the compact per-run rows."""

from __future__ import annotations

import gzip
import importlib.util
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
#: the project's bound on docs/results (issue 39: "docs/results is <= 5 MB")
MAX_BYTES = 5_000_000


def _script(rel: str):
    spec = importlib.util.spec_from_file_location(Path(rel).stem, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


compact = _script("docs/results/compact.py")


def _tracked() -> list[Path]:
    """The files of docs/results that git tracks (every file there, without git)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "docs/results"], cwd=ROOT,
                             capture_output=True, check=True).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return [p for p in RESULTS.rglob("*") if p.is_file()]
    files = [ROOT / p for p in out.decode().split("\0") if p]
    return [p for p in files if p.is_file()] or [p for p in RESULTS.rglob("*") if p.is_file()]


def test_docs_results_stays_within_5_mb():
    files = _tracked()
    total = sum(p.stat().st_size for p in files)
    assert total <= MAX_BYTES, f"docs/results holds {total:,} bytes in {len(files)} files"


def test_docs_results_holds_no_bulky_run_artefact():
    names = [p.relative_to(RESULTS).as_posix() for p in _tracked()]
    bulky = [n for n in names if n.endswith(("metrics.json", "episodes.csv", ".npz", ".npy"))
             or ("_metrics" in n and n.endswith(".json"))]  # fmt: skip
    assert bulky == []


@pytest.mark.slow  # about 7 s of one core: 9,000 rows and 60 aggregates
def test_the_controller_table_rebuilds_from_the_compact_rows():
    table = _script("docs/results/controller/make_table.py")
    assert table.render() == (RESULTS / "controller" / "table.md").read_text()


def test_the_ablation_table_rebuilds_from_the_compact_rows():
    table = _script("docs/results/ablation/make_tables.py")
    assert table.render() == (RESULTS / "ablation" / "table.md").read_text()


def test_a_gzip_member_carries_no_time_and_no_name(tmp_path):
    compact.write_csv_gz(tmp_path / "a.csv.gz", ["x"], [["1"]])
    raw = (tmp_path / "a.csv.gz").read_bytes()
    # RFC 1952: bytes 4-7 the mtime, bit 3 of the flags (byte 3) a file name
    assert raw[:2] == b"\x1f\x8b" and raw[4:8] == b"\0\0\0\0" and not raw[3] & 0x08
    compact.write_csv_gz(tmp_path / "b.csv.gz", ["x"], [["1"]])
    assert (tmp_path / "b.csv.gz").read_bytes() == raw
    assert gzip.decompress(raw) == b"x\n1\n"


@pytest.mark.parametrize("study", ["recipe", "ablation"])
def test_packing_the_committed_runs_again_gives_the_same_bytes(study, tmp_path):
    src = RESULTS / study
    compact._write_packed(tmp_path, compact._read_packed(src))
    for name in (compact.RUNS, compact.EVALUATIONS):
        assert (tmp_path / name).read_bytes() == (src / name).read_bytes(), name


def test_the_training_runs_unpack_and_pack_back_to_the_same_bytes(tmp_path):
    src = RESULTS / "recipe"
    folders = compact.unpack_training(src, tmp_path / "runs")
    assert [f.name for f in folders] == sorted(json.loads(
        gzip.decompress((src / compact.TRAINING_META).read_bytes())))  # fmt: skip
    first = (folders[0] / "episodes.csv").read_text().splitlines()[0]
    assert first.startswith("part,episode,global_step,reward")
    study = tmp_path / "again"
    study.mkdir()
    compact.pack_training(study, folders)
    for name in (compact.TRAINING, compact.VALIDATION, compact.TRAINING_META):
        assert (study / name).read_bytes() == (src / name).read_bytes(), name
    with pytest.raises(FileExistsError, match="exists"):
        compact.unpack_training(src, tmp_path / "runs")


def _metrics(runs: dict[str, dict], name: str = "a") -> dict:
    return {"scenario": {"name": "suite:val", "runs": list(runs), "seeds": [1, 2, 3]},
            "command": "auvpf compare ...", "definitions": "docs/evaluation.md",
            "controllers": {name: {"runs": runs, "members": None}}}  # fmt: skip


def _run(rms: float, done: bool = True, t: float | None = 10.5) -> dict:
    return {"completed": done, "completion_time_s": t, "steps": 105, "path_error_rms_m": rms,
            "path_error_rms_converged_m": rms, "ended": "completed" if done else "time limit",
            "effort": {"tau_u": 0.25}, "effort_tau_u": 0.25}  # fmt: skip


def test_an_evaluation_packs_losslessly_and_aggregates_as_compare_does(tmp_path):
    f32 = float(np.float32(1046.4915771484375))  # a float32 time, kept exactly
    runs = {"seed_1": _run(0.1 + 0.2, t=f32), "seed_2": _run(1 / 3),
            "seed_3": _run(2.0, False, None)}  # fmt: skip
    (tmp_path / "m.json").write_text(json.dumps(_metrics(runs)))
    (tmp_path / "n.json").write_text(json.dumps(_metrics(runs, "b")))  # the same runs again
    compact.add_evaluations(tmp_path, {"val_a": tmp_path / "m.json"})
    compact.add_evaluations(tmp_path, {"val_b": tmp_path / "n.json"})
    meta = json.loads((tmp_path / compact.EVALUATIONS).read_text())
    assert meta["columns"]["completion_time_s"] == "float32"
    assert meta["columns"]["path_error_rms_m"] == "float"
    assert meta["same_as"] == {"path_error_rms_converged_m": "path_error_rms_m"}
    assert meta["evaluations"]["val_b"]["controllers"]["b"]["same_runs_as"] == ["val_a", "a"]
    _, rows = compact.read_csv_gz(tmp_path / compact.RUNS)
    assert len(rows) == 3  # b's runs are a's: stored once
    ev = compact.load_evaluations(tmp_path)
    for source, name in (("val_a", "a"), ("val_b", "b")):
        got = ev[source]["controllers"][name]
        want = {k: {m: v for m, v in r.items() if m != "effort" and v is not None}
                for k, r in runs.items()}  # fmt: skip
        assert got["runs"] == want  # 0.30000000000000004 and 1/3 exactly
        agg = got["aggregate"]
        assert agg["runs"] == 3 and agg["completed"]["mean"] == pytest.approx(2 / 3)
        assert agg["path_error_rms_m"]["mean"] == pytest.approx((0.3 + 1 / 3 + 2.0) / 3)
        assert agg["completion_time_s"]["n"] == 2  # the lost run has no completion time


def test_a_broken_row_is_refused_naming_the_file_and_line(tmp_path):
    (tmp_path / "m.json").write_text(json.dumps(_metrics({"seed_1": _run(0.5)})))
    compact.add_evaluations(tmp_path, {"val": tmp_path / "m.json"})
    header, rows = compact.read_csv_gz(tmp_path / compact.RUNS)
    compact.write_csv_gz(tmp_path / compact.RUNS, header, [rows[0][:-1]])
    with pytest.raises(ValueError, match=r"runs\.csv\.gz: line 2 has"):
        compact.load_evaluations(tmp_path)
    rows[0][header.index("completed")] = "yes"
    compact.write_csv_gz(tmp_path / compact.RUNS, header, rows)
    with pytest.raises(ValueError, match="line 2, completed: 'yes' is not True or False"):
        compact.load_evaluations(tmp_path)


def test_paired_reads_a_committed_evaluation(capsys):
    paired = _script("docs/results/controller/paired.py")
    study = str(RESULTS / "controller")
    base, half = (f"{study}:scaled/suite_val_metrics_o_k{k}" for k in ("0.01", "0.5"))
    assert paired.main([base, half]) == 0
    # the controller README's row "O | 0.5 | 0.757 | +0.020 [0.015, 0.026] | 31 %"
    assert "n = 150, mean ΔRMS = +0.0204 m [+0.0148, +0.0262], lower on 31% of runs" in (
        capsys.readouterr().out
    )
    with pytest.raises(SystemExit, match="no evaluation 'nothing'"):
        paired._runs(f"{study}:nothing")


def test_the_ablation_checkpoints_are_chosen_again_from_the_packed_validation():
    tables = _script("docs/results/ablation/make_tables.py")
    chosen = json.loads((RESULTS / "ablation" / "chosen.json").read_text())
    assert set(chosen) == set("ABCDEFGH")
    for row, entries in chosen.items():
        study = RESULTS / ("recipe" if row == "E" else "ablation")
        run = "td3-s{}" if row == "E" else f"{row.lower()}-s{{}}"
        for e in entries:
            rows = tables._packed_validation_rows(study, run.format(e["seed"]))
            cols = ("global_step", "completed", "path_error_rms_m", "chattering_index")
            assert [{k: r[k] for k in cols} for r in rows] == e["validation"], (row, e["seed"])
            assert int(tables._best(rows)["global_step"]) == e["step"], (row, e["seed"])
