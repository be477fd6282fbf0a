"""The PID law of ``auvpf.tasks.pid_law`` against values worked by hand: the tuned gains of
docs/evaluation.md, the anti-windup rule at and around saturation, the integrator's bound,
the torque-to-action map and the three loops with their feed-forward."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks.pid_law import PidGains, loop_step, pid_params, pid_step, torque_action

DOCS = Path(__file__).resolve().parents[2] / "docs" / "evaluation.md"


def test_the_default_gains_are_the_tuned_table_of_the_docs():
    text = DOCS.read_text(encoding="utf-8")
    rows = {}
    for loop in ("surge u", "pitch θ", "heading ψ"):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| {loop} |"))
        cells = [c.strip() for c in line.strip("|").split("|")[1:]]
        rows[loop.split()[0]] = [float(re.match(r"[0-9.]+", c).group()) if c != "–" else None
                                 for c in cells]  # fmt: skip
    g = PidGains()
    assert rows["surge"] == [g.surge_ff, g.surge_kp, g.surge_ki, None]
    assert rows["pitch"] == [None, g.pitch_kp, g.pitch_ki, g.pitch_kd]
    assert rows["heading"] == [None, g.heading_kp, g.heading_ki, g.heading_kd]


def test_the_parameter_vector_is_kp_ki_kd_ff_with_no_surge_kd():
    g = PidGains(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
    # in field order: surge ff kp ki, pitch kp ki kd, heading kp ki kd
    assert pid_params(g) == (2.0, 4.0, 7.0, 3.0, 5.0, 8.0, 0.0, 6.0, 9.0, 1.0)


def test_gains_are_zero_or_positive_finite_numbers():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PidGains().pitch_kp = 1.0  # type: ignore[misc]
    assert PidGains(surge_ki=0.0, heading_ki=0.5).surge_ki == 0.0  # 0 (and under 1) allowed
    for bad in (-1e-9, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="pitch_kd = "):
            PidGains(pitch_kd=bad)


def test_gains_from_a_mapping_name_the_source_and_the_key():
    assert PidGains.from_dict({"pitch_kp": 2}).pitch_kp == 2.0
    with pytest.raises(ValueError, match=r"g\.json: unknown PID gain 'pitch_k'"):
        PidGains.from_dict({"pitch_k": 1.0}, "g.json")
    with pytest.raises(ValueError, match=r"unknown PID gain 'a_gain'"):  # the first, sorted
        PidGains.from_dict({"z_gain": 1.0, "a_gain": 1.0, "m_gain": 1.0}, "g.json")
    for value in ("fast", None):  # a ValueError and a TypeError of float(), both one line
        with pytest.raises(ValueError, match=r"^g\.json: "):
            PidGains.from_dict({"pitch_kp": value}, "g.json")
    with pytest.raises(ValueError, match=r"g\.json: PID gains must be a mapping, got list"):
        PidGains.from_dict([1.0], "g.json")  # type: ignore[arg-type]


def _loop(kp, ki, kd, e, rate, bias, integral, lo=-10.0, hi=10.0, dt=0.5):
    """One loop in NumPy (the law takes its array module; every value here is exact)."""
    a = [np.float32(v) for v in (kp, ki, kd, e, rate, bias, integral, lo, hi)]
    out, i = loop_step(*a[:7], a[7], a[8], dt, np)
    return float(out), float(i)


def test_an_unsaturated_loop_is_kp_e_plus_ki_i_minus_kd_rate_plus_bias():
    # base = 2·1.5 - 0.5·2 + 0.25 = 2.25; I = 1 + 1.5·0.5 = 1.75; out = 2.25 + 3·1.75 = 7.5
    assert _loop(2.0, 3.0, 0.5, 1.5, 2.0, 0.25, 1.0) == pytest.approx((7.5, 1.75))
    # a negative error integrates down the same way: I = 1 - 0.5 = 0.5, out = -2 + 1.5
    assert _loop(2.0, 3.0, 0.0, -1.0, 0.0, 0.0, 1.0) == pytest.approx((-0.5, 0.5))


def test_the_integrator_freezes_only_while_saturated_and_pushed_further_in():
    # raw = 4 + 1·2 = 6 >= hi = 5 and e > 0: frozen at 2; the output clipped at 5
    assert _loop(4.0, 1.0, 0.0, 1.0, 0.0, 0.0, 2.0, -5.0, 5.0, 1.0) == pytest.approx((5.0, 2.0))
    # exactly at the limit (raw = 2·2 + 1·1 = 5 = hi), e > 0: frozen too
    assert _loop(2.0, 1.0, 0.0, 2.0, 0.0, 0.0, 1.0, -5.0, 5.0, 1.0) == pytest.approx((5.0, 1.0))
    # saturated high but e < 0 (base = -1 - 8 + 14 = 5, raw = 5 + 2 = 7): the integrator
    # unwinds by e dt to 1, and the output base + ki I = 6 is clipped at 5
    assert _loop(1.0, 1.0, 4.0, -1.0, 2.0, 14.0, 2.0, -5.0, 5.0, 1.0) == pytest.approx((5.0, 1.0))
    # the same below: raw = -4 - 2 = -6 <= lo and e < 0: frozen; e > 0: integrates
    assert _loop(4.0, 1.0, 0.0, -1.0, 0.0, 0.0, -2.0, -5.0, 5.0, 1.0) == pytest.approx((-5.0, -2.0))
    assert _loop(4.0, 1.0, 0.0, -1.25, 0.0, 0.0, -1.0, -5.0, 5.0, 1.0) == pytest.approx(
        (-5.0, -1.0)
    )  # raw = -5 - 1 = -6 <= lo, e < 0: frozen
    assert _loop(0.0, 1.0, 1.0, 1.0, 8.0, 0.0, -2.0, -5.0, 5.0, 1.0) == pytest.approx(
        (-5.0, -1.0)
    )  # raw = -8 - 2 = -10 <= lo but e > 0: I = -2 + 1 = -1, out = clip(-9) = -5
    # exactly at the lower limit (raw = -4 - 1 = -5 = lo), e < 0: frozen
    assert _loop(2.0, 1.0, 0.0, -2.0, 0.0, 0.0, -1.0, -5.0, 5.0, 1.0) == pytest.approx((-5.0, -1.0))
    # errors under 1 in size decide by their sign: saturated high (raw = 6 + 1 = 7) with
    # e = -0.5 integrates (I = 0.5); saturated low (raw = -7) with e = 0.5 too (I = -0.5)
    assert _loop(0.0, 1.0, 0.0, -0.5, 0.0, 6.0, 1.0, -5.0, 5.0, 1.0) == pytest.approx((5.0, 0.5))
    assert _loop(0.0, 1.0, 0.0, 0.5, 0.0, -6.0, -1.0, -5.0, 5.0, 1.0) == pytest.approx((-5.0, -0.5))
    # the decision reads base + ki I (not base alone): base = 4 < hi, raw = 4 + 1·2 >= 5
    assert _loop(4.0, 1.0, 0.0, 1.0, 0.0, 0.0, 2.0, -5.0, 5.0, 1.0)[1] == pytest.approx(2.0)


def test_the_integral_action_stays_within_the_output_range_and_ki_zero_keeps_no_state():
    # base = -0.5·200 = -100 <= lo, e > 0: I = 9.5 + 1 = 10.5, bounded by (hi - lo) / ki = 10
    out, i = _loop(0.0, 2.0, 0.5, 1.0, 200.0, 0.0, 9.5, -10.0, 10.0, 1.0)
    assert (out, i) == pytest.approx((-10.0, 10.0))
    # the bound is (hi - lo) / ki on both sides: lo = -2, hi = 6, ki = 4: |I| <= 2; raw =
    # 10 - 6 = 4 is inside: I = -1.5 - 3 = -4.5 is bounded to -2, out = 10 - 8 = 2
    assert _loop(0.0, 4.0, 0.0, -3.0, 0.0, 10.0, -1.5, -2.0, 6.0, 1.0) == pytest.approx((2.0, -2.0))
    # a gain under 1: ki = 0.5, lo = -1, hi = 1: |I| <= 4; raw = -2 + 1.75 is inside and
    # e > 0: I = 3.5 + 1 = 4.5 is bounded to 4, out = -2 + 0.5·4 = 0
    assert _loop(0.0, 0.5, 0.0, 1.0, 0.0, -2.0, 3.5, -1.0, 1.0, 1.0) == pytest.approx((0.0, 4.0))
    # ki = 0: the integrator stays 0 whatever it was given and whatever the error
    assert _loop(2.0, 0.0, 0.0, 1.5, 0.0, 0.0, 3.0) == pytest.approx((3.0, 0.0))


def test_torques_map_affinely_onto_the_action_box():
    lo, hi = np.array([-2.0, -5.0, 0.0]), np.array([6.0, 5.0, 4.0])
    tau = np.array([4.0, -5.0, 1.0])
    # 2 (τ - lo) / (hi - lo) - 1: 2·6/8 - 1, 2·0/10 - 1, 2·1/4 - 1
    np.testing.assert_allclose(torque_action(tau, lo, hi, np), [0.5, -1.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(torque_action(hi, lo, hi, np), [1.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(torque_action(hi + 3.0, lo, hi, np), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(torque_action(lo - 3.0, lo, hi, np), [-1.0, -1.0, -1.0])


def test_the_three_loops_by_hand():
    g = PidGains(surge_ff=2.0, surge_kp=3.0, surge_ki=0.5, pitch_kp=4.0, pitch_ki=0.25,
                 pitch_kd=1.5, heading_kp=6.0, heading_ki=0.125, heading_kd=2.5)  # fmt: skip
    params = jnp.asarray(pid_params(g), jnp.float32)
    lo, hi = jnp.array([-10.0, -5.0, -5.0]), jnp.array([10.0, 5.0, 5.0])
    integral = jnp.array([0.5, -1.0, 2.0])
    u, q, r, theta_e, psi_e, u_e = 1.25, 0.5, -0.25, 0.25, -0.5, 0.25
    dt = 0.5
    step = jax.jit(lambda *a: pid_step(*a, lo, hi, dt))  # one compilation, not one per op
    act, new = step(params, u, q, r, theta_e, psi_e, u_e, integral)
    # u_d = u + u_e = 1.5: feed-forward 2·1.5·|1.5| = 4.5; surge: 3·0.25 + 0.5·(0.5 + 0.125)
    # + 4.5 = 5.5625; pitch: 4·0.25 - 1.5·0.5 + 0.25·(-1 + 0.125) = 0.03125; heading:
    # 6·(-0.5) + 2.5·0.25 + 0.125·(2 - 0.25) = -2.15625
    i_want = [0.625, -0.875, 1.75]
    tau = np.array([3 * 0.25 + 0.5 * 0.625 + 4.5, 1.0 - 0.75 + 0.25 * -0.875,
                    -3.0 + 0.625 + 0.125 * 1.75])  # fmt: skip
    np.testing.assert_allclose(new, i_want, rtol=1e-6)
    want = 2 * (tau - np.asarray(lo)) / 20.0 * [1, 2, 2] - 1
    np.testing.assert_allclose(act, want, rtol=1e-6, atol=1e-6)  # float32
    # a reverse desired speed: u_d = -1.5 gives the feed-forward -4.5 (u_d |u_d|, not u_d²)
    act2, _ = step(params, -1.75, q, r, theta_e, psi_e, u_e, integral)
    surge2 = 3 * 0.25 + 0.5 * 0.625 - 4.5
    assert float(act2[0]) == pytest.approx(2 * (surge2 + 10.0) / 20.0 - 1, rel=1e-6)
