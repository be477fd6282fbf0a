"""The LOS + PID control law as one pure function, and its gains (docs/evaluation.md).

The three loops of :class:`auvpf.control.pid.PidPolicy` (surge speed, pitch,
heading), written once in ``jax.numpy`` on physical quantities:

    τ_u = k_ff u_d |u_d| + k_p,u u_e + k_i,u ∫u_e dt           (u_d = u + u_e)
    τ_q = k_p,θ θ_e + k_i,θ ∫θ_e dt − k_d,θ q
    τ_r = k_p,ψ ψ_e + k_i,ψ ∫ψ_e dt − k_d,ψ r

with conditional-integration anti-windup, the integral bounded by the actuator
range over k_i, and the torques clipped to their limits. Two callers share it:
the evaluation engine's functional PID (:mod:`auvpf.control.functional`, in
float64) and the task core's residual mode (``TaskConfig.residual``: the
learned action is a bounded correction on top of this law's action, in
float32). :class:`PidGains` holds the tuned gains that both use by default.

The loop law itself (:func:`loop_step`) and the torque-to-action map
(:func:`torque_action`) take the array module ``xp`` (NumPy or ``jax.numpy``), as
:func:`auvpf.mlp.forward` does: the NumPy :class:`auvpf.control.pid.Pid` and this
module's :func:`pid_step` are the same lines, written once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from auvpf.mapping import check_ranges, ranged

__all__ = [
    "PID_PARAM_LAYOUT",
    "PidGains",
    "loop_step",
    "pid_params",
    "pid_step",
    "torque_action",
]


#: the largest PID gain (any unit of :class:`PidGains`)
MAX_GAIN = 1e4


@dataclass(frozen=True)
class PidGains:
    """Gains of the three loops; defaults are the tuned values (docs/evaluation.md).

    Each gain is in [0, MAX_GAIN]: beyond it a millimetre or a thousandth of a radian of
    error would already ask for the actuators' full range (10 N, 5 N m)."""

    surge_ff: float = ranged(1.513, 0.0, MAX_GAIN, unit="N s²/m²")
    """Feed-forward k_ff on u_d |u_d| [N s²/m²] (drag compensation)."""
    surge_kp: float = ranged(32.75, 0.0, MAX_GAIN, unit="N s/m")
    """Proportional gain on u_e [N s/m]."""
    surge_ki: float = ranged(0.09485, 0.0, MAX_GAIN, unit="N/m")
    """Integral gain on u_e [N/m]."""
    pitch_kp: float = ranged(13.41, 0.0, MAX_GAIN, unit="N m/rad")
    """Proportional gain on θ_e [N m/rad]."""
    pitch_ki: float = ranged(2.054, 0.0, MAX_GAIN, unit="N m/(rad s)")
    """Integral gain on θ_e [N m/(rad s)]."""
    pitch_kd: float = ranged(26.12, 0.0, MAX_GAIN, unit="N m s/rad")
    """Derivative gain on the measured pitch rate q [N m s/rad]."""
    heading_kp: float = ranged(44.96, 0.0, MAX_GAIN, unit="N m/rad")
    """Proportional gain on ψ_e [N m/rad]."""
    heading_ki: float = ranged(0.01872, 0.0, MAX_GAIN, unit="N m/(rad s)")
    """Integral gain on ψ_e [N m/(rad s)]."""
    heading_kd: float = ranged(51.75, 0.0, MAX_GAIN, unit="N m s/rad")
    """Derivative gain on the measured yaw rate r [N m s/rad]."""

    def __post_init__(self) -> None:
        check_ranges(self, "PID gains")

    def to_dict(self) -> dict[str, float]:
        """The gains as a plain mapping."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> PidGains:
        """Build gains from a mapping, refusing unknown keys."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: PID gains must be a mapping, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown PID gain {unknown[0]!r} (known: {sorted(known)})")
        try:
            return cls(**{k: float(v) for k, v in data.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from None


#: the (10,) parameter vector of :func:`pid_step`: k_p (surge, pitch, heading), k_i (same),
#: k_d (none for surge, pitch, heading), k_ff
PID_PARAM_LAYOUT = (
    ("surge_kp", "pitch_kp", "heading_kp"),
    ("surge_ki", "pitch_ki", "heading_ki"),
    (None, "pitch_kd", "heading_kd"),
    ("surge_ff",),
)


def pid_params(gains: PidGains) -> tuple[float, ...]:
    """The ten numbers of :data:`PID_PARAM_LAYOUT` for one gain set (a missing k_d is 0)."""
    return tuple(0.0 if k is None else float(getattr(gains, k))
                 for ks in PID_PARAM_LAYOUT for k in ks)  # fmt: skip


def loop_step(
    kp: Any, ki: Any, kd: Any, e: Any, rate: Any, bias: Any, integral: Any,
    lo: Any, hi: Any, dt: float, xp: Any,
) -> tuple[Any, Any]:  # fmt: skip
    """One step of PID loops with conditional-integration anti-windup: ``(output, integral)``.

    ``output = clip(kp e + ki I - kd rate + bias, lo, hi)``; the integrator ``I`` advances
    by ``e dt`` unless the unclipped output is saturated and ``e`` would drive it further
    in, and ``ki I`` alone stays within the output range's width (``I = 0`` where
    ``ki = 0``). Element-wise (one loop per element); ``xp`` is NumPy or ``jax.numpy``.
    """
    base = kp * e - kd * rate + bias
    raw = base + ki * integral
    frozen = ((raw >= hi) & (e > 0)) | ((raw <= lo) & (e < 0))
    new = xp.where(frozen, integral, integral + e * dt)
    span = (hi - lo) / xp.where(ki > 0, ki, 1.0)
    integral = xp.where(ki > 0, xp.clip(new, -span, span), 0.0)
    return xp.clip(base + ki * integral, lo, hi), integral


def torque_action(tau: Any, lo: Any, hi: Any, xp: Any) -> Any:
    """Torques within ``[lo, hi]`` as the action in [-1, 1] (eq. 12 inverted), clipped."""
    return xp.clip(2.0 * (tau - lo) / (hi - lo) - 1.0, -1.0, 1.0)


def pid_step(
    params: Any, u: Any, q: Any, r: Any, theta_e: Any, psi_e: Any, u_e: Any,
    integral: Any, lo: Any, hi: Any, dt: float,
) -> tuple[Any, Any]:  # fmt: skip
    """One step of the three loops: ``(action, integral)``.

    ``params`` is the (10,) vector of :func:`pid_params`, ``integral`` the (3,) integrators
    [∫u_e, ∫θ_e, ∫ψ_e], ``lo``/``hi`` the (3,) torque limits; every array has the caller's
    dtype (the engine runs float64, the core float32). The action is the affine map of
    the torques onto [-1, 1]^3 (eq. 12 inverted), clipped.
    """
    import jax.numpy as jnp

    kp, ki, kd, ff = params[0:3], params[3:6], params[6:9], params[9]
    u_d = u + u_e
    e = jnp.stack([u_e, theta_e, psi_e])
    rate = jnp.stack([jnp.zeros_like(q), q, r])
    bias = jnp.stack([ff * u_d * jnp.abs(u_d), jnp.zeros_like(q), jnp.zeros_like(q)])
    tau, integral = loop_step(kp, ki, kd, e, rate, bias, integral, lo, hi, dt, jnp)
    return torque_action(tau, lo, hi, jnp), integral
