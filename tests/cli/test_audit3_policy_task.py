"""Third audit, defects 1 and 10: a learned policy is evaluated under its own action
filter, observation maxima and lookahead (they follow it into the scenario's env), and
refused in one line when it was trained at another control step Δt, which the
scenario cannot follow."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import load_policy, save_policy
from auvpf.evaluation.controllers import check_compatible, controller_task
from auvpf.evaluation.scenarios import make_scenario

LAYERS = [(np.full((10, 4), 0.1, np.float32), np.zeros(4, np.float32)),
          (np.full((4, 3), 0.2, np.float32), np.zeros(3, np.float32))]  # fmt: skip


def _policy(tmp_path, config: dict, obs_max: dict | None = None):
    meta = {"algorithm": "td3", "task": {"config": config}}
    if obs_max is not None:
        meta["obs_max"] = obs_max
    js = save_policy(tmp_path / "p" / "policy", LAYERS, meta)
    return js, load_policy(js)


def test_a_policy_trained_without_filter_and_other_scales_is_evaluated_with_them(tmp_path):
    """T_f = 0 gives α = Δt / (T_f + Δt) = 1 (eq. 13); obs_max.u = 5 divides u by 5."""
    om = {"u": 5.0}
    _, pol = _policy(tmp_path, {"filter_time_constant": 0.0, "filter_surge": True,
                                "lookahead": 8.0, "obs_max": om}, obs_max=om)  # fmt: skip
    core = make_scenario("paper", max_time_s=20).make_core(controller_task(pol))
    assert core.config.filter_time_constant == 0.0
    assert core.config.filter_alpha == 1.0
    assert core.config.filter_surge is True
    assert core.config.lookahead == 8.0
    assert core.config.obs_max.u == 5.0 and core.config.obs_max.v == 0.5  # the rest default
    check_compatible("p", pol, core)  # the scales agree: not refused


def test_a_policy_trained_at_another_time_step_is_refused(tmp_path):
    _, pol = _policy(tmp_path, {"dt": 0.05})
    core = make_scenario("paper", max_time_s=20).make_core(controller_task(pol))
    with pytest.raises(
        ValueError,
        match=r"controller p: .*policy\.json was trained with "
        r"task\.dt = 0\.05, but the scenario steps at dt = 0\.1",
    ):
        check_compatible("p", pol, core)


def test_evaluate_refuses_a_policy_of_another_time_step_in_one_line(tmp_path, capsys):
    js, _ = _policy(tmp_path, {"dt": 0.05})
    out = tmp_path / "o"
    code = main(["evaluate", "--policy", str(js), "--scenario", "paper", "--max-time", "20",
                 "--out", str(out)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "task.dt = 0.05" in err.strip().splitlines()[-1]
    assert not out.exists()
