"""The controllers' JAX functions against their NumPy ``predict`` (the engine's controllers)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from auvpf.control.functional import device_params, functional_controller
from auvpf.control.pid import PidGains, PidPolicy
from auvpf.control.policy import Policy, load_policy

ULP = 1.2e-7  # one float32 step at 1.0: the actions are float32 in [-1, 1]


def run_fn(policy, observations, precision="float64"):
    """The functional controller stepped over a sequence of observations (jitted scan)."""
    fn, params = functional_controller(policy, precision)
    p = device_params(params)

    def body(state, obs):
        action, state = fn.apply(p, obs, state)
        return state, action

    _, actions = jax.jit(lambda o: jax.lax.scan(body, fn.init(p), o))(observations)
    return np.asarray(actions)


def test_the_mlp_function_is_predict_and_predict_does_not_depend_on_the_batch():
    policy = load_policy("td3-paper")
    obs = np.random.default_rng(0).normal(0.0, 0.5, (400, 10)).astype(np.float32)
    batch, _ = policy.predict(obs)
    single = np.stack([policy.predict(o)[0] for o in obs])
    # float64 inside: a batch and a single observation select other BLAS kernels, whose
    # float64 last bits round to the same float32 action unless one lands on a float32
    # rounding boundary (about 1e-8 per entry), so this holds to one float32 step, and was
    # equal on the machines measured
    np.testing.assert_allclose(batch, single, rtol=0, atol=ULP)
    assert batch.dtype == np.float32 and np.abs(batch).max() <= 1.0
    np.testing.assert_allclose(run_fn(policy, obs), single, rtol=0, atol=ULP)
    # the shipped TD3 saturates: many actions sit at the box's edge
    assert np.mean(np.abs(single) > 0.999) > 0.1


def test_the_pid_function_is_predict_with_its_integrators_and_saturation():
    gains = PidGains(surge_ki=2.0, pitch_ki=3.0, heading_ki=1.5)
    rng = np.random.default_rng(1)
    # a slowly drifting observation with large errors, so that loops saturate and
    # the anti-windup freezes and releases the integrators
    obs = np.cumsum(rng.normal(0.0, 0.05, (600, 10)), axis=0).astype(np.float32)
    pid = PidPolicy(gains)
    expected = np.stack([pid.predict(o)[0] for o in obs])
    assert np.mean(np.abs(expected) == 1.0) > 0.05  # saturated some of the time
    np.testing.assert_allclose(run_fn(PidPolicy(gains), obs), expected, rtol=0, atol=ULP)


def test_only_known_controllers_with_their_own_predict_are_converted():
    class Tweaked(Policy):
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return -super().predict(obs)[0], None

    base = load_policy("td3-paper")
    assert functional_controller(Tweaked(base.layers, base.meta)) is None
    assert functional_controller(PidPolicy([PidGains(), PidGains()])) is None  # batched gains
    assert functional_controller(object()) is None
    fn, params = functional_controller(base)
    assert fn.kind == "mlp" and fn.obs_size == 10 and len(params) == 3
    with pytest.raises(ValueError, match="activation 'swish' is not known"):
        from auvpf.control.functional import mlp_fn

        mlp_fn((10, 3), "swish", "tanh")


def test_a_float32_mlp_is_predict_within_float32_rounding_and_runs_in_float32():
    """The fast path (``precision="float32"``): float32 params and products, the action
    within the stated tolerance of the float64 ``predict`` (docs/evaluation.md,
    Precision): every component within 1e-3 and 99.9 % of them within 1e-4, on
    observations over the policies' range (measured on 60,000 components: at most
    2.8e-4 for td3-paper, whose pre-activations cancel most; 99.9 % within 1.4e-5)."""
    for name, size in (("td3-paper", 10), ("td3", 13), ("td3-residual", 11)):
        policy = load_policy(name)
        obs = np.random.default_rng(2).uniform(-1.5, 1.5, (2000, size)).astype(np.float32)
        expected = np.stack([policy.predict(o)[0] for o in obs])
        fn, params = functional_controller(policy, "float32")
        assert all(w.dtype == np.float32 and b.dtype == np.float32 for w, b in params)
        assert all(x.dtype == np.float32 for x in jax.tree_util.tree_leaves(device_params(params)))
        got = run_fn(policy, obs, "float32")
        diff = np.abs(got - expected)
        assert diff.max() <= 1e-3 and np.quantile(diff, 0.999) <= 1e-4
        assert diff.max() > 0  # it is another computation, not float64
    # the PID has no float32 path: its params stay float64 whatever is asked
    fn, params = functional_controller(PidPolicy(PidGains()), "float32")
    assert fn.kind == "pid" and np.asarray(params).dtype == np.float64
    with pytest.raises(ValueError, match="precision 'float16' is not known"):
        functional_controller(load_policy("td3"), "float16")
