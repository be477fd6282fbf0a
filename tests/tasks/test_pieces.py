"""Observation variants, path generators, displaced starts, θ_d saturation and failures."""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import ConfigError, TaskConfig, from_mapping, make_core
from auvpf.tasks.config import PathConfig
from auvpf.tasks.observations import OBSERVATIONS
from auvpf.tasks.paths import get_path_generator

KEY = jax.random.key(0)


def _rot(wp: np.ndarray, alpha: float, about: np.ndarray) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    rel = wp[:, :2] - about[:2]
    xy = about[:2] + rel @ np.array([[c, s], [-s, c]])
    return np.concatenate([xy, wp[:, 2:]], axis=1)


def _run(core, psi0: float, actions: np.ndarray) -> np.ndarray:
    ov = jnp.array([psi0, 0.05, 0.8, 1.2], jnp.float32)
    s, obs = core.reset(KEY, ov)
    out = [np.asarray(obs)]
    step = jax.jit(core.step)
    for a in actions:
        s, obs, *_ = step(s, jnp.asarray(a))
        out.append(np.asarray(obs))
    return np.stack(out)


@pytest.mark.parametrize("name", ["invariant", "invariant_tau"])
def test_invariant_observation_unchanged_when_the_scenario_is_rotated_about_the_vertical(name):
    wp = np.array([[10.0, 20.0, 30.0], [80.0, 60.0, 40.0], [60.0, 150.0, 35.0], [0, 200, 50]])
    actions = np.random.default_rng(0).uniform(-1, 1, (300, 3)).astype(np.float32)
    cfg = TaskConfig(observation=name)
    alpha = 2.1
    a = _run(make_core("fixed", cfg, waypoints=wp), 0.3, actions)
    b = _run(make_core("fixed", cfg, waypoints=_rot(wp, alpha, wp[0])), 0.3 + alpha, actions)
    assert a.shape[1] == OBSERVATIONS[name].size
    np.testing.assert_allclose(a, b, atol=2e-3)
    # the paper's observation holds ψ and changes under the same rotation
    p = _run(make_core("fixed", TaskConfig(), waypoints=wp), 0.3, actions[:5])
    q = _run(make_core("fixed", TaskConfig(), waypoints=_rot(wp, alpha, wp[0])), 0.3 + alpha,
             actions[:5])  # fmt: skip
    assert np.abs(p[:, 6] - q[:, 6]).max() > 0.5


def test_invariant_tau_carries_the_applied_filtered_torques():
    core = make_core("fixed", TaskConfig(observation="invariant_tau"),
                     waypoints=[[0, 0, 20], [100, 0, 20]])  # fmt: skip
    s, obs = core.reset(KEY)
    np.testing.assert_array_equal(np.asarray(obs[10:]), 0.0)
    s, obs, *_ = core.step(s, jnp.array([1.0, 1.0, -1.0]))
    alpha = 0.1 / (0.2 + 0.1)  # eq. (13) with Δt = 0.1 s, T_f = 0.2 s
    # τ_u is unfiltered: 10 N of 10; τ_q, τ_r: α of ±5 N m, divided by 5
    np.testing.assert_allclose(np.asarray(obs[10:]), [1.0, alpha, -alpha], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(obs[7:9]) @ np.asarray(obs[7:9]), 1.0, rtol=1e-6)
    assert core.obs_names[7:9] == ("sin_psi_e", "cos_psi_e")


def test_unknown_observation_or_generator_is_refused_by_name():
    with pytest.raises(ConfigError, match=re.escape("observation = 'nope'")):
        TaskConfig(observation="nope")
    with pytest.raises(ConfigError, match=re.escape("paths.generator = 'spiral'")):
        from_mapping({"paths": {"generator": "spiral"}})
    with pytest.raises(ConfigError, match=r"paths\.legs"):
        PathConfig(legs=(0, 3))


def test_multileg_paths_keep_every_leg_within_the_configured_ranges():
    pc = PathConfig(generator="multileg")
    gen = get_path_generator("multileg")
    wp, n = jax.vmap(lambda k: gen.fn(k, pc))(jax.random.split(KEY, 500))
    wp, n = np.asarray(wp, float), np.asarray(n)
    assert wp.shape == (500, 9, 3)
    assert n.min() == 4 and n.max() == 9  # 3-8 legs after P0
    turns, climbs = [], []
    for path, k in zip(wp, n, strict=True):
        d = np.diff(path[:k], axis=0)
        length = np.linalg.norm(d, axis=1)
        assert length.min() >= 50 * math.cos(math.radians(25)) - 1e-3 and length.max() <= 250.01
        assert path[:k, 2].min() >= 10 - 1e-4 and path[:k, 2].max() <= 100 + 1e-4
        climbs.extend(np.degrees(np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))))
        chi = np.arctan2(d[:, 1], d[:, 0])
        turns.extend(np.degrees(np.angle(np.exp(1j * np.diff(chi)))))
        np.testing.assert_array_equal(path[k:], np.repeat(path[k - 1 : k], 9 - k, axis=0))
    assert max(abs(c) for c in climbs) <= 25.0 + 1e-3
    assert max(abs(t) for t in turns) <= 150.0 + 1e-3 and max(abs(t) for t in turns) > 140
    # every direction: the first legs' courses cover the circle
    first = np.degrees(np.arctan2(wp[:, 1, 1] - wp[:, 0, 1], wp[:, 1, 0] - wp[:, 0, 0]))
    assert np.histogram(first, bins=8, range=(-180, 180))[0].min() > 30


def test_rotated_part2_is_algorithm_1_turned_about_p0():
    pc = PathConfig()
    keys = jax.random.split(KEY, 300)
    rot = np.asarray(jax.vmap(lambda k: get_path_generator("part2_rotated").fn(k, pc)[0])(keys))
    base = np.asarray(
        jax.vmap(lambda k: get_path_generator("part2").fn(jax.random.split(k)[0], pc)[0])(keys)
    )
    np.testing.assert_allclose(rot[:, :, 2], base[:, :, 2])
    np.testing.assert_allclose(rot[:, 0], base[:, 0], atol=1e-4)
    dist = lambda w: np.linalg.norm(w[:, 1:, :2] - w[:, :1, :2], axis=2)  # noqa: E731
    np.testing.assert_allclose(dist(rot), dist(base), rtol=1e-5)
    course = np.degrees(np.arctan2(rot[:, 2, 1] - rot[:, 0, 1], rot[:, 2, 0] - rot[:, 0, 0]))
    assert np.ptp(course) > 300  # legs in every direction (Algorithm 1's: within ±45°)


def test_path_task_uses_the_generator_and_starts_displaced_within_the_offsets():
    cfg = TaskConfig(paths=PathConfig(generator="multileg", start_offset=(20.0, 10.0)))
    core = make_core("path", cfg)
    s, obs = jax.vmap(core.reset)(jax.random.split(KEY, 1000))
    assert core.n_waypoints == 9 and s.waypoints.shape == (1000, 9, 3)
    assert set(np.unique(np.asarray(s.n_waypoints))) == set(range(4, 10))
    d = np.asarray(s.eta[:, :3]) - np.asarray(s.waypoints[:, 0])
    h = np.hypot(d[:, 0], d[:, 1])
    assert h.max() <= 20 + 1e-3 and h.max() > 19 and np.abs(d[:, 2]).max() <= 10 + 1e-3
    assert np.abs(d[:, 2]).max() > 9.5
    # default: no displacement, and Part II is Algorithm 1 unchanged
    s0, _ = make_core("path").reset(KEY)
    np.testing.assert_allclose(np.asarray(s0.eta[:3]), np.asarray(s0.waypoints[0]))


def test_theta_d_saturation_limits_the_desired_pitch():
    wp = [[0.0, 0.0, 50.0], [200.0, 0.0, 50.0]]
    for lim, want in ((math.radians(30), -math.radians(30)), (math.pi / 2, None)):
        core = make_core("fixed", TaskConfig(theta_d_max=lim), waypoints=wp)
        s, _ = core.reset(KEY, jnp.array([0.0, 0.0, 1.0, 1.0]))
        s = s._replace(eta=s.eta.at[2].set(30.0))  # 20 m above the path: LOS says dive
        theta_d = float(core._desired(s)[0])
        if want is None:
            # NED: the LOS point (Δ = 4 m ahead) lies 20 m deeper, so nose down
            np.testing.assert_allclose(theta_d, -math.atan2(20.0, 4.0), rtol=1e-5)
        else:
            np.testing.assert_allclose(theta_d, want, rtol=1e-6)


def test_a_pitch_past_the_limit_or_a_non_finite_state_ends_the_episode_as_a_failure():
    core = make_core("fixed", TaskConfig(), waypoints=[[0, 0, 50], [500, 0, 50]])
    s, _ = core.reset(KEY, jnp.array([0.0, 0.0, 1.0, 1.0]))
    bad = s._replace(eta=s.eta.at[3].set(math.radians(86)))
    ns, obs, r, term, trunc, info = core.step(bad, jnp.zeros(3))
    assert bool(term) and int(info["failure"]) == 2 and not bool(info["is_success"])
    assert float(r) < -10_000 + 1  # the failure penalty on top of a negative reward
    nan = s._replace(nu=s.nu.at[0].set(jnp.nan))
    ns, obs, r, term, trunc, info = core.step(nan, jnp.zeros(3))
    assert bool(term) and int(info["failure"]) == 1
    assert np.all(np.isfinite(np.asarray(obs))) and float(r) == -10_000.0
    ns, obs, r, term, trunc, info = core.step(s, jnp.zeros(3))
    assert not bool(term) and int(info["failure"]) == 0


def test_the_next_leg_preview_by_hand():
    """``invariant_tau_uqr_next``: the distance left on the active leg over 40 m, and the
    next leg's unit direction in the active leg's frame (along, starboard, below)."""
    import jax
    import jax.numpy as jnp

    from auvpf.tasks import TaskConfig, make_core
    from auvpf.tasks.observations import OBSERVATIONS, PREVIEW_HORIZON

    # east-north-down: leg 0 runs north 100 m, leg 1 turns to starboard (east) and dives
    # 30 m over 40 m horizontally, leg 2 climbs straight up... to the last point
    wp = np.array([[0, 0, 20], [100, 0, 20], [100, 40, 50], [100, 40, 45]], float)
    core = make_core("fixed", TaskConfig(observation="invariant_tau_uqr_next"), waypoints=wp)
    assert core.obs_names[-4:] == ("next_dist", "next_s", "next_e", "next_h")
    assert core.obs_size == OBSERVATIONS["invariant_tau_uqr"].size + 4
    s, _ = core.reset(jax.random.key(0))

    def preview(pos, segment):
        st = s._replace(eta=jnp.array([*pos, 0.0, 0.0]), segment=jnp.asarray(segment))
        return np.asarray(core.observe(st)[-4:], float)

    # 30 m along leg 0, 2 m off it: 70 m left (clipped to 1); next leg (0, 40, 30)/50
    np.testing.assert_allclose(preview([30, 2, 20], 0), [1.0, 0.0, 0.8, 0.6], atol=1e-6)
    # 90 m along: 10 m left
    np.testing.assert_allclose(preview([90, -1, 21], 0)[0], 10 / PREVIEW_HORIZON, atol=1e-6)
    # on leg 1 (direction (0, 0.8, 0.6)): leg 2 points up (0, 0, -1); in leg 1's frame
    # along = -0.6, starboard = 0 (leg 1 heads east, its starboard is south), below = -0.8
    got = preview([100, 20, 35], 1)
    np.testing.assert_allclose(got, [25 / PREVIEW_HORIZON, -0.6, 0.0, -0.8], atol=1e-6)
    # the last leg previews itself: no turn is coming
    np.testing.assert_allclose(preview([100, 40, 49], 2)[1:], [1.0, 0.0, 0.0], atol=1e-6)


def test_a_plugin_module_is_imported_by_the_config_that_names_it(tmp_path, fresh_python):
    """``task.plugins``: the config imports its modules before it checks the observation,
    so a fresh process knows a variant from the config alone; a module that cannot be
    imported is a ConfigError naming the field and the module."""
    (tmp_path / "plug_fresh.py").write_text(
        "from auvpf.tasks.observations import OBSERVATIONS, Observation, register_observation\n"
        "o = OBSERVATIONS['invariant']\n"
        "register_observation(Observation('fresh_obs', o.names, o.units, o.fn, scale=o.scale))\n",
        encoding="utf-8",
    )
    code = (
        "from auvpf.tasks.config import from_mapping\n"
        "from auvpf.tasks import make_core\n"
        "c = from_mapping({'plugins': ['plug_fresh'], 'observation': 'fresh_obs'})\n"
        "print(c.observation, make_core('path', c).obs_size)\n"
    )
    assert fresh_python(code, tmp_path).split() == ["fresh_obs", "10"]
    with pytest.raises(ConfigError, match=r"plugins = \['no_such_mod'\]: module 'no_such_mod'"):
        from_mapping({"plugins": ["no_such_mod"]})
