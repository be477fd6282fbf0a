"""Metrics against trajectories computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvpf.evaluation.geometry import replay_switching, segment_track_errors
from auvpf.evaluation.metrics import compute_metrics
from auvpf.evaluation.signals import caps_smoothness, chattering_index, high_frequency_share

DT = 0.1


def table(pos: np.ndarray, **cols: np.ndarray | float) -> dict[str, np.ndarray]:
    """A trajectory table for positions ``pos`` (T, 3); other columns default to 0."""
    n = len(pos)
    out = {"time": DT * np.arange(1, n + 1), "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}
    for k in ("tau_u", "tau_q", "tau_r", "u_e", "psi_e", "theta_e"):
        v = cols.get(k, 0.0)
        out[k] = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    return out


def test_straight_run_at_known_offset_gives_known_rms_errors():
    # path along +x at depth 10 m; the vehicle runs 3 m to starboard and 4 m deeper
    wp = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]])
    x = np.linspace(0.0, 90.0, 901)
    pos = np.column_stack([x, np.full_like(x, 3.0), np.full_like(x, 14.0)])
    m = compute_metrics(table(pos), wp)
    assert m["cross_track_rms_m"] == pytest.approx(3.0)
    assert m["vertical_track_rms_m"] == pytest.approx(4.0)
    assert m["path_error_rms_m"] == pytest.approx(5.0)
    assert m["path_error_max_m"] == pytest.approx(5.0)
    # never within 2 m of the path: the "converged" metrics are undefined
    assert m["converge_time_s"] is None and m["path_error_rms_converged_m"] is None


def test_track_error_signs_on_a_descending_eastward_segment():
    # segment heading east (chi = 90 deg) and descending at 45 deg
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([0.0, 100.0, 100.0])
    t_hat = (p1 - p0) / np.linalg.norm(p1 - p0)
    starboard = np.array([-1.0, 0.0, 0.0])  # right of a vehicle heading east is south
    below = np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0)  # perpendicular, pointing deeper
    pos = p0 + 30.0 * t_hat + 2.0 * starboard - 1.5 * below
    s, e, h = segment_track_errors(pos[None], p0[None], p1[None])
    assert (s[0], e[0], h[0]) == pytest.approx((30.0, 2.0, -1.5))


def test_converged_metrics_start_at_first_point_within_2_m():
    wp = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0]])
    # 8 rows closing from 10 m to 3 m off the path, then 92 rows at 1 m
    y = np.concatenate([np.linspace(10.0, 3.0, 8), np.full(92, 1.0)])
    pos = np.column_stack([np.arange(100.0), y, np.zeros(100)])
    m = compute_metrics(table(pos), wp)
    assert m["converge_time_s"] == pytest.approx(0.9)  # row 8 is the first with y <= 2
    assert m["path_error_rms_converged_m"] == pytest.approx(1.0)
    assert m["path_error_max_converged_m"] == pytest.approx(1.0)
    assert m["path_error_max_m"] == pytest.approx(10.0)
    assert m["path_error_rms_m"] == pytest.approx(math.sqrt(np.mean(y**2)))


def test_run_that_never_reaches_the_last_waypoint_is_not_complete():
    wp = np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    x = np.linspace(0.0, 94.5, 200)  # stops 5.5 m short of the last waypoint (R_T = 5 m)
    pos = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    m = compute_metrics(table(pos), wp)
    assert m["completed"] is False
    assert m["completion_time_s"] is None


def test_run_reaching_the_last_waypoint_is_complete_at_that_time():
    wp = np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    x = np.arange(0.0, 101.0, 1.0)
    pos = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    m = compute_metrics(table(pos), wp)
    # first row closer than 5 m to (100, 0, 0) is x = 96 (row 96, time 9.7 s)
    assert m["completed"] is True
    assert m["completion_time_s"] == pytest.approx(DT * 97)


def test_reaching_the_last_waypoint_without_passing_the_first_is_not_complete():
    # the vehicle skips WP1 (never within R_T of it) and goes to WP2: eq. (7) keeps i = 0
    wp = np.array([[0.0, 0.0, 0.0], [50.0, 30.0, 0.0], [100.0, 0.0, 0.0]])
    x = np.arange(0.0, 101.0, 1.0)
    pos = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    rep = replay_switching(pos, wp, 5.0)
    assert rep.reached_step is None and set(rep.segment) == {0}
    assert compute_metrics(table(pos), wp)["completed"] is False


def test_square_wave_torque_gives_known_chattering_index():
    n = 200
    wp = np.array([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    # tau_q flips between +5 and -5 N m every 10 steps (a 2 s square wave), tau_r = 0
    tau_q = np.where((np.arange(n) // 10) % 2 == 0, 5.0, -5.0)
    m = compute_metrics(table(pos, tau_q=tau_q), wp)
    # 19 flips of size 2 (normalised) among 199 differences, per 0.1 s, for tau_q
    assert m["chattering_tau_q"] == pytest.approx(19 * 2.0 / 199 / DT)
    assert m["chattering_tau_r"] == 0.0
    assert m["chattering_index"] == pytest.approx(19 * 2.0 / 199 / DT / 2)


def test_torque_flipping_every_step_has_all_power_above_1_hz():
    tau = np.where(np.arange(100) % 2 == 0, 1.0, -1.0)
    assert chattering_index(tau, DT) == pytest.approx(2.0 / DT)
    assert high_frequency_share(tau, DT) == pytest.approx(1.0)


def test_high_frequency_share_of_two_sines():
    t = DT * np.arange(200)  # 20 s: whole periods of 0.5 Hz and 2 Hz
    a, b = 0.6, 0.2
    x = a * np.sin(2 * np.pi * 0.5 * t) + b * np.sin(2 * np.pi * 2.0 * t)
    assert high_frequency_share(x, DT) == pytest.approx(b**2 / (a**2 + b**2))
    assert high_frequency_share(np.full(50, 0.3), DT) == 0.0


def test_caps_smoothness_of_a_sine_on_a_bin_is_hand_computed():
    # Sm = 2/(n f_s) * sum_i M_i f_i; a sine of amplitude A on bin k has M_k = A only:
    # Sm = 2 A (k / (N dt)) / (n / dt) = 2 A k / (N n), with n = N // 2 + 1 bins
    n_t, dt, k, amp = 1000, 0.1, 37, 0.4
    t = np.arange(n_t) * dt
    x = amp * np.sin(2 * np.pi * k * t / (n_t * dt)) + 0.3  # the offset is removed
    want = 2 * amp * k / (n_t * (n_t // 2 + 1))
    assert caps_smoothness(x, dt) == pytest.approx(want, rel=1e-9)
    # two channels: the mean of the two
    y = 0.1 * np.cos(2 * np.pi * 5 * t / (n_t * dt))
    two = caps_smoothness(np.stack([x, y], axis=1), dt)
    assert two == pytest.approx(0.5 * (want + 2 * 0.1 * 5 / (n_t * (n_t // 2 + 1))), rel=1e-9)


def test_caps_smoothness_is_zero_for_a_constant_and_grows_with_frequency():
    dt = 0.1
    t = np.arange(2000) * dt
    assert caps_smoothness(np.full(2000, 0.7), dt) == pytest.approx(0.0, abs=1e-15)
    slow = caps_smoothness(np.sin(2 * np.pi * 0.05 * t), dt)
    fast = caps_smoothness(np.sin(2 * np.pi * 2.0 * t), dt)
    flip = caps_smoothness(np.where(np.arange(2000) % 2 == 0, 1.0, -1.0), dt)
    assert 0 < slow < fast < flip
    # the Nyquist square wave: amplitude 1 at f_s / 2, counted once
    assert flip == pytest.approx(2 * 1.0 * 5.0 / (1001 / dt), rel=1e-9)
    assert math.isnan(caps_smoothness(np.zeros(1), dt))


def test_effort_is_mean_absolute_torque_over_its_limit():
    n = 10
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    tau_r = np.array([5.0, -5.0] * 5)
    m = compute_metrics(table(pos, tau_u=5.0, tau_q=-2.5, tau_r=tau_r), wp)
    assert m["effort"] == pytest.approx({"tau_u": 0.5, "tau_q": 0.5, "tau_r": 1.0})


def test_kinematic_error_rms_read_from_the_table():
    n = 4
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    cols = table(pos, u_e=np.array([1.0, -1.0, 1.0, -1.0]), psi_e=np.array([0, 0, 0, 2.0]))
    m = compute_metrics(cols, wp)
    assert m["u_e_rms_mps"] == pytest.approx(1.0)
    assert m["psi_e_rms_rad"] == pytest.approx(1.0)
    assert m["theta_e_rms_rad"] == 0.0


def test_single_row_trajectory_is_refused():
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="at least two rows"):
        compute_metrics(table(np.zeros((1, 3))), wp)


def test_straight_leg_median_ignores_the_rows_after_a_switch_and_before_a_leg_end():
    # one 300 m leg north at 10 m depth, 1.5 m/s: 5 m off the path for the first 30 s
    # (excluded: too soon after the start), 0.3012 m to starboard in between, and 2 m off
    # in the last 10 m of the leg (excluded: too near its end)
    wp = np.array([[0.0, 0.0, 10.0], [300.0, 0.0, 10.0]])
    t = DT * np.arange(1, 1951)
    x = 1.5 * t
    y = np.where(t < 30.0, 5.0, np.where(x > 290.0, 2.0, 0.3012))
    pos = np.column_stack([x, y, np.full_like(x, 10.0)])
    m = compute_metrics(table(pos), wp)
    # the row rule by hand: t >= 30 s and 300 - x >= 10 m
    assert m["straight_leg_rows"] == int(np.sum((t >= 30.0) & (300.0 - x >= 10.0)))
    assert m["straight_leg_rows"] > 1500
    # 0.3012 m lies in the 5 mm bin [0.300, 0.305): reported as its centre
    assert m["straight_leg_median_error_m"] == pytest.approx(0.3025)
    # the RMS over the whole run sees the excluded rows
    assert m["path_error_rms_m"] > 1.0


def test_straight_leg_median_is_none_without_a_straight_row():
    wp = np.array([[0.0, 0.0, 10.0], [30.0, 0.0, 10.0]])  # a leg shorter than the rule
    x = np.linspace(0.0, 29.0, 200)
    pos = np.column_stack([x, np.full_like(x, 0.5), np.full_like(x, 10.0)])
    m = compute_metrics(table(pos), wp)
    assert m["straight_leg_rows"] == 0 and m["straight_leg_median_error_m"] is None


def test_binned_median_is_the_lower_median_bin_by_hand():
    from auvpf.evaluation.signals import STRAIGHT_BIN_M, STRAIGHT_BINS, binned_median

    counts = np.zeros(STRAIGHT_BINS, int)
    assert binned_median(counts) is None
    counts[[3, 10, 400]] = [2, 1, 4]  # 7 rows: sorted bins 3 3 10 400 400 400 400
    assert binned_median(counts) == pytest.approx(400.5 * STRAIGHT_BIN_M)  # the 4th of 7
    counts[400] = 3  # 6 rows: the lower median is the 3rd, bin 10, not the mean of 10 and 400
    assert binned_median(counts) == pytest.approx(10.5 * STRAIGHT_BIN_M)
    counts[:] = 0
    counts[[0, 1999]] = [1, 1]  # two rows: the lower one, never the maximum
    assert binned_median(counts) == pytest.approx(0.5 * STRAIGHT_BIN_M)


def test_straight_leg_median_of_errors_that_differ_by_row():
    # a 300 m leg, 1.5 m/s: after the first 30 s the error steps through 0.1, 0.2, 0.4 m
    # in thirds of the counted rows (plus a 2 m spike of 5 rows): the median is 0.2 m's
    # bin, which neither the mean (≈ 0.24) nor the maximum (2.0) nor the minimum gives
    wp = np.array([[0.0, 0.0, 10.0], [300.0, 0.0, 10.0]])
    t = DT * np.arange(1, 1951)
    x = 1.5 * t
    counted = (t >= 30.0) & (300.0 - x >= 10.0)
    idx = np.flatnonzero(counted)
    y = np.zeros_like(x)
    thirds = np.array_split(idx, 3)
    for part, e in zip(thirds, (0.1012, 0.2012, 0.4012), strict=True):  # off the bin edges
        y[part] = e
    y[idx[:5]] = 2.0
    pos = np.column_stack([x, y, np.full_like(x, 10.0)])
    m = compute_metrics(table(pos), wp)
    assert m["straight_leg_rows"] == counted.sum()
    assert m["straight_leg_median_error_m"] == pytest.approx(0.2025)  # bin [0.200, 0.205)


def test_high_frequency_share_counts_the_nyquist_bin_once_and_a_sine_twice():
    # a Nyquist square wave of amplitude a (mean square a²) and a 0.5 Hz sine of amplitude b
    # (mean square b² / 2): the share above 1 Hz is the square wave's mean square
    n, a, b = 200, 0.5, 1.0
    t = DT * np.arange(n)
    x = a * np.where(np.arange(n) % 2 == 0, 1.0, -1.0) + b * np.sin(2 * np.pi * 0.5 * t)
    assert high_frequency_share(x, DT) == pytest.approx(a**2 / (a**2 + b**2 / 2))  # 1/3
    # an odd length has no Nyquist bin: a 2 Hz sine and a 0.5 Hz one, both counted twice
    t = DT * np.arange(201)
    y = a * np.sin(2 * np.pi * 2.0 * t) + b * np.sin(2 * np.pi * 0.5 * t)
    assert high_frequency_share(y, DT) == pytest.approx(a**2 / (a**2 + b**2), abs=2e-3)
