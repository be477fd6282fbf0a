"""Generated obstacle scenes: where each generator puts its obstacles, seeds, the suites."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf import seeds
from auvpf.tasks import ConfigError, TaskConfig, make_core
from auvpf.tasks.obstacle_generators import OBSTACLE_GENERATORS, generate
from auvpf.tasks.obstacles import ObstacleConfig, init_obstacles

WP = jnp.asarray([[0.0, 0.0, 30.0], [200.0, 0.0, 30.0], [200.0, 0.0, 30.0]], jnp.float32)
N = jnp.int32(2)  # the third row is padding


def _draw(name: str, k: int):
    return jax.tree_util.tree_map(np.asarray, OBSTACLE_GENERATORS[name](jax.random.key(k), WP, N))


@pytest.mark.parametrize("k", range(5))
def test_sphere_wall_piles_and_seabed_sit_where_they_are_declared(k):
    s = _draw("sphere", k)
    (n, e, d, r), ok = s.spheres[0], s.sphere_ok
    assert ok.tolist() == [True] and not s.cylinder_ok.any() and not s.seabed_ok
    assert 60.0 <= n <= 140.0 and e == pytest.approx(0.0, abs=1e-5) and d == pytest.approx(30.0)
    assert 4.0 <= r <= 10.0
    w = _draw("wall", k)
    rows = w.cylinders[w.cylinder_ok]
    assert len(rows) == 5 and np.ptp(rows[:, 0]) < 1e-4 and 60.0 <= rows[0, 0] <= 140.0
    np.testing.assert_allclose(np.diff(np.sort(rows[:, 1])), 6.0, atol=1e-4)  # touching piles
    assert abs(rows[:, 1].mean()) <= 8.0 and np.all(rows[:, 2] == 3.0)
    assert np.all((rows[:, 3] <= 30.0 - 8.0) & (rows[:, 3] >= 30.0 - 15.0))
    assert np.all((rows[:, 4] >= 30.0 + 8.0) & (rows[:, 4] <= 30.0 + 15.0))
    p = _draw("piles", k)
    assert p.cylinder_ok.all() and len(p.cylinders) == 8
    assert np.all((p.cylinders[:, 0] >= 50.0) & (p.cylinders[:, 0] <= 150.0))
    assert np.all(np.abs(p.cylinders[:, 1]) <= 15.0)
    assert np.all((p.cylinders[:, 2] >= 0.5) & (p.cylinders[:, 2] <= 2.0))
    assert np.all(p.cylinders[:, 3] == 0.0) and np.all(p.cylinders[:, 4] == 80.0)
    b = _draw("seabed", k)
    assert b.seabed_ok and 32.0 <= b.seabed <= 36.0 and not b.sphere_ok.any()


def test_mixed_draws_each_kind_and_a_seed_is_reproducible():
    kinds = set()
    for k in range(40):
        m = _draw("mixed", k)
        kinds.add((bool(m.sphere_ok.any()), int(m.cylinder_ok.sum()), bool(m.seabed_ok)))
    assert kinds == {(True, 0, False), (False, 5, False), (False, 8, False), (False, 0, True)}
    a, b = _draw("piles", 7), _draw("piles", 7)
    np.testing.assert_array_equal(a.cylinders, b.cylinders)
    assert not np.array_equal(a.cylinders, _draw("piles", 8).cylinders)


def test_generated_rows_follow_the_configured_ones_and_the_shallower_seabed_wins():
    oc = ObstacleConfig(spheres=((5.0, 5.0, 5.0, 1.0),), seabed=34.5, generator="seabed")
    assert oc.shape == (2, 8)
    fixed = init_obstacles(oc)
    out = jax.tree_util.tree_map(np.asarray, generate("seabed", jax.random.key(0), WP, N, fixed))
    assert out.sphere_ok.tolist() == [True, False]
    np.testing.assert_array_equal(out.spheres[0], [5.0, 5.0, 5.0, 1.0])
    drawn = float(_draw("seabed", 0).seabed)
    assert out.seabed == pytest.approx(min(34.5, drawn))


def test_a_core_with_a_generator_draws_its_scene_at_reset():
    cfg = TaskConfig(obstacles=ObstacleConfig(generator="sphere"))
    core = make_core("fixed", cfg, waypoints=np.asarray(WP[:2]))
    s1, _ = core.reset(jax.random.key(1))
    s2, _ = core.reset(jax.random.key(2))
    assert bool(s1.obst.sphere_ok[0]) and float(s1.obst.spheres[0, 1]) == pytest.approx(0.0)
    assert float(s1.obst.spheres[0, 0]) != float(s2.obst.spheres[0, 0])
    with pytest.raises(ConfigError, match=r"obstacles\.generator = 'rock'"):
        ObstacleConfig(generator="rock").check()


def test_the_obstacle_suites_take_their_own_disjoint_seeds():
    from auvpf.evaluation.scenarios import make_scenario

    for name, rng in (("suite:obstacles-val", seeds.OBSTACLES_VAL),
                      ("suite:obstacles-test", seeds.OBSTACLES_TEST)):  # fmt: skip
        sc = make_scenario(name)
        assert [s for _, s, _ in sc.runs] == list(rng)
        oc = sc.make_core().config.obstacles
        assert oc.generator == "mixed" and sc.make_core().config.paths.generator == "multileg"
    assert not set(seeds.OBSTACLES_VAL) & set(seeds.OBSTACLES_TEST)
    with pytest.raises(ValueError, match="has 50 paths"):
        make_scenario("suite:obstacles-val", seeds=51)


def test_obstacles_near_a_waypoint_of_a_turning_path_are_left_out():
    """The last waypoint lies on the middle of the first leg, where the generators place
    their obstacles: what comes within KEEP_CLEAR of it is dropped, the rest kept."""
    from auvpf.tasks.obstacle_generators import KEEP_CLEAR
    from auvpf.tasks.obstacles import clearance

    wp = jnp.asarray([[0, 0, 30], [200, 0, 30], [100, 60, 30], [100, 0, 30]], jnp.float32)
    empty = init_obstacles(ObstacleConfig(generator="mixed"))
    kept = dropped = 0
    for k in range(30):
        for name in ("sphere", "wall", "piles"):
            o = generate(name, jax.random.key(k), wp, jnp.int32(4), empty)
            raw = OBSTACLE_GENERATORS[name](jax.random.key(k), wp, jnp.int32(4))
            n_raw = int(raw.sphere_ok.sum() + raw.cylinder_ok.sum())
            n_kept = int(o.sphere_ok.sum() + o.cylinder_ok.sum())
            kept, dropped = kept + n_kept, dropped + n_raw - n_kept
            for p in wp:
                assert float(clearance(p, o)) >= KEEP_CLEAR - 1e-4
    assert kept > 0 and dropped > 0
