"""Switching by passing (``TaskConfig.waypoint_switching = "passing"``, docs/model.md).

Intermediate waypoints also switch when the along-track position passes the leg's end;
the last waypoint is reached only within R_T, and on the last leg the LOS point is held
at it. The positions are placed by hand on a path with one 90° turn, so every expected
segment, angle and LOS point is worked out by hand.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.guidance import los_guidance, switch_waypoint
from auvpf.tasks import ConfigError, TaskConfig, make_core
from auvpf.tasks.config import CONTROLLER_FIELDS

# east 100 m, then north 100 m, at 20 m depth
WP = jnp.array([[0.0, 0.0, 20.0], [100.0, 0.0, 20.0], [100.0, 100.0, 20.0]])
N = jnp.array(3)


def test_an_intermediate_waypoint_passed_outside_the_sphere_switches():
    pos = jnp.array([100.5, -6.0, 20.0])  # 0.5 m past the leg's end, 6.02 m from WP1
    i, done = switch_waypoint(pos, WP, jnp.array(0), N, 5.0)
    assert int(i) == 0 and not bool(done)  # eqs. 6-7: still on the first leg
    i, done = switch_waypoint(pos, WP, jnp.array(0), N, 5.0, passing=True)
    assert int(i) == 1 and not bool(done)
    before = jnp.array([99.5, -6.0, 20.0])  # not yet past: no switch either way
    assert int(switch_waypoint(before, WP, jnp.array(0), N, 5.0, passing=True)[0]) == 0


def test_the_rule_may_be_each_episodes_own_boolean():
    """A lane-guidance core passes the rule as an array (vmapped over episodes)."""
    pos = jnp.array([[100.5, -6.0, 20.0]] * 2)  # past WP1's leg end, outside the sphere
    rule = jnp.array([True, False])
    i, done = jax.vmap(lambda p, r: switch_waypoint(p, WP, jnp.array(0), N, 5.0, passing=r))(
        pos, rule
    )
    assert i.tolist() == [1, 0] and done.tolist() == [False, False]
    i, _ = switch_waypoint(pos[0], WP, jnp.array(0), N, 5.0, passing=jnp.array(False))
    assert int(i) == 0  # a false array is the sphere rule


def test_the_last_waypoint_is_reached_within_the_sphere_only():
    past = jnp.array([100.0, 100.5, 20.0])  # 0.5 m past WP2, on the leg
    i, done = switch_waypoint(past, WP, jnp.array(1), N, 5.0, passing=True)
    assert int(i) == 1 and bool(done)  # within R_T: reached
    wide = jnp.array([94.0, 100.5, 20.0])  # past the end, 6.02 m from WP2
    i, done = switch_waypoint(wide, WP, jnp.array(1), N, 5.0, passing=True)
    assert int(i) == 1 and not bool(done)  # passing the last waypoint is not reaching it
    # the existing along_track_switching counts it as reached
    assert bool(switch_waypoint(wide, WP, jnp.array(1), N, 5.0, along_track_switching=True)[1])


def test_the_los_point_is_held_at_the_last_waypoint():
    pos = jnp.array([94.0, 98.0, 20.0])  # on the last leg, 2 m before its end, 6 m west
    free = los_guidance(pos, WP, jnp.array(1), 4.0)
    np.testing.assert_allclose(free.los_point, [100.0, 102.0, 20.0], atol=1e-5)  # s + Δ = 102
    held = los_guidance(pos, WP, jnp.array(1), 4.0, hold_end=jnp.array(True))
    np.testing.assert_allclose(held.los_point, [100.0, 100.0, 20.0], atol=1e-5)
    assert float(held.psi_d) == pytest.approx(math.atan2(2.0, 6.0), abs=1e-6)
    # past the end the vehicle aims back at the waypoint
    back = los_guidance(jnp.array([100.0, 110.0, 20.0]), WP, jnp.array(1), 4.0,
                        hold_end=jnp.array(True))  # fmt: skip
    assert float(back.psi_d) == pytest.approx(-math.pi / 2, abs=1e-6)  # due south
    assert float(free.psi_d) == pytest.approx(math.atan2(4.0, 6.0), abs=1e-6)


def test_the_core_holds_the_los_point_on_the_last_leg_only():
    cfg = TaskConfig(waypoint_switching="passing")
    core = make_core("fixed", cfg, waypoints=np.asarray(WP))
    s, _ = core.reset(jax.random.key(0))
    place = lambda x, y, seg: s._replace(  # noqa: E731
        eta=jnp.asarray([x, y, 20.0, 0.0, 0.0], s.eta.dtype),
        segment=jnp.asarray(seg, s.segment.dtype),
    )
    plain = make_core("fixed", TaskConfig(), waypoints=np.asarray(WP))
    # last leg, 2 m before its end and 6 m west: the held LOS point is WP2 itself
    _, psi_d, _ = core._desired(place(94.0, 98.0, 1))
    assert float(psi_d) == pytest.approx(math.atan2(2.0, 6.0), abs=1e-5)
    _, psi_d, _ = plain._desired(place(94.0, 98.0, 1))
    assert float(psi_d) == pytest.approx(math.atan2(4.0, 6.0), abs=1e-5)
    # first leg, 2 m before its end and 6 m south: not held (the leg's line, 2 m past WP1)
    _, psi_d, _ = core._desired(place(98.0, -6.0, 0))
    assert float(psi_d) == pytest.approx(math.atan2(6.0, 4.0), abs=1e-5)


def test_a_step_past_an_intermediate_waypoint_takes_the_next_leg():
    for rule, want in (("sphere", 0), ("passing", 1)):
        core = make_core("fixed", TaskConfig(waypoint_switching=rule), waypoints=np.asarray(WP))
        s, _ = core.reset(jax.random.key(0))
        s = s._replace(
            eta=jnp.asarray([99.95, -6.0, 20.0, 0.0, 0.0], s.eta.dtype),  # 6 m off, heading east
            nu=jnp.asarray([1.0, 0.0, 0.0, 0.0, 0.0], s.nu.dtype),
            segment=jnp.asarray(0, s.segment.dtype),
        )
        out = core.step(s, jnp.zeros(3, jnp.float32))
        assert int(out[0].segment) == want, rule


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"waypoint_switching": "cone"},
            r"waypoint_switching = 'cone' must be one of sphere, passing",
        ),
        ({"waypoint_switching": "passing", "along_track_switching": True}, r"contradict"),
    ],
)
def test_bad_switching_is_refused_by_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TaskConfig(**kwargs)


def test_it_is_a_controller_field_a_pid_file_may_carry(tmp_path):
    from auvpf.control.pid import load_pid

    assert "waypoint_switching" in CONTROLLER_FIELDS
    f = tmp_path / "pid.json"
    f.write_text(json.dumps({"gains": {}, "task": {"waypoint_switching": "passing"}}))
    assert load_pid(str(f)).task_overrides == {"waypoint_switching": "passing"}
    f.write_text(json.dumps({"gains": {}, "task": {"waypoint_switching": "cone"}}))
    with pytest.raises(ValueError, match=r"pid\.json: task config: waypoint_switching = 'cone'"):
        load_pid(str(f))
