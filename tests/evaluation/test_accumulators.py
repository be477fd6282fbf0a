"""The metric registry (``auvpf.evaluation.accumulators``): both back-ends, the NumPy one over
a table and the JAX one of the rollout engine's scan, reduce the same hand-made rows to every
registry key with the hand-computed values."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.evaluation.accumulators import (
    ACCUMULATORS,
    METRIC_KEYS,
    METRICS,
    MetricInputs,
    Reduced,
    finalise,
    reduce_table,
    scan_init,
    scan_reduced,
    scan_step,
)
from auvpf.evaluation.signals import caps_smoothness, high_frequency_share

INTERVAL = 0.5  # [s]

#: five rows, every value exact in float32 (so the scan's float32 sums are exact)
ROWS = MetricInputs(
    time=np.array([0.5, 1.0, 1.5, 2.0, 2.5]),
    d=np.array([3.0, 1.0, 2.0, 0.5, 4.0]),
    e=np.array([1.0, -1.0, 2.0, 0.0, 0.0]),
    h=np.array([0.0, 0.0, 0.0, 3.0, -1.0]),
    u_e=np.full(5, 0.5),
    psi_e=np.array([1.0, 1.0, -1.0, -1.0, 0.0]),
    theta_e=np.array([0.0, 0.0, 0.0, 0.0, 0.5]),
    tau_n=np.column_stack(
        [[0.5, 0.5, 0.5, -0.5, 0.5], [1.0, -1.0, 1.0, -1.0, 1.0], [0.0, 0.0, 0.0, 0.0, 0.25]]
    ),
    dtau_n=np.column_stack(
        [[0.0, 0.0, 0.0, 1.0, 1.0], [0.0, 2.0, 2.0, 2.0, 2.0], [0.0, 0.0, 0.0, 0.0, 0.25]]
    ),
    travel=np.array([0.0, 1.0, 1.0, 2.0, 0.5]),
    reward=np.array([-1.0, -2.0, -0.5, 0.0, -1.0]),
    converged=np.array([False, True, True, True, True]),  # d <= 2 m from row 1 on
    reached=np.array([False, False, False, True, False]),
    straight=np.array([False, True, True, False, False]),
)

TAU_QR = ROWS.tau_n[:, 1:]

#: every metric of ROWS, by hand
HAND = {
    "completed": True,
    "completion_time_s": 2.0,
    "duration_s": 2.5,
    "steps": 5,
    "path_error_rms_m": math.sqrt(30.25 / 5),  # 9 + 1 + 4 + 0.25 + 16
    "path_error_max_m": 4.0,
    "straight_leg_median_error_m": 200.5 * 0.005,  # errors 1 and 2 m: the lower one's bin
    "straight_leg_rows": 2,
    "converge_time_s": 1.0,
    "path_error_rms_converged_m": math.sqrt(21.25 / 4),  # rows 1-4
    "path_error_max_converged_m": 4.0,
    "cross_track_rms_m": math.sqrt(6 / 5),
    "vertical_track_rms_m": math.sqrt(10 / 5),
    "u_e_rms_mps": 0.5,
    "psi_e_rms_rad": math.sqrt(4 / 5),
    "theta_e_rms_rad": math.sqrt(0.25 / 5),
    "effort": {"tau_u": 0.5, "tau_q": 1.0, "tau_r": 0.05},
    "effort_tau_u": 0.5,
    "effort_tau_q": 1.0,
    "effort_tau_r": 0.05,
    "chattering_index": 0.5 * (8 / 4 / INTERVAL + 0.25 / 4 / INTERVAL),
    "chattering_tau_q": 8 / 4 / INTERVAL,  # four changes of 2 over four intervals of 0.5 s
    "chattering_tau_r": 0.25 / 4 / INTERVAL,
    # the spectral metrics are the signal functions of the torque series (their own tests
    # check those by hand): the finaliser must hand them the series and the interval
    "high_freq_power_share": high_frequency_share(TAU_QR, INTERVAL, 1.0),
    "caps_smoothness": caps_smoothness(TAU_QR, INTERVAL),
    "distance_travelled_m": 4.5,
    "return": -4.5,
}


def scan_rows(rows: MetricInputs, live: list[bool]) -> dict:
    """The engine's back-end: ``scan_step`` row by row (float32), then ``scan_reduced``."""
    acc = scan_init()
    for t, alive in enumerate(live):
        row = MetricInputs(*(jnp.asarray(np.asarray(v)[t], jnp.bool_ if np.asarray(v).dtype ==
                                         bool else jnp.float32) for v in rows))  # fmt: skip
        acc = scan_step(acc, row, jnp.asarray(alive))
    return scan_reduced(jax.tree_util.tree_map(np.asarray, acc))


def mismatches(got: dict, want: dict) -> list[str]:
    """The keys whose values differ (float32 rounding allowed; None, bools and ints exact)."""
    bad = [k for k in want if k not in got] + [k for k in got if k not in want]
    for key, w in want.items():
        g = got.get(key)
        if isinstance(w, bool) or w is None or isinstance(w, int):
            same = type(g) is type(w) and g == w
        elif isinstance(w, dict):
            same = isinstance(g, dict) and g == pytest.approx(w, rel=1e-6, abs=1e-12)
        else:
            same = isinstance(g, float) and g == pytest.approx(w, rel=1e-6, abs=1e-12)
        if not same and key in got:
            bad.append(key)
    return bad


def test_the_hand_values_name_every_registry_key_in_order():
    assert list(HAND) == [m.key for m in METRICS]
    assert [k for k, _, _ in METRIC_KEYS] == [m.key for m in METRICS if m.label]


def test_both_back_ends_reduce_every_accumulator_and_finalise_every_key_by_hand():
    table = reduce_table(ROWS)
    scan = scan_rows(ROWS, [True] * 5)
    assert set(table) == set(scan) == {a.name for a in ACCUMULATORS}
    for acc in (table, scan):
        out = finalise(Reduced(acc, 5, INTERVAL, TAU_QR))
        assert mismatches(out, HAND) == []


def test_the_scan_holds_its_accumulators_after_the_last_row():
    """Rows after a lane's end (``live`` false) leave every accumulator as it was."""
    garbage = MetricInputs(*(np.concatenate([v, ~v if v.dtype == bool else v[::-1] * 7 + 1])
                             for v in ROWS))  # fmt: skip
    held = scan_rows(garbage, [True] * 5 + [False] * 5)
    assert mismatches(finalise(Reduced(held, 5, INTERVAL, TAU_QR)), HAND) == []


def test_undefined_metrics_are_none_and_an_absent_reward_omits_the_return():
    far = ROWS._replace(d=ROWS.d + 10.0, converged=np.zeros(5, bool), reached=np.zeros(5, bool),
                        straight=np.zeros(5, bool), reward=None)  # fmt: skip
    out = finalise(Reduced(reduce_table(far), 5, INTERVAL, None))
    for key in ("completion_time_s", "converge_time_s", "path_error_rms_converged_m",
                "path_error_max_converged_m", "straight_leg_median_error_m",
                "high_freq_power_share", "caps_smoothness"):  # fmt: skip
        assert out[key] is None, key
    assert out["completed"] is False and out["straight_leg_rows"] == 0
    assert "return" not in out and list(out) == [m.key for m in METRICS if m.key != "return"]
    with pytest.raises(ValueError, match="at least two rows"):
        finalise(Reduced(reduce_table(far), 1, INTERVAL, None))


@pytest.mark.parametrize("key", list(HAND))
def test_a_wrong_finaliser_in_one_back_end_is_caught_on_the_hand_table(key):
    """What the registry replaced: a back-end that finalised one key on its own. Any key
    finalised wrongly (off by 1 %, a flipped flag, a value for an undefined one) in the
    table's output alone is caught by the comparison with the hand values."""
    table = finalise(Reduced(reduce_table(ROWS), 5, INTERVAL, TAU_QR))
    scan = finalise(Reduced(scan_rows(ROWS, [True] * 5), 5, INTERVAL, TAU_QR))
    w = table[key]
    if isinstance(w, bool):
        wrong = not w
    elif isinstance(w, int):
        wrong = w + 1
    elif isinstance(w, dict):
        wrong = {k: v * 1.01 + 0.01 for k, v in w.items()}
    else:
        wrong = w * 1.01 + 0.01
    table[key] = wrong
    assert mismatches(table, HAND) == [key]
    assert mismatches(scan, HAND) == []
