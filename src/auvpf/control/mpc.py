"""A model-predictive controller on the true model: the optimal-control bound (``mpc``).

The controller is MPPI (model-predictive path integral control, Williams et al. 2017)
around the LOS + PID baseline: every control step it samples ``samples`` sequences of
*offsets* added to the PID's action, rolls each out through the vehicle model for
``horizon_s`` seconds, and applies the cost-weighted mean of the offsets' first step.

Each candidate is a closed loop, not an open torque sequence::

    a_k = clip(PID(s_k) + o_k, -1, 1),   o_k = plan_k + ε_j,   j = ⌊k Δt / knot_s⌋

with the PID of :func:`auvpf.tasks.pid_law.pid_step` (the tuned gains) on the rollout's
own LOS errors and integrators, the mean plan shifted by one step from the previous
control step (warm start), and Gaussian noise ε drawn per *knot* (every ``knot_s``),
linear between knots and zero at the first step, so a long horizon needs few random
numbers and the action applied now changes only as fast as the mean plan does (plain
per-step noise made the applied torques chatter). One candidate is the mean plan itself and
one is the plain PID (all offsets zero): inside the horizon the best candidate is never
worse than the PID under the planner's cost. Because the PID steers every candidate,
a 10-15 s horizon covers a torque-saturated turn, where an open-loop sample of that
length would be noise.

The cost of a rollout (per step of Δt, summed; the waypoint switching of eqs. 6-7 runs
inside it, so the legs after the next waypoint enter the cost before the turn)::

    J = Σ_k [ w_path d_k² + w_speed (u_k - u_d)² + w_smooth ‖Δτ_{q,r,k} / τ_max‖² ]
        + w_progress (path length left at the horizon's end) + w_fail (a pitch or depth failure)

with d the 3D distance to the path's polyline (the metrics' path error) and the cost held
once the rollout reaches the last waypoint. The weights are normalised by
``λ = temperature · (mean(J) - min(J))``: w_j ∝ exp(-(J_j - min J) / λ), and the mean
plan moves ``step_size`` of the way to the weighted mean of the candidates.

The planner's model is the task core's own step (:func:`model_step`): the scenario's
nominal vehicle parameters, its constant ocean current (``TaskConfig.current``: the
planner knows it), eq. (12)'s action map, the first-order actuator filter of eq. (13)
(``filter_time_constant``), RK4 with the task's substeps and the waypoint switching.
It does not know the robustness disturbances (:mod:`auvpf.tasks.disturbances`: a model
``mismatch``, actuator faults, a varying current, sensor noise): under them the MPC is
the *mismatched-model* bound. It reads the true episode state (no sensor noise).

The MPC runs only in the evaluation engine (:mod:`auvpf.evaluation.engine`), which
gives it the episode's state; its ``predict(obs)`` refuses, since an observation does
not hold the path or the position. Randomness comes from ``MpcConfig.seed`` in the
controller state: the same seed gives the same run. The defaults were chosen on
``suite:val`` paths (docs/evaluation.md, *The optimal-control bound*), never on
``suite:test`` or the paper path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.mapping import check_ranges, options_from_json_file, ranged

__all__ = ["MpcConfig", "MpcFn", "MpcPolicy", "load_mpc", "model_step"]


@dataclass(frozen=True)
class MpcConfig:
    """Options of the MPC (each with its range); defaults chosen on ``suite:val``."""

    horizon_s: float = ranged(12.0, 0.5, 60.0, unit="s")
    """Planning horizon [s] (a whole number of control steps)."""
    knot_s: float = ranged(1.0, 0.1, 20.0, unit="s")
    """How long one random offset is held in a candidate [s] (a whole number of steps)."""
    samples: int = ranged(48, 2, 4096)
    """Candidates per control step (two of them are the mean plan and the plain PID)."""
    temperature: float = ranged(0.1, 1e-4, 100.0)
    """MPPI temperature relative to the candidates' cost spread (small: near the best)."""
    step_size: float = ranged(1.0, 0.01, 1.0)
    """How far the mean plan moves towards the candidates' weighted mean each step (1:
    plain MPPI; smaller: less step-to-step jitter in the applied action)."""
    noise_surge: float = ranged(0.1, 0.0, 2.0, unit="action units")
    """Standard deviation of the surge offset [action units, 1 = half the range]."""
    noise_pitch: float = ranged(0.15, 0.0, 2.0, unit="action units")
    """Standard deviation of the pitch offset [action units]."""
    noise_yaw: float = ranged(0.15, 0.0, 2.0, unit="action units")
    """Standard deviation of the yaw offset [action units]."""
    w_path: float = ranged(1.0, 0.0, 1e4, unit="1/m²")
    """Weight of the squared 3D path error [1/m²] per step."""
    w_speed: float = ranged(1.0, 0.0, 1e4, unit="s²/m²")
    """Weight of the squared surge speed error [s²/m²] per step."""
    w_smooth: float = ranged(20.0, 0.0, 1e4)
    """Weight of the squared normalised torque change of τ_q, τ_r per step."""
    w_progress: float = ranged(1.0, 0.0, 1e4, unit="1/m")
    """Weight of the path length left at the horizon's end [1/m]."""
    w_fail: float = ranged(1e6, 0.0, 1e9)
    """Cost of a candidate that leaves the pitch limit or crosses the surface/floor."""
    seed: int = ranged(0, 0, 2**31 - 1)
    """Seed of the candidates' noise."""

    def __post_init__(self) -> None:
        check_ranges(self, "", "mpc")
        if self.knot_s > self.horizon_s:
            raise ValueError(f"mpc option knot_s = {self.knot_s!r} must be at most "
                             f"horizon_s = {self.horizon_s!r}")  # fmt: skip

    def steps(self, dt: float) -> tuple[int, int]:
        """(horizon, knot) in control steps of ``dt``; ValueError if not whole numbers."""
        out = []
        for name in ("horizon_s", "knot_s"):
            n = getattr(self, name) / dt
            if abs(n - round(n)) > 1e-6:
                raise ValueError(f"mpc option {name} = {getattr(self, name)!r} is not a whole "
                                 f"number of control steps of {dt:g} s")  # fmt: skip
            out.append(round(n))
        return out[0], out[1]


def load_mpc(spec: str | Path | None = None) -> MpcPolicy:
    """The MPC with the defaults (``None`` / ``"mpc"``) or the options of a JSON file (a
    mapping of :class:`MpcConfig` fields; missing ones keep their defaults)."""
    if spec is None or str(spec) == "mpc":
        return MpcPolicy()
    config = options_from_json_file(MpcConfig, spec, "MPC", table="mpc")
    try:
        return MpcPolicy(config)
    except ValueError as exc:
        raise ValueError(f"{spec}: {exc}") from None


class MpcPolicy:
    """The MPC as a controller (``mpc``): run by the evaluation engine, never by ``predict``.

    Parameters
    ----------
    config : MpcConfig, optional
        Its options (the defaults when omitted).
    dt : float
        The control step it plans with [s] (the task's Δt; checked against the task).
    """

    task_overrides: dict[str, Any] = {}  # noqa: RUF012  (it runs on the scenario's own task)

    def __init__(self, config: MpcConfig | None = None, dt: float = 0.1) -> None:
        self.config = config if config is not None else MpcConfig()
        self.dt = float(dt)
        self.config.steps(self.dt)

    def reset(self) -> None:
        """Nothing to reset (the engine keeps the controller state)."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> Any:  # fmt: skip
        """Refused: the MPC plans from the true episode state, which an observation lacks."""
        raise ValueError(
            "controller mpc runs in the evaluation engine only (auvpf evaluate / compare): "
            "it plans from the episode's true state and path, which predict(obs) does not see"
        )

    def functional(self) -> tuple[MpcFn, np.ndarray]:
        """The engine's ``(controller structure, params)`` of this MPC."""
        h, k = self.config.steps(self.dt)
        return MpcFn("mpc", 10, (self.config, self.dt, h, k)), np.zeros(0)


def model_step(core: Any, s: Any, action: Any) -> tuple[Any, Any]:
    """The planner's model: one step of ``core`` from ``s`` under ``action`` without the
    disturbance models, ``(next state, reached the last waypoint)``; the task core's
    ``_advance`` (and its ILOS/ALOS state) on the nominal vehicle and constant current."""
    from auvpf.guidance.los import switch_waypoint
    from auvpf.vehicle.dynamics import rk4_step

    c = core.config
    tau = core.filter_tau(s.tau, core.action_to_tau(jnp.asarray(action, jnp.float32)))
    current = jnp.asarray(c.current, jnp.float32) if any(c.current) else None
    eta, nu = rk4_step(s.eta, s.nu, tau, core.vehicle, c.dt, current, c.substeps)
    segment, reached = switch_waypoint(eta[:3], s.waypoints, s.segment, s.n_waypoints,
                                       c.switch_radius, c.along_track_switching,
                                       core._passing(s))  # fmt: skip
    ns = s._replace(eta=eta, nu=nu, tau=tau, time=s.time + c.dt, steps=s.steps + 1,
                    segment=segment)  # fmt: skip
    if core._guided:
        ns = ns._replace(guide=core._advance_guidance(s, ns, ns))
    return ns, reached


def _pid(core: Any, s: Any, integral: Any) -> tuple[Any, Any]:
    """The tuned PID's action and integrators on the state's own LOS errors (float32)."""
    from auvpf.tasks.pid_law import PidGains, pid_params, pid_step

    f32 = jnp.float32
    theta_e, psi_e, u_e, *_ = core._errors(s)
    return pid_step(jnp.asarray(pid_params(PidGains()), f32), s.nu[0], s.nu[3], s.nu[4],
                    theta_e, psi_e, u_e, integral, jnp.asarray(core.vehicle.tau_min, f32),
                    jnp.asarray(core.vehicle.tau_max, f32), core.config.dt)  # fmt: skip


def _left(pos: Any, wp: Any, seg: Any, n: Any) -> Any:
    """Path length left: to the active segment's end, then the later legs [m]."""
    legs = jnp.linalg.norm(wp[1:] - wp[:-1], axis=-1)
    later = jnp.arange(legs.shape[0]) > seg
    valid = jnp.arange(legs.shape[0]) < n - 1
    return jnp.linalg.norm(jnp.take(wp, seg + 1, axis=0) - pos) + jnp.sum(
        jnp.where(later & valid, legs, 0.0)
    )


def rollout_cost(core: Any, cfg: MpcConfig, s: Any, integral: Any, offsets: Any) -> Any:
    """The cost J of one candidate: ``offsets`` (H, 3) on the PID from state ``s``."""
    from auvpf.guidance.los import distance_to_path

    c = core.config
    scale = jnp.asarray(core.vehicle.tau_scale, jnp.float32)

    def body(carry: Any, o: Any) -> tuple[Any, None]:
        st, ig, done, cost, fail = carry
        a, ig2 = _pid(core, st, ig)
        ns, reached = model_step(core, st, jnp.clip(a + o, -1.0, 1.0))
        d = distance_to_path(ns.eta[:3], st.waypoints, st.n_waypoints)
        dtau = (ns.tau[1:] - st.tau[1:]) / scale[1:]
        step_cost = (cfg.w_path * d * d + cfg.w_speed * (ns.nu[0] - st.u_d) ** 2
                     + cfg.w_smooth * jnp.sum(dtau * dtau))  # fmt: skip
        bad = jnp.abs(ns.eta[3]) > c.max_pitch
        if c.terminate_at_surface:
            bad = bad | (ns.eta[2] < 0.0)
        if c.floor_depth > 0:
            bad = bad | (ns.eta[2] > c.floor_depth)
        live = ~done
        cost = cost + jnp.where(live, step_cost, 0.0)
        fail = fail | (live & bad)
        keep = lambda new, old: jnp.where(live, new, old)  # noqa: E731
        st2 = jax.tree_util.tree_map(keep, ns, st)
        return (st2, keep(ig2, ig), done | reached, cost, fail), None

    init = (s, integral, jnp.asarray(False), jnp.zeros((), jnp.float32), jnp.asarray(False))
    (sf, _, done, cost, fail), _ = jax.lax.scan(body, init, offsets)
    left = jnp.where(done, 0.0, _left(sf.eta[:3], sf.waypoints, sf.segment, sf.n_waypoints))
    total = cost + cfg.w_progress * left + jnp.where(fail, cfg.w_fail, 0.0)
    return jnp.where(jnp.isfinite(total), total, jnp.float32(3e38))


def _knot_noise(key: Any, n: int, h: int, k: int) -> Any:
    """(n, h, 3) standard noise, linear between knots every ``k`` steps, zero at step 0:
    the action applied now moves only by the mean plan's own step-to-step change."""
    n_knots = -(-h // k)
    z = jax.random.normal(key, (n, n_knots, 3), jnp.float32)
    z = jnp.concatenate([jnp.zeros((n, 1, 3), jnp.float32), z], axis=1)
    pos = np.arange(h) / k
    i = np.floor(pos).astype(np.int32)
    frac = jnp.asarray(pos - i, jnp.float32)[None, :, None]
    return z[:, i] * (1.0 - frac) + z[:, np.minimum(i + 1, n_knots)] * frac


@dataclass(frozen=True)
class MpcFn:
    """The engine's structure of the MPC (hashable): a controller that reads the episode
    state (``reads_state``); ``static = (MpcConfig, Δt, horizon steps, knot steps)``."""

    kind: str
    obs_size: int
    static: tuple

    reads_state = True

    def init(self, params: Any) -> Any:
        """(noise key, mean plan (H, 3), PID integrators (3,)) at an episode start."""
        cfg, _, h, _ = self.static
        return (jax.random.PRNGKey(cfg.seed), jnp.zeros((h, 3), jnp.float32),
                jnp.zeros(3, jnp.float32))  # fmt: skip

    def apply(self, params: Any, obs: Any, state: Any, env: Any, core: Any) -> tuple[Any, Any]:
        """One MPPI step from the true episode state ``env`` of ``core``'s task."""
        cfg, dt, h, k = self.static
        if abs(float(core.config.dt) - dt) > 1e-9:
            raise ValueError(f"mpc plans with dt = {dt:g} s, but the task's dt is "
                             f"{core.config.dt:g} s")  # fmt: skip
        if core.config.residual > 0 or core.kind == "attitude":
            raise ValueError("mpc follows a path with its own action: it needs a path task "
                             "without residual control")  # fmt: skip
        key, plan, integral = state
        key, sub = jax.random.split(key)
        sigma = jnp.asarray([cfg.noise_surge, cfg.noise_pitch, cfg.noise_yaw], jnp.float32)
        eps = _knot_noise(sub, cfg.samples, h, k) * sigma
        cand = plan[None] + eps
        cand = cand.at[0].set(plan).at[1].set(0.0)  # the mean plan; the plain PID
        cand = jnp.clip(cand, -2.0, 2.0)
        cost = jax.vmap(lambda o: rollout_cost(core, cfg, env, integral, o))(cand)
        lowest = jnp.min(cost)
        lam = cfg.temperature * (jnp.mean(cost) - lowest) + 1e-6
        w = jax.nn.softmax(-(cost - lowest) / lam)
        new_plan = plan + cfg.step_size * (jnp.tensordot(w, cand, axes=1) - plan)
        a, integral = _pid(core, env, integral)
        action = jnp.clip(a + new_plan[0], -1.0, 1.0)
        shifted = jnp.concatenate([new_plan[1:], new_plan[-1:]], axis=0)
        return action.astype(jnp.float32), (key, shifted, integral)
