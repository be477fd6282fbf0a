"""The port-starboard mirror symmetry of the observations and of the trainer's batches."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.replay import Batch
from auvpf.tasks import TaskConfig, make_core
from auvpf.tasks.observations import ACTION_MIRROR, OBSERVATIONS
from auvpf.training.config import ConfigError, load_config
from auvpf.training.loop import mirror_batch

WP = np.array([[0.0, 0.0, 20.0], [200.0, 0.0, 20.0], [200.0, 200.0, 40.0]])


def _reflect(s):
    """The state reflected about the first leg's vertical plane (y = 0): y, ψ, v, r, τ_r
    and the lateral guidance state change sign, and so does the path's y (the next leg's
    preview)."""
    eta = s.eta * jnp.array([1.0, -1.0, 1.0, 1.0, -1.0])
    nu = s.nu * jnp.array([1.0, -1.0, 1.0, 1.0, -1.0])
    tau = s.tau * jnp.asarray(ACTION_MIRROR)
    guide = None if s.guide is None else s.guide * jnp.array([-1.0, 1.0])
    wp = s.waypoints * jnp.array([1.0, -1.0, 1.0])
    return s._replace(eta=eta, nu=nu, tau=tau, guide=guide, waypoints=wp)


@pytest.mark.parametrize("name", [n for n, o in OBSERVATIONS.items() if o.mirror is not None])
@pytest.mark.parametrize("guidance", ["los", "ilos", "alos"])
def test_the_reflected_state_gives_the_reflected_observation(name, guidance):
    gain = {"los": 0.0, "ilos": 0.1, "alos": 0.02}[guidance]
    cfg = TaskConfig(observation=name, guidance=guidance, guidance_gain=gain)
    core = make_core("fixed", cfg, waypoints=WP)
    s, _ = core.reset(jax.random.key(1))
    s = s._replace(
        eta=jnp.array([50.0, 3.0, 22.0, 0.1, 0.3]),
        nu=jnp.array([1.4, 0.08, -0.02, 0.01, 0.05]),
        tau=jnp.array([4.0, 1.0, -2.0]),
        guide=None if s.guide is None else jnp.array([2.0, -1.0]),
    )
    signs = np.asarray(core.observation.mirror)
    np.testing.assert_allclose(core.observe(_reflect(s)), signs * core.observe(s), atol=1e-6)
    # and one step later, under the reflected action, the same holds (the dynamics and
    # the reward are symmetric)
    a = jnp.array([0.3, -0.2, 0.4])
    s1, o1, r1, *_ = core.step(s, a)
    m1, mo1, mr1, *_ = core.step(_reflect(s), a * jnp.asarray(ACTION_MIRROR))
    np.testing.assert_allclose(mo1, signs * np.asarray(o1), atol=1e-5)
    assert float(mr1) == pytest.approx(float(r1), rel=1e-5)
    np.testing.assert_allclose(_reflect(s1).eta, m1.eta, atol=1e-5)


def test_the_paper_observation_declares_no_mirror():
    assert OBSERVATIONS["paper"].mirror is None  # it holds the absolute heading ψ


def test_mirror_batch_flips_exactly_the_chosen_transitions():
    signs = jnp.asarray(OBSERVATIONS["invariant_tau_uqr"].mirror)
    n = signs.shape[0]
    obs = jnp.arange(2 * n, dtype=jnp.float32).reshape(2, n) + 1.0
    b = Batch(obs, jnp.ones((2, 3)), jnp.array([1.0, 2.0]), obs + 0.5, jnp.zeros(2))
    m = mirror_batch(b, jnp.array([False, True]), signs, jnp.asarray(ACTION_MIRROR))
    np.testing.assert_array_equal(m.obs[0], obs[0])
    np.testing.assert_array_equal(m.obs[1], obs[1] * signs)
    np.testing.assert_array_equal(m.next_obs[1], (obs[1] + 0.5) * signs)
    np.testing.assert_array_equal(m.action[1], [1.0, 1.0, -1.0])
    np.testing.assert_array_equal(m.reward, b.reward)


def test_train_mirror_needs_a_symmetric_observation():
    with pytest.raises(ConfigError, match="observation 'paper' is not mirror-symmetric"):
        load_config(overrides={"train": {"mirror": 0.5}})
    cfg = load_config(overrides={"train": {"mirror": 0.5}, "task": {"observation": "invariant"}})
    assert cfg.train.mirror == 0.5
    with pytest.raises(ConfigError, match=r"train\.mirror = 1\.5"):
        load_config(overrides={"train": {"mirror": 1.5}, "task": {"observation": "invariant"}})


def test_a_part_override_reaches_only_its_part():
    from auvpf.training.config import task_config

    cfg = load_config(overrides={"part2": {"overrides": {"terminate_at_surface": True}}})
    assert task_config(cfg, cfg.part2).terminate_at_surface is True
    assert task_config(cfg, cfg.part1).terminate_at_surface is False
    with pytest.raises(ConfigError, match=r"part2\.overrides\.observation"):
        load_config(overrides={"part2": {"overrides": {"observation": "invariant"}}})
    with pytest.raises(ConfigError, match="terminate_at_surface"):
        load_config(overrides={"part1": {"overrides": {"terminate_at_surface": "yes"}}})
