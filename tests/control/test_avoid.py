"""pid-avoid (auvpf.control.avoid): the avoidance direction's sign, the equality with the
PID where the sonar sees nothing, the refusals, and closed loops past a sphere."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.control.avoid import (
    AvoidConfig,
    AvoidPolicy,
    avoid_direction,
    cell_geometry,
    load_avoid,
)
from auvpf.control.functional import device_params, functional_controller, pid_fn, pid_params
from auvpf.control.pid import PidGains
from auvpf.evaluation.controllers import parse_named_policy, resolve_policy
from auvpf.mapping import ConfigError
from auvpf.tasks.obstacles import ObstacleConfig, init_obstacles
from auvpf.tasks.sonar import SonarConfig, pooled_ranges, sonar_ranges

SONAR = SonarConfig()
#: the options the geometry tests below are worked out for (the law's, not the shipped
#: defaults, which the rule of docs/obstacles.md chose on validation)
OPTS = AvoidConfig(trigger_m=15.0, angle_deg=10.0, margin_m=4.0)


def _cells(spheres, theta: float = 0.0) -> np.ndarray:
    """The 64 pooled ranges [m] of the default sonar at the origin, heading north, pitch θ."""
    obst = init_obstacles(ObstacleConfig(spheres=tuple(spheres)))
    eta = jnp.asarray([0.0, 0.0, 0.0, theta, 0.0], jnp.float32)
    ranges = sonar_ranges(SONAR, eta, obst)
    return np.asarray(pooled_ranges(SONAR, ranges, (8, 8))) * SONAR.range_m


def _direction(cells, theta=0.0, theta_e=0.0, psi_e=0.0, config=OPTS):
    centres, radii = cell_geometry(SONAR)
    opts = (config.trigger_m, math.radians(config.angle_deg), config.margin_m)
    with jax.enable_x64(True):
        te, pe, on = avoid_direction(jnp.float64(theta), jnp.float64(theta_e),
                                     jnp.float64(psi_e), jnp.asarray(cells, jnp.float64),
                                     jnp.asarray(opts, jnp.float64), centres, radii)  # fmt: skip
    return float(te), float(pe), bool(on)


def _angle_to(ned_dir: np.ndarray, theta_c: float, dpsi: float) -> float:
    v = np.array([math.cos(theta_c) * math.cos(dpsi), math.cos(theta_c) * math.sin(dpsi),
                  -math.sin(theta_c)])  # fmt: skip
    return math.degrees(math.acos(np.clip(v @ ned_dir / np.linalg.norm(ned_dir), -1, 1)))


@pytest.mark.parametrize(
    ("where", "centre"),
    [
        ("starboard", (12.0, 3.0, 0.0)),
        ("port", (12.0, -3.0, 0.0)),
        ("below", (12.0, 0.0, 3.0)),
        ("above", (12.0, 0.0, -3.0)),
    ],
)
def test_the_avoider_turns_away_from_a_sphere_on_the_side_it_is(where, centre):
    """A sphere of radius 3 m 12 m ahead, its centre 3 m off the line on one side: the
    command leaves the desired direction (straight ahead) to the other side, and the
    commanded direction clears the sphere's centre by more than its angular radius plus
    the avoidance angle."""
    cells = _cells([(*centre, 3.0)])
    assert cells.min() < OPTS.trigger_m
    te, pe, on = _direction(cells)
    assert on
    if where == "starboard":
        assert pe < -math.radians(5) and abs(pe) > abs(te)
    elif where == "port":
        assert pe > math.radians(5) and abs(pe) > abs(te)
    elif where == "below":  # nose up: θ_e > 0 (NED, depth down)
        assert te > math.radians(5) and abs(te) > abs(pe)
    else:
        assert te < -math.radians(5) and abs(te) > abs(pe)
    c = np.asarray(centre)
    cone = math.degrees(math.asin(3.0 / np.linalg.norm(c)))
    assert _angle_to(c, te, pe) > cone + OPTS.angle_deg


def test_the_command_is_the_desired_one_when_nothing_is_near():
    """No return within the trigger range (a sphere 22 m ahead, trigger 15 m; no return
    at all): the errors pass through unchanged, to the bit."""
    far = _cells([(23.0, 0.0, 0.0, 1.0)])
    assert 15.0 < far.min() < SONAR.range_m
    for cells in (far, np.full(64, SONAR.range_m)):
        assert _direction(cells, 0.1, 0.0123, -0.456) == (0.0123, -0.456, False)


def test_the_desired_direction_is_kept_when_it_is_clear_of_a_near_return():
    """A near sphere far to port does not bend a command straight ahead; the same sphere
    straight ahead does."""
    side = _cells([(6.0, -9.0, 0.0, 2.0)])
    assert side.min() < OPTS.trigger_m
    assert _direction(side) == (0.0, 0.0, False)
    assert _direction(_cells([(9.0, 0.0, 0.0, 2.0)]))[2]


def test_the_pitch_of_the_vehicle_turns_the_cells_into_the_heading_frame():
    """Nose up by 0.3 rad with a sphere level ahead of the vehicle's position (so below
    the sonar's axis): the chosen direction's angle to the sphere's centre is more than
    its cone plus α_0 (the cells are turned by R_y(θ) before they are compared)."""
    c = np.array([10.0, 0.0, 0.0])
    cells = _cells([(*c, 3.0)], theta=0.3)
    te, pe, on = _direction(cells, theta=0.3, theta_e=-0.3)  # desired: level
    assert on
    cone = math.degrees(math.asin(3.0 / 10.0))
    assert _angle_to(c, 0.3 + te, pe) > cone + OPTS.angle_deg


def _pid_and_avoid(obs10, cells_norm, state):
    """The same step of pid and of pid-avoid: (pid action, pid state, avoid action, state)."""
    fn, params = AvoidPolicy().functional()
    pfn = pid_fn(fn.static[0], fn.static[1], fn.static[2], fn.static[3])
    with jax.enable_x64(True):
        pp = device_params(pid_params(PidGains()))
        a0, s0 = pfn.apply(pp, jnp.asarray(obs10, jnp.float32), state)
        obs = np.concatenate([obs10, cells_norm]).astype(np.float32)
        a1, s1 = fn.apply(device_params(params), jnp.asarray(obs), state)
    return np.asarray(a0), np.asarray(s0), np.asarray(a1), np.asarray(s1)


def test_with_no_sonar_return_the_action_is_the_pids_exactly():
    """Random observations with every cell at 1 (nothing within range): action and
    integrators equal the PID's bit for bit; a cell at 0.2 (5 m) straight ahead changes
    the action."""
    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        state = jnp.asarray([0.3, -0.2, 0.1], jnp.float64)
    for _ in range(20):
        obs10 = rng.uniform(-0.8, 0.8, 10).astype(np.float32)
        a0, s0, a1, s1 = _pid_and_avoid(obs10, np.ones(64, np.float32), state)
        np.testing.assert_array_equal(a0, a1)
        np.testing.assert_array_equal(s0, s1)
    obs10 = np.zeros(10, np.float32)
    near = np.ones(64, np.float32)
    near[[27, 28, 35, 36]] = 0.2  # the four middle cells
    a0, _, a1, _ = _pid_and_avoid(obs10, near, state)
    assert np.max(np.abs(a0 - a1)) > 0.05


def test_the_engine_converts_pid_avoid_and_its_options_are_its_params():
    fn, params = functional_controller(resolve_policy("pid-avoid"))
    assert fn.kind == "pid-avoid" and fn.obs_size == 74
    shipped = AvoidConfig()
    assert (shipped.trigger_m, shipped.angle_deg, shipped.margin_m) == (10.0, 5.0, 4.0)
    assert params[10:].tolist() == pytest.approx([shipped.trigger_m,
                                                  math.radians(shipped.angle_deg),
                                                  shipped.margin_m])  # fmt: skip
    assert parse_named_policy("pid-avoid") == ("pid-avoid", "pid-avoid")
    other = AvoidPolicy(AvoidConfig(trigger_m=20.0)).functional()
    assert other[0] == fn  # the same structure: option sets share one compiled group


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"trigger_m": -1}, ["trigger_m", "-1"]),
        ({"angle_deg": 90}, ["angle_deg", "90"]),
        ({"margin_m": float("nan")}, ["margin_m", "nan"]),
        ({"trigger": 10}, ["trigger"]),
        ({"trigger_m": 40}, ["trigger_m", "40", "range_m"]),
    ],
)
def test_bad_options_are_refused_in_one_line_naming_file_field_and_value(tmp_path, data, words):
    path = tmp_path / "avoid.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError) as err:
        load_avoid(str(path))
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg
    with pytest.raises(FileNotFoundError, match="no such file"):
        resolve_policy(f"pid-avoid:{tmp_path / 'missing.json'}")


def test_a_options_file_sets_the_options_and_keeps_the_rest():
    pol = load_avoid(None)
    assert pol.config == AvoidConfig()
    with pytest.raises(ConfigError, match=r"trigger_m = 0\.5"):
        AvoidConfig(trigger_m=0.5)


def test_predict_is_the_functional_step_and_refuses_a_wrong_length():
    pol = AvoidPolicy()
    obs = np.concatenate([np.full(10, 0.1), np.ones(64)]).astype(np.float32)
    a, _ = pol.predict(obs, episode_start=np.array([True]))
    fn, params = pol.functional()
    with jax.enable_x64(True):
        ref, _ = fn.apply(device_params(params), jnp.asarray(obs), fn.init(params))
    np.testing.assert_array_equal(a, np.asarray(ref))
    with pytest.raises(ValueError, match="length 74"):
        pol.predict(np.zeros(10))


@pytest.mark.slow
def test_pid_hits_a_sphere_on_a_straight_path_and_pid_avoid_passes_it(tmp_path):
    """A sphere of radius 8 m centred on a 200 m straight leg: the PID ends as a collision;
    pid-avoid, which sees it only through the sonar, completes the path with its smallest
    clearance above the safety radius (1 m) and back on the line after it."""
    from auvpf.evaluation.engine import ended_reason, run_policies
    from auvpf.evaluation.scenarios import make_scenario

    path = tmp_path / "sphere.yaml"
    sphere = "  - {type: sphere, center: [100, 0, 30], radius: 8}\n"
    path.write_text("waypoints: [[0, 0, 30], [200, 0, 30]]\nobstacles:\n" + sphere)
    sc = make_scenario(path, max_time_s=400)
    both = [resolve_policy("pid"), resolve_policy("pid-avoid")]
    pid, avoid = (r[0] for r in run_policies(sc, both))
    assert ended_reason(pid.metrics, pid.meta) == "collision"
    m = avoid.metrics
    assert m["completed"] and not m["collided"]
    assert m["min_clearance_m"] >= 1.0
    # away from the sphere it follows the line as the PID does (its straight-leg median)
    assert m["straight_leg_median_error_m"] < 0.05


@pytest.mark.slow
def test_without_obstacles_pid_avoid_runs_the_pids_run(tmp_path):
    """On a path with no obstacles the sonar reads nothing: pid-avoid's run is the PID's
    (every recorded position and torque within 1e-6; measured December 2026: equal to
    the bit over its 1,250 steps)."""
    from auvpf.evaluation.engine import run_policies
    from auvpf.evaluation.scenarios import make_scenario

    path = tmp_path / "free.csv"
    path.write_text("x,y,z\n0,0,20\n80,0,26\n80,50,30\n")
    sc = make_scenario(path, max_time_s=300)
    both = [resolve_policy("pid"), resolve_policy("pid-avoid")]
    pid, avoid = (r[0] for r in run_policies(sc, both, keep=[[0], [0]]))
    assert pid.metrics["completed"] and avoid.metrics["completed"]
    a, b = pid.trajectory, avoid.trajectory
    assert len(a) == len(b)
    for k in ("x", "y", "z", "tau_q", "tau_r"):
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-6)
    assert avoid.metrics["path_error_rms_m"] == pytest.approx(pid.metrics["path_error_rms_m"],
                                                              abs=1e-9)  # fmt: skip


def test_for_core_takes_the_vehicles_limits_and_mismatch_names_what_differs():
    """``for_core`` of a core with other torque limits: the engine's structure holds them;
    the default avoider's ``mismatch`` names the field, and a PID's observation is refused."""
    from types import SimpleNamespace

    from auvpf.control.pid import PID_OBS_NAMES
    from auvpf.tasks.config import TaskConfig

    names = (*PID_OBS_NAMES, *(f"sonar_r{r}c{c}" for r in range(8) for c in range(8)))
    base = AvoidPolicy()
    core = SimpleNamespace(
        obs_names=names, obs_divisors=(*base.obs_max, *(1.0,) * 64),
        vehicle=SimpleNamespace(tau_min=(-5.0, -2.0, -2.0), tau_max=(5.0, 2.0, 2.0)),
        config=TaskConfig(observation="paper_sonar"),
    )  # fmt: skip
    fitted = base.for_core(core)
    assert fitted.functional()[0].static[:2] == ((-5.0, -2.0, -2.0), (5.0, 2.0, 2.0))
    assert fitted.mismatch(core) is None
    assert "tau_min" in base.mismatch(core)
    pid_core = SimpleNamespace(obs_names=PID_OBS_NAMES, config=TaskConfig())
    assert "'paper_sonar'" in base.mismatch(pid_core)
