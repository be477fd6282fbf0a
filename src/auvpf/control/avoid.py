"""A classical reactive obstacle avoider on the forward-looking sonar: ``pid-avoid``.

LOS + PID (:mod:`auvpf.tasks.pid_law`, the tuned gains) whose desired heading and
pitch are bent away from the sonar's near returns, in the spirit of the 3D constant
avoidance angle of Wiig, Pettersen and Krogstad ("A 3D reactive collision avoidance
algorithm for underactuated underwater vehicles", J. Field Robotics 2020): the
vehicle keeps a constant angle α_0 between its commanded direction and every
obstacle it ranges, using range measurements only (docs/obstacles.md, *The classical
avoider*).

It reads the observation ``paper_sonar``: the paper's eq. (8) (what ``pid`` reads)
followed by the sonar's 64 pooled ranges, the same 8 × 8 cells, normalised the same
way, as the learned avoider's ``invariant_tau_uqr_sonar`` (:mod:`auvpf.tasks.sonar`);
it never sees an obstacle's position. Each step:

1. A cell c whose range d_c is below the trigger range ``trigger_m`` blocks every
   direction closer than ``req_c = w_c + α_0 + asin(min(1, margin_m / d_c))`` to the
   cell's centre direction, with w_c the cell's own angular radius (the return lies
   somewhere in the cell) and the asin the collision cone of a point at d_c that the
   vehicle must pass ``margin_m`` clear of.
2. The LOS's desired direction (ψ_d, θ_d) and a fixed grid of candidate directions
   (heading offsets within ±:data:`YAW_SPAN_DEG`, pitches within ±:data:`PITCH_SPAN_DEG`,
   every :data:`GRID_STEP_DEG`) are scored by their angle from the desired direction
   plus :data:`VIOLATION_WEIGHT` times their largest violation
   ``max_c (cos(angle to c) - cos(req_c))⁺`` (a cosine, which spares an arccos per pair).
3. The lowest score wins (the desired direction first on a tie): with no blocking
   return the desired direction itself, so the action is ``pid``'s bit for bit; else the
   PID steers to the chosen direction (θ_e = θ_c - θ, ψ_e = Δψ_c).

Everything is pure JAX on arrays (no Python branch on a value), so the avoider runs in
the vmapped evaluation engine beside the other controllers; its three options are the
params of its lanes, so several option sets run as one compiled group. The defaults
were chosen on ``suite:obstacles-val`` only, by the rule of docs/obstacles.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.control.pid import DEFAULT_OBS_MAX, PID_OBS_NAMES
from auvpf.mapping import ConfigError, check_ranges, options_from_json_file, ranged
from auvpf.tasks.pid_law import PidGains, pid_params, pid_step
from auvpf.tasks.sonar import SonarConfig, pool_matrix, ray_directions

__all__ = [
    "AVOID_OBSERVATION",
    "AvoidConfig",
    "AvoidFn",
    "AvoidPolicy",
    "avoid_direction",
    "cell_geometry",
    "load_avoid",
]

#: the observation the avoider reads: eq. (8) plus the sonar's 8 x 8 pooled cells
AVOID_OBSERVATION = "paper_sonar"
#: its pooled grid (rows, columns): the learned avoider's
POOLED = (8, 8)
#: the candidate directions: heading offsets within ±YAW_SPAN_DEG of the current heading
#: and pitches within ±PITCH_SPAN_DEG, every GRID_STEP_DEG [deg]
YAW_SPAN_DEG = 90.0
PITCH_SPAN_DEG = 36.0
GRID_STEP_DEG = 6.0
#: score per unit of violated separation (a cosine: cos(angle) - cos(needed angle)),
#: against 1 per radian off the desired direction: a clear candidate beats any but a
#: marginal violation, and with none clear the least violating wins
VIOLATION_WEIGHT = 100.0
#: where the paper's observation holds the PID's inputs (eq. 8)
_U, _Q, _R, _THETA, _THETA_E, _PSI_E, _U_E = (
    PID_OBS_NAMES.index(k) for k in ("u", "q", "r", "theta", "theta_e", "psi_e", "u_e")
)


@dataclass(frozen=True)
class AvoidConfig:
    """Options of ``pid-avoid`` (each with its range); defaults chosen on
    ``suite:obstacles-val`` by the rule of docs/obstacles.md."""

    trigger_m: float = ranged(10.0, 1.0, 500.0, unit="m")
    """A sonar cell closer than this [m] blocks directions near it; at most the sonar's
    range (a miss reads the range and never triggers)."""
    angle_deg: float = ranged(5.0, 0.0, 60.0, unit="deg")
    """The constant avoidance angle α_0 [deg] kept beyond each blocking cell's cone."""
    margin_m: float = ranged(4.0, 0.0, 20.0, unit="m")
    """The distance [m] at which a return at range d is passed: the collision cone's
    half-angle asin(min(1, margin_m / d))."""

    def __post_init__(self) -> None:
        check_ranges(self, "pid-avoid")

    def check_sonar(self, sonar: SonarConfig, where: str = "pid-avoid") -> None:
        """Refuse a trigger range beyond the sonar's range (it could never be met)."""
        if self.trigger_m > sonar.range_m:
            raise ConfigError(f"{where}: trigger_m = {self.trigger_m!r} is beyond the sonar's "
                              f"range_m = {sonar.range_m!r}")  # fmt: skip


def cell_geometry(sc: SonarConfig, pooled: tuple[int, int] = POOLED) -> tuple[np.ndarray, ...]:
    """``(centres (cells, 3), radii (cells,))``: each pooled cell's mean ray direction in the
    body frame (unit) and the largest angle [rad] from it to one of the cell's rays."""
    rays = ray_directions(sc).astype(np.float64)
    member = pool_matrix(sc.rays, pooled)
    centres = np.stack([rays[m].mean(axis=0) for m in member])
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    radii = np.array([np.max(np.arccos(np.clip(rays[m] @ c, -1.0, 1.0)))
                      for m, c in zip(member, centres, strict=True)])  # fmt: skip
    return centres, radii


def _candidates() -> np.ndarray:
    """(K, 2) candidate (heading offset, pitch) [rad] of the grid (module docstring)."""
    yaw = np.arange(-YAW_SPAN_DEG, YAW_SPAN_DEG + 1e-9, GRID_STEP_DEG)
    pitch = np.arange(-PITCH_SPAN_DEG, PITCH_SPAN_DEG + 1e-9, GRID_STEP_DEG)
    y, p = np.meshgrid(yaw, pitch, indexing="ij")
    return np.radians(np.stack([y.ravel(), p.ravel()], axis=-1))


def _unit(dpsi: Any, theta: Any) -> Any:
    """Unit vector of heading offset ``dpsi`` and pitch ``theta`` (nose up positive) in the
    frame of the current heading (x ahead, y starboard, z down)."""
    ct = jnp.cos(theta)
    return jnp.stack([ct * jnp.cos(dpsi), ct * jnp.sin(dpsi), -jnp.sin(theta)], axis=-1)


def avoid_direction(
    theta: Any, theta_e: Any, psi_e: Any, ranges: Any, opts: Any, centres: Any, radii: Any
) -> tuple[Any, Any, Any]:
    """``(θ_e', ψ_e', avoiding)``: the PID's pitch and heading errors towards the chosen
    direction (module docstring), and whether it is not the desired one.

    Parameters
    ----------
    theta, theta_e, psi_e
        The vehicle's pitch and the LOS's pitch and heading errors [rad].
    ranges
        (cells,) the pooled sonar ranges [m].
    opts
        (trigger [m], α_0 [rad], margin [m]).
    centres, radii
        :func:`cell_geometry` of the sonar.
    """
    trigger, alpha0, margin = opts[0], opts[1], opts[2]
    ct, st = jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    # R_y(θ): the body frame -> the frame of the current heading (no roll)
    rot = jnp.stack([jnp.stack([ct, zero, st]), jnp.stack([zero, one, zero]),
                     jnp.stack([-st, zero, ct])])  # fmt: skip
    cells = jnp.asarray(centres) @ rot.T  # (C, 3)
    d = jnp.maximum(ranges, 1e-6)
    need = jnp.asarray(radii) + alpha0 + jnp.arcsin(jnp.minimum(1.0, margin / d))
    # (C,) cos of the angle each cell needs; 2 (never exceeded by a cosine): blocks nothing
    cos_need = jnp.where(ranges < trigger, jnp.cos(jnp.minimum(need, jnp.pi)), 2.0)
    cand = jnp.asarray(_candidates())
    theta_d = theta + theta_e
    dirs = jnp.concatenate([jnp.stack([psi_e, theta_d])[None, :], cand], axis=0)  # (K+1, 2)
    vec = _unit(dirs[:, 0], dirs[:, 1])  # (K+1, 3)
    violation = jnp.max(jnp.maximum(vec @ cells.T - cos_need[None, :], 0.0), axis=1)
    off = jnp.arccos(jnp.clip(vec @ vec[0], -1.0, 1.0)).at[0].set(0.0)
    score = off + VIOLATION_WEIGHT * violation
    # the first lowest score (argmin's reduction mixes dtypes inside the engine's x64 trace)
    index = jnp.arange(score.shape[0])
    k = jnp.min(jnp.where(score <= jnp.min(score), index, score.shape[0]))
    avoiding = k > 0
    theta_new = jnp.where(avoiding, dirs[k, 1] - theta, theta_e)
    psi_new = jnp.where(avoiding, dirs[k, 0], psi_e)
    return theta_new, psi_new, avoiding


@dataclass(frozen=True)
class AvoidFn:
    """The engine's structure of ``pid-avoid`` (hashable): ``static = (τ_min, τ_max, obs_max,
    Δt, sonar range_m, cell centres, cell radii)``; params = the PID's ten numbers
    (:data:`~auvpf.tasks.pid_law.PID_PARAM_LAYOUT`) then (trigger [m], α_0 [rad], margin [m])."""

    kind: str
    obs_size: int
    static: tuple

    def init(self, params: Any) -> Any:
        """The PID's integrators at an episode start (float64)."""
        with jax.enable_x64(True):
            return jnp.zeros(3, jnp.float64)

    def apply(self, params: Any, obs: Any, state: Any) -> tuple[Any, Any]:
        """``(action, integrators)`` for one observation (float32 action in [-1, 1]^3)."""
        tau_min, tau_max, obs_max, dt, range_m, centres, radii = self.static
        with jax.enable_x64(True):
            o = jnp.asarray(obs).astype(jnp.float64)
            x = o[:10] * jnp.asarray(obs_max, jnp.float64)
            ranges = o[10:] * range_m
            p = jnp.asarray(params, jnp.float64)
            theta_e, psi_e, _ = avoid_direction(x[_THETA], x[_THETA_E], x[_PSI_E], ranges,
                                                p[10:], np.asarray(centres),
                                                np.asarray(radii))  # fmt: skip
            action, state = pid_step(p[:10], x[_U], x[_Q], x[_R], theta_e, psi_e, x[_U_E],
                                     state, jnp.asarray(tau_min, jnp.float64),
                                     jnp.asarray(tau_max, jnp.float64), dt)  # fmt: skip
            return action.astype(jnp.float32), state


class AvoidPolicy:
    """``pid-avoid`` as a controller: the engine runs :meth:`functional`; ``predict`` runs
    the same function one observation at a time (with its integrators).

    Parameters
    ----------
    config : AvoidConfig, optional
        Its options (the shipped defaults when omitted).
    gains : PidGains, optional
        The PID's gains (the tuned defaults).
    sonar : SonarConfig, optional
        The sonar it reads (the default; the task's must be the same).
    tau_min, tau_max : sequence of 3 floats, optional
        Actuator limits (the shipped REMUS 100's).
    obs_max : sequence of 10 floats
        The divisors of the paper's observation (eq. 11).
    dt : float
        Control step [s].
    """

    name = "pid-avoid"

    def __init__(self, config: AvoidConfig | None = None, gains: PidGains | None = None,
                 sonar: SonarConfig | None = None, tau_min: Any = None, tau_max: Any = None,
                 obs_max: Any = DEFAULT_OBS_MAX, dt: float = 0.1) -> None:  # fmt: skip
        from auvpf.vehicle.params import default_vehicle

        self.config = config if config is not None else AvoidConfig()
        self.gains = gains if gains is not None else PidGains()
        self.sonar = sonar if sonar is not None else SonarConfig()
        self.config.check_sonar(self.sonar)
        vehicle = default_vehicle()
        self.tau_min = np.asarray(vehicle.tau_min if tau_min is None else tau_min, float)
        self.tau_max = np.asarray(vehicle.tau_max if tau_max is None else tau_max, float)
        self.obs_max = np.asarray(obs_max, float)
        self.dt = float(dt)
        self.task_overrides: dict[str, Any] = {"observation": AVOID_OBSERVATION}
        self.obs_size = 10 + POOLED[0] * POOLED[1]
        self._state: Any = None
        self._step: Any = None

    def functional(self) -> tuple[AvoidFn, np.ndarray]:
        """The engine's ``(controller structure, params)``."""
        centres, radii = cell_geometry(self.sonar)
        static = (tuple(float(v) for v in self.tau_min), tuple(float(v) for v in self.tau_max),
                  tuple(float(v) for v in self.obs_max), self.dt, float(self.sonar.range_m),
                  tuple(map(tuple, centres.tolist())), tuple(radii.tolist()))  # fmt: skip
        c = self.config
        opts = (c.trigger_m, math.radians(c.angle_deg), c.margin_m)
        return AvoidFn("pid-avoid", self.obs_size, static), np.asarray(
            (*pid_params(self.gains), *opts), np.float64
        )

    def for_core(self, core: Any) -> AvoidPolicy:
        """The same avoider for the task core ``core``: its vehicle's torque limits, its
        observation's divisors and Δt (the options, gains and sonar kept)."""
        return AvoidPolicy(self.config, self.gains, self.sonar,
                           tau_min=tuple(float(v) for v in core.vehicle.tau_min),
                           tau_max=tuple(float(v) for v in core.vehicle.tau_max),
                           obs_max=tuple(float(v) for v in core.obs_divisors[:10]),
                           dt=float(core.config.dt))  # fmt: skip

    def mismatch(self, core: Any) -> str | None:
        """What differs between this controller and the task core it would drive, or None."""
        names = tuple(core.obs_names)
        if names[:10] != PID_OBS_NAMES or len(names) != self.obs_size:
            return (f"pid-avoid reads the observation {AVOID_OBSERVATION!r}, but the "
                    f"environment's is {core.config.observation!r}")  # fmt: skip
        if core.config.sonar != self.sonar:
            return (f"pid-avoid reads the sonar {self.sonar}, the environment has "
                    f"{core.config.sonar}")  # fmt: skip
        env_max = np.asarray(core.obs_divisors, float)[:10]
        if np.any(np.abs(env_max - self.obs_max) > 1e-9):
            return f"pid-avoid has obs_max {self.obs_max.tolist()}, the env {env_max.tolist()}"
        for label, mine, theirs in (("tau_min", self.tau_min, core.vehicle.tau_min),
                                    ("tau_max", self.tau_max, core.vehicle.tau_max)):  # fmt: skip
            if np.any(np.abs(mine - np.asarray(theirs, float)) > 1e-9):
                return f"pid-avoid has {label} = {mine.tolist()}, the env's vehicle {list(theirs)}"
        if abs(self.dt - float(core.config.dt)) > 1e-12:
            return f"pid-avoid steps with dt = {self.dt:g} s, the env with {core.config.dt:g} s"
        return None

    def reset(self) -> None:
        """Clear the integrators (call at the start of an episode)."""
        self._state = None

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        """Action in [-1, 1]^3 for one observation of length 74; ``(action, None)`` like SB3."""
        obs = np.asarray(observation, float)
        if obs.shape != (self.obs_size,):
            raise ValueError(f"pid-avoid expects one observation of length {self.obs_size}, "
                             f"got shape {obs.shape}")  # fmt: skip
        if episode_start is not None and np.any(episode_start):
            self.reset()
        fn, params = self.functional()
        if self._step is None:
            self._step = jax.jit(fn.apply)
        if self._state is None:
            self._state = fn.init(params)
        with jax.enable_x64(True):
            action, self._state = self._step(jnp.asarray(params), jnp.asarray(obs), self._state)
        return np.asarray(action, np.float32), None


def load_avoid(spec: str | Path | None = None) -> AvoidPolicy:
    """``pid-avoid`` with the shipped options (``None`` / ``"pid-avoid"``) or those of a JSON
    file (a mapping of :class:`AvoidConfig` fields; missing ones keep their defaults)."""
    if spec is None or str(spec) == "pid-avoid":
        return AvoidPolicy()
    config = options_from_json_file(AvoidConfig, spec, "pid-avoid")
    try:
        return AvoidPolicy(config)
    except ConfigError as exc:
        raise ConfigError(f"{spec}: {exc}") from None
