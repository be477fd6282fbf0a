"""Classical baseline: LOS guidance + PID control of surge speed, pitch and heading.

The 3D LOS guidance lives in the environment (paper eqs. 4-7); it turns the
path into the desired pitch θ_d and heading ψ_d that appear in the
observation as the errors θ_e = θ_d − θ and ψ_e = ψ_d − ψ (eq. 9-10). This
module closes the loop the way a learned policy does: it reads only the
normalised observation of eq. (8),

    obs = [u, v, w, q, r, θ, ψ, θ_e, ψ_e, u_e] / obs_max,

and returns an action in [−1, 1]^3 through ``predict(obs, deterministic=True)``,
so the same evaluation code runs it and the TD3/DDPG policies.

Control laws (SI units; the action is the affine map of τ onto [−1, 1])::

    τ_u = k_ff u_d |u_d| + k_p,u u_e + k_i,u ∫u_e dt           (u_d = u + u_e)
    τ_q = k_p,θ θ_e + k_i,θ ∫θ_e dt − k_d,θ q
    τ_r = k_p,ψ ψ_e + k_i,ψ ∫ψ_e dt − k_d,ψ r

A positive τ_q pitches the nose up (θ' = q) and θ_e > 0 asks for nose up, so
all gains are positive. The derivative acts on the measured rate (q, r), not
on the error, so a waypoint switch (a step in ψ_d, θ_d) gives no derivative
kick. The feed-forward k_ff u_d |u_d| cancels the quadratic surge drag
(−X_{u|u|} = 1.62 kg/m for REMUS 100).

Anti-windup is conditional integration (clamping): the integrator does not
move while the unsaturated output is beyond a limit and the error would push
it further; the integral term is also bounded by the actuator range's width. Every
output is clipped to [τ_min, τ_max].

The gains shipped as defaults come from :mod:`auvpf.control.tuning` (a
seeded random search followed by coordinate refinement on Part II random
paths, never on the paper's test path); see docs/evaluation.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.tasks.pid_law import PidGains, loop_step, torque_action
from auvpf.vehicle.params import default_vehicle

__all__ = ["DEFAULT_OBS_MAX", "PID_OBS_NAMES", "Pid", "PidGains", "PidPolicy", "load_pid"]

# This module stays NumPy-only (no JAX import), so the two constants below are written
# out; tests/control/test_pid.py holds them equal to the paper variant's registry entry
# (its names, and the divisors it declares under the default obs_max). A PID built for a
# task core (``PidPolicy.from_core``) reads the core's own divisors.

#: the observation the PID reads: the paper's eq. (8), in this order
PID_OBS_NAMES = ("u", "v", "w", "q", "r", "theta", "psi", "theta_e", "psi_e", "u_e")

#: what the env divides that observation by under the default task config (eq. 11)
DEFAULT_OBS_MAX: tuple[float, ...] = (
    2.5, 0.5, 0.5, 0.5, 0.5, math.pi / 2, math.pi, math.pi, math.pi, 2.5,
)  # fmt: skip
_U, _Q, _R, _THETA_E, _PSI_E, _U_E = (PID_OBS_NAMES.index(k) for k in
                                      ("u", "q", "r", "theta_e", "psi_e", "u_e"))  # fmt: skip


class Pid:
    """One PID loop with conditional-integration anti-windup and output clipping.

    ``u = kp e + ki I − kd y_rate`` (plus an optional feed-forward added by the
    caller through ``bias``), clipped to ``[lo, hi]``. Works element-wise on
    arrays, so a batch of loops runs at once.

    Parameters
    ----------
    kp, ki, kd : float or ndarray
        Proportional, integral and derivative gains (arrays broadcast against
        the error, one loop per element).
    lo, hi : float
        Output limits.
    dt : float
        Step length [s].
    """

    def __init__(self, kp: Any, ki: Any, kd: Any, lo: float, hi: float, dt: float) -> None:
        if not hi > lo:
            raise ValueError(f"PID output limits must satisfy lo < hi, got [{lo}, {hi}]")
        if not dt > 0:
            raise ValueError(f"PID step dt must be positive, got {dt}")
        self.kp, self.ki, self.kd = (np.asarray(k, dtype=float) for k in (kp, ki, kd))
        self.lo, self.hi, self.dt = float(lo), float(hi), float(dt)
        self.integral: np.ndarray = np.zeros(())

    def reset(self) -> None:
        """Zero the integrator."""
        self.integral = np.zeros(())

    def __call__(self, error: Any, rate: Any = 0.0, bias: Any = 0.0) -> np.ndarray:
        """One step: returns the clipped output for ``error`` (and measured ``rate``).

        The integrator advances by ``error * dt`` unless the output is saturated
        and the error would drive it further into saturation. The integral
        term alone is kept within ± the width of the output range.
        """
        e = np.asarray(error, dtype=float)
        rate, bias = np.asarray(rate, dtype=float), np.asarray(bias, dtype=float)
        shape = np.broadcast_shapes(self.kp.shape, self.ki.shape, self.kd.shape, e.shape,
                                    rate.shape, bias.shape)  # fmt: skip
        integral = np.broadcast_to(self.integral, shape).astype(float)
        out, self.integral = loop_step(self.kp, self.ki, self.kd, e, rate, bias, integral,
                                       self.lo, self.hi, self.dt, np)  # fmt: skip
        return out


class PidPolicy:
    """LOS + PID baseline with the policy interface ``predict(obs, deterministic=True)``.

    Parameters
    ----------
    gains : PidGains or sequence of PidGains, optional
        Loop gains; the tuned defaults when omitted. A sequence of B gain sets
        runs B controllers at once on a batch of observations of shape (B, 10)
        (used by the tuning procedure).
    tau_min, tau_max : sequence of 3 floats, optional
        Actuator limits of [τ_u, τ_q, τ_r] [N, N m, N m]; the shipped REMUS 100's
        (:func:`auvpf.vehicle.params.default_vehicle`) when omitted.
    obs_max : sequence of 10 floats
        The maxima that divide the observation (eq. 11).
    dt : float
        Control step [s].

    Notes
    -----
    The controller keeps integrator state. :meth:`reset` clears it; ``predict``
    also clears it where ``episode_start`` is true (the Stable-Baselines3
    convention), and the evaluation rollouts call :meth:`reset` after each
    env reset.
    """

    name = "pid"

    def __init__(
        self,
        gains: PidGains | Sequence[PidGains] | None = None,
        tau_min: tuple[float, float, float] | None = None,
        tau_max: tuple[float, float, float] | None = None,
        obs_max: tuple[float, ...] = DEFAULT_OBS_MAX,
        dt: float = 0.1,
    ) -> None:
        self.gains = gains if gains is not None else PidGains()
        self.task_overrides: dict[str, Any] = {}
        """The PID's own guidance (``guidance``, ``guidance_gain``; empty = the scenario's
        LOS): the PID under ILOS / ALOS is :func:`load_pid` of ``pid-ilos`` / ``pid-alos``."""
        vehicle = default_vehicle()
        self.tau_min = np.asarray(vehicle.tau_min if tau_min is None else tau_min, dtype=float)
        self.tau_max = np.asarray(vehicle.tau_max if tau_max is None else tau_max, dtype=float)
        self.obs_max = np.asarray(obs_max, dtype=float)
        if self.tau_min.shape != (3,) or self.tau_max.shape != (3,):
            raise ValueError("tau_min and tau_max must each hold 3 values (τ_u, τ_q, τ_r)")
        if self.obs_max.shape != (10,) or np.any(self.obs_max <= 0):
            raise ValueError("obs_max must hold 10 positive values (eq. 11)")
        lo, hi = self.tau_min, self.tau_max
        if isinstance(self.gains, PidGains):
            g = {k: np.asarray(v) for k, v in self.gains.to_dict().items()}
        else:
            if len(self.gains) == 0:
                raise ValueError("a batch of PID gains must not be empty")
            g = {k: np.array([getattr(x, k) for x in self.gains]) for k in PidGains().to_dict()}
        self._surge_ff = g["surge_ff"]
        self.surge = Pid(g["surge_kp"], g["surge_ki"], 0.0, lo[0], hi[0], dt)
        self.pitch = Pid(g["pitch_kp"], g["pitch_ki"], g["pitch_kd"], lo[1], hi[1], dt)
        self.heading = Pid(g["heading_kp"], g["heading_ki"], g["heading_kd"], lo[2], hi[2], dt)

    @classmethod
    def for_core(cls, core: Any, gains: PidGains | Sequence[PidGains] | None = None) -> PidPolicy:
        """The PID that drives the task core ``core``: its torque limits, observation maxima
        and Δt (the gains are the vehicle's own business: the tuned defaults when omitted).

        Raises ValueError when the core's observation is not the one the PID reads.
        """
        names = tuple(core.obs_names)
        if names != PID_OBS_NAMES:
            raise ValueError(
                f"the PID reads the paper's observation {list(PID_OBS_NAMES)}; the environment's "
                f"observation {core.config.observation!r} is {list(names)}"
            )
        pid = cls(
            gains,
            tau_min=tuple(float(x) for x in core.vehicle.tau_min),
            tau_max=tuple(float(x) for x in core.vehicle.tau_max),
            obs_max=core.obs_divisors,
            dt=float(core.config.dt),
        )
        from auvpf.tasks.config import TaskConfig

        c, default = core.config, TaskConfig()
        # every PID task field the core sets: a group (the law and its gain, the speed
        # schedule) is copied whole when its first field differs from the default
        for group in _PID_TASK_GROUPS:
            if getattr(c, group[0]) != getattr(default, group[0]):
                pid.task_overrides.update({k: getattr(c, k) for k in group})
        return pid

    def mismatch(self, core: Any) -> str | None:
        """What differs between this PID and the task core ``core`` it would drive, or None.

        The PID un-normalises the observation with its ``obs_max`` and maps its torques
        with its limits; run on an env with other ones it would act on wrong numbers.
        """
        names = tuple(core.obs_names)
        if names != PID_OBS_NAMES:
            return (f"the PID reads the paper's observation, but the environment's observation "
                    f"{core.config.observation!r} is {list(names)}")  # fmt: skip
        env_max = np.asarray(core.obs_divisors, dtype=float)
        for i, name in enumerate(PID_OBS_NAMES):
            if abs(self.obs_max[i] - env_max[i]) > 1e-9:
                return f"the PID has obs_max.{name} = {self.obs_max[i]:g}, the env {env_max[i]:g}"
        for label, mine, theirs in (("tau_min", self.tau_min, core.vehicle.tau_min),
                                    ("tau_max", self.tau_max, core.vehicle.tau_max)):  # fmt: skip
            theirs = np.asarray(theirs, dtype=float)
            if np.any(np.abs(mine - theirs) > 1e-9):
                return (f"the PID has {label} = {[float(x) for x in mine]}, the env's vehicle "
                        f"{[float(x) for x in theirs]}")  # fmt: skip
        if abs(self.surge.dt - float(core.config.dt)) > 1e-12:
            return f"the PID steps with dt = {self.surge.dt:g} s, the env with {core.config.dt:g} s"
        return None

    def reset(self) -> None:
        """Clear the integrators (call at the start of an episode)."""
        for loop in (self.surge, self.pitch, self.heading):
            loop.reset()

    def torques(self, obs: Any) -> np.ndarray:
        """Torques [τ_u, τ_q, τ_r] [N, N m, N m] for obs of shape (10,) or (n, 10)."""
        x = np.asarray(obs, dtype=float) * self.obs_max
        u, q, r = x[..., _U], x[..., _Q], x[..., _R]
        theta_e, psi_e, u_e = x[..., _THETA_E], x[..., _PSI_E], x[..., _U_E]
        u_d = u + u_e
        tau_u = self.surge(u_e, bias=self._surge_ff * u_d * np.abs(u_d))
        tau_q = self.pitch(theta_e, rate=q)
        tau_r = self.heading(psi_e, rate=r)
        return np.stack([tau_u, tau_q, tau_r], axis=-1)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Action in [−1, 1]^3 for ``observation``; returns ``(action, None)`` like SB3.

        ``deterministic`` is accepted for interface compatibility; the
        controller has no randomness.
        """
        if episode_start is not None and np.any(episode_start):
            self.reset()
        obs = np.asarray(observation, dtype=float)
        if obs.shape[-1:] != (10,):
            raise ValueError(f"PID policy expects observations of length 10, got shape {obs.shape}")
        tau = self.torques(obs)
        return torque_action(tau, self.tau_min, self.tau_max, np).astype(np.float32), None


#: the PID's shipped guidance variants (docs/model.md, *Integral and adaptive LOS*): name ->
#: (guidance law, gain); the gains are those of the learned controllers' ILOS and a γ
#: with the same ≈ 40 s time constant for ALOS
PID_GUIDANCE = {"pid-ilos": ("ilos", 0.1), "pid-alos": ("alos", 0.02)}

#: the task fields a PID may carry as its own (its guidance and its speed schedule): the
#: controller fields of ``auvpf.tasks.config.CONTROLLER_FIELDS`` that do not change what
#: it reads (the observation) or what it outputs (residual control is a learned policy's)
PID_TASK_FIELDS = ("guidance", "guidance_gain", "theta_d_max", "turn_speed", "turn_angle",
                   "turn_preview", "waypoint_switching")  # fmt: skip

#: :data:`PID_TASK_FIELDS` in the groups that ``PidPolicy.for_core`` copies together
_PID_TASK_GROUPS = (
    ("guidance", "guidance_gain"),
    ("theta_d_max",),
    ("turn_speed", "turn_angle", "turn_preview"),
    ("waypoint_switching",),
)
assert sorted(k for g in _PID_TASK_GROUPS for k in g) == sorted(PID_TASK_FIELDS)

#: the speed schedule of ``pid-slow`` (docs/model.md, *Slowing for turns*): chosen on 50
#: ``suite:val`` paths by the rule of docs/results/controller/turn_speed_grid.py (the lowest
#: RMS within 1.10 x the plain PID's time), never on a test scenario
PID_SLOW = {"turn_speed": 0.5, "turn_angle": 1.0, "turn_preview": 20.0}

#: every named PID: name -> its task overrides (``PidPolicy.task_overrides``).
#: ``pid-slow`` switches waypoints by passing (docs/model.md, *Switching by passing*;
#: chosen on validation data, docs/results/controller, round 8); ``pid-slow-sphere`` is
#: the same schedule under the sphere rule alone, as first shipped
PID_VARIANTS: dict[str, dict[str, Any]] = {
    "pid": {},
    **{k: {"guidance": law, "guidance_gain": gain} for k, (law, gain) in PID_GUIDANCE.items()},
    "pid-slow": {**PID_SLOW, "waypoint_switching": "passing"},
    "pid-slow-sphere": dict(PID_SLOW),
}


def _pid_task(data: Any, path: Path) -> dict[str, Any]:
    """A gains file's ``task`` mapping, checked: only :data:`PID_TASK_FIELDS`, and values a
    :class:`~auvpf.tasks.config.TaskConfig` accepts (the error names the file and field)."""
    from auvpf.tasks.config import ConfigError, TaskConfig

    if not isinstance(data, dict):
        raise ValueError(f"{path}: task must be a mapping of task fields, got {data!r}")
    bad = sorted(set(data) - set(PID_TASK_FIELDS))
    if bad:
        raise ValueError(
            f"{path}: task.{bad[0]} is not a PID's own task field (known: "
            f"{', '.join(PID_TASK_FIELDS)})"
        )
    try:
        TaskConfig(**data)
    except (ConfigError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    return dict(data)


def load_pid(spec: str | Path | None = None, **kwargs: Any) -> PidPolicy:
    """A :class:`PidPolicy` from ``None``/``"pid"`` (tuned defaults), a name of
    :data:`PID_VARIANTS` (the tuned defaults under integral / adaptive LOS, or slowing for
    turns) or a JSON file.

    The file holds a mapping of gain names to values (missing names keep their
    defaults), or ``{"gains": {...}}`` as written by the tuning procedure (its other keys,
    the tuning's record, are not read), optionally with
    ``"task": {...}``: the PID's own guidance and speed schedule (:data:`PID_TASK_FIELDS`,
    e.g. ``{"turn_speed": 0.6, "turn_angle": 1.0}``; docs/model.md, *Slowing for turns*).
    """
    if spec is None or str(spec) in PID_VARIANTS:
        pid = PidPolicy(**kwargs)
        pid.task_overrides = dict(PID_VARIANTS[str(spec or "pid")])
        return pid
    path = Path(spec)
    if not path.is_file():
        raise FileNotFoundError(f"PID gains file {path}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    task: dict[str, Any] = {}
    if isinstance(data, dict) and "gains" in data:
        if "task" in data:
            task = _pid_task(data["task"], path)
        data = data["gains"]
    elif isinstance(data, dict) and "task" in data:
        raise ValueError(f"{path}: a file with task settings holds its gains under 'gains'")
    pid = PidPolicy(gains=PidGains.from_dict(data, source=str(path)), **kwargs)
    pid.task_overrides = task
    return pid
