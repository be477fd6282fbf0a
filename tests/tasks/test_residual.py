"""Residual control (``TaskConfig.residual``): the learned action corrects the LOS + PID's.

The base PID inside the core is the law of :mod:`auvpf.tasks.pid_law`, run in float32 on
the state the sensors report; the reference is :class:`auvpf.control.pid.PidPolicy` (NumPy,
float64) stepping the plain core. A zero correction must be that PID, a non-zero one must
be added before the torque map, and the whole must stay mirror-symmetric.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.control.pid import PidPolicy
from auvpf.tasks import ConfigError, TaskConfig, make_core
from auvpf.tasks.observations import ACTION_MIRROR

WP = np.array([[0.0, 0.0, 20.0], [200.0, 0.0, 20.0], [200.0, 200.0, 40.0]])


@pytest.mark.slow
@pytest.mark.parametrize(("guidance", "gain"), [("los", 0.0), ("ilos", 0.1)])
def test_a_zero_correction_is_the_pid_closed_loop(guidance, gain):
    """300 s of the paper's path: the residual core under a zero action follows the plain
    core driven by PidPolicy. Tolerance 1e-3 m: the two PIDs differ only in float32 against
    float64 arithmetic (5e-5 m was measured)."""
    cfg = TaskConfig(residual=0.3, guidance=guidance, guidance_gain=gain, max_steps=3000)
    core, plain = make_core("paper", cfg), make_core("paper", cfg.replace(residual=0.0))
    s, _ = core.reset(jax.random.key(0))
    p, o = plain.reset(jax.random.key(0))
    pid = PidPolicy.for_core(plain)
    step, step_plain = jax.jit(core.step), jax.jit(plain.step)
    worst = 0.0
    for _ in range(3000):
        a, _ = pid.predict(np.asarray(o))
        p, o, *_ = step_plain(p, a)
        s, *_ = step(s, jnp.zeros(3))
        worst = max(worst, float(jnp.max(jnp.abs(s.eta[:3] - p.eta[:3]))))
    assert worst < 1e-3
    # the run went somewhere: both passed the same waypoints (the paper's first leg is
    # ≈ 127 m long, so 300 s at ≈ 1.5 m/s passes at least one)
    assert int(s.segment) == int(p.segment) >= 1


def test_the_base_is_the_pid_of_the_first_observation():
    """At reset the core holds PidPolicy's first action and its integrators after it."""
    core = make_core("fixed", TaskConfig(residual=0.5), waypoints=WP)
    plain = make_core("fixed", TaskConfig(), waypoints=WP)
    s, _ = core.reset(jax.random.key(3))
    _, o = plain.reset(jax.random.key(3))
    pid = PidPolicy.for_core(plain)
    a, _ = pid.predict(np.asarray(o))
    np.testing.assert_allclose(np.asarray(s.base[1]), a, atol=1e-6)
    integ = [float(np.asarray(x.integral)) for x in (pid.surge, pid.pitch, pid.heading)]
    np.testing.assert_allclose(np.asarray(s.base[0]), integ, atol=1e-6)


def test_the_correction_is_added_before_the_torque_map_and_clipped():
    r = 0.4
    core = make_core("fixed", TaskConfig(residual=r, filter_time_constant=0.0), waypoints=WP)
    s, _ = core.reset(jax.random.key(5))
    a = jnp.array([1.0, -1.0, 0.25])
    s1, *_ = core.step(s, a)
    want = np.clip(np.asarray(s.base[1]) + r * np.asarray(a), -1.0, 1.0)
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    np.testing.assert_allclose(np.asarray(s1.tau), lo + 0.5 * (want + 1.0) * (hi - lo), atol=1e-5)
    # an action beyond [-1, 1] counts as its clip, as without residual control
    s2, *_ = core.step(s, jnp.array([3.0, -7.0, 0.25]))
    np.testing.assert_array_equal(np.asarray(s2.tau), np.asarray(s1.tau))
    # and the base moved on: a new PID action for the new state
    assert not np.allclose(np.asarray(s1.base[1]), np.asarray(s.base[1]))


def test_residual_control_is_mirror_symmetric():
    """Reflecting the state (y, ψ, v, r, τ_r, the heading integrator and the base action's
    τ_r) and the correction's τ_r reflects the next state."""
    cfg = TaskConfig(observation="invariant_tau", residual=0.3)
    core = make_core("fixed", cfg, waypoints=WP)
    s, _ = core.reset(jax.random.key(1))
    s = s._replace(
        eta=jnp.array([50.0, 3.0, 22.0, 0.1, 0.3]),
        nu=jnp.array([1.4, 0.08, -0.02, 0.01, 0.05]),
        tau=jnp.array([4.0, 1.0, -2.0]),
        base=jnp.array([[0.5, 0.2, -0.3], [0.1, 0.2, -0.4], [1.0, 1.0, 1.0]]),
    )
    sign = jnp.asarray(ACTION_MIRROR)
    # the integrators and the base action mirror as the actions do; the gate (row 2) is a
    # factor on the bound, the same on both sides
    base_sign = jnp.stack([sign, sign, jnp.ones(3)])
    flip5 = jnp.array([1.0, -1.0, 1.0, 1.0, -1.0])
    m = s._replace(eta=s.eta * flip5, nu=s.nu * flip5, tau=s.tau * sign, base=s.base * base_sign)
    a = jnp.array([0.3, -0.2, 0.4])
    s1, o1, r1, *_ = core.step(s, a)
    m1, mo1, mr1, *_ = core.step(m, a * sign)
    np.testing.assert_allclose(np.asarray(m1.eta), np.asarray(s1.eta * flip5), atol=1e-5)
    np.testing.assert_allclose(np.asarray(m1.base), np.asarray(s1.base * base_sign), atol=1e-5)
    np.testing.assert_allclose(mo1, np.asarray(core.observation.mirror) * np.asarray(o1),
                               atol=1e-5)  # fmt: skip
    assert float(mr1) == pytest.approx(float(r1), rel=1e-5)


@pytest.mark.parametrize("value", [-0.1, 2.5, True, float("nan")])
def test_a_residual_bound_outside_0_2_is_refused(value):
    with pytest.raises(
        ConfigError, match=r"task config: residual = .* must be (a number )?in \[0, 2\]"
    ):
        TaskConfig(residual=value)


def test_without_residual_control_the_state_has_no_base():
    s, _ = make_core("fixed", TaskConfig(), waypoints=WP).reset(jax.random.key(0))
    assert s.base is None


def test_the_onnx_contract_refuses_a_residual_policy(tmp_path):
    """The exported graph maps the network's action to torques; a residual policy's torques
    need the PID too, so exporting one is refused in one line naming the file."""
    from auvpf.control.policy import PolicyError, load_policy, save_policy
    from auvpf.deploy.onnx_export import deployment_contract

    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(13, 4)), np.zeros(4)), (rng.normal(size=(4, 3)), np.zeros(3))]
    meta = {"algorithm": "td3", "observation": "invariant_tau",
            "task": {"config": {"observation": "invariant_tau", "residual": 0.3}}}  # fmt: skip
    save_policy(tmp_path / "res", layers, meta)
    policy = load_policy(tmp_path / "res.json")
    assert policy.task_overrides["residual"] == 0.3  # evaluated with its own bound
    with pytest.raises(PolicyError, match=r"res\.json.*residual = 0\.3: a residual policy"):
        deployment_contract(policy, {"json": tmp_path / "res.json"})


def test_a_residual_policy_is_refused_by_an_env_without_its_pid():
    """check_compatible (every evaluation) refuses a residual policy on an env whose
    actions are torques, and the other way round."""
    from auvpf.control.policy import load_policy
    from auvpf.evaluation.controllers import check_compatible, controller_task

    policy = load_policy("td3-residual")
    assert controller_task(policy)["residual"] == 0.3
    plain = make_core("fixed", TaskConfig(observation=policy.task_overrides["observation"]),
                      waypoints=WP)  # fmt: skip
    with pytest.raises(ValueError, match=r"controller r: trained with residual = 0\.3"):
        check_compatible("r", policy, plain)
    check_compatible("r", policy, make_core("fixed", plain.config.replace(residual=0.3),
                                            waypoints=WP))  # fmt: skip
    with pytest.raises(ValueError, match=r"trained with residual = 0 .* has residual = 0\.3"):
        check_compatible(
            "t",
            load_policy("td3"),
            make_core("fixed", TaskConfig(observation="invariant_tau", residual=0.3), waypoints=WP),
        )


def test_a_surge_bound_of_its_own_scales_only_the_surge_correction():
    """``residual_surge`` bounds τ_u's correction; τ_q and τ_r keep ``residual``."""
    r, rs = 0.3, 1.0
    cfg = TaskConfig(residual=r, residual_surge=rs, filter_time_constant=0.0)
    core = make_core("fixed", cfg, waypoints=WP)
    s, _ = core.reset(jax.random.key(5))
    a = jnp.array([-0.5, 0.5, -1.0])
    s1, *_ = core.step(s, a)
    base = np.asarray(s.base[1])
    want = np.clip(base + np.array([rs * -0.5, r * 0.5, r * -1.0]), -1.0, 1.0)
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    np.testing.assert_allclose(np.asarray(s1.tau), lo + 0.5 * (want + 1.0) * (hi - lo), atol=1e-5)
    # against the one bound on every channel: τ_q and τ_r agree, τ_u is lower by
    # (rs - r) · 0.5 = 0.35 action units, i.e. 0.35 · 0.5 · 10 N = 1.75 N (not clipped)
    assert -1.0 < want[0] < 1.0
    plain, *_ = make_core("fixed", cfg.replace(residual_surge=None), waypoints=WP).step(s, a)
    np.testing.assert_allclose(np.asarray(s1.tau)[1:], np.asarray(plain.tau)[1:], atol=1e-6)
    drop = (rs - r) * 0.5 * 0.5 * (hi[0] - lo[0])
    assert float(plain.tau[0] - s1.tau[0]) == pytest.approx(drop, abs=1e-4)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"residual": 0.3, "residual_surge": 2.5},
            r"residual_surge = 2\.5 is out of range: must be in \[0, 2\]",
        ),
        (
            {"residual": 0.3, "residual_surge": True},
            r"residual_surge = True must be a number in \[0, 2\]",
        ),
        ({"residual_surge": 1.0}, r"residual_surge = 1\.0 needs residual > 0"),
    ],
)
def test_a_bad_surge_bound_is_refused(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TaskConfig(**kwargs)


def test_a_policy_with_a_surge_bound_needs_an_env_with_it(tmp_path):
    """The surge bound is a controller field: the policy carries it, and an env built
    without it (or with another) is refused in one line naming both."""
    from auvpf.control.policy import load_policy, save_policy
    from auvpf.evaluation.controllers import check_compatible, controller_task

    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(10, 4)), np.zeros(4)), (rng.normal(size=(4, 3)), np.zeros(3))]
    meta = {"algorithm": "td3", "task": {"config": {"residual": 0.3, "residual_surge": 1.0}}}
    save_policy(tmp_path / "rs", layers, meta)
    policy = load_policy(tmp_path / "rs.json")
    assert controller_task(policy)["residual_surge"] == 1.0
    cfg = TaskConfig(residual=0.3)
    with pytest.raises(ValueError, match=r"residual_surge = 1 .* has residual = 0\.3 "):
        check_compatible("rs", policy, make_core("fixed", cfg, waypoints=WP))
    check_compatible("rs", policy, make_core("fixed", cfg.replace(residual_surge=1.0),
                                             waypoints=WP))  # fmt: skip


def _gated_state(core, x, psi):
    """A reset of ``core`` moved to (x, 0, 20) on WP's first leg with heading ``psi``, at
    rest in pitch, its residual base (and gate) recomputed there."""
    s, _ = core.reset(jax.random.key(2))
    s = s._replace(
        eta=jnp.array([x, 0.0, 20.0, 0.0, psi], jnp.float32),
        nu=jnp.array([1.5, 0.0, 0.0, 0.0, 0.0], jnp.float32),
        segment=jnp.asarray(0, s.segment.dtype),
    )
    return core._start(s)[0]


def test_the_straight_leg_gate_scales_the_bound_by_the_turn_demand():
    """γ + (1 - γ) ρ by hand on WP's first leg (along x at 20 m; a 90° turn at x = 200):
    mid-leg on the line, the LOS aims along it (ψ_d = 0, θ_d = 0), so ρ = |ψ| / χ_0; 5 m
    before the corner ρ_end = (1 - 5 / D) min(1, (π/2) / χ_0); the applied action is the
    base's plus bound × gate × action, clipped."""
    r, gamma, chi0, d = 0.8, 0.25, 0.5, 20.0
    cfg = TaskConfig(residual=r, residual_gate=gamma, turn_angle=chi0, turn_preview=d,
                     filter_time_constant=0.0)  # fmt: skip
    core = make_core("fixed", cfg, waypoints=WP)
    mid = _gated_state(core, 100.0, 0.2)
    want_mid = gamma + (1 - gamma) * (0.2 / chi0)  # 0.55
    np.testing.assert_allclose(np.asarray(mid.base[2]), [want_mid] * 3, rtol=1e-5)
    corner = _gated_state(core, 195.0, 0.0)
    want_corner = gamma + (1 - gamma) * (1 - 5.0 / d) * 1.0  # 0.8125
    np.testing.assert_allclose(np.asarray(corner.base[2]), [want_corner] * 3, rtol=1e-5)
    a = jnp.array([0.5, -1.0, 0.75])
    s1, *_ = core.step(mid, a)
    want = np.clip(np.asarray(mid.base[1]) + r * want_mid * np.asarray(a), -1.0, 1.0)
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    np.testing.assert_allclose(np.asarray(s1.tau), lo + 0.5 * (want + 1.0) * (hi - lo), atol=1e-5)


def test_a_closed_gate_leaves_the_pid_alone_on_the_line():
    """γ = 0 on the line, heading along it, far from a corner: ρ = 0, so any correction
    is multiplied by 0 and the torques are the base PID's to the bit; without the gate
    the same correction moves them."""
    cfg = TaskConfig(residual=1.0, residual_gate=0.0, turn_preview=20.0, filter_time_constant=0.0)
    core = make_core("fixed", cfg, waypoints=WP)
    s = _gated_state(core, 100.0, 0.0)
    assert np.asarray(s.base[2]).tolist() == [0.0, 0.0, 0.0]
    big, zero = core.step(s, jnp.array([1.0, -1.0, 1.0]))[0], core.step(s, jnp.zeros(3))[0]
    np.testing.assert_array_equal(np.asarray(big.tau), np.asarray(zero.tau))
    open_core = make_core("fixed", cfg.replace(residual_gate=None, turn_preview=0.0), waypoints=WP)
    s_open = _gated_state(open_core, 100.0, 0.0)
    assert np.asarray(s_open.base[2]).tolist() == [1.0, 1.0, 1.0]
    moved = open_core.step(s_open, jnp.array([1.0, -1.0, 1.0]))[0]
    assert not np.allclose(np.asarray(moved.tau), np.asarray(zero.tau))


def test_the_gate_needs_a_residual():
    with pytest.raises(ConfigError, match=r"residual_gate = 0\.5 needs residual > 0"):
        TaskConfig(residual_gate=0.5)
    with pytest.raises(ConfigError, match=r"residual_gate"):
        TaskConfig(residual=0.5, residual_gate=1.5)
