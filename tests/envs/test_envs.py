"""Gymnasium API: check_env, determinism, pickling, validation, time limits, vector env."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import auvpf  # noqa: F401  (registers the envs)
from auvpf.envs import ENV_IDS
from auvpf.guidance import paper_path

IDS = list(ENV_IDS)


def rollout(env, seed, n=50):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        out.append(np.concatenate([obs, [r], info["eta"]]))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_and_different_seed_differs(env_id):
    a = rollout(gym.make(env_id), 3)
    b = rollout(gym.make(env_id), 3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    if env_id != "auvpf/PaperPath-v0":  # the paper's start is fixed
        c = rollout(gym.make(env_id), 4)
        assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("env_id", IDS)
def test_env_pickles_mid_episode(env_id):
    env = gym.make(env_id)
    env.reset(seed=1)
    a = np.array([0.5, 0.2, -0.3], np.float32)
    for _ in range(10):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, 1.5, 0], [-1.01, 0, 0], [0, 0, np.inf]])
def test_bad_actions_are_refused_and_leave_the_state_alone(bad):
    env = gym.make("auvpf/PathFollowing-v0")
    env.reset(seed=0)
    before = np.asarray(env.unwrapped._flat).copy()
    with pytest.raises(ValueError, match=r"NaN|outside \[-1, 1\]"):
        env.step(np.array(bad, np.float32))
    np.testing.assert_array_equal(np.asarray(env.unwrapped._flat), before)
    obs, *_ = env.step(np.zeros(3, np.float32))
    assert np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4, np.float32))


def test_registered_time_limits_and_override():
    assert gym.spec("auvpf/AttitudeTracking-v0").max_episode_steps == 3500
    assert gym.spec("auvpf/PathFollowing-v0").max_episode_steps == 3500
    assert gym.spec("auvpf/PaperPath-v0").max_episode_steps == 30000
    env = gym.make("auvpf/AttitudeTracking-v0", max_episode_steps=7)
    env.reset(seed=0)
    ends = [env.step(np.zeros(3, np.float32))[3] for _ in range(7)]
    assert ends == [False] * 6 + [True]


def test_info_holds_the_documented_keys():
    env = gym.make("auvpf/PaperPath-v0")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.array([0.0, 0.0, 0.0], np.float32))
    for key in ("eta", "nu", "tau", "waypoint_index", "path_error", "reward_terms",
                "is_success", "psi_d", "theta_d", "along_track_error",
                "horizontal_cross_track_error", "vertical_track_error", "action"):  # fmt: skip
        assert key in info
    assert info["waypoint_index"] == 1 and info["is_success"] is False
    assert info["tau"][0] == pytest.approx(5.0)  # action 0 -> middle of [0, 10] N
    terms = info["reward_terms"]
    assert terms["path_following"] + terms["smoothing"] == pytest.approx(r, rel=1e-5)
    np.testing.assert_array_equal(env.unwrapped.waypoints, paper_path())


def test_fixed_waypoints_from_a_file_start_at_the_first_row(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("x,y,z\n10,20,30\n60,20,30\n60,80,35\n")
    env = gym.make("auvpf/PathFollowing-v0", waypoints=str(path))
    _, info = env.reset(seed=0, options={"psi": 0.0, "theta": 0.0, "u": 1.0, "u_d": 1.2})
    np.testing.assert_allclose(info["eta"], [10, 20, 30, 0, 0], atol=1e-6)
    assert info["u_d"] == pytest.approx(1.2)
    with pytest.raises(ValueError, match="unknown reset option 'yaw'"):
        env.reset(options={"yaw": 1.0})


def test_options_reach_the_core():
    env = gym.make("auvpf/PaperPath-v0", current=(0.1, 0.0, 0.0), lookahead=6.0,
                   switch_radius=3.0, filter_time_constant=0.5,
                   reward_weights={"k3": 0.0}, obs_max={"u": 2.0}).unwrapped  # fmt: skip
    cfg = env.core.config
    assert cfg.current == (0.1, 0.0, 0.0) and cfg.lookahead == 6.0 and cfg.switch_radius == 3.0
    assert cfg.filter_time_constant == 0.5 and cfg.reward.k3 == 0.0 and cfg.obs_max.u == 2.0
    with pytest.raises(ValueError, match="unknown key 'k9'"):
        gym.make("auvpf/PaperPath-v0", reward_weights={"k9": 1.0})


def test_hundred_thousand_random_steps_stay_finite_and_in_range():
    venv = gym.make_vec("auvpf/PathFollowing-v0", num_envs=100, max_episode_steps=400)
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(1000):
        obs, r, term, trunc, info = venv.step(rng.uniform(-1, 1, (100, 3)).astype(np.float32))
        eta = info["eta"]
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r)) and np.all(np.isfinite(eta))
        assert np.all(np.abs(eta[:, 3]) < np.pi / 2) and np.all(np.abs(eta[:, 4]) <= np.pi)
        assert np.all(np.abs(obs[:, 5:9]) <= 1.0 + 1e-6)
        ends += int(np.sum(trunc))
    assert ends >= 200  # the vector env's time limit truncates and autoresets


def test_vector_env_matches_single_env_steps():
    venv = gym.make_vec("auvpf/AttitudeTracking-v0", num_envs=4)
    assert type(venv).__name__ == "AUVVectorEnv"
    obs, _ = venv.reset(seed=5)
    core = venv.core
    import jax

    state = jax.tree_util.tree_map(lambda x: x[2], venv._state)
    a = np.tile(np.array([0.4, -0.2, 0.3], np.float32), (4, 1))
    obs_v, r_v, *_ = venv.step(a)
    _, obs_1, r_1, *_ = core.step(state, a[2])
    np.testing.assert_allclose(obs_v[2], np.asarray(obs_1), atol=1e-6)
    assert r_v[2] == pytest.approx(float(r_1), rel=1e-6)


def test_import_auvpf_and_load_a_policy_without_jax(tmp_path):
    """Registration is by entry-point string: a controller runs with NumPy alone."""
    import subprocess
    import sys

    from auvpf.control.policy import save_policy

    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(10, 4)), np.zeros(4)), (rng.normal(size=(4, 3)), np.zeros(3))]
    save_policy(tmp_path / "p", layers, {"algorithm": "td3"})
    code = (
        "import sys\n"
        "sys.modules['jax'] = None\n"  # any 'import jax' now raises ImportError
        "import gymnasium as gym, auvpf\n"
        "assert 'auvpf/PaperPath-v0' in gym.registry\n"
        f"a, _ = auvpf.load_policy({str(tmp_path / 'p.json')!r}).predict([0.1] * 10)\n"
        "print(a.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(3,)"


# reset options outside physical ranges are refused, naming the range
@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"u": -100.0}, "reset option u = -100.0 m/s is outside the physical range [-1, 3] m/s"),
        ({"u_d": 10.0}, "reset option u_d = 10.0 m/s is outside the physical range [0, 3] m/s"),
        ({"theta": 1.6}, "reset option theta = 1.6 rad is outside the physical range"),
        ({"psi": 90.0}, "reset option psi = 90.0 rad is outside the physical range"),
        ({"u": "fast"}, "reset option u = 'fast' must be a number"),
    ],
)
def test_reset_options_outside_physical_ranges_are_refused(options, message):
    env = gym.make("auvpf/PathFollowing-v0")
    with pytest.raises(ValueError) as exc:
        env.reset(seed=0, options=options)
    assert str(exc.value) == message or str(exc.value).startswith(message)


def test_a_current_outside_physical_ranges_is_refused():
    from auvpf.tasks.config import ConfigError

    with pytest.raises(ConfigError, match=r"vertical current of 1\.5 m/s is outside"):
        gym.make("auvpf/PaperPath-v0", current=(0.0, 0.0, 1.5))
    with pytest.raises(ConfigError, match=r"current = \[10\.0, 0\.0, 0\.0\] is out of range"):
        gym.make("auvpf/PathFollowing-v0", current=(10.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"horizontal current of 4\.2\d* m/s is outside"):
        gym.make("auvpf/PathFollowing-v0", current=(3.0, 3.0, 0.0))  # each in range, |V| not
    gym.make("auvpf/PathFollowing-v0", current=(1.0, -1.0, 0.05))  # fine
