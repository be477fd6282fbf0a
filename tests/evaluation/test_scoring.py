"""score_policies: many policies on one scenario, one summary each, in order."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import save_policy
from auvpf.evaluation import score_policies
from auvpf.evaluation.scenarios import make_scenario
from auvpf.training.ship import ship_scenario


@pytest.fixture
def tau_file(tmp_path):
    rng = np.random.default_rng(3)
    layers = [(rng.normal(0, 0.3, (13, 8)), np.zeros(8)), (rng.normal(0, 0.3, (8, 3)), np.zeros(3))]
    meta = {"algorithm": "td3", "task": {"config": {"observation": "invariant_tau"}}}
    return save_policy(tmp_path / "tau" / "policy", layers, meta)


def test_score_policies_summarises_every_policy_as_compare_does(tmp_path, tau_file):
    specs = ["td3-paper", str(tau_file), "pid"]
    sc = make_scenario("suite:val", seeds=3, max_time_s=120.0)
    scores = score_policies(specs, sc)
    assert [s["policy"] for s in scores] == specs
    out = tmp_path / "cmp"
    assert main(["compare", *(f"c{i}={p}" for i, p in enumerate(specs)), "--scenario",
                 "suite:val", "--seeds", "3", "--max-time", "120", "--no-figures",
                 "--out", str(out)]) == 0  # fmt: skip
    ctrl = json.loads((out / "metrics.json").read_text())["controllers"]
    for i, s in enumerate(scores):
        assert s["scenario"] == "suite:val" and s["runs"] == 3
        assert list(s["per_run"]) == ["seed_2000", "seed_2001", "seed_2002"]
        entry = ctrl[f"c{i}"]
        for run, m in s["per_run"].items():
            assert m["path_error_rms_m"] == pytest.approx(entry["runs"][run]["path_error_rms_m"])
        rms = [m["path_error_rms_m"] for m in s["per_run"].values()]
        assert s["path_error_rms_m"] == pytest.approx(np.mean(rms))
        assert s["path_error_rms_m"] == pytest.approx(entry["path_error_rms_m"])
        assert s["completed"] == sum(m["completed"] for m in s["per_run"].values())
        assert s["completion_rate"] == pytest.approx(s["completed"] / 3)
        assert set(s["effort"]) == {"tau_u", "tau_q", "tau_r"}
    # 120 s is not enough for a multi-leg path of 150-2000 m
    assert all(s["completion_time_s"] is None for s in scores if s["completed"] == 0)


def flat(tree, prefix=""):
    """Nested metrics as {dotted key: number} (None as -1, booleans as 0 or 1)."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = -1.0 if v is None else float(v)
    return out


@pytest.mark.slow  # two batch shapes, two compilations: 34 s measured
def test_score_policies_in_small_batches_gives_the_same_scores():
    specs = ["td3-paper", "ddpg-paper", "td3-paper"]
    one = score_policies(specs, "part2", seeds=2, max_time_s=60.0, spectral=False)
    small = score_policies(specs, "part2", seeds=2, max_time_s=60.0, spectral=False, max_lanes=4)
    # Batches of 4 lanes against one batch, and one policy in two lanes of a batch: XLA's
    # CPU code differs with the batch shape (and a lane's place in it) in the last float32
    # bits, which the learned policies' bang-bang chattering can amplify, so these agree to
    # the regression pins' tolerance for learned policies (1e-3 relative), not to the bit.
    for a, b in zip(one, small, strict=True):
        assert flat(a["per_run"]) == pytest.approx(flat(b["per_run"]), rel=1e-3, abs=1e-9)
    assert flat(one[0]["per_run"]) == pytest.approx(flat(one[2]["per_run"]), rel=1e-3, abs=1e-9)
    assert one[0]["high_freq_power_share"] is None  # spectral=False
    agg = score_policies(["pid"], "part2", seeds=2, max_time_s=60.0, aggregate=True)[0]
    assert agg["aggregate"]["path_error_rms_m"]["n"] == 2


def test_score_policies_errors_name_the_bad_input(tmp_path):
    with pytest.raises(ValueError, match=r"nowhere\.json"):
        score_policies([str(tmp_path / "nowhere.json")], "part2", seeds=1)
    with pytest.raises(ValueError, match="at least one policy"):
        score_policies([], "part2")
    with pytest.raises(ValueError, match="max_lanes"):
        score_policies(["pid"], "part2", max_lanes=0)


def test_ship_scores_in_a_current_when_given_one():
    """``auvpf ship --current``: every family of the suite runs in that current, its
    seeds are the nominal suite's, and the recorded rule says so."""
    from auvpf.training.ship import _describe

    nominal = ship_scenario("suite:families-val", 2)
    cur = ship_scenario("suite:families-val", 2, current=(0.2, 0.2, 0.0))
    assert [p.current for p in cur.parts] == [(0.2, 0.2, 0.0)] * 6
    assert [p.current for p in nominal.parts] == [(0.0, 0.0, 0.0)] * 6
    assert [s for _, s, _ in cur.runs] == [s for _, s, _ in nominal.runs]
    assert "in a current of (0.2, 0.2, 0) m/s" in _describe(cur)
    assert "current" not in _describe(nominal)
    assert ship_scenario("part2", 2, current=(0.0, 0.3, 0.0)).current == (0.0, 0.3, 0.0)


def test_ship_validates_on_part2_or_the_validation_suite_only(tmp_path, capsys):
    assert [s for _, s, _ in ship_scenario("part2").runs] == list(range(500, 520))
    assert [s for _, s, _ in ship_scenario("part2", 3).runs] == [500, 501, 502]
    val = ship_scenario("suite:val", max_time_s=100.0)
    assert [s for _, s, _ in val.runs] == list(range(2000, 2050)) and val.max_time_s == 100.0
    assert len(ship_scenario("suite:val", 5).runs) == 5
    for bad in ("paper", "suite:test", "my_path.csv"):
        with pytest.raises(ValueError, match="ship validates on part2, suite:val or a family"):
            ship_scenario(bad)
    with pytest.raises(ValueError, match="--validation must be at least 1"):
        ship_scenario("suite:val", 0)
    out = tmp_path / "o"
    assert (
        main(["ship", "x", str(tmp_path), "--scenario", "suite:test", "--out-dir", str(out)]) == 2
    )
    assert "never on the paper's test path or a test suite" in capsys.readouterr().err
    assert not out.exists()
