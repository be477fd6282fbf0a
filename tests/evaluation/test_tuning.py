"""The PID tuning procedure: its cost separates good from useless gains; it is reproducible."""

from __future__ import annotations

from auvpf.control.pid import PidGains
from auvpf.evaluation.tuning import W_INCOMPLETE, evaluate_gains, tune_pid


def test_cost_penalises_gains_that_never_finish_the_path():
    no_thrust = PidGains(surge_ff=0.0, surge_kp=0.0, surge_ki=0.0)
    cost = evaluate_gains([PidGains(), no_thrust], [0], max_time_s=700.0)
    assert cost[0] < 2.0  # the shipped gains complete Part II path 0 closely
    assert cost[1] >= W_INCOMPLETE


def test_tuning_is_reproducible_and_never_worse_than_its_start():
    kw = {"seed": 3, "n_paths": 1, "n_random": 2, "rounds": 1, "max_time_s": 30.0}
    a, b = tune_pid(**kw), tune_pid(**kw)
    assert a.gains == b.gains and a.cost == b.cost
    assert a.cost <= a.start_cost
    assert a.to_dict()["settings"]["path_seeds"] == [0]
