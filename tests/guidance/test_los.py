"""3D LOS guidance, switching and track errors against hand computations (docs/model.md)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.guidance import (
    distance_to_path,
    heading_error,
    los_guidance,
    switch_waypoint,
    track_errors,
)

SEG = jnp.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]])  # north along x at 10 m depth
I0 = jnp.array(0)


def guide(pos, wp=SEG, i=I0, lookahead=4.0):
    return los_guidance(jnp.asarray(pos, jnp.float32), wp, i, lookahead)


def test_vehicle_beside_the_segment():
    g = guide([30.0, 3.0, 10.0])  # 3 m to starboard (east)
    assert float(g.along_track) == pytest.approx(30.0)
    assert float(g.cross_track) == pytest.approx(3.0)
    assert float(g.vertical_track) == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(g.los_point, [34.0, 0.0, 10.0], atol=1e-5)
    assert float(g.psi_d) == pytest.approx(np.arctan2(-3.0, 4.0))  # turn to port
    assert float(g.theta_d) == pytest.approx(0.0, abs=1e-6)


def test_vehicle_above_the_segment_commands_nose_down():
    g = guide([30.0, 0.0, 7.0])  # 3 m shallower than the path
    assert float(g.vertical_track) == pytest.approx(-3.0)
    # NED: the LOS point is deeper -> theta_d < 0 (nose down)
    assert float(g.theta_d) == pytest.approx(np.arctan2(-3.0, 4.0))
    assert float(g.theta_d) < 0


def test_vehicle_below_the_segment_commands_nose_up():
    g = guide([30.0, 0.0, 13.0])
    assert float(g.vertical_track) == pytest.approx(3.0)
    assert float(g.theta_d) == pytest.approx(np.arctan2(3.0, 4.0))


def test_deeper_los_point_on_a_descending_segment_commands_nose_down():
    wp = jnp.array([[0.0, 0.0, 0.0], [30.0, 40.0, 50.0]])  # 50 m descent over 50 m horizontal
    g = guide([0.0, 0.0, 0.0], wp=wp, lookahead=10.0)
    horiz = np.hypot(30.0, 40.0)
    assert float(g.theta_d) == pytest.approx(-np.arctan2(50.0, horiz), rel=1e-5)
    assert float(g.psi_d) == pytest.approx(np.arctan2(40.0, 30.0), rel=1e-5)


def test_vehicle_behind_and_past_the_segment():
    g = guide([-10.0, 0.0, 10.0])
    assert float(g.along_track) == pytest.approx(-10.0)
    np.testing.assert_allclose(g.los_point, [-6.0, 0.0, 10.0], atol=1e-5)
    assert float(g.psi_d) == pytest.approx(0.0, abs=1e-6)
    g = guide([110.0, 2.0, 10.0])
    assert float(g.along_track) == pytest.approx(110.0)
    assert float(g.segment_length) == pytest.approx(100.0)
    np.testing.assert_allclose(g.los_point, [114.0, 0.0, 10.0], atol=1e-4)


def test_track_errors_in_a_sloped_segment_frame():
    p0, p1 = jnp.array([0.0, 0.0, 0.0]), jnp.array([0.0, 10.0, -10.0])  # east and up at 45 deg
    pos = jnp.array([0.0, 5.0, -5.0]) + jnp.array([0.0, 1.0, 1.0]) / np.sqrt(2) * 2.0
    s, e, h, length = track_errors(pos, p0, p1)
    assert float(length) == pytest.approx(np.sqrt(200.0))
    assert float(s) == pytest.approx(np.sqrt(50.0), rel=1e-5)
    assert float(e) == pytest.approx(0.0, abs=1e-5)
    assert float(h) == pytest.approx(2.0, rel=1e-5)  # below the climbing segment
    s, e, h, _ = track_errors(jnp.array([1.0, 5.0, -5.0]), p0, p1)
    assert float(e) == pytest.approx(-1.0, abs=1e-5)  # north of an eastward path = port side


def test_switching_happens_at_radius_and_not_before():
    wp = jnp.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]])
    n = jnp.array(3)
    i, done = switch_waypoint(jnp.array([94.9, 0.0, 0.0]), wp, I0, n, 5.0)
    assert int(i) == 0 and not bool(done)
    i, done = switch_waypoint(jnp.array([95.1, 0.0, 0.0]), wp, I0, n, 5.0)
    assert int(i) == 1 and not bool(done)
    i, done = switch_waypoint(jnp.array([100.0, 94.0, 0.0]), wp, jnp.array(1), n, 5.0)
    assert int(i) == 1 and not bool(done)
    i, done = switch_waypoint(jnp.array([100.0, 96.0, 0.0]), wp, jnp.array(1), n, 5.0)
    assert int(i) == 1 and bool(done)  # last waypoint reached: i stays, the episode ends


def test_along_track_switching_option():
    wp = jnp.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]])
    pos = jnp.array([101.0, -20.0, 0.0])  # past the end, far outside R_T
    i, _ = switch_waypoint(pos, wp, I0, jnp.array(3), 5.0)
    assert int(i) == 0
    i, _ = switch_waypoint(pos, wp, I0, jnp.array(3), 5.0, along_track_switching=True)
    assert int(i) == 1


def test_heading_error_wraps_as_eq_10():
    assert float(heading_error(jnp.array(3.0), jnp.array(-3.0))) == pytest.approx(6.0 - 2 * np.pi)
    assert float(heading_error(jnp.array(-3.0), jnp.array(3.0))) == pytest.approx(2 * np.pi - 6.0)
    assert float(heading_error(jnp.array(1.0), jnp.array(0.5))) == pytest.approx(0.5)
    assert float(heading_error(jnp.array(np.pi), jnp.array(-np.pi + 1e-6))) == pytest.approx(
        -1e-6, abs=1e-5)  # fmt: skip


def test_distance_to_the_polyline_uses_the_nearest_valid_segment():
    wp = jnp.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0], [99.0, 99.0, 99.0]])
    d = distance_to_path(jnp.array([12.0, 5.0, 0.0]), wp, jnp.array(3))
    assert float(d) == pytest.approx(2.0)
    d = distance_to_path(jnp.array([-3.0, 4.0, 0.0]), wp, jnp.array(3))
    assert float(d) == pytest.approx(5.0)  # to the end point P0
    # the padded row 4 is ignored
    assert float(distance_to_path(jnp.array([99.0, 99.0, 99.0]), wp, jnp.array(3))) > 100
