"""The pure env core: explicit state, reset and step for every task (docs/model.md).

A :class:`TaskCore` is a frozen, hashable description of a task (vehicle,
configuration, kind of reset, fixed path). Its methods are pure functions of
an explicit :class:`EnvState` pytree and a PRNG key, with no hidden state and
no Python branching on array values, so they run under ``jax.jit`` and
``jax.vmap`` (the trainer steps a batch of vehicles this way) and behind the
Gymnasium wrappers in :mod:`auvpf.envs`.

Kinds of task:

``attitude``  Part I: random initial and target heading / pitch / speed (Table 2).
``path``      Part II: random paths from the generator ``config.paths.generator``
              (:mod:`auvpf.tasks.paths`; the default ``part2`` is Algorithm 1:
              start [0, U(0,250), U(0,50)], WP1 [250, ...], WP2 [500, ...]).
``fixed``     a given path; the vehicle starts at its first row (P0), with
              attitude and speeds drawn as in Part II.
``paper``     the test scenario: Table 3's start and Table 4's waypoints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from auvpf.guidance.los import (
    distance_to_path,
    guidance_advance,
    los_guidance,
    switch_waypoint,
    track_errors,
    wrap_angle,
)
from auvpf.guidance.path import PAPER_INITIAL_STATE, paper_path, validate_waypoints
from auvpf.tasks import disturbances as _dist
from auvpf.tasks import obstacles as _obst
from auvpf.tasks.config import TaskConfig
from auvpf.tasks.observations import Observation, get_observation, obs_divisors
from auvpf.tasks.paths import get_path_generator
from auvpf.tasks.pid_law import PidGains, pid_params, pid_step
from auvpf.tasks.rewards import RewardInputs, reward_terms
from auvpf.vehicle.dynamics import rk4_step
from auvpf.vehicle.params import VehicleParams, load_vehicle

__all__ = [
    "FAILURE_REASONS",
    "KINDS",
    "LANE_FIELDS",
    "OVERRIDE_FIELDS",
    "EnvState",
    "TaskCore",
    "lane_core",
    "lane_vector",
    "make_core",
]

KINDS = ("attitude", "path", "fixed", "paper")

#: ``info["failure"]`` codes: why an episode ended as a failure (0 = it did not)
FAILURE_NONFINITE = 1
FAILURE_PITCH = 2
FAILURE_SURFACED = 3
FAILURE_FLOOR = 4
FAILURE_COLLISION = 5
FAILURE_REASONS = {
    0: "",
    FAILURE_NONFINITE: "non-finite state",
    FAILURE_PITCH: "pitch limit",
    FAILURE_SURFACED: "surfaced",
    FAILURE_FLOOR: "floor",
    FAILURE_COLLISION: "collision",
}

#: the task fields a lane-guidance core reads from each episode's state (``EnvState.lane``,
#: in this order, :func:`lane_vector`): the switching rule and the speed schedule
LANE_FIELDS = ("waypoint_switching", "turn_speed", "turn_angle", "turn_preview")
#: their values in the configuration of a lane-guidance core (the TaskConfig defaults)
_LANE_DEFAULTS = {"waypoint_switching": "sphere", "turn_speed": None, "turn_angle": 1.0,
                  "turn_preview": 0.0}  # fmt: skip

#: order of the entries of the ``overrides`` array of :meth:`TaskCore.reset`
OVERRIDE_FIELDS = ("psi", "theta", "u", "u_d")

#: fold_in tag of the sonar noise's key (auvpf.tasks.sonar)
_SONAR_KEY = 0x50AA
#: fold_in tag of the generated obstacle scene's key (auvpf.tasks.obstacle_generators)
_OBST_KEY = 0x0B57

ATTITUDE_START = (0.0, 0.0, 50.0)  # [m] Part I has no path; the position only moves


def reset_ranges(config: TaskConfig) -> dict[str, tuple[float, float, str]]:
    """Physical range (min, max, unit) of each reset override (:data:`OVERRIDE_FIELDS`)."""
    from auvpf.tasks.config import DESIRED_SPEED_RANGE, START_SPEED_RANGE

    return {
        "psi": (-2 * np.pi, 2 * np.pi, "rad"),  # wrapped onto (-pi, pi]; refuses degrees
        "theta": (-config.max_pitch, config.max_pitch, "rad"),
        "u": (*START_SPEED_RANGE, "m/s"),
        "u_d": (*DESIRED_SPEED_RANGE, "m/s"),
    }


class EnvState(NamedTuple):
    """The whole state of one episode (a pytree of arrays)."""

    eta: Array  # (5,) [x, y, z, theta, psi] [m, m, m, rad, rad]
    nu: Array  # (5,) [u, v, w, q, r] [m/s, m/s, m/s, rad/s, rad/s]
    tau: Array  # (3,) applied [tau_u, tau_q, tau_r] after the filter [N, N m, N m]
    time: Array  # () [s]
    steps: Array  # () int32, steps taken in this episode
    waypoints: Array  # (W, 3) the path, P0 first [m]
    n_waypoints: Array  # () int32, valid rows of ``waypoints``
    segment: Array  # () int32, active segment i (P_i -> P_{i+1})
    u_d: Array  # () desired surge speed [m/s]
    theta_target: Array  # () attitude task: desired pitch [rad]
    psi_target: Array  # () attitude task: desired heading [rad]
    dist: Any = None  # DisturbanceState when a disturbance model is on (else None: no leaves)
    guide: Any = None  # (2,) ILOS integrals / ALOS crab estimates (else None: no leaves)
    base: Any = None  # (3, 3) residual mode: the PID's integrators, its action, the gate
    lane: Any = None  # (4,) a lane-guidance core's LANE_FIELDS of this episode (else None)
    obst: Any = None  # ObstacleState when the task has obstacles (else None: no leaves)


@dataclass(frozen=True)
class TaskCore:
    """A task: vehicle + configuration + kind (+ a fixed path). Build with :func:`make_core`."""

    kind: str
    vehicle: VehicleParams
    config: TaskConfig
    fixed_waypoints: tuple[tuple[float, float, float], ...] | None = None
    lane_guidance: bool = False
    """Whether the switching rule and the speed schedule (:data:`LANE_FIELDS`) are read from
    each episode's state (``EnvState.lane``) instead of ``config``, whose own values of them
    are then the defaults: one compiled program for tasks that differ in them alone
    (:func:`lane_core`, :meth:`with_lane`; the rollout engine's groups)."""

    action_size = 3

    @property
    def observation(self) -> Observation:
        """The observation variant (``config.observation``): names, units, function."""
        return get_observation(self.config.observation)

    @property
    def obs_size(self) -> int:
        """Length of the observation vector."""
        return self.observation.size

    @property
    def obs_names(self) -> tuple[str, ...]:
        """Names of the observation entries, in order."""
        return self.observation.names

    # ------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Control step Δt [s]."""
        return self.config.dt

    @property
    def max_steps(self) -> int:
        """Episode step limit (truncation)."""
        return int(self.config.max_steps)

    @property
    def n_waypoints(self) -> int:
        """Rows of the waypoint array (including P0)."""
        if self.kind == "attitude":
            return 2
        if self.kind == "path":
            return get_path_generator(self.config.paths.generator).rows(self.config.paths)
        assert self.fixed_waypoints is not None
        return len(self.fixed_waypoints)

    # ------------------------------------------------------------------ reset
    def reset(
        self, key: Array, overrides: Array | None = None, levels: Any = None
    ) -> tuple[EnvState, Array]:
        """Start an episode; returns ``(state, obs)``.

        ``overrides`` is an optional (4,) array of [psi, theta, u, u_d]; a NaN
        entry is drawn as the task says, a finite one is used as given.
        ``levels`` (a :class:`~auvpf.tasks.disturbances.DisturbanceLevels`) replaces
        the configured draws of the disturbance models (NaN = drawn as configured).
        The disturbances draw from ``fold_in(key, ...)``, so the other draws of a
        reset are those of the same key without disturbances.
        """
        c = self.config
        k = jax.random.split(key, 8)
        n_valid = None
        pr = c.pitch_range
        psi0 = jax.random.uniform(k[0], minval=-jnp.pi, maxval=jnp.pi)
        theta0 = jax.random.uniform(k[1], minval=-pr, maxval=pr)
        u0 = jax.random.uniform(k[2], minval=c.speed_range[0], maxval=c.speed_range[1])
        u_d = jax.random.uniform(
            k[3], minval=c.desired_speed_range[0], maxval=c.desired_speed_range[1]
        )
        psi_t = jax.random.uniform(k[4], minval=-jnp.pi, maxval=jnp.pi)
        theta_t = jax.random.uniform(k[5], minval=-pr, maxval=pr)
        if self.kind == "attitude":
            wp = jnp.array([ATTITUDE_START, ATTITUDE_START], dtype=jnp.float32)
        elif self.kind == "path":
            gen = get_path_generator(c.paths.generator)
            wp, n_valid = gen.fn(k[6], c.paths)
            if c.paths.start_heading == "path":  # along the first leg, level (a path file's)
                psi0 = jnp.arctan2(wp[1, 1] - wp[0, 1], wp[1, 0] - wp[0, 0])
                theta0 = jnp.zeros_like(theta0)
        else:
            wp = jnp.asarray(self.fixed_waypoints, dtype=jnp.float32)
        if self.kind == "paper":
            psi0 = jnp.asarray(PAPER_INITIAL_STATE["psi"])
            theta0 = jnp.asarray(PAPER_INITIAL_STATE["theta"])
            u0 = jnp.asarray(PAPER_INITIAL_STATE["u"])
            u_d = jnp.asarray(PAPER_INITIAL_STATE["u_d"])
        if overrides is not None:
            ov = jnp.asarray(overrides, dtype=jnp.float32)
            pick = lambda j, drawn: jnp.where(jnp.isnan(ov[j]), drawn, ov[j])  # noqa: E731
            psi0, theta0, u0, u_d = (pick(j, v) for j, v in enumerate((psi0, theta0, u0, u_d)))
        f32 = jnp.float32
        start = wp[0]
        off_h, off_v = c.paths.start_offset
        if self.kind in ("path", "fixed") and (off_h > 0 or off_v > 0):
            ko = jax.random.split(k[7], 3)
            r = off_h * jnp.sqrt(jax.random.uniform(ko[0]))  # uniform over the disc
            ang = jax.random.uniform(ko[1], minval=-jnp.pi, maxval=jnp.pi)
            dz = jax.random.uniform(ko[2], minval=-off_v, maxval=off_v)
            start = start + jnp.stack([r * jnp.cos(ang), r * jnp.sin(ang), dz])
            start = start.at[2].set(jnp.maximum(start[2], 1.0))  # stay below the surface
        state = EnvState(
            eta=jnp.stack([start[0], start[1], start[2], theta0, wrap_angle(psi0)]).astype(f32),
            nu=jnp.stack([u0, 0.0 * u0, 0.0 * u0, 0.0 * u0, 0.0 * u0]).astype(f32),
            tau=jnp.zeros(3, f32),
            time=jnp.zeros((), f32),
            steps=jnp.zeros((), jnp.int32),
            waypoints=wp.astype(f32),
            n_waypoints=jnp.asarray(wp.shape[0] if n_valid is None else n_valid, jnp.int32),
            segment=jnp.zeros((), jnp.int32),
            u_d=jnp.asarray(u_d, f32),
            theta_target=jnp.asarray(theta_t, f32),
            psi_target=jnp.asarray(psi_t, f32),
        )
        if c.disturbance.active:
            state = state._replace(dist=_dist.init_state(c.disturbance, key, c.dt, levels))
        if self._guided:
            state = state._replace(guide=jnp.zeros(2, f32))
        if self.lane_guidance:
            state = state._replace(lane=jnp.asarray(lane_vector(c), f32))
        if c.obstacles.active:
            obst = _obst.init_obstacles(c.obstacles)
            if c.obstacles.generator is not None:  # a scene drawn around this episode's path
                from auvpf.tasks.obstacle_generators import generate

                n = jnp.asarray(wp.shape[0] if n_valid is None else n_valid, jnp.int32)
                obst = generate(c.obstacles.generator, jax.random.fold_in(key, _OBST_KEY),
                                wp.astype(f32), n, obst)  # fmt: skip
            if c.sonar.noise_m > 0:  # the sonar's noise: its own stream of the reset key
                obst = obst._replace(key=_dist._pack_key(jax.random.fold_in(key, _SONAR_KEY)))
            state = state._replace(obst=obst)
        return self._start(state)

    def _start(self, state: EnvState) -> tuple[EnvState, Array]:
        """The end of a reset: the residual base's first step and the first observation."""
        if self.config.residual == 0:
            return state, self.observe(state)
        # residual control: the base PID's first step on the observation's own errors
        m = self.measured(state)
        theta_e, psi_e, u_e, _, _, g = self._errors(m)
        zero = jnp.zeros(3, jnp.float32)
        state = state._replace(base=self._pid_base(m, zero, theta_e, psi_e, u_e, g))
        return state, self._obs(m, theta_e, psi_e, u_e)

    def with_lane(self, state: EnvState, lane: Array) -> tuple[EnvState, Array]:
        """A reset state of this lane-guidance core given the episode's own
        :data:`LANE_FIELDS` (``lane``, :func:`lane_vector`): ``(state, obs)`` as the
        reset of the task those values come from gives them."""
        if not self.lane_guidance:
            raise ValueError("with_lane needs a core made by lane_core")
        return self._start(state._replace(lane=jnp.asarray(lane, jnp.float32)))

    def _passing(self, s: EnvState) -> Any:
        """Whether waypoints switch by passing: a Python bool, or the episode's (lane)."""
        if self.lane_guidance:
            return s.lane[0] > 0.5
        return self.config.waypoint_switching == "passing"

    # ------------------------------------------------------------------ guidance
    @property
    def _guided(self) -> bool:
        """Whether the guidance law keeps a state (ILOS / ALOS on a path task)."""
        return self.config.guidance != "los" and self.kind != "attitude"

    def _desired(self, s: EnvState) -> tuple[Array, Array, Any]:
        """(theta_d, psi_d, guidance or None) for the state's active segment."""
        if self.kind == "attitude":
            return s.theta_target, s.psi_target, None
        c = self.config
        passing = self._passing(s)
        hold = None
        if passing is not False:
            hold = (s.segment >= s.n_waypoints - 2) & passing
        g = los_guidance(
            s.eta[:3], s.waypoints, s.segment, c.lookahead, c.guidance, s.guide, c.guidance_gain,
            hold,
        )  # fmt: skip
        lim = self.config.theta_d_max
        theta_d = g.theta_d if lim >= np.pi / 2 else jnp.clip(g.theta_d, -lim, lim)
        return theta_d, g.psi_d, g

    def _errors(self, s: EnvState) -> tuple[Array, Array, Array, Array, Array, Any]:
        theta_d, psi_d, g = self._desired(s)
        theta_e = theta_d - s.eta[3]
        psi_e = wrap_angle(psi_d - s.eta[4])  # eq. (10)
        if g is None or (self.config.turn_speed is None and not self.lane_guidance):
            u_e = s.u_d - s.nu[0]
        else:  # slowing for turns: the speed the controller is given
            u_e = self.turn_speed(s, theta_e, psi_e, g) - s.nu[0]
        return theta_e, psi_e, u_e, theta_d, psi_d, g

    def turn_speed(self, s: EnvState, theta_e: Array, psi_e: Array, g: Any) -> Array:
        """The desired speed under ``TaskConfig.turn_speed`` (docs/model.md, *Slowing for
        turns*): ``u_d (1 - (1 - f) ρ)`` with the turn demand ρ of :meth:`turn_demand`."""
        if self.lane_guidance:  # the episode's value (lane_vector); no schedule slows by 0
            slowing = s.lane[1]
        else:  # 1 - f in Python: the float32 constant of the product is that of a lane
            slowing = 1.0 - self.config.turn_speed
        rho = self.turn_demand(s, theta_e, psi_e, g)
        return (s.u_d * (1.0 - slowing * rho)).astype(s.u_d.dtype)

    def turn_demand(self, s: EnvState, theta_e: Array, psi_e: Array, g: Any) -> Array:
        """The turn demand ρ in [0, 1] of ``TaskConfig.turn_speed`` and
        ``TaskConfig.residual_gate`` (docs/model.md, *Slowing for turns*):
        ``ρ = max(min(1, max(|ψ_e|, |θ_e|) / χ_0), ρ_end, ρ_start)``; for D > 0 the two
        corners of the active leg add ``ρ_end = (1 - min(1, (L - s) / D)) min(1, α_end / χ_0)``
        and ``ρ_start = (1 - min(1, max(s, 0) / D)) min(1, α_start / χ_0)``, with s the
        along-track position on the leg, L its length and α the angle between the legs
        that meet at its end (0 on the last leg) and at its start (0 on the first); s and L
        are the guidance's own (``g``, :func:`~auvpf.guidance.los.los_guidance` of ``s``)."""
        c = self.config
        dtype = s.u_d.dtype
        if self.lane_guidance:  # the episode's values (lane_vector)
            turn_angle, preview = s.lane[2], s.lane[3]
            # XLA divides by a constant as a product with its float32 reciprocal: so do the
            # lanes, and a lane's run is its task's to the bit
            over = lambda x, v: x * (1.0 / v)  # noqa: E731
        else:
            turn_angle, preview = c.turn_angle, c.turn_preview
            over = lambda x, v: x / v  # noqa: E731
        chi = jnp.maximum(jnp.abs(psi_e), jnp.abs(theta_e)).astype(dtype)
        rho = jnp.minimum(1.0, over(chi, turn_angle))
        if self.lane_guidance or preview > 0:
            wp, i, n = s.waypoints, s.segment, s.n_waypoints
            last = wp.shape[0] - 1
            pick = lambda k: jnp.take(wp, jnp.clip(k, 0, last), axis=0)  # noqa: E731
            p_prev, p0, p1, p2 = pick(i - 1), pick(i), pick(i + 1), pick(i + 2)
            along, length = g.along_track, g.segment_length
            a_start = jnp.where(i >= 1, _corner_angle(p_prev, p0, p1), 0.0)
            a_end = jnp.where(i + 2 < n, _corner_angle(p0, p1, p2), 0.0)
            on = preview > 0  # a lane's preview may be 0: no corner terms
            d = jnp.where(on, preview, 1.0) if self.lane_guidance else preview
            near_end = 1.0 - jnp.clip(over(length - along, d), 0.0, 1.0)
            near_start = 1.0 - jnp.clip(over(along, d), 0.0, 1.0)
            for near, angle in ((near_end, a_end), (near_start, a_start)):
                demand = near * jnp.minimum(1.0, over(angle, turn_angle))
                if self.lane_guidance:
                    demand = jnp.where(on, demand, 0.0)
                rho = jnp.maximum(rho, demand.astype(dtype))
        return rho

    def _advance_guidance(self, s: EnvState, ns: EnvState, m: EnvState) -> Array:
        """The ILOS / ALOS state after a step: zero on a new segment, then one Euler step
        on the track errors of the segment now active, at the measured position of ``m``
        (``measured(ns)``)."""
        c = self.config
        p0 = jnp.take(ns.waypoints, ns.segment, axis=0)
        p1 = jnp.take(ns.waypoints, ns.segment + 1, axis=0)
        _, e, h, _ = track_errors(m.eta[:3], p0, p1)
        prev = jnp.where(ns.segment != s.segment, 0.0, s.guide)
        return guidance_advance(c.guidance, e, h, prev, c.lookahead, c.guidance_gain, c.dt)

    @property
    def obs_divisors(self) -> tuple[float, ...]:
        """What each observation entry is divided by (``Observation.scale``: eq. 11's
        ``obs_max``, the torque limits; ValueError for a variant that declares none)."""
        return obs_divisors(self.observation, self.config.obs_max, self.vehicle.tau_scale)

    def _obs(self, s: EnvState, theta_e: Array, psi_e: Array, u_e: Array) -> Array:
        """The observation: the variant's raw entries divided by their divisors, in float32."""
        obs = self.observation
        raw = obs.fn(self, s, theta_e, psi_e, u_e).astype(jnp.float32)
        if obs.scale is None:  # the variant normalises itself
            return raw
        return raw / jnp.asarray(self.obs_divisors, jnp.float32)

    def measured(self, s: EnvState) -> EnvState:
        """The state as the controller's sensors report it (``s`` itself without noise)."""
        if self.config.disturbance.noise is None:
            return s
        eta_m, nu_m = _dist.measure(self.config.disturbance, s.dist, s.eta, s.nu, s.steps)
        return s._replace(eta=eta_m, nu=nu_m)

    def observe(self, s: EnvState) -> Array:
        """The observation (``config.observation``; eq. 8 normalised by eq. 11 by default).

        With sensor noise it is computed from :meth:`measured` (the guidance errors too).
        """
        return self._observe_measured(self.measured(s))

    def _observe_measured(self, m: EnvState) -> Array:
        """The observation of an already measured state (:meth:`measured`)."""
        theta_e, psi_e, u_e, *_ = self._errors(m)
        return self._obs(m, theta_e, psi_e, u_e)

    # ------------------------------------------------------------------ residual control
    def _pid_base(
        self, m: EnvState, integral: Array, theta_e: Array, psi_e: Array, u_e: Array, g: Any
    ) -> Array:
        """(3, 3): the base PID's integrators after a step on the measured state ``m`` and
        its errors, its action for them (``TaskConfig.residual``; docs/model.md), and the
        straight-leg gate of the correction's bound on each channel (:meth:`residual_gate`)."""
        f32 = jnp.float32
        params = jnp.asarray(pid_params(PidGains()), f32)
        lo = jnp.asarray(self.vehicle.tau_min, f32)
        hi = jnp.asarray(self.vehicle.tau_max, f32)
        action, integral = pid_step(params, m.nu[0], m.nu[3], m.nu[4], theta_e, psi_e, u_e,
                                    integral, lo, hi, self.config.dt)  # fmt: skip
        gate = jnp.broadcast_to(self.residual_gate(m, theta_e, psi_e, g), (3,))
        return jnp.stack([integral, action, gate]).astype(f32)

    def residual_gate(self, m: EnvState, theta_e: Array, psi_e: Array, g: Any) -> Array:
        """The factor on the residual correction's bound: 1 without
        ``TaskConfig.residual_gate``; with it, ``γ + (1 - γ) ρ``, the turn demand ρ of
        :meth:`turn_demand` on what the sensors report, so that the correction fades to
        γ times its bound on a straight leg flown on the path (docs/model.md, *Residual
        control*)."""
        floor = self.config.residual_gate
        if floor is None or g is None:
            return jnp.float32(1.0)
        rho = self.turn_demand(m, theta_e, psi_e, g).astype(jnp.float32)
        return floor + (1.0 - floor) * rho

    def applied_action(self, s: EnvState, action: Array) -> Array:
        """The action the actuators get: ``action`` itself (eq. 12 clips it), or in residual
        mode the base PID's action plus the bound times ``action`` (each clipped to
        [-1, 1]); the bound is ``residual`` on every channel, or ``residual_surge`` on τ_u,
        times the straight-leg gate (:meth:`residual_gate`) where one is configured."""
        c = self.config
        if c.residual == 0:
            return action
        a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
        if c.residual_surge is None:
            bound = jnp.float32(c.residual)
        else:
            bound = jnp.asarray([c.residual_surge, c.residual, c.residual], jnp.float32)
        if c.residual_gate is not None:
            bound = bound * s.base[2]
        return jnp.clip(s.base[1] + bound * a, -1.0, 1.0)

    # ------------------------------------------------------------------ actions
    def action_to_tau(self, action: Array) -> Array:
        """Map an action in [-1, 1]^3 affinely onto [tau_min, tau_max] (eq. 12)."""
        lo = jnp.asarray(self.vehicle.tau_min)
        hi = jnp.asarray(self.vehicle.tau_max)
        a = jnp.clip(action, -1.0, 1.0)
        return lo + 0.5 * (a + 1.0) * (hi - lo)

    def filter_tau(self, tau_prev: Array, tau_cmd: Array) -> Array:
        """First-order filter of eq. (13) on tau_q and tau_r (and tau_u if configured)."""
        alpha = self.config.filter_alpha
        mask = jnp.array([1.0 if self.config.filter_surge else 0.0, 1.0, 1.0])
        a = mask * alpha + (1.0 - mask)
        return (1.0 - a) * tau_prev + a * tau_cmd

    # ------------------------------------------------------------------ step
    def step(
        self, s: EnvState, action: Array
    ) -> tuple[EnvState, Array, Array, Array, Array, dict[str, Any]]:
        """One control step: ``(state, obs, reward, terminated, truncated, info)``.

        Four named stages, as gymnax splits ``step_env``: :meth:`_advance` (actuators,
        disturbances, dynamics, waypoint switching), :meth:`_sense` (guidance state,
        errors, observation, the residual base), the reward (:mod:`auvpf.tasks.rewards`)
        and :meth:`_failure`; :meth:`_info` assembles what a step reports."""
        c = self.config
        action = jnp.asarray(action, jnp.float32)
        ns, reached, plant = self._advance(s, action)
        ns, obs, errors, g = self._sense(s, ns)
        theta_e, psi_e, u_e = errors[:3]
        # reward, eqs. (14)-(16); tau normalised by its limit, tau' per second
        scale = jnp.asarray(self.vehicle.tau_scale)
        no_base = jnp.zeros(3, jnp.float32)
        correction = plant["applied"] - s.base[1] if c.residual > 0 else no_base
        dist = self._path_error(s, ns, g)
        inputs = RewardInputs(
            theta_e,
            psi_e,
            u_e,
            ns.tau / scale,
            (ns.tau - s.tau) / scale / c.dt,
            correction,
            dist if c.reward.c_path != 0 else 0.0,
        )
        reward, terms = reward_terms(c.reward, inputs)
        clear = None if ns.obst is None else _obst.clearance(ns.eta[:3], ns.obst)
        failure = self._failure(ns, clear)
        failed = failure > 0
        # a failed episode ends with the failure penalty, and every output is kept finite
        # so that a learner never stores a NaN
        reward = jnp.where(jnp.isfinite(reward), reward, 0.0) - jnp.where(
            failed, jnp.float32(c.failure_penalty), 0.0
        )
        obs = jnp.where(jnp.isfinite(obs), obs, 0.0)
        reached = reached & ~failed
        terminated = reached | failed  # eq. (17): last waypoint within R_T; or a failure
        truncated = (ns.steps >= c.max_steps) & ~terminated  # eq. (17): T = T_end
        info = self._info(ns, action, errors, g, dist, reached, failure, terms, plant)
        if clear is not None:  # the distance to the nearest obstacle surface [m]
            info["clearance"] = clear
        return ns, obs, reward, terminated, truncated, info

    def _advance(self, s: EnvState, action: Array) -> tuple[EnvState, Array, dict[str, Any]]:
        """Actuators (residual base, eq. 12, eq. 13), disturbances, one RK4 step and the
        waypoint switch: ``(next state, reached the last waypoint, plant facts)``."""
        c = self.config
        applied = self.applied_action(s, action)
        tau_cmd = self.action_to_tau(applied)
        tau = self.filter_tau(s.tau, tau_cmd)
        # the current is static configuration; a zero current (the default) skips its terms
        current = jnp.asarray(c.current, jnp.float32) if any(c.current) else None
        dc, d = c.disturbance, s.dist
        tau_plant, mismatch = tau, None
        if dc.active:  # disturbances (auvpf.tasks.disturbances); off: the nominal code
            if dc.current is not None:
                gm = _dist.current_vector(dc, d, s.eta[2])
                current = gm if current is None else current + gm
            if dc.mismatch is not None:
                mismatch = d.mismatch
            if dc.actuator is not None:
                d, tau_plant = _dist.actuate(d, tau, c.dt)
            d = _dist.advance(dc, d, s.steps, c.dt)
        eta, nu = rk4_step(s.eta, s.nu, tau_plant, self.vehicle, c.dt, current, c.substeps,
                           mismatch)  # fmt: skip
        if self.kind == "attitude":
            segment, reached = s.segment, jnp.asarray(False)
        else:
            segment, reached = switch_waypoint(
                eta[:3], s.waypoints, s.segment, s.n_waypoints,
                c.switch_radius, c.along_track_switching, self._passing(s),
            )  # fmt: skip
        ns = s._replace(
            eta=eta, nu=nu, tau=tau, time=s.time + c.dt, steps=s.steps + 1, segment=segment
        )
        if dc.active:
            ns = ns._replace(dist=d)
        return ns, reached, {"tau_plant": tau_plant, "current": current, "applied": applied}

    def _sense(self, s: EnvState, ns: EnvState) -> tuple[EnvState, Array, tuple, Any]:
        """What the controller sees after a step: the guidance state and the residual base
        advanced on the measured state, the observation, and the true errors
        ``(theta_e, psi_e, u_e, theta_d, psi_d)`` with the guidance (reward and info)."""
        c = self.config
        m = self.measured(ns)  # the controller's view (``ns`` itself without noise)
        if self._guided:  # the guidance state integrates what the sensors report
            guide = self._advance_guidance(s, ns, m)
            ns, m = ns._replace(guide=guide), m._replace(guide=guide)
        theta_e, psi_e, u_e, theta_d, psi_d, g = self._errors(ns)  # true errors
        if c.disturbance.noise is None:
            seen, g_seen = (theta_e, psi_e, u_e), g
        else:  # the measured state and its errors
            *seen, _, _, g_seen = self._errors(m)
        obs = self._obs(m, *seen)
        if c.residual > 0:  # the base PID acts on what the sensors report, as a policy does
            ns = ns._replace(base=self._pid_base(m, s.base[0], *seen, g_seen))
        return ns, obs, (theta_e, psi_e, u_e, theta_d, psi_d), g

    def _failure(self, ns: EnvState, clear: Array | None = None) -> Array:
        """The failure code of the state after a step (0 = none): a non-finite state (the
        model left its valid range), a pitch past ``max_pitch`` (the Euler-angle kinematics
        are singular at ±90°), the optional sea surface and floor (docs/model.md), and a
        clearance ``clear`` below the safety radius (:mod:`auvpf.tasks.obstacles`)."""
        c = self.config
        eta, nu = ns.eta, ns.nu
        finite = jnp.all(jnp.isfinite(eta)) & jnp.all(jnp.isfinite(nu))
        pitched = jnp.abs(eta[3]) > c.max_pitch
        failure = jnp.zeros((), jnp.int32)
        if c.floor_depth > 0:
            failure = jnp.where(eta[2] > c.floor_depth, FAILURE_FLOOR, failure)
        if c.terminate_at_surface:
            failure = jnp.where(eta[2] < 0.0, FAILURE_SURFACED, failure)
        if clear is not None:
            failure = jnp.where(clear < c.obstacles.safety_radius, FAILURE_COLLISION, failure)
        return jnp.where(~finite, FAILURE_NONFINITE, jnp.where(pitched, FAILURE_PITCH, failure))

    def _path_error(self, s: EnvState, ns: EnvState, g: Any) -> Array:
        """The true 3D distance from the vehicle to the path's polyline after a step [m]
        (0 on the attitude task): the metrics' path error and the ``c_path`` term's input."""
        if g is None:
            return jnp.zeros((), jnp.float32)
        return distance_to_path(ns.eta[:3], s.waypoints, s.n_waypoints)

    def _info(
        self, ns: EnvState, action: Array, errors: tuple, g: Any, dist: Array,
        reached: Array, failure: Array, terms: dict[str, Any], plant: dict[str, Any],
    ) -> dict[str, Any]:  # fmt: skip
        """The step's ``info``: the state, the errors, the track errors and the terms."""
        theta_e, psi_e, u_e, theta_d, psi_d = errors
        if g is None:
            zero = jnp.zeros((), jnp.float32)
            along = cross = vert = zero
        else:
            along, cross, vert = g.along_track, g.cross_track, g.vertical_track
        info = {
            "time": ns.time,
            "eta": ns.eta,
            "nu": ns.nu,
            "tau": ns.tau,
            "action": jnp.clip(action, -1.0, 1.0),
            "waypoint_index": ns.segment + 1,
            "theta_d": theta_d,
            "psi_d": psi_d,
            "u_d": ns.u_d,
            "theta_e": theta_e,
            "psi_e": psi_e,
            "u_e": u_e,
            "along_track_error": along,
            "horizontal_cross_track_error": cross,
            "vertical_track_error": vert,
            "path_error": dist,
            "is_success": reached,
            "failure": failure.astype(jnp.int32),
            "reward_terms": terms,
        }
        dc = self.config.disturbance
        if dc.active:
            info["tau_plant"] = plant["tau_plant"]
            if dc.current is not None:
                info["current"] = plant["current"]
        return info


def _corner_angle(p0: Array, p1: Array, p2: Array) -> Array:
    """The turn angle [rad] at ``p1`` between the legs p0 -> p1 and p1 -> p2 (0 when either
    has no length)."""
    a, b = p1 - p0, p2 - p1
    na, nb = jnp.linalg.norm(a), jnp.linalg.norm(b)
    ok = (na > 0) & (nb > 0)
    cos = jnp.dot(a, b) / jnp.where(ok, na * nb, 1.0)
    return jnp.where(ok, jnp.arccos(jnp.clip(cos, -1.0, 1.0)), 0.0)


def lane_vector(config: TaskConfig) -> np.ndarray:
    """``config``'s :data:`LANE_FIELDS` as a lane-guidance core reads them: (4,) float32
    [1 if switching by passing else 0, 1 - turn_speed (0: no slowing), turn_angle,
    turn_preview]; each the float32 constant the task's own core computes with, so that
    a lane's run is that core's, bit for bit."""
    return np.asarray(
        [
            1.0 if config.waypoint_switching == "passing" else 0.0,
            0.0 if config.turn_speed is None else 1.0 - config.turn_speed,
            config.turn_angle,
            config.turn_preview,
        ],
        np.float32,
    )


def lane_core(core: TaskCore) -> TaskCore:
    """The lane-guidance core of ``core``'s task: the same task with :data:`LANE_FIELDS` read
    from each episode (:meth:`TaskCore.with_lane` with ``lane_vector(core.config)`` gives
    ``core``'s episodes). Cores that differ in those fields alone have the same one."""
    return replace(core, config=replace(core.config, **_LANE_DEFAULTS), lane_guidance=True)


def make_core(
    kind: str = "path",
    config: TaskConfig | None = None,
    vehicle: str | VehicleParams = "remus100",
    waypoints: Any = None,
) -> TaskCore:
    """Build a :class:`TaskCore`.

    Parameters
    ----------
    kind
        ``"attitude"`` (Part I), ``"path"`` (Part II, random two-waypoint
        paths), ``"fixed"`` (``waypoints`` required) or ``"paper"`` (Tables 3-4).
    config
        Task configuration; defaults to :class:`TaskConfig` (``max_steps``
        3,500). For ``"paper"`` pass e.g. ``TaskConfig(max_steps=30_000)``.
    vehicle
        A shipped vehicle name, a parameter file, or :class:`VehicleParams`.
    waypoints
        (N, 3) array for ``kind="fixed"``; P0 (the start) first.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown task kind {kind!r} (known: {', '.join(KINDS)})")
    config = config if config is not None else TaskConfig()
    params = load_vehicle(vehicle)
    fixed = None
    if kind == "fixed":
        if waypoints is None:
            raise ValueError("task kind 'fixed' needs waypoints")
        fixed = tuple(tuple(float(v) for v in row) for row in validate_waypoints(waypoints))
    elif waypoints is not None:
        raise ValueError(f"task kind {kind!r} takes no waypoints (use kind='fixed')")
    if kind == "paper":
        fixed = tuple(tuple(float(v) for v in row) for row in paper_path())
    return TaskCore(kind=kind, vehicle=params, config=config, fixed_waypoints=fixed)


def waypoints_array(core: TaskCore) -> np.ndarray | None:
    """The fixed path of a core as a NumPy array (None for random paths)."""
    return None if core.fixed_waypoints is None else np.asarray(core.fixed_waypoints)
