"""The forward-looking sonar: analytic ranges against a brute-force march, pooling, noise."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import ConfigError, TaskConfig, make_core
from auvpf.tasks.obstacles import ObstacleConfig, init_obstacles
from auvpf.tasks.sonar import (
    SonarConfig,
    attitude_matrix,
    pool_matrix,
    ray_directions,
    sonar_ranges,
)

SC = SonarConfig()  # 15 x 15 rays over 140 x 140 deg, 25 m
CENTRE = 7 * 15 + 7  # the ray straight ahead


def _ranges(oc, pos, theta=0.0, psi=0.0, sc=SC):
    eta = jnp.asarray([*pos, theta, psi], jnp.float32)
    return np.asarray(sonar_ranges(sc, eta, init_obstacles(oc)), np.float64)


def _march(oc, pos, theta, psi, sc=SC, step=2e-3):
    """The first point along each ray inside the scene's obstacles, found by stepping."""
    R = np.asarray(attitude_matrix(jnp.float32(theta), jnp.float32(psi)), np.float64)
    d = ray_directions(sc).astype(np.float64) @ R.T
    t = np.arange(0.0, sc.range_m + step, step)
    pts = np.asarray(pos)[None, None, :] + t[None, :, None] * d[:, None, :]  # (R, T, 3)
    inside = np.zeros(pts.shape[:2], bool)
    for n, e, dd, r in oc.spheres:
        inside |= np.linalg.norm(pts - [n, e, dd], axis=-1) <= r
    for n, e, r, z0, z1 in oc.cylinders:
        radial = np.hypot(pts[..., 0] - n, pts[..., 1] - e) <= r
        inside |= radial & (pts[..., 2] >= z0) & (pts[..., 2] <= z1)
    if oc.seabed is not None:
        inside |= pts[..., 2] >= oc.seabed
    first = np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)
    return np.where(first >= 0, t[first], sc.range_m)


def test_the_body_rays_are_unit_and_the_middle_one_looks_straight_ahead():
    d = ray_directions(SC)
    assert d.shape == (225, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(d[CENTRE], [1.0, 0.0, 0.0], atol=1e-7)
    # the corners: 70 deg to port and up, 70 deg to starboard and down
    a = math.radians(70.0)
    np.testing.assert_allclose(d[0], [math.cos(a) ** 2, -math.cos(a) * math.sin(a),
                                      -math.sin(a)], atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(d[-1], [math.cos(a) ** 2, math.cos(a) * math.sin(a),
                                       math.sin(a)], atol=1e-6)  # fmt: skip


def test_a_ray_straight_at_a_sphere_returns_distance_minus_radius_and_a_miss_the_range():
    oc = ObstacleConfig(spheres=((20.0, 0.0, 30.0, 4.0),))
    r = _ranges(oc, (0.0, 0.0, 30.0))
    assert r[CENTRE] == pytest.approx(16.0, abs=1e-4)
    behind = _ranges(ObstacleConfig(spheres=((-20.0, 0.0, 30.0, 4.0),)), (0.0, 0.0, 30.0))
    np.testing.assert_array_equal(behind, 25.0)
    beyond = _ranges(ObstacleConfig(spheres=((40.0, 0.0, 30.0, 4.0),)), (0.0, 0.0, 30.0))
    np.testing.assert_array_equal(beyond, 25.0)  # nothing within 25 m
    # heading east: the same sphere geometry turned by 90 deg
    east = _ranges(ObstacleConfig(spheres=((0.0, 20.0, 30.0, 4.0),)), (0.0, 0.0, 30.0),
                   psi=math.pi / 2)  # fmt: skip
    np.testing.assert_allclose(east, r, atol=1e-4)
    inside = _ranges(oc, (20.0, 1.0, 30.0))
    np.testing.assert_array_equal(inside, 0.0)


@pytest.mark.parametrize(
    ("oc", "pos", "theta", "psi"),
    [
        (ObstacleConfig(spheres=((15.0, 6.0, 25.0, 5.0), (8.0, -9.0, 36.0, 3.0))),
         (0.0, 0.0, 30.0), 0.2, 0.3),
        (ObstacleConfig(cylinders=((12.0, 3.0, 2.0, 0.0, 80.0),)), (0.0, 0.0, 30.0), 0.0, 0.1),
        (ObstacleConfig(cylinders=((8.0, 0.0, 5.0, 40.0, 80.0),)), (0.0, 0.0, 30.0), -0.3, 0.0),
        (ObstacleConfig(seabed=40.0, spheres=((10.0, 0.0, 30.0, 2.0),)), (0.0, 0.0, 30.0),
         -0.4, 0.0),
    ],
)  # fmt: skip
def test_every_ray_agrees_with_a_brute_force_march(oc, pos, theta, psi):
    got = _ranges(oc, pos, theta, psi)
    want = _march(oc, pos, theta, psi)
    assert (want < 25.0).sum() > 5  # the scene is seen by several rays
    np.testing.assert_allclose(got, want, atol=3e-3)


def test_a_cylinder_from_the_side_and_one_whose_span_is_below():
    side = ObstacleConfig(cylinders=((10.0, 0.0, 2.0, 0.0, 80.0),))
    assert _ranges(side, (0.0, 0.0, 30.0))[CENTRE] == pytest.approx(8.0, abs=1e-4)
    below = ObstacleConfig(cylinders=((10.0, 0.0, 2.0, 40.0, 80.0),))
    assert _ranges(below, (0.0, 0.0, 30.0))[CENTRE] == 25.0  # level ray passes over its top
    # pitched 45 deg nose down, the straight-ahead ray meets the top cap at depth 40
    r = _ranges(below, (0.0, 0.0, 30.0), theta=-math.pi / 4)[CENTRE]
    assert r == pytest.approx(10.0 * math.sqrt(2.0), abs=1e-4)  # at (10, 0, 40): inside R


def test_the_seabed_at_a_known_pitch():
    oc = ObstacleConfig(seabed=40.0)
    down = _ranges(oc, (0.0, 0.0, 30.0), theta=-math.radians(30.0))
    assert down[CENTRE] == pytest.approx(10.0 / math.sin(math.radians(30.0)), abs=1e-4)
    level = _ranges(oc, (0.0, 0.0, 30.0))
    assert level[CENTRE] == 25.0
    # the bottom row at 70 deg down, level vehicle: 10 / sin 70 along the middle column
    assert level[14 * 15 + 7] == pytest.approx(10.0 / math.sin(math.radians(70.0)), abs=1e-4)


def test_pooling_takes_the_nearest_range_of_each_cell():
    m = pool_matrix((15, 15), (8, 8))
    assert m.shape == (64, 225) and m.sum(axis=0).tolist() == [1] * 225
    assert m.sum(axis=1).max() == 4 and m.sum(axis=1).min() == 1  # 2 x 2 cells, the last 1 x 1
    assert m[3 * 8 + 3, CENTRE]  # rows 6-7, columns 6-7


def test_the_sonar_observation_of_a_core():
    oc = ObstacleConfig(spheres=((20.0, 0.0, 30.0, 4.0),))
    cfg = TaskConfig(obstacles=oc, observation="invariant_tau_uqr_sonar")
    core = make_core("fixed", cfg, waypoints=[[0, 0, 30], [200, 0, 30]])
    assert core.obs_size == 11 + 64
    _, obs = core.reset(jax.random.key(0), jnp.asarray([0.0, 0.0, 0.5, 1.0]))
    sonar = np.asarray(obs[11:]).reshape(8, 8)
    assert sonar[3, 3] == pytest.approx(16.0 / 25.0, abs=1e-5)
    assert sonar[0, 0] == 1.0 and sonar.min() == sonar[3, 3]
    free = make_core("fixed", cfg.replace(obstacles=ObstacleConfig()),
                     waypoints=[[0, 0, 30], [200, 0, 30]])  # fmt: skip
    _, obs_free = free.reset(jax.random.key(0), jnp.asarray([0.0, 0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(np.asarray(obs_free[11:]), 1.0)
    np.testing.assert_array_equal(np.asarray(obs_free[:11]), np.asarray(obs[:11]))


def test_sonar_noise_perturbs_hits_only_and_is_reproducible():
    oc = ObstacleConfig(spheres=((20.0, 0.0, 30.0, 4.0),))
    cfg = TaskConfig(obstacles=oc, observation="invariant_tau_uqr_sonar",
                     sonar=SonarConfig(noise_m=0.5))  # fmt: skip
    core = make_core("fixed", cfg, waypoints=[[0, 0, 30], [200, 0, 30]])
    ov = jnp.asarray([0.0, 0.0, 0.5, 1.0])
    s, obs = core.reset(jax.random.key(3), ov)
    _, again = core.reset(jax.random.key(3), ov)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(again))
    sonar = np.asarray(obs[11:]).reshape(8, 8)
    assert sonar[0, 0] == 1.0  # a miss has no echo and no noise
    assert sonar[3, 3] != pytest.approx(16.0 / 25.0, abs=1e-6)
    assert abs(sonar[3, 3] * 25.0 - 16.0) < 5 * 0.5
    s2, obs2, *_ = core.step(s, jnp.zeros(3))
    assert not np.array_equal(np.asarray(obs2[11:]), np.asarray(obs[11:]))  # a new draw


def test_sonar_config_refusals():
    with pytest.raises(
        ConfigError, match=r"sonar.range_m = 0 is out of range: must be in \[1, 500\] m"
    ):
        TaskConfig(sonar=SonarConfig(range_m=0))
    with pytest.raises(ConfigError, match=r"sonar\.fov_deg"):
        TaskConfig(sonar=SonarConfig(fov_deg=(140.0, 200.0)))
    with pytest.raises(ConfigError, match=r"sonar.noise_m = -1"):
        TaskConfig(sonar=SonarConfig(noise_m=-1))
    with pytest.raises(ConfigError, match="fewer rays than the observation's pooled grid"):
        TaskConfig(sonar=SonarConfig(rays=(4, 15)), observation="invariant_tau_uqr_sonar")
    TaskConfig(sonar=SonarConfig(rays=(4, 15)))  # no sonar observation: fine
