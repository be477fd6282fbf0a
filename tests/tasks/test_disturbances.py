"""Disturbance models: each test can fail if its model is wrong."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import TaskConfig, from_mapping, make_core
from auvpf.tasks.config import ConfigError
from auvpf.tasks.core import FAILURE_FLOOR, FAILURE_REASONS, FAILURE_SURFACED
from auvpf.tasks.disturbances import (
    ActuatorModel,
    DisturbanceConfig,
    DisturbanceLevels,
    GaussMarkovCurrent,
    ModelMismatch,
    SensorNoise,
    gauss_markov_step,
)
from auvpf.vehicle import load_vehicle
from auvpf.vehicle.dynamics import nu_dot

WP = [[0.0, 0.0, 30.0], [400.0, 0.0, 30.0], [800.0, 100.0, 40.0]]
REMUS = load_vehicle("remus100")


def _rollout(core, key, actions):
    """(eta, nu, obs, info) of every step with the given actions, jitted scan."""

    def body(s, a):
        s, obs, r, term, trunc, info = core.step(s, a)
        return s, (s.eta, s.nu, obs, info)

    s0, obs0 = core.reset(key)
    _, out = jax.jit(lambda s, a: jax.lax.scan(body, s, a))(s0, actions)
    return obs0, out


def _actions(n, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.3, 0.3, (n, 3)).astype(np.float32)
    a[:, 0] = 0.2
    return jnp.asarray(a)


# ---------------------------------------------------------------------------- Gauss-Markov
def test_gauss_markov_step_keeps_the_stationary_mean_variance_and_correlation():
    sigma, T, dt, n_chain, n_step = 0.3, 5.0, 0.1, 4000, 400
    key = jax.random.key(1)
    x0 = sigma * jax.random.normal(key, (n_chain,))

    def body(x, k):
        x = gauss_markov_step(x, sigma, T, dt, jax.random.normal(k, (n_chain,)))
        return x, x

    keys = jax.random.split(jax.random.key(2), n_step)
    _, xs = jax.lax.scan(body, x0, keys)
    xs = np.asarray(xs, np.float64)
    assert abs(xs.mean()) < 4 * sigma / math.sqrt(n_chain)
    # each step keeps variance sigma^2: the last step is independent across chains
    assert xs[-1].var() == pytest.approx(sigma**2, rel=4 * math.sqrt(2 / n_chain))
    # autocorrelation at 10 steps = exp(-10 dt / T)
    rho = np.mean(xs[-1] * xs[-11]) / sigma**2
    assert rho == pytest.approx(math.exp(-10 * dt / T), abs=0.05)


def test_current_keeps_its_mean_and_variance_over_a_long_run():
    """The core's current: mean speed 1.0 m/s, sigma 0.1 m/s, direction 30 deg +- 5 deg."""
    gm = GaussMarkovCurrent(
        speed=(1.0, 1.0),
        direction_deg=(30.0, 30.0),
        speed_std=0.1,
        speed_time=20.0,
        direction_std_deg=5.0,
        direction_time=20.0,
    )
    core = make_core("fixed", TaskConfig(disturbance=DisturbanceConfig(current=gm)), waypoints=WP)
    n_ep, n = 32, 3000  # 300 s each = 15 time constants: ~240 independent samples in all
    keys = jax.random.split(jax.random.key(7), n_ep)
    acts = _actions(n)
    _, (_, _, _, info) = jax.vmap(lambda k: _rollout(core, k, acts))(keys)
    cur = np.asarray(info["current"], np.float64)  # (n_ep, n, 3)
    speed = np.hypot(cur[..., 0], cur[..., 1])
    direction = np.degrees(np.arctan2(cur[..., 1], cur[..., 0]))
    eff = n_ep * n * 0.1 / (2 * 20.0)
    assert speed.mean() == pytest.approx(1.0, abs=4 * 0.1 / math.sqrt(eff))
    assert speed.std() == pytest.approx(0.1, rel=0.2)
    assert direction.mean() == pytest.approx(30.0, abs=4 * 5.0 / math.sqrt(eff))
    assert direction.std() == pytest.approx(5.0, rel=0.2)
    assert np.all(cur[..., 2] == 0.0)


def test_current_speed_stays_inside_its_limits_and_follows_the_depth_profile():
    gm = GaussMarkovCurrent(
        speed=(0.5, 0.5), speed_std=1.0, speed_time=1.0, speed_limits=(0.2, 0.8), profile_depth=60.0
    )
    core = make_core("fixed", TaskConfig(disturbance=DisturbanceConfig(current=gm)), waypoints=WP)
    _, (eta, _, _, info) = _rollout(core, jax.random.key(0), _actions(600))
    cur = np.asarray(info["current"], np.float64)
    speed = np.hypot(cur[:, 0], cur[:, 1])
    # the depth before each step sets that step's current: V = V_gm ((d - z) / d)^(1/7)
    z = np.concatenate([[WP[0][2]], np.asarray(eta)[:-1, 2]])
    raw = speed / ((60.0 - z) / 60.0) ** (1 / 7)
    assert raw.min() >= 0.2 - 1e-5 and raw.max() <= 0.8 + 1e-5
    assert raw.min() == pytest.approx(0.2, abs=1e-5)  # sigma = 0.5 m/s: the limits bind


# ---------------------------------------------------------------------------- sensor noise
def test_noise_changes_what_the_controller_sees_but_not_the_true_trajectory():
    acts = _actions(400)
    key = jax.random.key(11)
    clean = make_core("fixed", TaskConfig(), waypoints=WP)
    noisy = make_core(
        "fixed", TaskConfig(disturbance=DisturbanceConfig(noise=SensorNoise())), waypoints=WP
    )
    obs0_c, (eta_c, nu_c, obs_c, info_c) = _rollout(clean, key, acts)
    obs0_n, (eta_n, nu_n, obs_n, info_n) = _rollout(noisy, key, acts)
    np.testing.assert_array_equal(np.asarray(eta_c), np.asarray(eta_n))
    np.testing.assert_array_equal(np.asarray(nu_c), np.asarray(nu_n))
    # the metrics' inputs are the true errors
    for k in ("psi_e", "theta_e", "u_e", "path_error"):
        np.testing.assert_array_equal(np.asarray(info_c[k]), np.asarray(info_n[k]))
    assert not np.array_equal(np.asarray(obs0_c), np.asarray(obs0_n))
    # the surge entry (u / 2.5): noise 0.005 m/s plus a bias of sigma 0.003 m/s
    du = (np.asarray(obs_n) - np.asarray(obs_c))[:, 0] * 2.5
    assert np.std(du) == pytest.approx(0.005, rel=0.25)
    assert abs(np.mean(du)) < 4 * 0.003 + 4 * 0.005 / math.sqrt(400)


def test_zero_noise_scale_gives_the_clean_observation_and_levels_override_the_draw():
    key = jax.random.key(3)
    clean = make_core("fixed", TaskConfig(), waypoints=WP)
    cfg = TaskConfig(disturbance=DisturbanceConfig(noise=SensorNoise(scale=(2.0, 3.0))))
    noisy = make_core("fixed", cfg, waypoints=WP)
    s, _ = noisy.reset(key)
    assert 2.0 <= float(s.dist.noise_scale) <= 3.0
    lv = DisturbanceLevels(*(jnp.float32(v) for v in (np.nan, 0.0, np.nan, np.nan, np.nan)))
    s0, obs0 = noisy.reset(key, None, lv)
    assert float(s0.dist.noise_scale) == 0.0
    _, obs_clean = clean.reset(key)
    np.testing.assert_allclose(np.asarray(obs0), np.asarray(obs_clean), atol=1e-7)


# ---------------------------------------------------------------------------- mismatch
def test_zero_mismatch_reproduces_the_nominal_run_bit_for_bit():
    acts = _actions(300)
    key = jax.random.key(5)
    nominal = make_core("fixed", TaskConfig(current=(0.2, -0.1, 0.0)), waypoints=WP)
    zero = make_core("fixed", TaskConfig(current=(0.2, -0.1, 0.0), disturbance=DisturbanceConfig(
        mismatch=ModelMismatch(0.3, 5.0))), waypoints=WP)  # fmt: skip
    lv = DisturbanceLevels(*(jnp.float32(v) for v in (np.nan, np.nan, 0.0, 0.0, np.nan)))

    def run(core, levels):
        def body(s, a):
            s, *_ = core.step(s, a)
            return s, jnp.concatenate([s.eta, s.nu])

        s0, _ = core.reset(key, None, levels)
        return np.asarray(jax.jit(lambda s: jax.lax.scan(body, s, acts)[1])(s0))

    ref = run(nominal, None)
    np.testing.assert_array_equal(run(zero, lv), ref)
    assert not np.allclose(run(zero, None), ref)  # a drawn mismatch moves the plant


def test_mismatch_scales_the_coefficients_and_offsets_the_buoyancy():
    m = REMUS.mass
    eta = jnp.array([0.0, 0.0, 10.0, 0.0, 0.0])
    nu = jnp.array([1.2, 0.0, 0.0, 0.0, 0.0])
    tau = jnp.array([3.0, 0.0, 0.0])
    mis = jnp.array([0.2, 0.1, 0.0, 5.0])  # added mass +20 %, damping +10 %, dB = +5 N
    acc = np.asarray(nu_dot(eta, nu, tau, REMUS, None, mis), np.float64)
    # surge: (tau_u + 1.1 X_uu u|u|) / (m - 1.2 X_udot)
    u_dot = (3.0 + 1.1 * REMUS.X_uu * 1.44) / (m - 1.2 * REMUS.X_udot)
    assert acc[0] == pytest.approx(u_dot, rel=1e-5)
    # heave/pitch at rest apart from surge: f_w = W - (B + 5) = -5 N (plus lift 0), f_q = 0
    a, b = m - 1.2 * REMUS.Z_wdot, -1.2 * REMUS.Z_qdot
    c, d = -1.2 * REMUS.M_wdot, REMUS.I_y - 1.2 * REMUS.M_qdot
    f_w, f_q = REMUS.weight - (REMUS.buoyancy + 5.0), 0.0
    det = a * d - b * c
    assert acc[2] == pytest.approx((d * f_w - b * f_q) / det, rel=1e-5)
    assert acc[3] == pytest.approx((a * f_q - c * f_w) / det, rel=1e-5)


# ---------------------------------------------------------------------------- actuator
def test_actuator_lag_is_a_first_order_step_response_and_dead_time_delays():
    T, dt = 0.5, 0.1
    cfg = TaskConfig(
        disturbance=DisturbanceConfig(actuator=ActuatorModel(lag=(T, T), dead_time=0.3))
    )
    core = make_core("fixed", cfg, waypoints=WP)
    acts = jnp.tile(jnp.array([[1.0, 0.0, 0.0]], jnp.float32), (20, 1))
    _, (_, _, _, info) = _rollout(core, jax.random.key(0), acts)
    tu = np.asarray(info["tau_plant"])[:, 0]
    assert np.all(tu[:3] == 0.0)  # 3 steps of dead time
    k = np.arange(1, 18)
    np.testing.assert_allclose(tu[3:], 10.0 * (1 - np.exp(-k * dt / T)), rtol=1e-5)
    # the command side (the filter of eq. 13 leaves tau_u unfiltered) is not delayed
    assert np.all(np.asarray(info["tau"])[:, 0] == 10.0)


# ---------------------------------------------------------------------------- surface, floor
def _climb(cfg):
    core = make_core("fixed", cfg, waypoints=[[0.0, 0.0, 3.0], [500.0, 0.0, 3.0]])
    s, _ = core.reset(jax.random.key(0), jnp.array([0.0, 0.4, 1.5, 1.5]))  # nose up (NED)
    step = jax.jit(core.step)
    for i in range(400):
        s, _, r, term, trunc, info = step(s, jnp.array([1.0, 0.6, 0.0]))
        if bool(term):
            return i, int(info["failure"]), float(r), np.asarray(s.eta)
    return None, 0, float(r), np.asarray(s.eta)


def test_a_run_that_surfaces_ends_as_surfaced():
    i, code, reward, eta = _climb(TaskConfig(terminate_at_surface=True))
    assert code == FAILURE_SURFACED and FAILURE_REASONS[code] == "surfaced"
    assert eta[2] < 0.0 and reward < -9_000  # the failure penalty
    # the paper's default has no surface: the same run goes on above z = 0
    j, code0, _, _ = _climb(TaskConfig())
    assert code0 == 0


def test_a_floor_ends_the_run_as_floor():
    core = make_core("fixed", TaskConfig(floor_depth=35.0), waypoints=WP)
    s, _ = core.reset(jax.random.key(0), jnp.array([0.0, -0.4, 1.5, 1.5]))  # nose down
    step = jax.jit(core.step)
    for _ in range(400):
        s, _, _, term, _, info = step(s, jnp.array([1.0, -0.6, 0.0]))
        if bool(term):
            break
    assert int(info["failure"]) == FAILURE_FLOOR and float(s.eta[2]) > 35.0


def test_the_engine_reports_surfaced():
    from auvpf.control.pid import load_pid
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import Scenario

    class Up:  # a controller the engine cannot compile: the Gymnasium loop, same meta
        def predict(self, obs, deterministic=True):
            return np.array([1.0, 0.6, 0.0], np.float32), None

    cfg = TaskConfig(terminate_at_surface=True)
    sc = Scenario(
        "shallow",
        "auvpf/PathFollowing-v0",
        {"waypoints": [[0.0, 0.0, 2.0], [300.0, 0.0, 2.0]], "config": cfg},
        (("r0", 0, {"psi": 0.0, "theta": 0.4, "u": 1.5, "u_d": 1.5}),),
        60.0,
    )
    (gym_res,), (pid_res,) = run_policies(sc, [Up(), load_pid()], spectral=False)
    assert gym_res.meta["failure"] == "surfaced" and not gym_res.metrics["completed"]
    assert pid_res.meta["failure"] in ("", "surfaced")  # the PID may dive in time


# ---------------------------------------------------------------------------- core contract
def test_all_models_are_deterministic_per_key_and_vmap():
    dc = DisturbanceConfig(
        current=GaussMarkovCurrent(speed=(0.1, 0.4)),
        noise=SensorNoise(scale=(0.5, 2.0)),
        mismatch=ModelMismatch(0.2, 3.0),
        actuator=ActuatorModel(lag=(0.1, 0.4), dead_time=0.2),
    )
    core = make_core("fixed", TaskConfig(disturbance=dc), waypoints=WP)
    acts = _actions(200)
    a = _rollout(core, jax.random.key(4), acts)[1]
    b = _rollout(core, jax.random.key(4), acts)[1]
    c = _rollout(core, jax.random.key(5), acts)[1]
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    np.testing.assert_array_equal(np.asarray(a[2]), np.asarray(b[2]))
    assert not np.allclose(np.asarray(a[0]), np.asarray(c[0]))
    keys = jax.random.split(jax.random.key(0), 4)
    states, obs = jax.vmap(core.reset)(keys)
    assert obs.shape == (4, core.obs_size) and states.dist.mismatch.shape == (4, 4)


def test_the_gymnasium_env_runs_a_disturbed_task_reproducibly():
    import gymnasium as gym

    from auvpf.envs import register_envs

    register_envs()
    dc = DisturbanceConfig(current=GaussMarkovCurrent(speed=(0.3, 0.3)), noise=SensorNoise())
    runs = []
    for _ in range(2):
        env = gym.make("auvpf/PathFollowing-v0", config=TaskConfig(disturbance=dc))
        obs, _ = env.reset(seed=3)
        for _ in range(5):
            obs, *_ = env.step(np.array([0.5, 0.1, -0.1], np.float32))
        runs.append(obs)
        # the key survives the env's float32 state round trip
        core = env.unwrapped.core
        s, _ = core.reset(jax.random.key(0))
        from jax.flatten_util import ravel_pytree

        flat, unravel = ravel_pytree(s)
        np.testing.assert_array_equal(np.asarray(unravel(flat).dist.key), np.asarray(s.dist.key))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_config_from_a_mapping_and_one_line_errors():
    cfg = from_mapping({"terminate_at_surface": True, "disturbance": {
        "current": {"speed": [0.0, 0.5], "speed_time": 120.0},
        "mismatch": {"scale": 0.2, "buoyancy_offset": 3.0}}})  # fmt: skip
    assert cfg.disturbance.current.speed == (0.0, 0.5)
    assert cfg.disturbance.mismatch.scale == 0.2 and cfg.disturbance.noise is None
    assert from_mapping(cfg.to_dict()) == cfg  # JSON round trip (config.json)
    with pytest.raises(
        ConfigError,
        match=r"^task config: disturbance\.current\.speed = \[0\.0, 5\.0\] is out of "
        r"range: each item must be in \[0, 3\] m/s$",
    ):
        from_mapping({"disturbance": {"current": {"speed": [0.0, 5.0]}}})
    with pytest.raises(ConfigError, match=r"unknown key 'disturbance\.wind' \(known keys: current"):
        from_mapping({"disturbance": {"wind": {}}})
    with pytest.raises(
        ConfigError,
        match=r"disturbance\.mismatch\.scale = 1\.5 is out of range: "
        r"must be in \[0, 0\.9\] \(a fraction\)",
    ):
        from_mapping({"disturbance": {"mismatch": {"scale": 1.5}}})
    with pytest.raises(ConfigError, match=r"floor_depth = -1"):
        TaskConfig(floor_depth=-1.0)
    assert not TaskConfig().disturbance.active


# ---------------------------------------------------------------------------- randomisation
def test_domain_randomisation_draws_each_range_per_episode():
    dc = DisturbanceConfig(
        current=GaussMarkovCurrent(speed=(0.1, 0.5), direction_deg=(-90.0, 90.0)),
        noise=SensorNoise(scale=(0.5, 2.0)),
        mismatch=ModelMismatch(0.3, 7.0),
        actuator=ActuatorModel(lag=(0.0, 0.5)),
    )
    core = make_core("path", TaskConfig(disturbance=dc))
    states, _ = jax.vmap(core.reset)(jax.random.split(jax.random.key(9), 400))
    d = states.dist
    speed, direction = np.asarray(d.current_mean).T
    assert 0.1 <= speed.min() and speed.max() <= 0.5 and np.ptp(speed) > 0.35
    assert -np.pi / 2 <= direction.min() and direction.max() <= np.pi / 2
    scale = np.asarray(d.noise_scale)
    assert 0.5 <= scale.min() and scale.max() <= 2.0 and np.ptp(scale) > 1.3
    mis = np.asarray(d.mismatch)
    assert np.abs(mis[:, :3]).max() <= 0.3 and np.abs(mis[:, 3]).max() <= 7.0
    # uniform on (-0.3, 0.3): standard deviation 0.3 / sqrt(3)
    assert mis[:, :3].std() == pytest.approx(0.3 / math.sqrt(3), rel=0.1)
    lag = np.asarray(d.lag)
    assert lag.min() >= 0.0 and lag.max() <= 0.5 and lag.mean() == pytest.approx(0.25, abs=0.03)


def test_a_training_config_turns_randomisation_on_and_the_loop_can_reset_mid_scan():
    from auvpf.training.config import load_config, task_config

    cfg = load_config("td3", overrides={"task": {"disturbance": {
        "current": {"speed": [0.0, 0.5]}, "actuator": {"lag": [0.0, 0.5]}}}})  # fmt: skip
    tc = task_config(cfg, cfg.part2)
    assert tc.disturbance.current.speed == (0.0, 0.5) and tc.disturbance.noise is None
    core = make_core("path", tc)

    @jax.jit
    def step_or_reset(s, key, done):  # what the trainer's step does at an episode's end
        ns, obs, *_ = core.step(s, jnp.zeros(3))
        return jax.lax.cond(done, lambda: core.reset(key), lambda: (ns, obs))

    s, _ = core.reset(jax.random.key(0))
    s1, _ = step_or_reset(s, jax.random.key(1), jnp.asarray(True))
    s2, _ = step_or_reset(s, jax.random.key(1), jnp.asarray(False))
    assert float(s1.dist.current_mean[0]) != float(s.dist.current_mean[0])
    assert float(s2.dist.current_mean[0]) == float(s.dist.current_mean[0])


def test_a_current_without_variation_is_the_constant_current():
    """sigma = 0 and a fixed direction: the run of TaskConfig.current = the same vector."""
    v, beta = 0.4, math.radians(-60.0)
    gm = GaussMarkovCurrent(
        speed=(v, v), direction_deg=(-60.0, -60.0), speed_std=0.0, direction_std_deg=0.0
    )
    const = make_core("fixed", TaskConfig(current=(v * math.cos(beta), v * math.sin(beta), 0.0)),
                      waypoints=WP)  # fmt: skip
    varying = make_core("fixed", TaskConfig(disturbance=DisturbanceConfig(current=gm)),
                        waypoints=WP)  # fmt: skip
    acts = _actions(300)
    _, (eta_c, nu_c, _, _) = _rollout(const, jax.random.key(2), acts)
    _, (eta_v, nu_v, _, _) = _rollout(varying, jax.random.key(2), acts)
    np.testing.assert_allclose(np.asarray(eta_v), np.asarray(eta_c), rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(np.asarray(nu_v), np.asarray(nu_c), rtol=1e-5, atol=1e-5)
    clean = make_core("fixed", TaskConfig(), waypoints=WP)
    _, (eta_0, _, _, _) = _rollout(clean, jax.random.key(2), acts)
    assert np.abs(np.asarray(eta_0) - np.asarray(eta_c))[:, :2].max() > 5.0  # it matters
