"""The seed split (auvpf.seeds): disjoint ranges, and every user takes its seeds from it."""

from __future__ import annotations

import itertools

import pytest

from auvpf import seeds


def test_the_ranges_are_disjoint_and_in_order():
    ranges = list(seeds.RANGES.values())
    for a, b in itertools.combinations(ranges, 2):
        assert not set(a) & set(b)
    assert [r.start for r in ranges] == sorted(r.start for r in ranges)


def test_the_scenarios_ship_and_tuning_use_the_split():
    from auvpf.evaluation.scenarios import PART2_SEED_START, make_scenario
    from auvpf.training.ship import VALIDATION_SEED_START, ship_scenario

    assert PART2_SEED_START == seeds.EVALUATION.start
    assert VALIDATION_SEED_START == seeds.SHIP_VALIDATION.start
    for name, rng in (("suite:val", seeds.SUITE_VAL), ("suite:test", seeds.SUITE_TEST)):
        assert [seed for _, seed, _ in make_scenario(name).runs] == list(rng)
    part2 = [seed for _, seed, _ in make_scenario("part2", seeds=5).runs]
    assert part2 == list(seeds.EVALUATION[:5])
    ship = [seed for _, seed, _ in ship_scenario("part2", 3, 100.0).runs]
    assert ship == list(seeds.SHIP_VALIDATION[:3])


def test_tuning_refuses_more_paths_than_its_range():
    from auvpf.control.tuning import tune_pid
    from auvpf.evaluation.pid_cost import evaluate_gains

    with pytest.raises(ValueError, match=r"n_paths = 501: the tuning paths are reset seeds 0-499"):
        tune_pid(evaluate_gains, n_paths=501)
