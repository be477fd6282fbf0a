"""The path families: each generator's geometry against its mission's definition, the
padding rule, the depth band and the on-path start."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from auvpf.tasks import families as fam
from auvpf.tasks.config import ConfigError, PathConfig, TaskConfig
from auvpf.tasks.core import make_core
from auvpf.tasks.paths import PATH_GENERATORS, get_path_generator

PC = PathConfig()
KEYS = range(12)


def _paths(name: str, pc: PathConfig = PC) -> list[np.ndarray]:
    gen = get_path_generator(name)
    fn = jax.jit(lambda k: gen.fn(k, pc))
    out = []
    for s in KEYS:
        wp, n = fn(jax.random.key(s))
        wp, n = np.asarray(wp, float), int(n)
        assert wp.shape == (gen.rows(pc), 3)
        assert np.all(wp[n:] == wp[n - 1]), "rows past the last valid one repeat it"
        out.append(wp[:n])
    return out


def _legs(wp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = np.diff(wp, axis=0)
    horiz = np.linalg.norm(d[:, :2], axis=1)
    course = np.arctan2(d[:, 1], d[:, 0])
    climb = np.degrees(np.arctan2(-d[:, 2], horiz))
    return horiz, course, climb


def _turns_deg(course: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs((np.diff(course) + np.pi) % (2 * np.pi) - np.pi))


def test_every_family_is_a_registered_generator_with_a_mission():
    assert set(fam.FAMILIES) <= set(PATH_GENERATORS)
    for name in fam.FAMILIES:
        assert fam.family_doc(name)
        TaskConfig(paths=PathConfig(generator=name))  # accepted by the task config


@pytest.mark.parametrize("name", fam.FAMILIES)
def test_waypoints_stay_in_the_depth_band(name):
    pc = PathConfig(depth=(20.0, 60.0))
    for wp in _paths(name, pc):
        assert wp[:, 2].min() >= 20.0 - 1e-4 and wp[:, 2].max() <= 60.0 + 1e-4
        assert np.all(np.linalg.norm(np.diff(wp, axis=0), axis=1) > PC.start_offset[0] + 5.0)


def test_lawnmower_is_parallel_lines_joined_by_cross_legs_at_one_depth():
    for wp in _paths("lawnmower"):
        n = len(wp)
        assert n % 2 == 0 and fam.LAWNMOWER_LINES[0] <= n // 2 <= fam.LAWNMOWER_LINES[1]
        assert np.ptp(wp[:, 2]) < 1e-4  # one depth
        horiz, course, _ = _legs(wp)
        lines, cross = horiz[0::2], horiz[1::2]
        assert np.allclose(lines, lines[0], atol=1e-3)  # every line equally long
        assert fam.LAWNMOWER_LENGTH[0] <= lines[0] <= fam.LAWNMOWER_LENGTH[1]
        assert np.all((cross >= fam.LAWNMOWER_SPACING[0] - 1e-3)
                      & (cross <= fam.LAWNMOWER_SPACING[1] + 1e-3))  # fmt: skip
        turns = _turns_deg(course)
        assert np.allclose(turns, 90.0, atol=1e-2)  # each turnaround: two 90° corners
        # consecutive lines run opposite ways: a 180° turnaround
        assert np.allclose(_turns_deg(course[0::2]), 180.0, atol=1e-2)


def test_transect_has_long_legs_gentle_turns_and_shallow_climbs():
    for wp in _paths("transect"):
        length = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        horiz, course, climb = _legs(wp)
        assert fam.TRANSECT_LEGS[0] <= len(length) <= fam.TRANSECT_LEGS[1]
        assert np.all(length <= fam.TRANSECT_LENGTH[1] + 1e-2)
        assert np.all(horiz >= fam.TRANSECT_LENGTH[0] * math.cos(math.radians(5.0)) - 1e-2)
        assert np.all(_turns_deg(course) <= fam.TRANSECT_TURN_DEG + 1e-3)
        assert np.all(np.abs(climb) <= fam.TRANSECT_CLIMB_DEG + 1e-3)


def test_helix_points_lie_on_one_circle_with_a_constant_climb():
    for wp in _paths("helix"):
        # the circle through the first three points: every point lies on it
        a, b, c = wp[0, :2], wp[1, :2], wp[2, :2]
        m = np.array([b - a, c - a])
        rhs = 0.5 * np.array([b @ b - a @ a, c @ c - a @ a])
        centre = np.linalg.solve(m, rhs)
        r = np.linalg.norm(wp[:, :2] - centre, axis=1)
        assert np.allclose(r, r[0], rtol=1e-4)
        assert fam.HELIX_RADIUS[0] - 1e-3 <= r[0] <= fam.HELIX_RADIUS[1] + 1e-3
        dz = np.diff(wp[:, 2])
        assert np.allclose(dz, dz[0], atol=1e-3) and abs(dz[0]) > 0  # one way, evenly
        # each chord spans HELIX_STEP_DEG of arc, turning the same way
        ang = np.unwrap(np.arctan2(*(wp[:, :2] - centre)[:, ::-1].T))
        assert np.allclose(np.abs(np.diff(ang)), math.radians(fam.HELIX_STEP_DEG), atol=1e-4)
        turns = (len(wp) - 1) * fam.HELIX_STEP_DEG / 360.0
        assert fam.HELIX_TURNS[0] - 0.05 <= turns <= fam.HELIX_TURNS[1] + 0.05
        _, _, climb = _legs(wp)
        assert np.all(np.abs(climb) <= fam.HELIX_CLIMB_DEG[1] + 1e-3)


def test_yoyo_alternates_dives_and_climbs_of_the_family_angles():
    for wp in _paths("yoyo"):
        _, course, climb = _legs(wp)
        dz = np.diff(wp[:, 2])
        assert np.all(np.sign(dz[1:]) == -np.sign(dz[:-1]))  # dive, climb, dive, ...
        steep = np.abs(climb)
        assert np.all(steep <= fam.YOYO_CLIMB_DEG[1] + 1e-3)
        assert np.all(steep >= fam.YOYO_CLIMB_DEG[0] - 1e-3)
        assert np.all(_turns_deg(course) <= 2 * fam.YOYO_TURN_DEG + 1e-3)


def test_loop_closes_at_its_start_around_a_centre():
    for wp in _paths("loop"):
        assert np.allclose(wp[-1], wp[0], atol=1e-4)  # closed
        corners = wp[:-1]
        assert fam.LOOP_VERTICES[0] <= len(corners) <= fam.LOOP_VERTICES[1]
        assert np.ptp(corners[:, 2]) <= 2 * fam.LOOP_DEPTH + 1e-4
        _, course, _ = _legs(wp)
        turn = (np.diff(course) + np.pi) % (2 * np.pi) - np.pi
        # once around (a simple polygon): the signed turns, the closing one included, add
        # up to one full turn, and the corners wind once about their centroid
        closing = (course[0] - course[-1] + np.pi) % (2 * np.pi) - np.pi
        assert abs(np.sum(turn) + closing) == pytest.approx(2 * math.pi, abs=1e-3)
        rel = wp[:, :2] - corners[:, :2].mean(axis=0)
        winding = np.sum(np.diff(np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))))
        assert abs(winding) == pytest.approx(2 * math.pi, abs=1e-3)


def test_multileg_keeps_its_definition():
    # the multi-leg suites' generator (suite:val's paths are pinned in test_regression_pins)
    for wp in _paths("multileg"):
        length = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        _, course, climb = _legs(wp)
        assert np.all((length >= 50.0 - 1e-3) & (length <= 250.0 + 1e-3))
        assert np.all(_turns_deg(course) <= 150.0 + 1e-3)
        assert np.all(np.abs(climb) <= 25.0 + 1e-2)


def test_on_path_start_points_along_the_first_leg_level():
    for name in ("lawnmower", "helix", "multileg"):
        core = make_core("path", config=TaskConfig(
            paths=PathConfig(generator=name, start_heading="path")))  # fmt: skip
        drawn = make_core("path", config=TaskConfig(paths=PathConfig(generator=name)))
        for s in range(4):
            st, _ = core.reset(jax.random.key(s))
            st_d, _ = drawn.reset(jax.random.key(s))
            wp = np.asarray(st.waypoints, float)
            assert np.array_equal(wp, np.asarray(st_d.waypoints))  # the same path
            d = wp[1] - wp[0]
            assert float(st.eta[4]) == pytest.approx(math.atan2(d[1], d[0]), abs=1e-6)
            assert float(st.eta[3]) == 0.0
            assert np.allclose(np.asarray(st.eta[:3]), wp[0])


def test_a_wrong_start_heading_is_refused_in_one_line():
    with pytest.raises(ConfigError, match=r"paths.start_heading = 'north' \(known: drawn, path\)"):
        PathConfig(start_heading="north")


def test_the_mixture_draws_every_family_and_pads_to_the_largest():
    gen = get_path_generator("families")
    rows = gen.rows(PC)
    assert rows == max(get_path_generator(f).rows(PC) for f in fam.FAMILIES)
    fn = jax.jit(lambda k: gen.fn(k, PC))
    k_f, k_p = jax.random.split(jax.random.key(7))
    which = int(jax.random.randint(k_f, (), 0, len(fam.FAMILIES)))
    wp, n = fn(jax.random.key(7))
    own, n_own = get_path_generator(fam.FAMILIES[which]).fn(k_p, PC)
    assert int(n) == int(n_own)
    assert np.array_equal(np.asarray(wp)[: int(n)], np.asarray(own)[: int(n)])
    assert np.all(np.asarray(wp)[int(n) :] == np.asarray(wp)[int(n) - 1])
    seen = set()
    for s in range(60):
        k_f, _ = jax.random.split(jax.random.key(s))
        seen.add(int(jax.random.randint(k_f, (), 0, len(fam.FAMILIES))))
    assert seen == set(range(len(fam.FAMILIES)))
