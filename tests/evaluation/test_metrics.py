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


def _quiet(fn, *args):
    """``fn(*args)`` with every warning an error (a guard must answer without numpy's
    "mean of empty slice")."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*args)


@pytest.mark.parametrize("fn", [chattering_index, high_frequency_share, caps_smoothness])
def test_torque_metrics_of_one_row_are_nan_and_of_two_rows_are_hand_computed(fn):
    # one row has no change and no spectrum: NaN, quietly (no numpy warning)
    assert math.isnan(_quiet(fn, np.array([0.3]), DT))
    assert math.isnan(_quiet(fn, np.zeros((1, 2)), DT))
    # two rows 0.7, -0.1: one change of 0.8 in 0.1 s; about the mean, ±0.4 at the
    # Nyquist frequency 5 Hz only (all the power above 1 Hz); CAPS: M = 0.4 at
    # f = 5 Hz over n = 2 bins: Sm = 2 / (2 · 10) · 0.4 · 5 = 0.2
    want = {chattering_index: 8.0, high_frequency_share: 1.0, caps_smoothness: 0.2}[fn]
    assert _quiet(fn, np.array([0.7, -0.1]), DT) == pytest.approx(want, rel=1e-12)


def test_odd_length_spectra_count_their_last_bin_twice():
    # five samples, dt = 1 s: bins at 0, 0.2 and 0.4 Hz, the last an interior one (±f)
    n = np.arange(5)
    low, high = np.cos(2 * np.pi * n / 5), np.cos(2 * np.pi * 2 * n / 5)
    # equal amplitudes on both bins: half of the power above 0.3 Hz
    assert high_frequency_share(low + high, 1.0, 0.3) == pytest.approx(0.5, rel=1e-12)
    # a cosine of amplitude 1 on the last bin: M = 1 at 0.4 Hz, n = 3 bins:
    # Sm = 2 / (3 · 1) · 1 · 0.4
    assert caps_smoothness(high, 1.0) == pytest.approx(0.8 / 3, rel=1e-12)


def test_high_frequency_share_counts_only_strictly_above_the_cutoff():
    # 20 s at 0.1 s: 1 Hz is exactly bin 20; its power is not above a 1 Hz cutoff
    t = DT * np.arange(200)
    assert np.fft.rfftfreq(200, DT)[20] == 1.0
    x = 0.6 * np.sin(2 * np.pi * 1.0 * t) + 0.2 * np.sin(2 * np.pi * 2.0 * t)
    assert high_frequency_share(x, DT) == pytest.approx(0.2**2 / (0.6**2 + 0.2**2))
    assert high_frequency_share(x, DT, 0.5) == pytest.approx(1.0)


def test_spectral_metrics_read_tau_q_and_tau_r_with_the_1_hz_default_cutoff():
    # 200 rows at 0.1 s (bins every 0.05 Hz); normalised torques (limits 10, 5, 5):
    # tau_u a Nyquist square wave of 0.9 (left out of the chattering measures),
    # tau_q a 0.5 Hz sine of 0.6 (bin 10), tau_r a 1.5 Hz sine of 0.3 (bin 30)
    n = 200
    t = DT * np.arange(1, n + 1)
    wp = np.array([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    tau_u = 10.0 * 0.9 * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    tau_q = 5.0 * 0.6 * np.sin(2 * np.pi * 0.5 * t)
    tau_r = 5.0 * 0.3 * np.sin(2 * np.pi * 1.5 * t)
    m = compute_metrics(table(pos, tau_u=tau_u, tau_q=tau_q, tau_r=tau_r), wp)
    # mean squares 0.6² / 2 and 0.3² / 2: only tau_r's lies above 1 Hz
    assert m["high_freq_power_share"] == pytest.approx(0.3**2 / (0.6**2 + 0.3**2))
    # Sm of a sine of amplitude A on bin k: 2 A k / (N n) with n = N / 2 + 1 bins; the mean
    # of the two channels
    bins = n // 2 + 1
    want = 0.5 * (2 * 0.6 * 10 / (n * bins) + 2 * 0.3 * 30 / (n * bins))
    assert m["caps_smoothness"] == pytest.approx(want, rel=1e-9)


def test_a_two_row_run_is_evaluated_and_its_duration_is_the_last_time():
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.array([[0.0, 1.0, 0.0], [1.5, 1.0, 0.0]])
    m = compute_metrics(table(pos, tau_q=np.array([3.5, -0.5])), wp)
    assert m["steps"] == 2 and m["duration_s"] == pytest.approx(0.2)
    assert m["path_error_rms_m"] == pytest.approx(1.0)
    # tau_q / 5 N m: 0.7, -0.1 (the two-row values above); tau_r = 0
    assert m["chattering_tau_q"] == pytest.approx(8.0)
    assert m["chattering_index"] == pytest.approx(4.0)
    # the times of a longer run: its last one, not the second or the one before the last
    x = np.arange(7, dtype=float)
    m = compute_metrics(table(np.column_stack([x, np.zeros(7), np.zeros(7)])), wp)
    assert m["duration_s"] == pytest.approx(0.7) and m["steps"] == 7


def test_straight_leg_bins_are_5_mm_wide_and_the_last_one_holds_the_rest():
    from auvpf.evaluation.signals import STRAIGHT_BINS, straight_leg_bins

    d = np.array([0.0, 0.0049, 0.005, 0.0123, 9.9951, 9.996, 50.0, np.inf, np.nan])
    # a NaN error (a run that blew up) counts as the largest
    assert straight_leg_bins(d).tolist() == [0, 0, 1, 2, 1999, 1999, 1999, 1999, 1999]
    assert STRAIGHT_BINS == 2000


def test_straight_leg_rows_restart_the_30_s_at_each_switch_by_hand():
    from auvpf.evaluation.signals import straight_leg_rows

    # rows every 10 s; the segment switches at 50 s; 100 m segments
    time = 10.0 * np.arange(11)  # 0 .. 100 s
    segment = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    along = np.array([0, 15, 30, 45, 90, 0, 15, 30, 45, 90, 95], dtype=float)
    length = np.full(11, 100.0)
    # counted: 30 s or more since the start (t = 30, 40; at 40 s exactly 10 m before the
    # end) or since the switch (t = 80, 90: exactly 30 s and 10 m; not 100: 5 m before
    # the end); never the rows 0 to 29 s after the switch
    want = [False, False, False, True, True, False, False, False, True, True, False]
    assert straight_leg_rows(time, segment, along, length).tolist() == want


def test_track_errors_of_the_second_leg_are_measured_on_that_leg():
    from auvpf.evaluation.metrics import path_errors

    # north 100 m, then east 100 m, at 10 m depth; R_T = 5 m
    wp = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [100.0, 100.0, 10.0]])
    pos = np.array([[50.0, 2.0, 13.0], [98.0, 1.0, 10.0], [97.0, 60.0, 8.0]])
    e = path_errors(pos, wp, 5.0)
    # row 0: leg 1, 50 m along, 2 m to starboard (east), 3 m deeper; row 1 within R_T of
    # WP1 is on leg 2 (heading east: starboard is south), 1 m along, 2 m south; row 2: 60 m
    # along, 3 m south, 2 m shallower
    assert e["segment"].tolist() == [0, 1, 1] and e["reached_step"] is None
    assert e["length"].tolist() == [100.0, 100.0, 100.0]
    assert e["along"] == pytest.approx([50.0, 1.0, 60.0])
    assert e["cross"] == pytest.approx([2.0, 2.0, 3.0])
    assert e["vertical"] == pytest.approx([3.0, 0.0, -2.0])
    assert e["distance"] == pytest.approx([math.sqrt(13.0), 1.0, math.sqrt(13.0)], rel=1e-6)


def test_converged_metrics_start_at_the_first_row_within_2_m_inclusive():
    wp = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0]])
    # 10, 5, exactly 2, 1.5, then 0.5 m off the path
    y = np.array([10.0, 5.0, 2.0, 1.5] + [0.5] * 46)
    pos = np.column_stack([np.arange(50.0), y, np.zeros(50)])
    m = compute_metrics(table(pos), wp)
    assert m["converge_time_s"] == pytest.approx(0.3)  # row 2, time 0.3 s
    assert m["path_error_max_converged_m"] == pytest.approx(2.0)
    # a radius of 1 m starts at row 4
    m = compute_metrics(table(pos), wp, converge_radius=1.0)
    assert m["converge_time_s"] == pytest.approx(0.5)
    assert m["path_error_max_converged_m"] == pytest.approx(0.5)


def test_distance_travelled_is_the_length_of_the_polyline_of_positions():
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 12.0]])
    assert compute_metrics(table(pos), wp)["distance_travelled_m"] == pytest.approx(17.0)


def test_the_options_of_compute_metrics_are_keyword_only():
    # a positional 5.0 is refused, never taken for the switch radius
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(3.0), np.zeros(3), np.zeros(3)])
    with pytest.raises(TypeError):
        compute_metrics(table(pos), wp, 5.0)


def test_a_run_whose_positions_turn_nan_reports_no_converged_rms():
    # converged at row 0, then the state blows up (NaN positions): no NaN RMS is reported
    wp = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    pos = np.column_stack([np.arange(5.0), np.full(5, 0.5), np.zeros(5)])
    pos[3:] = np.nan
    m = compute_metrics(table(pos), wp)
    assert m["converge_time_s"] == pytest.approx(0.1)
    assert m["path_error_rms_converged_m"] is None
