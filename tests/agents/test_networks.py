"""The plain-JAX networks: the parameter layout and draws of the earlier flax modules,
the forward pass of :func:`auvpf.mlp.forward`, and the two initialisations' laws.

``tests/data/network_init_reference.json`` was recorded with the flax modules
(flax 0.12.8, jax 0.10.2) before flax was dropped: per parameter its shape, first and
last values and sums, and the networks' outputs on fixed inputs. The draws are
compared to a relative 1e-6 (the truncated normal goes through ``erfinv``, whose last
bit may differ on another CPU); on one machine they are equal bit for bit, which the
comparison with flax itself checks where flax is installed.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.agents.networks import (
    INITS,
    Actor,
    Critic,
    CriticEnsemble,
    actor_layers,
    dense,
    init_mlp,
    layer_key,
)
from auvpf.mlp import forward
from auvpf.training.checkpoint import flatten_named

REFERENCE = json.loads(
    (Path(__file__).parents[1] / "data" / "network_init_reference.json").read_text()
)
OBS = np.linspace(-1, 1, 10, dtype=np.float32)[None, :] * np.ones((2, 1), np.float32)
OBS[1] *= -0.5
ACT = np.asarray([[0.3, -0.7, 0.1], [-0.2, 0.5, 0.9]], np.float32)


def build(network: str, init: str):
    if network == "actor":
        return Actor(hidden=(200, 100), action_size=3, weight_init=init)
    return CriticEnsemble(hidden=(100, 100, 200), n_critics=int(network[-1]), weight_init=init)


def init_and_apply(net, key):
    if isinstance(net, Actor):
        p = net.init(key, jnp.asarray(OBS[:1]))
        return p, net.apply(p, jnp.asarray(OBS))
    p = net.init(key, jnp.asarray(OBS[:1]), jnp.asarray(ACT[:1]))
    return p, net.apply(p, jnp.asarray(OBS), jnp.asarray(ACT))


CASES = [(c["seed"], c["weight_init"], c["network"]) for c in REFERENCE["cases"]]


@pytest.mark.parametrize(("seed", "init", "network"), CASES)
def test_a_seed_draws_the_parameters_the_flax_modules_drew(seed, init, network):
    (case,) = [c for c in REFERENCE["cases"] if (c["seed"], c["weight_init"], c["network"])
               == (seed, init, network)]  # fmt: skip
    params, out = init_and_apply(build(network, init), jax.random.PRNGKey(seed))
    got = flatten_named(params)
    assert sorted(got) == sorted(case["leaves"])  # the checkpoints' array names
    for name, want in case["leaves"].items():
        a = np.asarray(got[name], np.float64)
        assert got[name].dtype == np.float32 and list(a.shape) == want["shape"], name
        np.testing.assert_allclose(a.ravel()[:3], want["first"], rtol=1e-6, err_msg=name)
        np.testing.assert_allclose(a.ravel()[-2:], want["last"], rtol=1e-6, err_msg=name)
        assert a.sum() == pytest.approx(want["sum"], rel=1e-5, abs=1e-5), name
        assert (a * a).sum() == pytest.approx(want["sumsq"], rel=1e-6), name
    np.testing.assert_allclose(np.asarray(out), case["output"], rtol=1e-5, atol=1e-6)


def test_the_flax_modules_and_these_networks_agree_bit_for_bit():
    """Where flax is installed (it is no dependency any more), its modules with the
    initialisers they were built with give the same arrays and outputs, bit for bit."""
    nn = pytest.importorskip("flax.linen")

    def flax_dense(width, fan_in, init):
        if init == "flax":
            return nn.Dense(width)
        bound = 1.0 / float(fan_in) ** 0.5
        return nn.Dense(
            width,
            kernel_init=nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform"),
            bias_init=lambda k, s, d=jnp.float32: jax.random.uniform(k, s, d, -bound, bound),
        )

    class FlaxCritic(nn.Module):
        hidden: tuple
        init_name: str

        @nn.compact
        def __call__(self, obs, action):
            x = jnp.concatenate([obs, action], axis=-1)
            for width in self.hidden:
                x = nn.relu(flax_dense(width, x.shape[-1], self.init_name)(x))
            return flax_dense(1, x.shape[-1], self.init_name)(x)[..., 0]

    class FlaxEnsemble(nn.Module):
        hidden: tuple
        n: int
        init_name: str

        @nn.compact
        def __call__(self, obs, action):
            stacked = nn.vmap(FlaxCritic, variable_axes={"params": 0},
                              split_rngs={"params": True}, in_axes=None, out_axes=0,
                              axis_size=self.n)  # fmt: skip
            return stacked(self.hidden, self.init_name, name="critics")(obs, action)

    key = jax.random.PRNGKey(3)
    obs, act = jnp.asarray(OBS), jnp.asarray(ACT)
    for init in INITS:
        ref = FlaxEnsemble((7, 5), 2, init)
        want = ref.init(key, obs, act)
        ours = CriticEnsemble((7, 5), 2, init)
        got = ours.init(key, obs, act)
        w, g = flatten_named(want), flatten_named(got)
        assert w.keys() == g.keys()
        for name in w:
            np.testing.assert_array_equal(g[name], w[name], err_msg=f"{init} {name}")
        np.testing.assert_array_equal(ours.apply(got, obs, act), ref.apply(want, obs, act))


def test_the_actor_is_the_policy_files_forward_pass():
    actor = Actor(hidden=(6, 5), action_size=3)
    params = actor.init(jax.random.PRNGKey(1), jnp.zeros((1, 10)))
    x = np.random.default_rng(0).normal(size=(4, 10)).astype(np.float32) * 3
    np.testing.assert_allclose(
        np.asarray(actor.apply(params, jnp.asarray(x))),
        forward(actor_layers(params), x),  # NumPy, as Policy.predict runs it
        rtol=1e-5,
        atol=1e-6,
    )
    assert [w.shape for w, _ in actor_layers(params)] == [(10, 6), (6, 5), (5, 3)]


def test_each_critic_of_the_ensemble_is_its_own_slice():
    ens = CriticEnsemble((4, 3), n_critics=3)
    obs, act = jnp.asarray(OBS), jnp.asarray(ACT)
    params = ens.init(jax.random.PRNGKey(2), obs, act)
    q = np.asarray(ens.apply(params, obs, act))
    assert q.shape == (3, 2)
    for i in range(3):
        one = jax.tree.map(lambda p, i=i: p[i], params["params"]["critics"])
        x = np.concatenate([OBS, ACT], axis=-1)
        hand = x
        layers = [(one[f"Dense_{j}"]["kernel"], one[f"Dense_{j}"]["bias"]) for j in range(3)]
        for j, (w, b) in enumerate(layers):
            hand = hand @ np.asarray(w) + np.asarray(b)
            hand = np.maximum(hand, 0.0) if j < 2 else hand
        np.testing.assert_allclose(q[i], hand[:, 0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            q[i], Critic((4, 3)).apply({"params": one}, obs, act), rtol=1e-6, atol=1e-7
        )
    assert not np.allclose(q[0], q[1])  # independent draws


def test_the_pytorch_init_is_uniform_within_one_over_root_fan_in():
    layer = dense(jax.random.PRNGKey(0), 400, 300, "pytorch", ("Dense_0",))
    bound = 1 / np.sqrt(400)
    for a in (np.asarray(layer["kernel"]), np.asarray(layer["bias"])):
        assert np.abs(a).max() <= bound and np.abs(a).max() > 0.99 * bound
        # U(-c, c) has variance c^2 / 3
        assert a.var() == pytest.approx(bound**2 / 3, rel=0.05)


def test_the_flax_init_is_lecun_normal_with_zero_biases():
    layer = dense(jax.random.PRNGKey(0), 400, 300, "flax", ("Dense_0",))
    kernel, bias = np.asarray(layer["kernel"]), np.asarray(layer["bias"])
    assert not bias.any()
    assert kernel.var() == pytest.approx(1 / 400, rel=0.05)  # variance 1 / fan_in
    # the normal is truncated at 2 standard deviations of the untruncated one
    assert np.abs(kernel).max() <= 2 * np.sqrt(1 / 400) / 0.87962566103423978 + 1e-6


def test_layers_draw_from_their_own_keys():
    key = jax.random.PRNGKey(0)
    assert not np.array_equal(layer_key(key, "Dense_0", 1), layer_key(key, "Dense_0", 2))
    assert not np.array_equal(layer_key(key, "Dense_0", 1), layer_key(key, "Dense_1", 1))
    p = init_mlp(key, (5, 5, 5))["params"]
    assert not np.allclose(p["Dense_0"]["kernel"], p["Dense_1"]["kernel"])


def test_an_unknown_weight_init_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown weight init 'xavier'"):
        Actor(hidden=(4,), action_size=3, weight_init="xavier").init(
            jax.random.PRNGKey(0), jnp.zeros((1, 10))
        )
