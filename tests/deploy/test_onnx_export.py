"""``auvpf export --format onnx``: the graph against Policy.predict and the env's own mapping."""

from __future__ import annotations

import json

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

import gymnasium as gym  # noqa: E402

from auvpf import load_policy  # noqa: E402
from auvpf.cli import main  # noqa: E402
from auvpf.control.policy import save_policy  # noqa: E402
from auvpf.deploy.onnx_export import (  # noqa: E402
    OnnxController,
    build_onnx_model,
    deployment_contract,
    export_onnx,
    read_contract,
)
from auvpf.tasks.config import TaskConfig  # noqa: E402

N_ENVS, STEPS = 50, 210  # 10,500 observations per variant


def _record(policy, seed: int) -> np.ndarray:
    """Observations of ``policy`` driving N_ENVS Part II paths (Gymnasium vector env)."""
    cfg = TaskConfig().replace(**policy.task_overrides)
    env = gym.make_vec("auvpf/PathFollowing-v0", num_envs=N_ENVS, config=cfg)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(STEPS - 1):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(np.clip(action, -1.0, 1.0))
        out.append(obs)
    env.close()
    return np.concatenate(out)


@pytest.fixture(scope="module")
def recorded():
    """variant -> recorded observations (the env's normalised ones)."""
    inv_tau = _record(load_policy("td3"), seed=11)
    paper = _record(load_policy("td3-paper"), seed=12)
    return {"invariant_tau": inv_tau, "invariant": inv_tau[:, :10], "paper": paper}


@pytest.fixture(scope="module")
def invariant_policy(tmp_path_factory):
    """A policy of the ``invariant`` observation: td3's network without its torque inputs."""
    td3 = load_policy("td3")
    layers = [(w.copy(), b.copy()) for w, b in td3.layers]
    layers[0] = (layers[0][0][:10], layers[0][1])
    meta = {
        k: v
        for k, v in td3.meta.items()
        if k not in ("format", "version", "network", "sha256", "weights", "obs_names")
    }
    meta["observation"] = "invariant"
    meta["task"] = json.loads(json.dumps(td3.meta["task"]))
    meta["task"]["config"]["observation"] = "invariant"
    return save_policy(tmp_path_factory.mktemp("inv") / "policy", layers, meta)


CASES = [("td3", "invariant_tau"), ("td3-paper", "paper"), ("ddpg-paper", "paper"),
         ("invariant", "invariant")]  # fmt: skip


@pytest.mark.parametrize(("name", "variant"), CASES)
def test_graph_agrees_with_predict_on_recorded_observations(
    name, variant, recorded, invariant_policy, tmp_path
):
    spec = str(invariant_policy) if name == "invariant" else name
    policy = load_policy(spec)
    out = tmp_path / "p.onnx"
    contract = export_onnx(spec, out)
    assert contract["observation"] == variant
    ctl = OnnxController(out)
    y = recorded[variant]
    assert len(y) >= 10_000 and y.shape[1] == policy.obs_size
    # the measurements, in the variant's units, that the env normalised into y
    raw = y.astype(np.float64) * ctl.divisors
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(contract["tau_min"]), np.asarray(contract["tau_max"])
    prev = rng.uniform(lo, hi, size=(len(y), 3))
    tau, nxt, action = ctl.run(raw, prev)
    err = np.abs(action - policy.predict(y)[0]).max()
    # the float32 graph (runtimes without double): its own rounding, not held to 1e-5
    (tmp_path / "p32.onnx").write_bytes(
        build_onnx_model(policy, contract, precision="float32").SerializeToString()
    )
    ctl32 = OnnxController(tmp_path / "p32.onnx")
    _, _, action32 = ctl32.run(raw.astype(np.float32), prev.astype(np.float32))
    err32 = np.abs(action32 - policy.predict(y)[0]).max()
    print(f"{name}: {len(y)} observations, max |onnx - predict| = {err:.3g} "
          f"(float64 graph), {err32:.3g} (float32 graph)")  # fmt: skip
    assert err <= 1e-5
    assert err32 <= 1e-3
    # eqs. (12)-(13) as the env's core computes them, from the graph's own action
    from auvpf.tasks.core import make_core

    cfg = TaskConfig().replace(observation=variant)
    core = make_core("path", cfg)
    want = np.asarray(core.filter_tau(prev.astype(np.float32), core.action_to_tau(action)))
    assert np.abs(tau - want).max() <= 1e-5 * 10
    np.testing.assert_array_equal(nxt, tau)
    # the filter really acts: τ_q, τ_r move by alpha of the way; τ_u (unfiltered) jumps
    alpha = contract["filter_alpha"]
    assert alpha == pytest.approx([1.0, 0.1 / 0.3, 0.1 / 0.3])


def test_metadata_contract(tmp_path):
    out = tmp_path / "td3.onnx"
    assert main(["export", "td3", "--format", "onnx", "--out", str(out)]) == 0
    model = onnx.load(str(out))
    props = {p.key: p.value for p in model.metadata_props}
    contract = read_contract(out)
    assert contract["observation"] == props["observation"] == "invariant_tau"
    assert json.loads(props["obs_names"])[-3:] == ["tau_u", "tau_q", "tau_r"]
    assert json.loads(props["obs_units"])[:2] == ["m/s", "m/s"]
    assert contract["obs_divisors"][7:] == [1.0, 1.0, 2.5, 10.0, 5.0, 5.0]
    assert contract["tau_min"] == [0.0, -5.0, -5.0] and contract["tau_max"] == [10.0, 5.0, 5.0]
    assert contract["dt"] == 0.1 and contract["filter_time_constant"] == 0.2
    assert contract["guidance"] == "los" and contract["guidance_gain"] == 0.0
    # td3 was trained at the episode's speed throughout: no schedule, the defaults
    assert contract["turn_speed"] is None
    assert contract["turn_angle"] == 1.0 and contract["turn_preview"] == 0.0
    assert contract["waypoint_switching"] == "sphere"  # eqs. 6-7, as it was trained
    import hashlib

    from auvpf.control.policy import _SHIPPED

    for ext in ("npz", "json"):
        digest = hashlib.sha256((_SHIPPED / f"td3.{ext}").read_bytes()).hexdigest()
        assert props[f"policy_sha256_{ext}"] == digest == contract["policy_sha256"][ext]
    assert [i.name for i in model.graph.input] == ["observation", "filter_state"]
    assert [o.name for o in model.graph.output] == ["tau", "filter_state_next", "action"]
    # a single observation: raw zero error state at rest → finite torques within limits
    ctl = OnnxController(out)
    tau = ctl.step(np.zeros(13))
    assert tau.shape == (3,) and np.all(tau >= [0, -5, -5]) and np.all(tau <= [10, 5, 5])
    np.testing.assert_array_equal(ctl.state[0], tau)


def test_export_refusals(tmp_path, capsys):
    out = tmp_path / "a.onnx"
    assert main(["export", "td3", "--out", str(out)]) == 0
    assert main(["export", "td3", "--out", str(out)]) == 2
    assert "the file exists; pass --overwrite" in capsys.readouterr().err
    assert main(["export", "td3", "--out", str(out), "--overwrite"]) == 0
    assert main(["export", "nosuch", "--out", str(tmp_path / "b.onnx")]) == 2
    assert "no policy file or shipped policy named 'nosuch'" in capsys.readouterr().err
    assert main(["export", "td3", "--out", str(tmp_path / "b.txt")]) == 2
    assert "must end with .onnx" in capsys.readouterr().err
    assert main(["export", "td3", "--out", str(tmp_path / "no" / "b.onnx")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "b.onnx").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.onnx"]  # no temporary left


def test_export_from_a_run_folder_and_a_policy_file(tmp_path):
    src = load_policy("td3-paper")
    meta = {k: v for k, v in src.meta.items() if k in ("algorithm", "obs_max", "task")}
    js = save_policy(tmp_path / "run" / "policy", src.layers, meta)
    import hashlib

    want = hashlib.sha256(js.with_suffix(".npz").read_bytes()).hexdigest()
    for spec in (tmp_path / "run", js.with_suffix(".npz")):
        out = tmp_path / f"{spec.name}.onnx"
        contract = export_onnx(spec, out)
        assert contract["policy_sha256"]["npz"] == want
        assert contract["observation"] == "paper"
        ctl = OnnxController(out)
        y = np.full((1, 10), 0.1, np.float32)
        assert (
            np.abs(ctl.run(y * ctl.divisors, np.zeros((1, 3)))[2] - src.predict(y)[0]).max() < 1e-7
        )
        with pytest.raises(ValueError, match=r"observation has shape \(1, 13\); the graph takes"):
            ctl.run(np.zeros((1, 13)), np.zeros((1, 3)))


def _policy_of(variant: str, n_in: int):
    """A policy of ``variant`` with td3-paper's metadata and a random first layer."""
    from auvpf.control.policy import Policy

    td3 = load_policy("td3-paper")
    meta = json.loads(json.dumps(td3.meta))
    meta["task"]["config"]["observation"] = variant
    meta.pop("obs_names")
    rng = np.random.default_rng(3)
    layers = [(rng.normal(size=(n_in, 8)).astype(np.float32), np.zeros(8, np.float32)),
              (rng.normal(size=(8, 3)).astype(np.float32), np.zeros(3, np.float32))]  # fmt: skip
    return Policy(layers, {**meta, "network": {"layer_sizes": [n_in, 8, 3]}})


def test_a_variant_without_declared_divisors_is_refused():
    """A variant whose function normalises itself (no ``scale``) has no raw form the
    graph could take: refused by name, not exported wrong."""
    import jax.numpy as jnp

    from auvpf.tasks.observations import OBSERVATIONS, Observation, register_observation

    def squared(core, s, theta_e, psi_e, u_e):
        return jnp.stack([theta_e**2, psi_e, u_e]).astype(jnp.float32)

    register_observation(Observation("test_sq", ("theta_e", "psi_e", "u_e"),
                                     ("rad", "rad", "m/s"), squared))  # fmt: skip
    try:
        with pytest.raises(ValueError, match="observation 'test_sq' declares no divisors"):
            deployment_contract(_policy_of("test_sq", 3))
    finally:
        OBSERVATIONS.pop("test_sq")


def test_a_new_entry_with_declared_divisors_is_exported(tmp_path):
    """docs/extending.md's ``z_dot`` entry: its declared divisor reaches the contract, and
    the graph on the raw entries equals Policy.predict on the env's observation."""
    import jax
    import jax.numpy as jnp

    from auvpf.tasks import make_core
    from auvpf.tasks.observations import OBSERVATIONS, Observation, register_observation

    inv = OBSERVATIONS["invariant"]

    def with_depth_rate(core, s, theta_e, psi_e, u_e):
        base = inv.fn(core, s, theta_e, psi_e, u_e)
        return jnp.concatenate([base, s.nu[2:3] * jnp.cos(s.eta[3])])

    register_observation(Observation("test_zdot", (*inv.names, "z_dot"), (*inv.units, "m/s"),
                                     with_depth_rate, scale=(*inv.scale, "w")))  # fmt: skip
    try:
        pol = _policy_of("test_zdot", 11)
        contract = deployment_contract(pol)
        assert contract["obs_names"][-1] == "z_dot"
        assert contract["obs_divisors"][-1] == pytest.approx(0.5)  # obs_max.w
        out = tmp_path / "zdot.onnx"
        build = build_onnx_model(pol, contract)
        out.write_bytes(build.SerializeToString())
        ctl = OnnxController(out)
        core = make_core("path", TaskConfig(observation="test_zdot"))
        s, obs = core.reset(jax.random.key(4))
        s = s._replace(nu=jnp.array([1.2, 0.1, 0.3, 0.02, -0.05]))
        obs = np.asarray(core.observe(s))
        raw = np.asarray(with_depth_rate(core, s, *core._errors(s)[:3]), float)
        assert raw[-1] == pytest.approx(0.3 * np.cos(float(s.eta[3])), rel=1e-6)
        np.testing.assert_allclose(obs, raw / np.asarray(contract["obs_divisors"]), rtol=1e-6)
        _, _, action = ctl.run(raw[None], np.zeros((1, 3)))
        np.testing.assert_allclose(action[0], pol.predict(obs)[0], atol=1e-6)
    finally:
        OBSERVATIONS.pop("test_zdot")


@pytest.mark.slow
def test_closed_loop_on_paper_path_matches_evaluate(tmp_path):
    """td3 through onnxruntime on the paper path: the metrics of ``auvpf evaluate``."""
    from auvpf.evaluation.comparison import run_comparison
    from auvpf.evaluation.metrics import compute_metrics
    from auvpf.evaluation.rollout import rollout
    from auvpf.evaluation.scenarios import make_scenario

    out = tmp_path / "td3.onnx"
    export_onnx("td3", out)
    ctl = OnnxController(out)
    sc = make_scenario("paper")
    policy = load_policy("td3")
    env = sc.make_env(policy.task_overrides)
    _, seed, options = sc.runs[0]
    tr = rollout(ctl, env, seed=seed, options=options)
    env.close()
    # the graph's torques are the env's applied ones, every step
    taus = np.asarray(ctl.taus)
    env_tau = np.column_stack([tr["tau_u"], tr["tau_q"], tr["tau_r"]])
    assert taus.shape == env_tau.shape
    assert np.abs(taus - env_tau).max() <= 1e-5 * 10
    got = compute_metrics(tr.columns, tr.waypoints, switch_radius=5.0, tau_scale=(10.0, 5.0, 5.0))
    ref = run_comparison({"td3": policy}, sc)["controllers"]["td3"]
    assert got["completed"] and ref["completed"]
    for key in ("path_error_rms_m", "path_error_max_m", "completion_time_s",
                "cross_track_rms_m", "vertical_track_rms_m", "u_e_rms_mps", "chattering_index",
                "distance_travelled_m"):  # fmt: skip
        if key in ref and ref[key] is not None:
            print(f"{key}: onnx {got[key]!r} evaluate {ref[key]!r}")
            assert got[key] == pytest.approx(ref[key], rel=1e-4, abs=1e-6), key


def test_a_sonar_policy_exports_the_sonar_in_its_contract(tmp_path):
    """A policy of ``invariant_tau_uqr_sonar`` (11 entries + 8 x 8 sonar cells): the
    contract says where the cells sit, what they hold and which rays each pools; the
    first ray looks up and to port, the last down and to starboard (the documented
    order); the graph takes all 75 inputs and agrees with predict."""
    import math

    rng = np.random.default_rng(3)
    layers = [(rng.normal(0, 0.3, (a, b)).astype(np.float32), np.zeros(b, np.float32))
              for a, b in ((75, 16), (16, 3))]  # fmt: skip
    from auvpf.tasks.observations import get_observation

    obs = get_observation("invariant_tau_uqr_sonar")
    cfg = TaskConfig(observation="invariant_tau_uqr_sonar")
    meta = {"algorithm": "td3", "observation": cfg.observation, "obs_names": list(obs.names),
            "action_limits": {"tau_min": [0.0, -5.0, -5.0], "tau_max": [10.0, 5.0, 5.0]},
            "task": {"kind": "path", "config": cfg.to_dict()}}  # fmt: skip
    spec = save_policy(tmp_path / "sonar", layers, meta)
    out = tmp_path / "sonar.onnx"
    contract = export_onnx(str(spec), out)
    sonar = read_contract(out)["sonar"]
    assert sonar == contract["sonar"]
    assert (sonar["first_index"], sonar["cells"], sonar["pooled"]) == (11, 64, [8, 8])
    assert contract["obs_names"][11] == "sonar_r0c0" and contract["obs_names"][-1] == "sonar_r7c7"
    assert contract["obs_divisors"][11:] == [1.0] * 64
    assert (sonar["fov_deg"], sonar["range_m"], sonar["rays"]) == ([140.0, 140.0], 25.0, [15, 15])
    # 15 rays split 2, 2, 2, 2, 2, 2, 2, 1 per cell row and column
    assert sonar["cell_rays"][0] == [0, 1, 15, 16] and sonar["cell_rays"][-1] == [224]
    assert sorted(r for c in sonar["cell_rays"] for r in c) == list(range(225))
    first, last = np.asarray(sonar["ray_directions_body"])[[0, -1]]
    h = math.radians(70.0)
    np.testing.assert_allclose(first, [math.cos(h) ** 2, -math.cos(h) * math.sin(h),
                                       -math.sin(h)], atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(last, [math.cos(h) ** 2, math.cos(h) * math.sin(h),
                                      math.sin(h)], atol=1e-6)  # fmt: skip
    policy = load_policy(str(spec))
    y = rng.uniform(-1, 1, (64, 75)).astype(np.float32)
    _, _, action = OnnxController(out).run(y.astype(np.float64) * np.asarray(
        contract["obs_divisors"]), np.zeros((64, 3)))  # fmt: skip
    assert np.abs(action - policy.predict(y)[0]).max() <= 1e-5
