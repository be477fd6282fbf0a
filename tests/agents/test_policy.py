"""Policies as plain data: export, NumPy inference equal to the JAX actor, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import auvpf
from auvpf.agents.config import AgentConfig
from auvpf.agents.td3 import TD3
from auvpf.control import policy as policy_mod
from auvpf.control.policy import PolicyError, load_policy, save_policy
from auvpf.training.logs import actor_layers


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    agent = TD3(AgentConfig(), 10, 3)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    folder = tmp_path_factory.mktemp("run")
    save_policy(folder / "policy", actor_layers(state.actor), {"algorithm": "td3"})
    return agent, state, folder


def obs_batch(n=5):
    return np.random.default_rng(0).normal(size=(n, 10)).astype(np.float32)


def test_numpy_policy_equals_the_jax_actor_single_and_batched(exported):
    agent, state, folder = exported
    pol = load_policy(folder / "policy.npz")
    obs = obs_batch()
    expected = np.asarray(jax.jit(agent.act)(state.actor, obs))
    action, st = pol.predict(obs, deterministic=True)
    assert st is None and action.shape == (5, 3) and action.dtype == np.float32
    np.testing.assert_allclose(action, expected, rtol=1e-5, atol=1e-6)
    one, _ = pol.predict(obs[0])
    assert one.shape == (3,)
    np.testing.assert_allclose(one, expected[0], rtol=1e-5, atol=1e-6)
    meta = json.loads((folder / "policy.json").read_text())
    assert meta["network"]["layer_sizes"] == [10, 200, 100, 3]
    assert meta["format"] == "auvpf-policy" and meta["algorithm"] == "td3"


def test_load_by_json_by_folder_and_through_the_package(exported):
    _, _, folder = exported
    a = load_policy(folder / "policy.json").predict(obs_batch())[0]
    b = load_policy(folder).predict(obs_batch())[0]
    c = auvpf.load_policy(str(folder / "policy.npz")).predict(obs_batch())[0]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


def test_wrong_observation_shape_is_refused(exported):
    pol = load_policy(exported[2])
    with pytest.raises(ValueError, match=r"expects \(10,\)"):
        pol.predict(np.zeros(9))


def copy_policy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for name in ("policy.npz", "policy.json"):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def test_truncated_weights_are_reported(exported, tmp_path):
    d = copy_policy(exported[2], tmp_path / "p")
    blob = (d / "policy.npz").read_bytes()
    (d / "policy.npz").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(PolicyError, match="truncated or corrupt"):
        load_policy(d)


def test_corrupt_metadata_is_reported(exported, tmp_path):
    d = copy_policy(exported[2], tmp_path / "p")
    (d / "policy.json").write_text("{not json")
    with pytest.raises(PolicyError, match="corrupt policy metadata"):
        load_policy(d / "policy.npz")


def test_foreign_file_is_reported(exported, tmp_path):
    d = copy_policy(exported[2], tmp_path / "p")
    (d / "policy.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(PolicyError, match="foreign file"):
        load_policy(d)
    np.savez(tmp_path / "other.npz", w=np.zeros(3))
    with pytest.raises(PolicyError, match="metadata file is missing"):
        load_policy(tmp_path / "other.npz")


def test_weights_that_do_not_match_the_metadata_are_reported(exported, tmp_path):
    d = copy_policy(exported[2], tmp_path / "p")
    meta = json.loads((d / "policy.json").read_text())
    meta["network"]["layer_sizes"] = [10, 64, 64, 3]
    (d / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="mismatched"):
        load_policy(d)


def test_shipped_name_lookup_lists_the_available_names(tmp_path, monkeypatch):
    monkeypatch.setattr(policy_mod, "_SHIPPED", tmp_path)
    with pytest.raises(PolicyError, match=r"shipped policies: none"):
        load_policy("td3-paper")
    rng = np.random.default_rng(1)
    layers = [(rng.normal(size=(10, 4)), np.zeros(4)), (rng.normal(size=(4, 3)), np.zeros(3))]
    save_policy(tmp_path / "tiny", layers, {"algorithm": "ddpg"})
    assert policy_mod.available_policies() == ["tiny"]
    assert load_policy("tiny").algorithm == "ddpg"
    with pytest.raises(PolicyError, match=r"shipped policies: \['tiny'\]"):
        load_policy("td3-paper")


def test_policy_module_runs_without_jax(exported):
    """The loader imports NumPy only: run it in a fresh interpreter with JAX blocked."""
    path = Path(policy_mod.__file__)
    code = (
        "import sys, importlib.util\n"
        "sys.modules['jax'] = None\n"  # any 'import jax' now raises ImportError
        f"spec = importlib.util.spec_from_file_location('p', {str(path)!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        f"a, _ = m.load_policy({str(exported[2])!r}).predict([0.1] * 10)\n"
        "assert a.shape == (3,)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"


def test_a_failed_save_leaves_the_old_policy_and_no_temporary_file(tmp_path, monkeypatch):
    import os

    small = [(np.ones((10, 3), np.float32), np.zeros(3, np.float32))]
    save_policy(tmp_path / "policy", small, {"algorithm": "td3"})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real = os.replace

    def replace(src, dst):  # the weights are renamed into place; the metadata's rename fails
        if str(dst).endswith(".json"):
            raise OSError(28, "No space left on device", str(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="No space left"):
        save_policy(tmp_path / "policy", [(2 * w, b) for w, b in small], {"algorithm": "td3"})
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before)  # no policy.*.tmp
    assert (tmp_path / "policy.json").read_bytes() == before["policy.json"]
    assert (tmp_path / "policy.npz").read_bytes() != before["policy.npz"]  # new weights ...
    with pytest.raises(PolicyError, match="SHA-256 does not match"):  # ... the old .json refuses
        load_policy(tmp_path / "policy.npz")


def test_make_env_gives_a_shipped_policy_the_observation_it_was_trained_for():
    import auvpf

    policy = auvpf.load_policy("td3")
    assert policy.obs_size != 10  # the recipe's observation, not the paper's eq. (8)
    env = auvpf.make_env("auvpf/PathFollowing-v0", policy)
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (policy.obs_size,)
        action, _ = policy.predict(obs)
        assert action.shape == (3,)
        assert env.unwrapped.core.config.observation == policy.task_overrides["observation"]
    finally:
        env.close()
    plain = auvpf.make_env("auvpf/PathFollowing-v0")
    try:
        obs, _ = plain.reset(seed=0)
        with pytest.raises(ValueError, match=r"auvpf.make_env\(ENV_ID, policy\)"):
            policy.predict(obs)
    finally:
        plain.close()
