"""The accuracy-time frontier: the desired-speed sweep, the matched PID by hand, its files,
and the family suites in robustness and ship."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from auvpf.evaluation.frontier import frontier_verdicts, with_desired_speed, write_rows
from auvpf.evaluation.scenarios import make_scenario


def test_the_desired_speed_is_set_on_every_run_and_part():
    sc = with_desired_speed(make_scenario("suite:families-val", seeds=2), 0.7)
    assert all(opt == {"u": 0.2, "u_d": 0.7} for _, _, opt in sc.runs)
    assert all(opt["u_d"] == 0.7 for p in sc.parts for _, _, opt in p.runs)
    assert np.allclose(sc.reset_overrides()[:, 3], 0.7)
    drawn = with_desired_speed(make_scenario("suite:val", seeds=2), 1.2)
    assert [opt for _, _, opt in drawn.runs] == [{"u_d": 1.2}, {"u_d": 1.2}]


@pytest.mark.parametrize("bad", [0.0, -1.0, 3.5, float("nan")])
def test_a_desired_speed_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match=r"desired speed .* must be in"):
        with_desired_speed(make_scenario("suite:val", seeds=1), bad)


def _row(base, u_d, run, rms, t, completed=True):
    return {"base": base, "u_d": u_d, "family": "a", "run": run, "seed": 0,
            "completed": completed, "path_error_rms_m": rms,
            "completion_time_s": t if completed else None, "chattering_index": 0.0}  # fmt: skip


ROWS = [
    _row("pid", 0.7, "a-seed_1", 0.1, 200.0), _row("pid", 0.7, "a-seed_2", 0.2, 200.0),
    _row("pid", 1.0, "a-seed_1", 0.3, 100.0), _row("pid", 1.0, "a-seed_2", 0.4, 100.0),
    # fast and accurate, but it loses a run: never the match of a controller completing both
    _row("pid", 1.5, "a-seed_1", 0.01, 60.0), _row("pid", 1.5, "a-seed_2", 0.01, 60.0, False),
]  # fmt: skip
FAMILY_OF = {"a-seed_1": "a", "a-seed_2": "a"}


def _runs(rms, t):
    return {f"a-seed_{i + 1}": {"path_error_rms_m": v, "completed": True, "completion_time_s": t}
            for i, v in enumerate(rms)}  # fmt: skip


def test_matched_pid_and_verdicts_by_hand():
    v = frontier_verdicts(ROWS, {"x": _runs((0.05, 0.15), 150.0),
                                 "y": _runs((0.2, 0.3), 250.0),
                                 "z": _runs((0.5, 0.5), 50.0)}, FAMILY_OF)["a"]  # fmt: skip
    # x finishes in 150 s: only u_d = 1.0 (100 s, both runs) is as fast: 0.05-0.3, 0.15-0.4
    assert (v["x"]["matched"]["base"], v["x"]["matched"]["u_d"]) == ("pid", 1.0)
    assert v["x"]["rms_minus_matched_m"]["mean"] == pytest.approx(-0.25)
    assert v["x"]["beats_frontier"] and not v["x"]["loses_to_frontier"]
    # y takes 250 s: both complete configurations qualify; the more accurate is u_d = 0.7
    assert v["y"]["matched"]["u_d"] == 0.7 and v["y"]["matched"]["rms_m"] == pytest.approx(0.15)
    assert v["y"]["rms_minus_matched_m"]["mean"] == pytest.approx(0.1)
    assert v["y"]["loses_to_frontier"] and not v["y"]["beats_frontier"]
    # z is faster than anything that completes: matched with the fastest configuration
    assert v["z"]["faster_than_frontier"] and v["z"]["matched"]["u_d"] == 1.5
    assert v["z"]["rms_minus_matched_m"]["mean"] == pytest.approx(0.49)  # a lost run has an RMS


def test_the_rows_file_is_a_deterministic_gzip_csv(tmp_path):
    write_rows(ROWS, tmp_path / "a.csv.gz")
    write_rows(ROWS, tmp_path / "b.csv.gz")
    assert (tmp_path / "a.csv.gz").read_bytes() == (tmp_path / "b.csv.gz").read_bytes()
    lines = gzip.decompress((tmp_path / "a.csv.gz").read_bytes()).decode().splitlines()
    assert lines[0].startswith("base,u_d,family,run,seed,completed,path_error_rms_m")
    assert lines[-1] == "pid,1.5,a,a-seed_2,0,False,0.01,,0.0"


def test_points_from_another_scenario_are_refused_in_one_line(tmp_path, capsys):
    from auvpf.cli import main

    m = tmp_path / "metrics.json"
    m.write_text('{"scenario": {"name": "suite:val"}, "controllers": {}}')
    assert main(["frontier", "--points", str(m), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("auvpf frontier: error: --points") and "\n" not in err
    assert "scenario = 'suite:val'" in err and "suite:families-val" in err
    assert not (tmp_path / "o").exists()
    assert main(["frontier", "--points", str(tmp_path / "none.json"), "--out",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    assert "none.json: no such file" in capsys.readouterr().err


def test_robustness_takes_a_family_suite_as_one_scenario_per_family():
    from auvpf.evaluation.robustness import suite_scenarios
    from auvpf.tasks.families import FAMILIES

    scs = suite_scenarios(["suite:families-val", "suite:val"], 2)
    assert [s.name for s in scs] == [f"suite:{f}-val" for f in FAMILIES] + ["suite:val"]
    assert all(len(s.runs) == 2 for s in scs)
    from auvpf.evaluation.robustness import expand_levels

    with pytest.raises(ValueError, match="swept one family at a time"):
        expand_levels(make_scenario("suite:families-val", seeds=1), {"current": [0.1]})


def test_ship_validates_on_family_validation_suites_only():
    from auvpf.training.ship import ship_scenario

    assert len(ship_scenario("suite:families-val", 3).parts) == 6
    assert ship_scenario("suite:helix-val-displaced", 2).family == "helix"
    for bad in ("suite:families-test", "suite:helix-test-displaced", "suite:test"):
        with pytest.raises(ValueError, match="never on the paper's test path or a test suite"):
            ship_scenario(bad)


def test_ship_scores_a_family_suite_per_family_each_weighted_equally():
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies
    from auvpf.training.ship import _scores

    sc = make_scenario("suite:families-val", seeds=2, max_time_s=20.0)
    pid = load_pid("pid")
    (score,) = _scores([pid], sc)
    lanes = run_policies(sc, [pid], spectral=False)[0]
    fams = sc.run_families()
    by_fam: dict[str, list[float]] = {}
    for f, lane in zip(fams, lanes, strict=True):
        by_fam.setdefault(f, []).append(lane.metrics["path_error_rms_m"])
    assert list(score["families"]) == list(by_fam)
    for f, vals in by_fam.items():
        assert score["families"][f]["path_error_rms_m"] == pytest.approx(np.mean(vals))
    equal = np.mean([np.mean(v) for v in by_fam.values()])
    assert score["path_error_rms_m"] == pytest.approx(equal)
    assert score["completion_rate"] == 0.0  # 20 s completes no family's path
