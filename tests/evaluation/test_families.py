"""Family suites: their seeds and parts, the engine over parts, and the families section."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvpf import seeds
from auvpf.evaluation.families import families_section, families_table, path_of
from auvpf.evaluation.scenarios import make_scenario
from auvpf.tasks.families import FAMILIES


def test_family_suites_have_one_part_per_family_on_their_own_seeds():
    val = make_scenario("suite:families-val")
    test = make_scenario("suite:families-test")
    assert [p.family for p in val.parts] == list(FAMILIES)
    assert len(val.runs) == seeds.FAMILY_VAL_PATHS * len(FAMILIES)
    assert len(test.runs) == seeds.FAMILY_TEST_PATHS * len(FAMILIES)
    v = {s for _, s, _ in val.runs}
    t = {s for _, s, _ in test.runs}
    assert len(v) == len(val.runs) and len(t) == len(test.runs)  # no path twice
    assert v <= set(seeds.FAMILIES_VAL) and t <= set(seeds.FAMILIES_TEST)
    for other in ("suite:val", "suite:test"):
        assert not ({s for _, s, _ in make_scenario(other).runs} & (v | t))
    helix = val.parts[FAMILIES.index("helix")]
    first = seeds.FAMILIES_VAL.start + seeds.FAMILY_VAL_PATHS * FAMILIES.index("helix")
    assert helix.runs[0] == (f"helix-seed_{first}", first, {"u": 0.2, "u_d": 1.0})
    assert helix.env_kwargs["config"].paths.generator == "helix"
    assert helix.env_kwargs["config"].paths.start_heading == "path"
    assert val.run_families()[: seeds.FAMILY_VAL_PATHS] == ["lawnmower"] * seeds.FAMILY_VAL_PATHS
    assert val.describe()["families"] == dict.fromkeys(FAMILIES, seeds.FAMILY_VAL_PATHS)


def test_displaced_suites_take_the_same_paths_with_drawn_starts():
    on = make_scenario("suite:families-val")
    off = make_scenario("suite:families-val-displaced")
    assert [s for _, s, _ in on.runs] == [s for _, s, _ in off.runs]
    assert all(opt is None for _, _, opt in off.runs)
    assert off.parts[0].env_kwargs["config"].paths.start_heading == "drawn"
    assert np.isnan(off.reset_overrides()).all()
    assert np.allclose(on.reset_overrides()[:, 2:], [0.2, 1.0])


def test_one_family_part_and_its_first_paths():
    sc = make_scenario("suite:loop-test", seeds=3)
    assert not sc.parts and sc.family == "loop" and len(sc.runs) == 3
    assert sc.describe()["family"] == "loop"
    assert sc.run_families() == ["loop"] * 3


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("suite:families-train", "unknown suite"),
        ("suite:spiral-val", "unknown suite"),
        ("suite:families", "unknown suite"),
    ],
)
def test_unknown_family_suites_are_refused_naming_the_known_ones(spec, message):
    with pytest.raises(ValueError, match=message) as err:
        make_scenario(spec)
    assert "suite:families-val[-displaced]" in str(err.value) and "\n" not in str(err.value)


def test_more_paths_than_a_family_has_are_refused():
    with pytest.raises(ValueError, match="has 10 paths per family; --seeds 11"):
        make_scenario("suite:families-val", seeds=11)


def test_a_family_suite_has_no_single_gymnasium_env():
    with pytest.raises(ValueError, match="one environment per family"):
        make_scenario("suite:families-val").make_env()


def _run(rms, completed=True, t=100.0, chat=0.01):
    return {"path_error_rms_m": rms, "completed": completed,
            "completion_time_s": t if completed else None, "chattering_index": chat}  # fmt: skip


def test_families_section_means_completions_and_paired_differences_by_hand():
    family_of = {"a-seed_1": "a", "a-seed_2": "a", "b-seed_3": "b"}
    runs = {
        "pid": {"a-seed_1": _run(0.2), "a-seed_2": _run(0.4), "b-seed_3": _run(1.0)},
        # a group of two members: each path's mean over the members is paired with pid's
        "g": {"s0-a-seed_1": _run(0.1), "s1-a-seed_1": _run(0.3), "s0-a-seed_2": _run(0.1),
              "s1-a-seed_2": _run(0.1, completed=False), "s0-b-seed_3": _run(2.0),
              "s1-b-seed_3": _run(float("nan"))},
    }  # fmt: skip
    sec = families_section(runs, family_of)
    assert list(sec) == ["a", "b"]
    assert sec["a"]["pid"]["runs"] == 2 and sec["a"]["pid"]["completed"] == 2
    assert sec["a"]["pid"]["rms_m"]["mean"] == pytest.approx(0.3)
    assert sec["a"]["g"]["runs"] == 4 and sec["a"]["g"]["completed"] == 3
    assert sec["a"]["g"]["rms_m"]["mean"] == pytest.approx(0.15)
    assert sec["a"]["g"]["completion_time_s"]["n"] == 3
    # path 1: mean(0.1, 0.3) - 0.2 = 0; path 2: mean(0.1, 0.1) - 0.4 = -0.3
    d = sec["a"]["g"]["rms_minus_reference_m"]
    assert d["mean"] == pytest.approx(-0.15) and d["n"] == 2 and d["reference"] == "pid"
    assert d["ci95"][0] == pytest.approx(-0.3) and d["ci95"][1] == pytest.approx(0.0)
    # a non-finite RMS is never averaged in: b's group mean is its one finite run
    assert sec["b"]["g"]["rms_m"]["mean"] == pytest.approx(2.0)
    assert sec["b"]["g"]["rms_m"]["n"] == 1
    assert "rms_minus_reference_m" not in sec["a"]["pid"]
    table = families_table(sec)
    assert table.splitlines()[0] == "| family | `pid` | `g` |"
    assert "| a | 0.300 [0.200, 0.400] m; 2/2; 100 s |" in table
    assert "Δ -0.150 [-0.300, +0.000]" in table and "**" not in table  # 0 is not below zero


def test_a_difference_wholly_below_zero_is_bold():
    family_of = {f"a-seed_{i}": "a" for i in range(4)}
    runs = {"pid": {f"a-seed_{i}": _run(1.0 + i) for i in range(4)},
            "x": {f"a-seed_{i}": _run(0.5 + i) for i in range(4)}}  # fmt: skip
    table = families_table(families_section(runs, family_of))
    assert "**Δ -0.500 [-0.500, -0.500]**" in table


def test_path_of_strips_a_group_members_label_only():
    assert path_of("s0-lawnmower-seed_4000") == "lawnmower-seed_4000"
    assert path_of("s12-helix-seed_4020") == "helix-seed_4020"
    assert path_of("lawnmower-seed_4000") == "lawnmower-seed_4000"
    assert path_of("seed_2000") == "seed_2000"


def test_the_engine_runs_a_family_suite_as_its_parts_in_order():
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies

    sc = make_scenario("suite:families-val", seeds=1, max_time_s=20.0)
    pid = load_pid("pid")
    whole = run_policies(sc, [pid], keep=[[1, 4]], spectral=False)[0]
    assert len(whole) == len(FAMILIES)
    for i, part in enumerate(sc.parts):
        alone = run_policies(part, [pid], keep=[[0]] if i in (1, 4) else None,
                             spectral=False)[0]  # fmt: skip
        assert whole[i].metrics["path_error_rms_m"] == alone[0].metrics["path_error_rms_m"]
        assert whole[i].meta["seed"] == part.runs[0][1]
        assert (whole[i].trajectory is not None) == (i in (1, 4))
    # the on-path start: the first recorded heading points along the first leg
    tr = whole[1].trajectory
    wp = tr.waypoints
    assert math.isclose(tr.columns["psi"][0], math.atan2(*(wp[1] - wp[0])[1::-1]), abs_tol=0.05)
