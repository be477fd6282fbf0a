"""Distilling the MPC (``auvpf distill``, :mod:`auvpf.training.distill`): the labels,
the mirror, the regression and the run folder, against values worked out by hand."""

from __future__ import annotations

import json
import subprocess
import sys

import jax
import numpy as np
import pytest

from auvpf.training.distill import (
    DistillConfig,
    _mirror,
    _rollout_fn,
    fit,
    init_layers,
    retrain_command,
)

#: a small, fast expert for the closed-loop tests
SMALL_MPC = {"samples": 8, "horizon_s": 2.0, "knot_s": 1.0}


@pytest.mark.parametrize(
    ("field", "value"),
    [("residual", -0.1), ("lanes", 0), ("steps", 2.5), ("beta", 1.5), ("learning_rate", 0.0),
     ("hidden", ()), ("epochs", True)],
)  # fmt: skip
def test_config_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"distill options: distill.{field} = "):
        DistillConfig(**{field: value})


def test_task_fields_reach_both_cores_and_own_fields_are_refused():
    """``task`` sets the episodes' guidance and disturbances for the policy's core and
    the expert's alike; a field with an option of its own, or a bad value, is refused
    naming it."""
    from auvpf.training.distill import _cores

    cfg = DistillConfig(residual=1.0, residual_gate=0.0, turn_angle=0.5, turn_preview=20.0,
                        task={"guidance": "ilos", "guidance_gain": 0.1,
                              "disturbance": {"current": {"speed": [0.0, 0.5]}}})  # fmt: skip
    core, plant = _cores(cfg, "path")
    for c in (core, plant):
        assert (c.config.guidance, c.config.guidance_gain) == ("ilos", 0.1)
        assert c.config.disturbance.current.speed == (0.0, 0.5)
        assert c.config.paths.generator == "families"
    assert (core.config.residual, core.config.residual_gate) == (1.0, 0.0)
    assert (plant.config.residual, plant.config.residual_gate) == (0.0, None)
    assert (core.config.turn_angle, plant.config.turn_angle) == (0.5, 1.0)
    with pytest.raises(ValueError, match=r"distill\.task\.residual: set by distill's own option"):
        DistillConfig(task={"residual": 0.5})
    with pytest.raises(ValueError, match=r"distill\.task\.guidance_gain = -1\.0 is out of range"):
        DistillConfig(task={"guidance_gain": -1.0})
    with pytest.raises(ValueError, match=r"unknown key 'distill\.task\.nope'"):
        DistillConfig(task={"nope": 1})


def test_the_command_line_and_a_file_are_refused_naming_their_source(tmp_path):
    from auvpf.cli.distill import distill_config

    cfg = distill_config(None, ["lanes=2", "hidden=[16]", "residual=0", 'mpc={"samples": 8}'], 7)
    got = (cfg.lanes, cfg.hidden, cfg.residual, cfg.mpc, cfg.seed)
    assert got == (2, (16,), 0.0, {"samples": 8}, 7)
    with pytest.raises(ValueError, match=r"^command line: unknown key 'distill.lane'"):
        distill_config(None, ["lane=2"], 0)
    with pytest.raises(ValueError, match=r"^command line: distill.lanes = 0 is out of range"):
        distill_config(None, ["lanes=0"], 0)
    f = tmp_path / "d.json"
    f.write_text('{"epochs": 0}')
    with pytest.raises(ValueError, match=rf"^{f}: distill.epochs = 0 is out of range"):
        distill_config(str(f), [], 0)
    f.write_text('{"epochs": 3}')
    assert distill_config(str(f), ["epochs=4"], 0).epochs == 4  # the command line wins


def test_mirror_flips_the_lateral_entries_and_the_yaw_torque():
    cfg = DistillConfig(observation="invariant_tau_uqr_next")
    names = ["u", "q", "r", "theta", "theta_e", "sin_psi_e", "cos_psi_e", "u_e",
             "tau_u", "tau_q", "tau_r", "next_dist", "next_s", "next_e", "next_h"]  # fmt: skip
    obs = np.arange(1, 16, dtype=np.float32)[None]
    lab = np.asarray([[0.1, 0.2, 0.3]], np.float32)
    o2, l2 = _mirror(cfg, obs, lab)
    assert o2.shape == (2, 15) and l2.shape == (2, 3)
    np.testing.assert_array_equal(o2[0], obs[0])
    flipped = {"r", "sin_psi_e", "tau_r", "next_e"}  # yaw rate, heading error, yaw, lateral
    for i, n in enumerate(names):
        assert o2[1, i] == (-obs[0, i] if n in flipped else obs[0, i]), n
    np.testing.assert_allclose(l2[1], [0.1, 0.2, -0.3])


def test_init_layers_are_bounded_by_the_fan_in_and_seeded():
    layers = init_layers([5, 8, 3], jax.random.PRNGKey(0))
    assert [w.shape for w, _ in layers] == [(5, 8), (8, 3)]
    assert [b.shape for _, b in layers] == [(8,), (3,)]
    assert np.abs(layers[0][0]).max() <= 1 / np.sqrt(5)
    assert np.abs(layers[1][0]).max() <= 1 / np.sqrt(8)
    assert np.abs(layers[0][0]).max() > 0.8 / np.sqrt(5)  # spread over the whole range
    again = init_layers([5, 8, 3], jax.random.PRNGKey(0))
    np.testing.assert_array_equal(layers[1][0], again[1][0])


def test_fit_recovers_a_known_map():
    rng = np.random.default_rng(0)
    a = np.asarray([[0.5, -0.3, 0.0], [0.2, 0.4, -0.6]], np.float32)
    x = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    y = np.tanh(x @ a)
    cfg = DistillConfig(hidden=(32,), epochs=150, batch_size=256, learning_rate=3e-3)
    layers = init_layers([2, 32, 3], jax.random.PRNGKey(1))
    layers, _, loss = fit(layers, x, y, cfg, jax.random.PRNGKey(2))
    assert loss < 2e-4
    x_new = rng.uniform(-1, 1, (256, 2)).astype(np.float32)
    from auvpf.mlp import forward

    err = np.abs(forward(layers, x_new) - np.tanh(x_new @ a)).max()
    assert err < 0.05


def test_fit_ignores_what_its_weights_zero():
    """Rows of weight 0 carry garbage labels; the weighted fit recovers the map from the
    others, and an unweighted fit of the same rows does not."""
    rng = np.random.default_rng(1)
    a = np.asarray([[0.5, -0.3, 0.2], [0.2, 0.4, -0.6]], np.float32)
    x = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    y = np.tanh(x @ a)
    junk = x[:, 0] > 0.3  # a region of labels to ignore
    y_bad = np.where(junk[:, None], 0.9, y).astype(np.float32)
    w = np.where(junk[:, None], 0.0, 1.0).astype(np.float32) * np.ones((1, 3), np.float32)
    cfg = DistillConfig(hidden=(32,), epochs=150, batch_size=256, learning_rate=3e-3)
    from auvpf.mlp import forward

    errs = []
    for weights in (w, None):
        layers = init_layers([2, 32, 3], jax.random.PRNGKey(1))
        layers, _, _ = fit(layers, x, y_bad, cfg, jax.random.PRNGKey(2), weights=weights)
        keep = ~junk
        errs.append(np.abs(forward(layers, x[keep]) - y[keep]).max())
    assert errs[0] < 0.05  # the rows it fits
    assert errs[1] > 0.1  # the garbage pulls an unweighted fit off near the boundary


@pytest.mark.slow
@pytest.mark.parametrize("gate", [None, 0.6])
def test_expert_labels_in_residual_units_apply_the_mpc_action(gate):
    """An episode driven by its residual labels (base PID + bound × gate × label) follows
    the same trajectory as one driven by the MPC's own action (end to end), while no
    label is clipped: the label is the MPC's offset from the base PID over the (gated)
    bound, and its weight the gate."""
    common = {"lanes": 2, "steps": 60, "mpc": SMALL_MPC, "generator": "lawnmower"}
    opts = {} if gate is None else {"residual_gate": gate, "turn_angle": 0.5,
                                    "turn_preview": 20.0}  # fmt: skip
    res = _rollout_fn(DistillConfig(residual=1.0, **opts, **common), "path")
    e2e = _rollout_fn(DistillConfig(residual=0.0, **common), "path")
    keys = jax.random.split(jax.random.PRNGKey(3), 2)
    expert = np.ones(2, bool)
    zero = [(np.zeros((15, 3), np.float32), np.zeros(3, np.float32))]
    o_r, lab_r, w_r, alive_r, err_r = (np.asarray(v) for v in res(zero, keys, expert))
    o_e, lab_e, w_e, alive_e, err_e = (np.asarray(v) for v in e2e(zero, keys, expert))
    assert alive_r.all() and alive_e.all()
    assert (w_e == 1.0).all()
    if gate is None:
        assert (w_r == 1.0).all()
    else:  # between the floor and 1, and not constant: the demand moves it
        assert w_r.min() >= gate - 1e-6 and w_r.max() <= 1.0 + 1e-6
        assert w_r.max() - w_r.min() > 0.01
    assert np.abs(lab_r).max() < 1.0  # the premise: no label clipped
    assert np.abs(lab_r).max() > 0.01  # the MPC corrects the PID here
    np.testing.assert_allclose(err_r, err_e, atol=1e-3)
    np.testing.assert_allclose(o_r, o_e, atol=1e-3)
    # end to end the label is the applied action itself, in [-1, 1]
    assert np.abs(lab_e).max() <= 1.0


@pytest.mark.slow
def test_learner_lanes_with_a_zero_correction_fly_the_base_pid():
    """A residual policy whose output is 0 (tanh of a zero network) leaves the base PID
    alone: its trajectory is the PID's, whatever the MPC would have done."""
    cfg = DistillConfig(residual=0.5, lanes=1, steps=40, mpc=SMALL_MPC, generator="transect")
    run = _rollout_fn(cfg, "path")
    keys = jax.random.split(jax.random.PRNGKey(4), 1)
    zero = [(np.zeros((15, 3), np.float32), np.zeros(3, np.float32))]
    _, _, _, _, err_learn = (np.asarray(v) for v in run(zero, keys, np.zeros(1, bool)))
    # the same episode with the residual core's own zero action, step by step
    from auvpf.training.distill import _cores

    core, _ = _cores(cfg, "path")
    k_reset, _ = jax.random.split(keys[0])
    nan = np.float32(np.nan)
    s, _ = core.reset(k_reset, np.asarray([nan, nan, 0.2, nan], np.float32))
    step = jax.jit(core.step)
    errs = []
    for _ in range(40):
        s, _, _, _, _, info = step(s, np.zeros(3, np.float32))
        errs.append(float(info["path_error"]))
    np.testing.assert_allclose(err_learn[0], errs, atol=1e-5)


@pytest.mark.slow
def test_distill_cli_writes_policies_that_evaluate_reads(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "auvpf.cli", "distill", "--seed", "7", "--out", str(out),
           "--set", "lanes=2", "--set", "steps=20", "--set", "iterations=2",
           "--set", "epochs=1", "--set", "hidden=[16]", "--set", f"mpc={json.dumps(SMALL_MPC)}",
           "--quiet"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "2 DAgger iterations" in done.stdout
    rows = [json.loads(r) for r in (out / "distill.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [0, 1]
    # 2 lanes x 20 steps per iteration, none ended early on a 20-step episode
    assert [r["labelled_steps"] for r in rows] == [40, 80]
    assert [r["samples"] for r in rows] == [80, 160]  # mirrored
    snaps = sorted(p.name for p in (out / "part2" / "snapshots").glob("*.json"))
    assert snaps == ["step_000000040.json", "step_000000080.json"]
    from auvpf.control.policy import load_policy

    pol = load_policy(out / "policy.json")
    meta = json.loads((out / "policy.json").read_text())
    assert meta["task"]["config"]["residual"] == 0.3
    assert meta["task"]["config"]["guidance"] == "los"
    assert meta["observation"] == "invariant_tau_uqr_next"
    assert meta["network"]["layer_sizes"] == [15, 16, 3]
    a = pol.predict(np.zeros(15, np.float32))[0]
    assert a.shape == (3,) and np.all(np.abs(a) <= 1)
    line = retrain_command(out)
    assert line.startswith("auvpf distill --seed 7 --out runs/retrain/distill-seed7")
    assert "--set lanes=2" in line and "--set iterations=2" in line
    assert "residual" not in line  # the default is not repeated
    assert (out / "command.txt").read_text().startswith("auvpf distill --seed 7")


@pytest.mark.slow
def test_a_killed_distill_run_resumes_to_the_uninterrupted_result(tmp_path):
    """Killed while writing its second iteration's checkpoint (a named fault point), the
    run resumes from its first iteration and ends with the uninterrupted run's weights,
    log (but the wall time) and snapshots, bit for bit; --resume refuses new options and
    a new run refuses a folder that holds one."""
    import os

    args = ["--seed", "3", "--set", "lanes=2", "--set", "steps=15", "--set", "iterations=3",
            "--set", "epochs=2", "--set", "hidden=[8]", "--set", f"mpc={json.dumps(SMALL_MPC)}",
            "--set", "residual_gate=0.2", "--set", "turn_preview=20", "--quiet"]  # fmt: skip
    base = [sys.executable, "-m", "auvpf.cli", "distill"]

    def cli(*words, fault=None):
        env = {**os.environ, **({"AUVPF_FAULT": fault} if fault else {})}
        return subprocess.run([*base, *words], capture_output=True, text=True, timeout=600,
                              env=env)  # fmt: skip

    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert cli("--out", str(whole), *args).returncode == 0
    killed = cli("--out", str(cut), *args, fault="distill-iteration-commit=2")
    assert killed.returncode == -9  # died at the fault point
    assert not (cut / "policy.json").exists()
    assert len((cut / "distill.jsonl").read_text().splitlines()) == 1
    refused = cli("--out", str(cut), *args)
    assert refused.returncode != 0 and "continue it with --resume" in refused.stderr
    refused = cli("--resume", str(cut), "--set", "lanes=4")
    assert refused.returncode != 0 and "--set cannot be given with it" in refused.stderr
    done = cli("--resume", str(cut))
    assert done.returncode == 0, done.stderr
    from auvpf.control.policy import load_policy

    a, b = load_policy(whole / "policy.json"), load_policy(cut / "policy.json")
    for (wa, ba), (wb, bb) in zip(a.layers, b.layers, strict=True):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)

    def log(d):
        lines = (d / "distill.jsonl").read_text().splitlines()
        return [{k: v for k, v in json.loads(r).items() if k != "wall_s"} for r in lines]

    rows = [log(whole), log(cut)]
    assert rows[0] == rows[1] and len(rows[0]) == 3
    snaps = [
        sorted(p.name for p in (d / "part2" / "snapshots").glob("*.npz")) for d in (whole, cut)
    ]
    assert snaps[0] == snaps[1] and len(snaps[0]) == 3
