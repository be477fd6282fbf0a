"""Lane-guidance cores (TaskCore.lane_guidance): the switching rule and the speed schedule
read from each episode's state give the run of the task they come from.

The rollout engine runs tasks that differ in these fields alone as one compiled group
this way (docs/evaluation.md); here each of four tasks on the paper path, stepped for
3,000 steps (two switches, slowing and corner previews), is compared
with its lane on the common lane core.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import TaskConfig, make_core
from auvpf.tasks.core import LANE_FIELDS, lane_core, lane_vector

# the residual base PID steers (zero corrections), so the schedule and the rule matter
COMMON = {"observation": "invariant_tau_uqr", "theta_d_max": 0.5236, "guidance": "ilos",
          "guidance_gain": 0.1, "residual": 0.3, "max_steps": 30_000}  # fmt: skip
VARIANTS = {
    "plain": {},
    "shipped": {
        "turn_speed": 0.5,
        "turn_angle": 1.0,
        "turn_preview": 20.0,
        "waypoint_switching": "passing",
    },
    "odd": {"turn_speed": 0.6, "turn_angle": 0.8, "turn_preview": 13.0},
}
STEPS = 3000


def _run(core, lane=None):
    def run(key):
        s, obs = core.reset(key)
        if lane is not None:
            s, obs = core.with_lane(s, lane)

        def body(c, _):
            ns, obs2, r, *_ = core.step(c, jnp.zeros(3, jnp.float32))
            return ns, (ns.eta, ns.nu, ns.segment, obs2, r)

        first = obs
        _, out = jax.lax.scan(body, s, None, length=STEPS)
        return first, out

    first, out = jax.jit(run)(jax.random.key(0))
    return [np.asarray(first)] + [np.asarray(x) for x in out]


def test_the_lane_vector_and_the_common_core():
    cores = {k: make_core("paper", TaskConfig(**COMMON, **v)) for k, v in VARIANTS.items()}
    assert len({lane_core(c) for c in cores.values()}) == 1
    assert lane_core(cores["plain"]).lane_guidance and not cores["plain"].lane_guidance
    assert LANE_FIELDS == ("waypoint_switching", "turn_speed", "turn_angle", "turn_preview")
    np.testing.assert_array_equal(lane_vector(cores["plain"].config), [0, 0, 1, 0])
    np.testing.assert_array_equal(lane_vector(cores["shipped"].config), [1, 0.5, 1, 20])
    with pytest.raises(ValueError, match="lane_core"):
        cores["plain"].with_lane(None, np.zeros(4))


@pytest.mark.slow
def test_each_lane_is_its_tasks_run():
    runs = {}
    for name, fields in VARIANTS.items():
        core = make_core("paper", TaskConfig(**COMMON, **fields))
        ref = _run(core)
        got = _run(lane_core(core), lane_vector(core.config))
        # the same arithmetic (the lane values are the core's own float32 constants);
        # float32 rounding allowed, as the engine's equivalence tests allow it
        names = ("first obs", "eta", "nu", "segment", "obs", "reward")
        for n, a, b in zip(names, got, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-4, err_msg=f"{name}: {n}")
        np.testing.assert_array_equal(got[3], ref[3])  # the same switches, step for step
        runs[name] = ref
    assert runs["plain"][3][-1] >= 2  # legs were switched
    # the lanes are read: slowing for turns changes the run
    assert np.abs(runs["shipped"][1] - runs["plain"][1]).max() > 1.0
    assert np.abs(runs["odd"][1] - runs["plain"][1]).max() > 1.0
