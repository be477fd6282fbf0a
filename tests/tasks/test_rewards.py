"""The reward registry: one entry per term, and everything else derived from it."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvpf.tasks import TaskConfig, make_core
from auvpf.tasks.layout import SLICES, TERM_NAMES
from auvpf.tasks.rewards import REWARD_GROUPS, REWARD_TERMS, RewardWeights

SRC = Path(__file__).resolve().parents[2] / "src"
WP = np.array([[0.0, 0.0, 20.0], [200.0, 0.0, 20.0], [200.0, 200.0, 40.0]])


def test_the_weights_the_info_and_the_packed_step_all_come_from_the_registry():
    assert [f.name for f in dataclasses.fields(RewardWeights)] == [t.weight for t in REWARD_TERMS]
    assert RewardWeights().k_pf == 3.0 and RewardWeights().c2 == 0.1  # Table 1
    assert TERM_NAMES == (*REWARD_GROUPS, *(t.name for t in REWARD_TERMS))
    width = SLICES["reward_terms"].stop - SLICES["reward_terms"].start
    assert width == len(TERM_NAMES)
    core = make_core("fixed", TaskConfig(), waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    _, _, reward, _, _, info = core.step(s, jnp.array([0.2, -0.3, 0.5]))
    terms = info["reward_terms"]
    assert tuple(terms) == TERM_NAMES
    for g in REWARD_GROUPS:
        members = [float(terms[t.name]) for t in REWARD_TERMS if t.group == g]
        assert float(terms[g]) == pytest.approx(sum(members), rel=1e-6)
    assert float(reward) == pytest.approx(sum(float(terms[g]) for g in REWARD_GROUPS), rel=1e-6)


def test_the_terms_by_hand():
    """eqs. (14)-(15) at one state, with θ_e, ψ_e, u_e computed here from the state after
    the step and the path's geometry (eqs. 4-5 on the first leg, along +x at 20 m depth),
    and the applied torques by hand."""
    core = make_core("fixed", TaskConfig(filter_time_constant=0.0), waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    a = jnp.array([0.2, -0.3, 0.5])
    ns, _, reward, _, _, info = core.step(s, a)
    x, y, z, theta, psi = (float(v) for v in ns.eta)
    assert int(ns.segment) == 0  # still on the first leg (s = x, e = y, h = z - 20)
    lk = TaskConfig().lookahead  # Δ = 4 m (Table 1)
    # the LOS point is (x + Δ, 0, 20): psi_d = atan2(-y, Δ), theta_d = atan2(z - 20, |(Δ, y)|)
    psi_d = math.atan2(-y, lk)
    theta_d = math.atan2(z - 20.0, math.hypot(lk, y))
    th = theta_d - theta
    ps = math.remainder(psi_d - psi, 2.0 * math.pi)
    ue = float(ns.u_d) - float(ns.nu[0])
    assert (float(info["theta_e"]), float(info["psi_e"]), float(info["u_e"])) == pytest.approx(
        (th, ps, ue), abs=1e-5
    )
    t = info["reward_terms"]
    want = {
        "linear": -3.0 * (abs(th) + abs(ps) + abs(ue)),
        "theta_atan": -10.0 * math.atan(th**2),
        "psi_atan": -10.0 * math.atan(ps**2),
        "u_atan": -30.0 * math.atan(ue**2),
        # τ_q = -0.3 · 5 N m and τ_r = 0.5 · 5 N m from τ = 0 over Δt = 0.1 s:
        # |τ_n| + |τ_n'| = 0.3 + 3 and 0.5 + 5
        "tau_q": -0.1 * (0.3 + 0.3 / 0.1),
        "tau_r": -0.1 * (0.5 + 0.5 / 0.1),
        "tau_rate": 0.0,  # c_rate = 0 (the paper's reward)
        "correction": 0.0,
        "path_distance": 0.0,
    }
    for name, value in want.items():
        assert float(t[name]) == pytest.approx(value, rel=1e-5, abs=1e-7), name
    pf = sum(want[k] for k in ("linear", "theta_atan", "psi_atan", "u_atan"))
    assert float(t["path_following"]) == pytest.approx(pf, rel=1e-5)
    assert float(t["smoothing"]) == pytest.approx(want["tau_q"] + want["tau_r"], rel=1e-5)
    assert float(reward) == pytest.approx(pf + want["tau_q"] + want["tau_r"], rel=1e-5)


@pytest.mark.slow
def test_a_new_term_is_one_entry_in_the_registry(tmp_path, fresh_python):
    """The recipe of docs/extending.md: add one RewardTerm to rewards.py (a copy of the
    package), and the weight parses from a task config, the term reaches the Gymnasium
    info, the packed step and a recorded trajectory's columns."""
    pkg = tmp_path / "src"
    shutil.copytree(SRC, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    rewards = pkg / "auvpf" / "tasks" / "rewards.py"
    text = rewards.read_text(encoding="utf-8")
    entry = (
        '    RewardTerm("depth_rate", "path_following", "k_w", 2.0, "Weight of |w|.",\n'
        "               lambda x: _abs(x.psi_e) * 0.0 + 1.0),\n"
        ")  # fmt: skip\n"
    )
    marker = ")  # fmt: skip\n\n\ndef _check"
    assert marker in text
    rewards.write_text(text.replace(marker, entry + "\n\ndef _check", 1), encoding="utf-8")
    code = (
        "import numpy as np\n"
        "from auvpf.tasks.config import from_mapping\n"
        "from auvpf.evaluation.rollout import rollout\n"
        "from auvpf.envs.common import build_core\n"
        "import gymnasium as gym, auvpf\n"
        "cfg = from_mapping({'reward': {'k_w': 4.0}})\n"
        "env = gym.make('auvpf/PaperPath-v0', config=cfg, max_episode_steps=5)\n"
        "env.reset(seed=0)\n"
        "_, r, *_, info = env.step(np.zeros(3, np.float32))\n"
        "print(info['reward_terms']['depth_rate'])\n"
        "class Zero:\n"
        "    def predict(self, obs, deterministic=True):\n"
        "        return np.zeros(3, np.float32), None\n"
        "traj = rollout(Zero(), env, seed=0)\n"
        "print(float(traj.columns['reward_depth_rate'][0]))\n"
    )
    assert [float(v) for v in fresh_python(code, pkg).split()] == [-4.0, -4.0]


def test_the_rate_and_correction_terms_by_hand():
    """The two terms beyond the paper: ``tau_rate`` is c1, c2's rate half alone, and
    ``correction`` the size of the residual correction actually applied (after the clip)."""
    w = RewardWeights(c1=0.0, c2=0.0, c_rate=0.2, c_res=0.5)
    cfg = TaskConfig(filter_time_constant=0.0, residual=0.3, reward=w)
    core = make_core("fixed", cfg, waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    base = np.asarray(s.base[1], float)
    a = np.array([0.2, -0.3, 0.5])
    _, _, _, _, _, info = core.step(s, jnp.asarray(a, jnp.float32))
    t = info["reward_terms"]
    applied = np.clip(base + 0.3 * a, -1.0, 1.0)
    corr = applied - base
    assert float(t["correction"]) == pytest.approx(-0.5 * (abs(corr[1]) + abs(corr[2])), rel=1e-5)
    # from τ = 0 with no filter: τ_n' = the applied action's τ_n over Δt = 0.1 s
    lo, hi = np.asarray(core.vehicle.tau_min), np.asarray(core.vehicle.tau_max)
    tau_n = (lo + 0.5 * (applied + 1.0) * (hi - lo)) / np.asarray(core.vehicle.tau_scale)
    rate = abs(tau_n[1]) / 0.1 + abs(tau_n[2]) / 0.1
    assert float(t["tau_rate"]) == pytest.approx(-0.2 * rate, rel=1e-5)
    assert float(t["tau_q"]) == 0.0 and float(t["tau_r"]) == 0.0


def test_the_terms_beyond_the_paper_are_off_by_default():
    """Default weights 0: the reward of a step is eq. (16)'s sum of the paper's terms (float32
    sums in another order: 1e-6), and without residual control the correction is 0. The
    regression pins hold the reward to the bit."""
    core = make_core("fixed", TaskConfig(), waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    _, _, reward, _, _, info = core.step(s, jnp.array([0.2, -0.3, 0.5]))
    t = info["reward_terms"]
    assert float(t["tau_rate"]) == 0.0 and float(t["correction"]) == 0.0
    assert float(t["path_distance"]) == 0.0 and float(info["path_error"]) > 0.0
    paper = ("linear", "theta_atan", "psi_atan", "u_atan", "tau_q", "tau_r")
    pf = np.float32(t["linear"]) + np.float32(t["theta_atan"]) + np.float32(t["psi_atan"])
    pf = pf + np.float32(t["u_atan"])
    sm = np.float32(t["tau_q"]) + np.float32(t["tau_r"])
    beyond = {"tau_rate", "correction", "path_distance"}
    assert set(paper) | beyond == {x.name for x in REWARD_TERMS}
    assert float(reward) == pytest.approx(float(pf + sm), rel=1e-6)


def test_the_path_distance_term_by_hand():
    """``path_distance``: c_path times the distance to the polyline that the step's
    ``path_error`` reports, by hand from the position, and capped at PATH_DISTANCE_CAP."""
    from auvpf.tasks.rewards import PATH_DISTANCE_CAP

    core = make_core("fixed", TaskConfig(reward=RewardWeights(c_path=0.7)), waypoints=WP)
    s, _ = core.reset(jax.random.key(0))
    for start, expect_capped in (([50.0, 3.0, 24.0], False), ([60.0, 30.0, 20.0], True)):
        s0 = s._replace(eta=jnp.array([*start, 0.0, 0.0]), nu=jnp.array([1.5, 0, 0, 0, 0.0]))
        s1, _, _, _, _, info = core.step(s0, jnp.zeros(3))
        x, y, z = np.asarray(s1.eta[:3], float)
        by_hand = np.hypot(y, z - 20.0)  # the first leg, y = 0 and z = 20 m, is the nearest
        assert float(info["path_error"]) == pytest.approx(by_hand, rel=1e-5)
        assert (by_hand > PATH_DISTANCE_CAP) == expect_capped
        penalty = min(by_hand, PATH_DISTANCE_CAP)
        assert float(info["reward_terms"]["path_distance"]) == pytest.approx(
            -0.7 * penalty, rel=1e-5
        )


def test_the_default_weights_are_table_1_and_the_extras_are_off():
    assert dataclasses.asdict(RewardWeights()) == {
        "k_pf": 3.0, "k1": 10.0, "k2": 10.0, "k3": 30.0, "c1": 0.1, "c2": 0.1,
        "c_rate": 0.0, "c_res": 0.0, "c_path": 0.0,
    }  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):
        RewardWeights().k1 = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        REWARD_TERMS[0].weight = "k2"  # type: ignore[misc]


def test_the_terms_beyond_the_paper_by_hand():
    """c_rate, c_res and c_path (off by default) on values worked by hand."""
    from auvpf.tasks.rewards import PATH_DISTANCE_CAP, RewardInputs, reward_terms

    w = RewardWeights(c_rate=2.0, c_res=3.0, c_path=0.5)
    x = RewardInputs(theta_e=0.0, psi_e=0.0, u_e=0.0,
                     tau_n=jnp.array([0.9, 0.2, -0.4]), dtau_n=jnp.array([7.0, -1.5, 2.5]),
                     correction=jnp.array([5.0, -0.25, 0.75]), path_error=-3.0)  # fmt: skip
    reward, t = reward_terms(w, x)
    assert float(t["tau_rate"]) == pytest.approx(-2.0 * (1.5 + 2.5))  # q and r rates only
    assert float(t["correction"]) == pytest.approx(-3.0 * (0.25 + 0.75))  # q and r only
    assert float(t["path_distance"]) == pytest.approx(-0.5 * 3.0)
    assert float(t["tau_q"]) == pytest.approx(-0.1 * (0.2 + 1.5))
    assert float(t["tau_r"]) == pytest.approx(-0.1 * (0.4 + 2.5))
    assert float(t["linear"]) == 0.0 and float(t["u_atan"]) == 0.0
    assert float(t["path_following"]) == pytest.approx(-1.5)
    assert float(t["smoothing"]) == pytest.approx(-8.0 - 3.0 - 0.17 - 0.29)
    assert float(reward) == pytest.approx(-1.5 - 8.0 - 3.0 - 0.17 - 0.29, rel=1e-6)
    # the path distance stops growing at the cap (10 m), on either side
    assert PATH_DISTANCE_CAP == 10.0
    far = x._replace(path_error=12.5)
    assert float(reward_terms(w, far)[1]["path_distance"]) == pytest.approx(-0.5 * 10.0)
    near = x._replace(path_error=9.5)
    assert float(reward_terms(w, near)[1]["path_distance"]) == pytest.approx(-0.5 * 9.5)
    # without a path error given (its default): no path-distance penalty
    bare = RewardInputs(0.0, 0.0, 0.0, jnp.zeros(3), jnp.zeros(3), jnp.zeros(3))
    assert float(reward_terms(w, bare)[1]["path_distance"]) == 0.0


def test_the_registry_refuses_a_duplicate_an_unknown_group_and_a_group_name():
    from auvpf.tasks.rewards import RewardTerm, _check

    def term(name, group="smoothing", weight=None):
        return RewardTerm(name, group, weight or f"w_{name}", 1.0, "doc", lambda x: 0.0)

    _check((term("a"), term("b")))  # two distinct terms pass
    with pytest.raises(ValueError, match="reward registry: term name 'a' is used twice"):
        _check((term("a"), term("b"), term("a")))
    with pytest.raises(ValueError, match="reward registry: weight 'k' is used twice"):
        _check((term("a", weight="k"), term("b", weight="k")))
    with pytest.raises(ValueError, match="reward registry: term 'b' has no known group"):
        _check((term("a"), term("b", group="other")))
    with pytest.raises(ValueError, match="term name 'smoothing' is a group's name"):
        _check((term("a"), term("smoothing")))
    # of several offenders, the first (sorted) is named
    with pytest.raises(ValueError, match="term name 'a' is used twice"):
        _check((term("b"), term("a"), term("b"), term("a")))
    with pytest.raises(ValueError, match="term 'b' has no known group"):
        _check((term("a"), term("b", group="x"), term("c", group="y")))
    with pytest.raises(ValueError, match="term name 'path_following' is a group's name"):
        _check((term("smoothing"), term("path_following")))
