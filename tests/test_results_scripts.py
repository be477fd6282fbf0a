"""The results scripts under docs/results/ that compute published figures."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(rel: str):
    spec = importlib.util.spec_from_file_location(Path(rel).stem, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


sat = _script("docs/results/controller/saturation_budget.py")


def test_saturated_reads_either_torque_at_either_bound():
    lo, hi = (-5.0, -4.0), (5.0, 4.0)
    tau_q = np.array([0.0, -4.995, 4.98, 0.0, 5.0])
    tau_r = np.array([4.0, 0.0, 0.0, -3.0, 0.0])
    # 4.0 is τ_r's bound; -4.995 is within 0.01 of τ_q's; 4.98 is not; 5.0 is τ_q's bound
    assert sat.saturated(tau_q, tau_r, lo, hi).tolist() == [True, True, False, False, True]


def test_widen_extends_forward_only_and_stays_in_the_run():
    m = np.array([False, True, False, False, False, True])
    assert sat.widen(m, 2).tolist() == [False, True, True, True, False, True]
    assert sat.widen(m, 0).tolist() == m.tolist()
    assert sat.widen(m, 10).tolist() == [False] + [True] * 5


def test_shares_are_the_hand_computed_sums():
    e = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 0.0])
    m = np.array([False, True, False, False, False, False])
    got = sat.shares(e, m, 2)
    # Σe² = 1+4+9+16+25 = 55; on the saturated step 4; with 2 steps after it 4+9+16 = 29
    assert got == {"steps": 6.0, "sat_steps": 1.0, "e2": 55.0, "e2_sat": 4.0, "e2_window": 29.0}


def test_budget_refuses_a_folder_without_runs(tmp_path):
    with pytest.raises(ValueError, match="no run folders"):
        sat.budget(tmp_path, (-5.0, -5.0), (5.0, 5.0), 5.0)


def _grid_row(f, angle, preview, rms, time, completed=50):
    return {"f": f, "angle": angle, "preview": preview, "rms": rms, "time": time,
            "completed": completed, "runs": 50}  # fmt: skip


def test_the_turn_speed_rule_takes_the_lowest_rms_within_the_time_bound():
    grid = _script("docs/results/controller/turn_speed_grid.py")
    rows = [
        _grid_row(0.5, 1.0, 40.0, 0.30, 751.0),  # lowest RMS, but 751 > 1.10 x 680 = 748
        _grid_row(0.5, 1.0, 20.0, 0.35, 700.0),  # chosen
        _grid_row(0.6, 1.0, 0.0, 0.34, 690.0, completed=49),  # lower, but one run failed
        _grid_row(0.8, 1.0, 0.0, 0.50, 681.0),
    ]
    assert grid.choose(rows, 680.0) is rows[1]
    # a tie on the RMS goes to the gentler schedule: the larger f, then the smaller D
    tie = [_grid_row(0.5, 1.0, 20.0, 0.35, 700.0), _grid_row(0.6, 1.0, 20.0, 0.35, 700.0),
           _grid_row(0.6, 1.0, 0.0, 0.35, 700.0)]  # fmt: skip
    assert grid.choose(tie, 680.0) is tie[2]
    assert grid.choose([rows[0]], 680.0) is None


def test_the_disturbed_turn_speed_rule_keeps_the_unscheduled_pids_completions():
    grid = _script("docs/results/controller/turn_speed_grid.py")
    rows = [
        dict(_grid_row(0.4, 1.0, 20.0, 0.30, 700.0), disturbed_completed=95),  # one short
        dict(_grid_row(0.5, 1.0, 20.0, 0.35, 700.0), disturbed_completed=96),  # chosen
        dict(_grid_row(0.6, 1.0, 20.0, 0.40, 690.0), disturbed_completed=99),  # higher RMS
        dict(_grid_row(0.3, 1.0, 40.0, 0.25, 760.0), disturbed_completed=99),  # over the time bound
    ]
    assert grid.choose_robust(rows, 680.0, 96) is rows[1]
    # the nominal rule alone would take the lower RMS that loses a disturbed run
    assert grid.choose(rows, 680.0) is rows[0]
    assert grid.choose_robust(rows, 680.0, 100) is None
    assert 0.3 in grid.GRID_F_WIDE and set(grid.GRID_F) <= set(grid.GRID_F_WIDE)


def test_paired_pairs_a_single_controller_with_every_member_on_its_seed():
    paired = _script("docs/results/controller/paired.py")
    single = {"seed_1": 1.0, "seed_2": 2.0}
    pooled = {"s0-seed_1": 1.5, "s1-seed_1": 0.5, "s0-seed_2": 2.5, "s0-seed_3": 9.0}
    assert paired.pairs(single, pooled) == [(1.0, 1.5), (2.0, 2.5), (1.0, 0.5)]
    assert paired.pairs(pooled, single) == [(1.5, 1.0), (2.5, 2.0), (0.5, 1.0)]
    # two pooled entries pair on the whole run id
    other = {"s0-seed_1": 1.0, "s1-seed_1": 1.0}
    assert paired.pairs(pooled, other) == [(1.5, 1.0), (0.5, 1.0)]
    assert paired.pairs({"s0-seed_7": 1.0}, {"s1-seed_8": 1.0}) == []
