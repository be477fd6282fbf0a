"""The PID baseline: saturation, anti-windup, the action mapping and the gains file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvpf.control.pid import DEFAULT_OBS_MAX, Pid, PidGains, PidPolicy, load_pid


def obs_of(**values: float) -> np.ndarray:
    """A normalised observation from physical values (u, q, r, theta_e, psi_e, u_e ...)."""
    names = ("u", "v", "w", "q", "r", "theta", "psi", "theta_e", "psi_e", "u_e")
    raw = np.array([values.get(n, 0.0) for n in names])
    return raw / np.asarray(DEFAULT_OBS_MAX)


def test_pid_output_is_clipped_to_its_limits():
    pid = Pid(kp=2.0, ki=0.5, kd=1.0, lo=-5.0, hi=5.0, dt=0.1)
    assert pid(100.0) == 5.0
    assert pid(-100.0) == -5.0
    pid.reset()
    assert pid(1.0, rate=0.5) == pytest.approx(2.0 * 1.0 - 1.0 * 0.5 + 0.5 * 0.1)


def test_anti_windup_freezes_the_integrator_while_saturated():
    pid = Pid(kp=1.0, ki=1.0, kd=0.0, lo=-1.0, hi=1.0, dt=0.1)
    for _ in range(100):  # 10 s of an error that saturates the output
        assert pid(5.0) == 1.0
    assert float(pid.integral) == 0.0
    # when the error reverses the output leaves saturation at once: -0.5 + 1.0 * (-0.05)
    assert pid(-0.5) == pytest.approx(-0.55)
    # a plain integrator would have stored 50 and stayed at +1 for ~100 more steps


def test_integral_action_removes_a_constant_disturbance():
    # plant x' = u - 0.4 (a constant disturbance), PI drives x to the reference 1
    pid = Pid(kp=2.0, ki=1.0, kd=0.0, lo=-5.0, hi=5.0, dt=0.1)
    x = 0.0
    for _ in range(600):
        x += 0.1 * (float(pid(1.0 - x)) - 0.4)
    assert x == pytest.approx(1.0, abs=1e-4)
    assert float(pid.integral) * 1.0 == pytest.approx(0.4, abs=1e-3)


def test_policy_actions_stay_in_the_box_and_saturate_at_the_limits():
    pid = PidPolicy()
    a, state = pid.predict(obs_of(u=0.0, u_e=2.5, theta_e=-1.0, psi_e=2.0))
    assert state is None
    assert a.dtype == np.float32 and a.shape == (3,)
    assert a.tolist() == [1.0, -1.0, 1.0]  # full thrust, full nose-down, full starboard
    pid.reset()
    a, _ = pid.predict(obs_of())  # at rest with u_d = 0: no thrust, no torque
    assert a.tolist() == [-1.0, 0.0, 0.0]
    rng = np.random.default_rng(0)
    for o in rng.normal(0.0, 2.0, size=(200, 10)):
        a, _ = pid.predict(o)
        assert np.all(np.abs(a) <= 1.0)


def test_policy_torques_follow_the_control_laws():
    g = PidGains(surge_ff=1.5, surge_kp=4.0, surge_ki=0.0, pitch_kp=3.0, pitch_ki=0.0,
                 pitch_kd=2.0, heading_kp=2.0, heading_ki=0.0, heading_kd=1.0)  # fmt: skip
    pid = PidPolicy(g)
    tau = pid.torques(obs_of(u=0.8, u_e=0.2, theta_e=0.1, q=0.05, psi_e=-0.3, r=0.1))
    assert tau == pytest.approx([1.5 * 1.0 + 4.0 * 0.2, 3.0 * 0.1 - 2.0 * 0.05,
                                 2.0 * -0.3 - 1.0 * 0.1])  # fmt: skip


def test_reset_and_episode_start_clear_the_integrators():
    pid = PidPolicy(PidGains(pitch_ki=1.0))
    o = obs_of(theta_e=0.05)
    first, _ = pid.predict(o)
    for _ in range(20):
        later, _ = pid.predict(o)
    assert later[1] > first[1]
    again, _ = pid.predict(o, episode_start=np.array([True]))
    assert again[1] == pytest.approx(first[1])


def test_batched_gains_match_separate_controllers():
    g1, g2 = PidGains(), PidGains(heading_kp=1.0, pitch_ki=0.5, surge_kp=3.0)
    batch = PidPolicy([g1, g2])
    single = [PidPolicy(g1), PidPolicy(g2)]
    rng = np.random.default_rng(1)
    for o in rng.normal(0.0, 0.3, size=(30, 2, 10)):
        a_b, _ = batch.predict(o)
        for j in range(2):
            assert a_b[j] == pytest.approx(single[j].predict(o[j])[0], abs=1e-6)


def test_gains_file_round_trip_and_errors(tmp_path):
    f = tmp_path / "gains.json"
    f.write_text(json.dumps({"gains": {"heading_kp": 3.5}, "cost": 1.0}))
    assert load_pid(f).gains == PidGains(heading_kp=3.5)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"heading_kq": 1.0}))
    with pytest.raises(ValueError, match="unknown PID gain 'heading_kq'"):
        load_pid(bad)
    with pytest.raises(FileNotFoundError):
        load_pid(tmp_path / "missing.json")
    with pytest.raises(ValueError, match=r"^PID gains: pitch_kp = nan is out of range: must be in "
                       r"\[0, 10000\] N m/rad$"):  # fmt: skip
        PidGains(pitch_kp=math.nan)
    with pytest.raises(ValueError, match="length 10"):
        PidPolicy().predict(np.zeros(9))


# ------------------------------------------------- the PID and the env it drives
def _core(**task):
    from auvpf.tasks import make_core
    from auvpf.tasks.config import from_mapping

    return make_core("path", from_mapping(task))


def test_a_pid_with_other_scaling_limits_or_step_is_refused_naming_what_differs():
    from auvpf.evaluation.comparison import check_compatible

    core = _core()
    check_compatible("pid", PidPolicy(), core)  # the defaults are the env's
    other_core = _core(obs_max={"u": 2.0})
    with pytest.raises(
        ValueError, match=r"controller pid: the PID has obs_max\.u = 2\.5, the env 2"
    ):
        check_compatible("pid", PidPolicy(), other_core)
    with pytest.raises(ValueError, match=r"tau_max = \[8\.0, 5\.0, 5\.0\]"):
        check_compatible("pid", PidPolicy(tau_max=(8.0, 5.0, 5.0)), core)
    with pytest.raises(ValueError, match=r"dt = 0\.05 s, the env with 0\.1 s"):
        check_compatible("pid", PidPolicy(dt=0.05), core)
    with pytest.raises(ValueError, match="observation 'invariant'"):
        check_compatible("pid", PidPolicy(), _core(observation="invariant"))


def test_the_pid_built_for_a_core_takes_its_scaling_and_acts_on_physical_values():
    core = _core(obs_max={"u": 2.0, "psi_e": 2.0})
    pid = PidPolicy.for_core(core)
    assert pid.mismatch(core) is None
    assert pid.obs_max[0] == 2.0 and pid.obs_max[8] == 2.0 and pid.obs_max[7] == math.pi
    # the same physical state, normalised by each env's own maxima, gives the same torques
    raw = np.array([1.2, 0.0, 0.0, 0.01, -0.02, 0.0, 0.3, 0.05, -0.4, 0.3])
    default = PidPolicy()
    t_default = default.torques(raw / np.asarray(DEFAULT_OBS_MAX))
    t_core = pid.torques(raw / pid.obs_max)
    np.testing.assert_allclose(t_core, t_default, rtol=1e-12)
    with pytest.raises(ValueError, match="the PID reads the paper's observation"):
        PidPolicy.for_core(_core(observation="invariant_tau"))


def test_pid_ilos_and_pid_alos_carry_their_guidance_into_the_evaluation():
    from auvpf.control.pid import PID_GUIDANCE, load_pid
    from auvpf.evaluation.comparison import (
        controller_task,
        parse_named_policy,
        resolve_policy,
    )
    from auvpf.tasks import TaskConfig, make_core

    assert controller_task(resolve_policy("pid")) == {}
    for name, (law, gain) in PID_GUIDANCE.items():
        pid = resolve_policy(name)
        assert controller_task(pid) == {"guidance": law, "guidance_gain": gain}
        assert parse_named_policy(name) == (name, name)
        # the same gains as the plain PID: only the guidance differs
        assert pid.gains == load_pid().gains
    # a PID rebuilt for a core keeps that core's guidance
    core = make_core("path", TaskConfig(guidance="alos", guidance_gain=0.05))
    assert controller_task(PidPolicy.for_core(core)) == {"guidance": "alos", "guidance_gain": 0.05}
    # and every other PID task field it sets, the θ_d limit included
    task = {"guidance": "ilos", "guidance_gain": 0.1, "theta_d_max": 0.4, "turn_speed": 0.5,
            "turn_angle": 0.8, "turn_preview": 15.0, "waypoint_switching": "passing"}  # fmt: skip
    from auvpf.control.pid import PID_TASK_FIELDS

    assert sorted(task) == sorted(PID_TASK_FIELDS)
    core = make_core("path", TaskConfig(**task))
    assert controller_task(PidPolicy.for_core(core)) == task
    assert controller_task(PidPolicy.for_core(make_core("path", TaskConfig()))) == {}


@pytest.mark.slow
def test_integral_guidance_removes_the_pids_steady_offset_in_a_cross_current(tmp_path):
    # a four-waypoint path in a 0.28 m/s cross current: with plain LOS the PID crabs
    # with a steady offset on the straight legs; ILOS and ALOS drive it to (near) zero
    from auvpf.evaluation.comparison import resolve_policy
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario

    path = tmp_path / "legs.csv"
    path.write_text("x,y,z\n0,0,20\n200,0,20\n300,150,40\n100,300,30\n")
    sc = make_scenario(path, current=(0.2, 0.2, 0.0), max_time_s=800.0)
    names = ("pid", "pid-ilos", "pid-alos")
    lanes = run_policies(sc, [resolve_policy(n) for n in names])
    m = {n: ls[0].metrics for n, ls in zip(names, lanes, strict=True)}
    assert all(v["completed"] for v in m.values())
    assert m["pid"]["straight_leg_median_error_m"] > 0.3
    assert m["pid-ilos"]["straight_leg_median_error_m"] < 0.1
    assert m["pid-alos"]["straight_leg_median_error_m"] < 0.1


def test_the_pids_constants_are_the_paper_variants_declaration():
    """pid.py writes out the paper observation's names and default divisors (it imports no
    JAX); they are the registry's: the names it registers and the divisors it declares."""
    import subprocess
    import sys

    from auvpf.control.pid import DEFAULT_OBS_MAX, PID_OBS_NAMES
    from auvpf.tasks.config import ObservationScale
    from auvpf.tasks.observations import get_observation, obs_divisors

    paper = get_observation("paper")
    assert PID_OBS_NAMES == paper.names
    assert DEFAULT_OBS_MAX == obs_divisors(paper, ObservationScale(), None)
    code = "import sys, auvpf.control.policy, auvpf.control.pid; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
