"""Obstacles in the core: analytic clearances, padding, batching, the collision failure."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import ConfigError, TaskConfig, from_mapping, make_core
from auvpf.tasks.core import FAILURE_COLLISION, FAILURE_REASONS
from auvpf.tasks.obstacles import FAR, ObstacleConfig, clearance, init_obstacles

P = jnp.asarray


def _clear(oc: ObstacleConfig, p) -> float:
    return float(clearance(jnp.asarray(p, jnp.float32), init_obstacles(oc)))


def test_sphere_clearance_is_distance_to_centre_minus_radius():
    oc = ObstacleConfig(spheres=((100.0, 0.0, 30.0, 8.0),))
    assert _clear(oc, [90.0, 0.0, 30.0]) == pytest.approx(2.0, abs=1e-5)
    assert _clear(oc, [100.0, 3.0, 26.0]) == pytest.approx(5.0 - 8.0, abs=1e-5)  # inside
    assert _clear(oc, [0.0, 0.0, 30.0]) == pytest.approx(92.0, abs=1e-4)


def test_cylinder_clearance_side_cap_rim_and_inside():
    oc = ObstacleConfig(cylinders=((0.0, 0.0, 3.0, 20.0, 80.0),))
    assert _clear(oc, [10.0, 0.0, 50.0]) == pytest.approx(7.0, abs=1e-5)  # from the side
    assert _clear(oc, [0.0, 1.0, 10.0]) == pytest.approx(10.0, abs=1e-5)  # above the top cap
    assert _clear(oc, [0.0, 0.0, 85.0]) == pytest.approx(5.0, abs=1e-5)  # below the bottom
    assert _clear(oc, [7.0, 0.0, 10.0]) == pytest.approx(math.hypot(4.0, 10.0), abs=1e-5)
    assert _clear(oc, [1.0, 0.0, 50.0]) == pytest.approx(-2.0, abs=1e-5)  # inside: to the wall
    assert _clear(oc, [0.0, 0.0, 22.0]) == pytest.approx(-2.0, abs=1e-5)  # inside: to the cap


def test_seabed_clearance_is_the_depth_difference_and_the_nearest_obstacle_wins():
    oc = ObstacleConfig(seabed=90.0)
    assert _clear(oc, [5.0, -3.0, 30.0]) == pytest.approx(60.0)
    oc = ObstacleConfig(spheres=((0.0, 0.0, 80.0, 5.0),), seabed=90.0,
                        cylinders=((0.0, 50.0, 2.0, 0.0, 90.0),))  # fmt: skip
    assert _clear(oc, [0.0, 0.0, 60.0]) == pytest.approx(15.0, abs=1e-5)  # sphere: 20 - 5
    assert _clear(oc, [0.0, 0.0, 88.0]) == pytest.approx(2.0, abs=1e-5)  # seabed
    assert _clear(oc, [0.0, 45.0, 40.0]) == pytest.approx(3.0, abs=1e-5)  # cylinder


def test_empty_slots_are_ignored_and_no_obstacle_is_far():
    oc = ObstacleConfig(spheres=((10.0, 0.0, 0.0, 1.0),), slots=(4, 3))
    o = init_obstacles(oc)
    assert o.spheres.shape == (4, 4) and o.cylinders.shape == (3, 5)
    assert np.asarray(o.sphere_ok).tolist() == [True, False, False, False]
    # the empty rows (zeros, radius 1) would be at 0 m from the origin if they counted
    assert float(clearance(P([0.0, 0.0, 0.0]), o)) == pytest.approx(9.0)
    empty = init_obstacles(ObstacleConfig(slots=(2, 2)))
    assert float(clearance(P([0.0, 0.0, 0.0]), empty)) == FAR


def test_clearance_vmaps_over_positions_and_scenes():
    scenes = [ObstacleConfig(spheres=((float(k), 0.0, 0.0, 1.0),), slots=(2, 1)) for k in range(3)]
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *map(init_obstacles, scenes))
    pos = P([[10.0, 0.0, 0.0], [0.0, 5.0, 0.0], [2.0, 0.0, 3.0]], jnp.float32)
    got = np.asarray(jax.jit(jax.vmap(clearance))(pos, stacked))
    want = [10.0 - 0.0 - 1.0, math.hypot(1.0, 5.0) - 1.0, 3.0 - 1.0]
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_obstacle_free_task_has_no_obstacle_state_and_no_clearance():
    core = make_core("fixed", waypoints=[[0, 0, 30], [100, 0, 30]])
    s, _ = core.reset(jax.random.key(0))
    assert s.obst is None
    _, _, _, _, _, info = core.step(s, jnp.zeros(3))
    assert "clearance" not in info


def test_running_into_a_sphere_ends_as_a_collision_at_the_safety_radius():
    """Full thrust straight at a sphere on the path: the episode ends as a collision at the
    first step whose clearance is below the safety radius, about 2 m before its surface."""
    oc = ObstacleConfig(spheres=((40.0, 0.0, 30.0, 5.0),), safety_radius=2.0)
    core = make_core("fixed", TaskConfig(obstacles=oc), waypoints=[[0, 0, 30], [200, 0, 30]])
    s, _ = core.reset(jax.random.key(0), jnp.asarray([0.0, 0.0, 1.5, 1.5]))
    step = jax.jit(core.step)
    clears = []
    for _ in range(400):
        s, _, reward, term, _, info = step(s, jnp.asarray([1.0, 0.0, 0.0]))
        clears.append(float(info["clearance"]))
        if bool(term):
            break
    assert bool(term) and int(info["failure"]) == FAILURE_COLLISION
    assert FAILURE_REASONS[FAILURE_COLLISION] == "collision"
    assert clears[-1] < 2.0 <= clears[-2]
    # the clearance is the analytic one of the position the step reports
    p = np.asarray(info["eta"][:3], np.float64)
    assert clears[-1] == pytest.approx(np.linalg.norm(p - [40.0, 0.0, 30.0]) - 5.0, abs=1e-3)
    assert float(reward) < -TaskConfig().failure_penalty / 2


def test_collision_state_runs_through_the_gymnasium_env():
    import gymnasium as gym

    from auvpf.envs import register_envs

    register_envs()
    oc = ObstacleConfig(spheres=((30.0, 0.0, 30.0, 4.0),))
    env = gym.make("auvpf/PathFollowing-v0", waypoints=np.array([[0, 0, 30], [200, 0, 30.0]]),
                   config=TaskConfig(obstacles=oc))  # fmt: skip
    env.reset(seed=0, options={"psi": 0.0, "theta": 0.0, "u": 1.5, "u_d": 1.5})
    for _ in range(400):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
        if term or trunc:
            break
    env.close()
    assert term and info["failure_reason"] == "collision"


def test_obstacle_config_from_a_mapping_and_its_refusals():
    cfg = from_mapping({"obstacles": {"spheres": [[1, 2, 3, 4]], "seabed": 90,
                                      "cylinders": [[0, 0, 2, 0, 50]]}})  # fmt: skip
    assert cfg.obstacles.spheres == ((1.0, 2.0, 3.0, 4.0),)
    assert cfg.obstacles.cylinders == ((0.0, 0.0, 2.0, 0.0, 50.0),)
    assert cfg.obstacles.seabed == 90.0
    hash(cfg)  # a static argument of jit
    assert TaskConfig().replace(obstacles=cfg.to_dict()["obstacles"]) == cfg
    with pytest.raises(ConfigError, match=r"obstacles.spheres\[1\]: radius = -1"):
        ObstacleConfig(spheres=((0, 0, 0, 1), (0, 0, 0, -1))).check()
    with pytest.raises(ConfigError, match=r"obstacles.cylinders\[0\]: z = \[5, 1\]"):
        TaskConfig(obstacles=ObstacleConfig(cylinders=((0, 0, 1, 5, 1),)))
    with pytest.raises(ConfigError, match="safety_radius = 30"):
        TaskConfig(obstacles=ObstacleConfig(safety_radius=30))
    with pytest.raises(ConfigError, match="seabed = 0"):
        TaskConfig(obstacles=ObstacleConfig(seabed=0))
