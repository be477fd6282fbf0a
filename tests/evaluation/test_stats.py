"""Bootstrap intervals, the interquartile mean and the aggregate of runs."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.evaluation.stats import aggregate_runs, bootstrap_ci, iqm, stratified_bootstrap_ci


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    # n = 5: the middle half is 3/4 of 2, all of 3, 3/4 of 4; the outlier does not count
    assert iqm([1, 2, 3, 4, 100]) == pytest.approx((0.75 * 2 + 3 + 0.75 * 4) / 2.5)
    assert iqm([7.0]) == 7.0
    assert np.isnan(iqm([]))


def test_bootstrap_interval_of_the_mean_matches_the_normal_theory_width():
    x = np.random.default_rng(1).normal(0.0, 1.0, 400)
    lo, hi = bootstrap_ci(x, n_boot=4000, seed=0)
    assert lo < x.mean() < hi
    assert hi - lo == pytest.approx(2 * 1.96 * x.std() / np.sqrt(x.size), rel=0.1)


def test_bootstrap_is_reproducible_and_degenerate_for_constant_values():
    x = np.random.default_rng(2).uniform(size=20)
    assert bootstrap_ci(x, seed=3) == bootstrap_ci(x, seed=3)
    assert bootstrap_ci(x, seed=3) != bootstrap_ci(x, seed=4)
    assert bootstrap_ci(np.full(5, 2.5)) == (2.5, 2.5)
    assert bootstrap_ci([4.0]) == (4.0, 4.0)


def test_stratified_bootstrap_keeps_every_task_in_each_resample():
    # task 0 scores near 0, task 1 near 100: a resample that mixed tasks could give a
    # column-0 mean far above 1; resampling within tasks never does
    rng = np.random.default_rng(0)
    scores = np.column_stack([rng.uniform(0, 1, 10), rng.uniform(99, 100, 10)])
    lo, hi = stratified_bootstrap_ci(scores, lambda s: s[:, 0].mean(), n_boot=500)
    assert 0.0 <= lo <= hi <= 1.0
    lo, hi = stratified_bootstrap_ci(scores, iqm, n_boot=500)
    assert 0.0 < lo <= iqm(scores) <= hi < 100.0


def test_aggregate_counts_only_defined_values_and_rates_completion():
    runs = [
        {"completed": True, "completion_time_s": 100.0, "path_error_rms_m": 1.0, "effort": {}},
        {"completed": False, "completion_time_s": None, "path_error_rms_m": 3.0, "effort": {}},
    ]
    agg = aggregate_runs(runs)
    assert agg["runs"] == 2
    assert agg["completed"]["mean"] == 0.5
    assert agg["completion_time_s"]["n"] == 1 and agg["completion_time_s"]["mean"] == 100.0
    assert agg["path_error_rms_m"]["mean"] == 2.0
    lo, hi = agg["path_error_rms_m"]["ci95"]
    assert 1.0 <= lo <= hi <= 3.0
    assert "effort" not in agg  # mappings are aggregated through their flat keys
