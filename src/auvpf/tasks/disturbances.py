"""Disturbances of the task core: varying currents, sensor noise, model mismatch, actuators.

Every model is off by default (``TaskConfig.disturbance`` is empty), and then the
core runs the nominal code, bit for bit the paper's simulator. A model that is
switched on is configured by a frozen dataclass below (static, part of the
hashable task config) and draws its randomness from a PRNG key carried in the
episode state (:class:`DisturbanceState`), so the core stays a pure function
under ``jax.jit`` and ``jax.vmap`` and the same reset key gives the same run.

``current`` (:class:`GaussMarkovCurrent`)
    Fossen (2021, *Handbook of Marine Craft Hydrodynamics and Motion Control*,
    2nd ed., ch. 8): the speed ``V_c`` and the direction ``beta_c`` of a
    horizontal current are first-order Gauss–Markov processes
    ``x' + x / T = w`` about a mean drawn per episode, with the speed kept in
    ``[V_min, V_max]``; optionally a 1/7-power depth profile. It adds to the
    constant ``TaskConfig.current``.
``noise`` (:class:`SensorNoise`)
    The controller sees ``eta + b_eta + n_eta`` and ``nu + b_nu + n_nu``: white
    Gaussian noise ``n`` plus a bias ``b`` that drifts as a first-order
    Gauss–Markov process; the LOS guidance errors of its observation come from
    the measured state. The physics, the reward, the waypoint switching and the
    metrics use the true state.
``mismatch`` (:class:`ModelMismatch`)
    Per episode, the coefficients of each of the vehicle file's sections
    ``[added_mass]``, ``[damping]`` and ``[lift]`` are multiplied by a factor
    drawn from ``U(1 - s, 1 + s)`` (one factor per section), and the buoyancy by
    an offset ``dB ~ U(-b, b)`` N. The controller is unchanged; the plant differs.
``actuator`` (:class:`ActuatorModel`)
    After the limits and the filter of eq. (13), a dead time (whole control
    steps) and a first-order lag of time constant ``T_a`` drawn per episode.

Each model may be given a *level* per run instead of its drawn magnitude
(:class:`DisturbanceLevels`; the robustness sweep, ``auvpf robustness``, makes
each level a lane of the rollout engine). Units and sources: docs/model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from auvpf.mapping import ConfigError, check_ranges, dataclass_from_mapping, ranged

#: largest horizontal current speed [m/s] (the fastest ocean currents, about the vehicle's
#: top speed) and largest |vertical current| [m/s] (vertical ocean currents are below a
#: few cm/s); a current beyond these is refused, not simulated
MAX_CURRENT_HORIZONTAL = 3.0
MAX_CURRENT_VERTICAL = 0.5

__all__ = [
    "NOMINAL_NOISE",
    "ActuatorModel",
    "DisturbanceConfig",
    "DisturbanceLevels",
    "DisturbanceState",
    "GaussMarkovCurrent",
    "ModelMismatch",
    "SensorNoise",
    "disturbance_from_mapping",
    "gauss_markov_step",
    "no_levels",
]


def _err(where: str, name: str, value: Any, why: str) -> ValueError:
    return ConfigError(f"{where}: {name} = {value!r} {why}")


def _check_pair(where: str, name: str, value: Any, lo: float, hi: float, unit: str) -> None:
    """A ``(min, max)`` pair in order and inside ``[lo, hi]`` (its items' own ranges are
    checked before, :func:`auvpf.mapping.check_ranges`)."""
    a, b = value
    if not lo <= a <= b <= hi:
        raise _err(
            where, name, tuple(value), f"must be a range {lo:g} <= min <= max <= {hi:g} {unit}"
        )


# ---------------------------------------------------------------------------- configs
@dataclass(frozen=True)
class GaussMarkovCurrent:
    """A horizontal current of slowly varying speed and direction (Fossen 2021, ch. 8)."""

    speed: tuple[float, float] = ranged((0.0, 0.0), 0.0, MAX_CURRENT_HORIZONTAL, unit="m/s")
    """Range of the episode's mean speed, drawn uniformly per episode [m/s]."""
    direction_deg: tuple[float, float] = ranged((-180.0, 180.0), -360.0, 360.0, unit="deg")
    """Range of the episode's mean direction (towards which the water flows, from the
    x axis towards y, NED) drawn uniformly per episode [deg]."""
    speed_std: float = ranged(0.2, 0.0, 1.0, why="a fraction of the mean")
    """Stationary standard deviation of the speed as a fraction of the mean speed."""
    speed_time: float = ranged(300.0, 1e-3, 1e7, unit="s")
    """Time constant T of the speed's Gauss–Markov process [s]."""
    direction_std_deg: float = ranged(10.0, 0.0, 180.0, unit="deg")
    """Stationary standard deviation of the direction [deg]."""
    direction_time: float = ranged(300.0, 1e-3, 1e7, unit="s")
    """Time constant of the direction's Gauss–Markov process [s]."""
    speed_limits: tuple[float, float] = ranged((0.0, 3.0), 0.0, MAX_CURRENT_HORIZONTAL, unit="m/s")
    """``[V_min, V_max]``: the speed is kept inside (Fossen's saturation) [m/s]."""
    profile_depth: float = ranged(0.0, 0.0, 1e4, unit="m")
    """Depth d of a 1/7-power profile ``V(z) = V ((d - z) / d)^(1/7)`` (zero below d)
    [m]; 0 = the same current at every depth."""

    def check(self, where: str, table: str) -> None:
        check_ranges(self, where, table)
        at = f"{where}: {table}"
        _check_pair(at, "speed_limits", self.speed_limits, 0.0, MAX_CURRENT_HORIZONTAL, "m/s")
        _check_pair(at, "speed", self.speed, *self.speed_limits, "m/s")
        _check_pair(at, "direction_deg", self.direction_deg, -360.0, 360.0, "deg")


#: nominal sensor errors (1 sigma) of a REMUS 100-class vehicle, docs/model.md gives the
#: sources: white noise and Gauss-Markov bias of [x, y, z, theta, psi] [m, m, m, rad, rad]
#: and of [u, v, w, q, r] [m/s, m/s, m/s, rad/s, rad/s]
NOMINAL_NOISE: dict[str, tuple[float, ...]] = {
    "eta_noise": (0.05, 0.05, 0.02, math.radians(0.2), math.radians(0.5)),
    "eta_bias": (2.0, 2.0, 0.1, math.radians(0.2), math.radians(1.0)),
    "nu_noise": (0.005, 0.005, 0.005, math.radians(0.1), math.radians(0.1)),
    "nu_bias": (0.003, 0.003, 0.003, math.radians(0.02), math.radians(0.02)),
}


@dataclass(frozen=True)
class SensorNoise:
    """Noise and drifting bias on what the controller sees (never on the physics)."""

    scale: tuple[float, float] = ranged((1.0, 1.0), 0.0, 100.0, why="a multiplier")
    """Range of the episode's multiplier of every sigma below, drawn per episode."""
    eta_noise: tuple[float, ...] = ranged(NOMINAL_NOISE["eta_noise"], 0.0, 100.0)
    """White-noise sigma of [x, y, z, theta, psi] [m, m, m, rad, rad]."""
    eta_bias: tuple[float, ...] = ranged(NOMINAL_NOISE["eta_bias"], 0.0, 100.0)
    """Stationary bias sigma of [x, y, z, theta, psi]."""
    nu_noise: tuple[float, ...] = ranged(NOMINAL_NOISE["nu_noise"], 0.0, 100.0)
    """White-noise sigma of [u, v, w, q, r] [m/s, m/s, m/s, rad/s, rad/s]."""
    nu_bias: tuple[float, ...] = ranged(NOMINAL_NOISE["nu_bias"], 0.0, 100.0)
    """Stationary bias sigma of [u, v, w, q, r]."""
    bias_time: float = ranged(600.0, 1e-3, 1e7, unit="s")
    """Time constant of the biases' Gauss–Markov processes [s]."""

    def check(self, where: str, table: str) -> None:
        check_ranges(self, where, table)
        _check_pair(f"{where}: {table}", "scale", self.scale, 0.0, 100.0, "(a multiplier)")
        for name in ("eta_noise", "eta_bias", "nu_noise", "nu_bias"):
            v = getattr(self, name)
            if len(v) != 5:
                raise _err(f"{where}: {table}", name, tuple(v), "must be 5 numbers >= 0")

    def sigmas(self) -> tuple[np.ndarray, np.ndarray]:
        """(white-noise sigma, bias sigma) of the ten measured entries [eta, nu]."""
        noise = np.asarray((*self.eta_noise, *self.nu_noise), np.float32)
        bias = np.asarray((*self.eta_bias, *self.nu_bias), np.float32)
        return noise, bias


@dataclass(frozen=True)
class ModelMismatch:
    """Per-episode scaling of the hydrodynamic coefficients and a buoyancy offset."""

    scale: float = ranged(0.0, 0.0, 0.9, why="a fraction")
    """Half-width s: each section's factor is drawn from U(1 - s, 1 + s)."""
    buoyancy_offset: float = ranged(0.0, 0.0, 100.0, unit="N")
    """Half-width b [N]: the buoyancy is B + U(-b, b)."""

    def check(self, where: str, table: str) -> None:
        check_ranges(self, where, table)


@dataclass(frozen=True)
class ActuatorModel:
    """Dead time and first-order lag of the applied torques, after the filter of eq. (13)."""

    lag: tuple[float, float] = ranged((0.0, 0.0), 0.0, 60.0, unit="s")
    """Range of the lag's time constant T_a, drawn per episode [s]; 0 = no lag."""
    dead_time: float = ranged(0.0, 0.0, 10.0, unit="s")
    """Dead time [s], rounded to whole control steps (static: it sizes a buffer)."""

    def check(self, where: str, table: str) -> None:
        check_ranges(self, where, table)
        _check_pair(f"{where}: {table}", "lag", self.lag, 0.0, 60.0, "s")

    def delay_steps(self, dt: float) -> int:
        """The dead time in control steps."""
        return int(round(self.dead_time / dt))


_MODELS: dict[str, type] = {
    "current": GaussMarkovCurrent,
    "noise": SensorNoise,
    "mismatch": ModelMismatch,
    "actuator": ActuatorModel,
}


@dataclass(frozen=True)
class DisturbanceConfig:
    """Which disturbance models are on (None = off) and how each is drawn."""

    current: GaussMarkovCurrent | None = None
    noise: SensorNoise | None = None
    mismatch: ModelMismatch | None = None
    actuator: ActuatorModel | None = None

    @property
    def active(self) -> bool:
        """Whether any model is on (else the core runs the nominal code)."""
        return any(getattr(self, f.name) is not None for f in fields(self))

    def check(self, where: str = "task config", table: str = "disturbance") -> None:
        for f in fields(self):
            model = getattr(self, f.name)
            if model is None:
                continue
            if not isinstance(model, _MODELS[f.name]):
                raise _err(f"{where}: {table}", f.name, model,
                           f"must be a {_MODELS[f.name].__name__}")  # fmt: skip
            model.check(where, f"{table}.{f.name}")


def disturbance_from_mapping(
    data: Any, where: str = "task config", table: str = "disturbance"
) -> DisturbanceConfig:
    """A :class:`DisturbanceConfig` from a mapping (``[task.disturbance.<model>]`` tables).

    An unknown model or key, or a value of the wrong type, is a one-line
    :class:`~auvpf.mapping.ConfigError` naming ``where`` and the dotted key
    (``disturbance.current.speed``); the ranges are checked by :meth:`DisturbanceConfig.check`.
    """
    return dataclass_from_mapping(DisturbanceConfig, data, where, table=table)


# ---------------------------------------------------------------------------- state
class DisturbanceLevels(NamedTuple):
    """Per-run magnitudes that replace the configured draws (NaN = draw as configured).

    ``current``  mean current speed [m/s] (the direction is still drawn);
    ``noise``    multiplier of the sensor sigmas;
    ``mismatch`` half-width s of the coefficient factors;
    ``buoyancy`` half-width b of the buoyancy offset [N];
    ``lag``      actuator lag time constant [s].
    """

    current: Array
    noise: Array
    mismatch: Array
    buoyancy: Array
    lag: Array


def no_levels(n: int | None = None) -> DisturbanceLevels:
    """Levels that draw everything as configured (NaN), for one run or ``n`` runs (NumPy)."""
    shape = () if n is None else (n,)
    return DisturbanceLevels(*(np.full(shape, np.nan, np.float32) for _ in range(5)))


class DisturbanceState(NamedTuple):
    """The disturbances' part of the episode state (a pytree of float32/int32 arrays)."""

    key: Array  # (2k,) int32: the episode's key data as 16-bit halves (exact in float32)
    current_mean: Array  # (2,) mean speed [m/s] and direction [rad] of the episode
    current_dev: Array  # (2,) Gauss-Markov deviations of speed [m/s] and direction [rad]
    noise_scale: Array  # () multiplier of the sensor sigmas
    bias: Array  # (10,) sensor biases of [eta, nu]
    mismatch: Array  # (4,) [d_added, d_damping, d_lift, dB]
    lag: Array  # () actuator lag time constant [s]
    tau_act: Array  # (3,) the torques acting on the plant [N, N m, N m]
    delay: Array  # (n, 3) dead-time buffer, oldest first


def _pack_key(key: Array) -> Array:
    data = jax.random.key_data(key).astype(jnp.uint32).reshape(-1)
    hi = (data >> 16).astype(jnp.int32)
    lo = (data & 0xFFFF).astype(jnp.int32)
    return jnp.concatenate([hi, lo])


def _unpack_key(packed: Array) -> Array:
    p = jnp.round(packed).astype(jnp.uint32)  # a float32 round trip (ravel) keeps them exact
    n = p.shape[0] // 2
    return jax.random.wrap_key_data((p[:n] << 16) | p[n:])


#: fold_in tags of the key streams (reset draws, process noise per step, sensor noise per step)
_RESET, _PROCESS, _SENSOR = 0x5EED, 1, 2


def gauss_markov_step(x: Array, sigma: Array, tau: float | Array, dt: float, eps: Array) -> Array:
    """One exact step of ``x' = -x / T + w`` with stationary standard deviation ``sigma``.

    ``x_{k+1} = phi x_k + sigma sqrt(1 - phi^2) eps``, ``phi = exp(-dt / T)``, eps ~ N(0, 1):
    the discretisation keeps the stationary mean 0 and variance sigma^2 for any dt.
    """
    phi = math.exp(-dt / tau) if isinstance(tau, int | float) else jnp.exp(-dt / tau)
    return phi * x + sigma * jnp.sqrt(1.0 - phi * phi) * eps


def _level(levels: Any, name: str, drawn: Array) -> Array:
    if levels is None:
        return drawn
    v = jnp.asarray(getattr(levels, name), jnp.float32)
    return jnp.where(jnp.isnan(v), drawn, v)


def init_state(
    dc: DisturbanceConfig, key: Array, dt: float, levels: Any = None
) -> DisturbanceState:
    """The disturbance state of a fresh episode, drawn from ``key`` (the reset's key)."""
    f32 = jnp.float32
    dkey = jax.random.fold_in(key, _RESET)
    k = jax.random.split(dkey, 10)
    cur_mean = jnp.zeros(2, f32)
    cur_dev = jnp.zeros(2, f32)
    if dc.current is not None:
        c = dc.current
        lo, hi = c.speed
        speed = _level(levels, "current", jax.random.uniform(k[0], minval=lo, maxval=hi))
        d0, d1 = (math.radians(v) for v in c.direction_deg)
        direction = jax.random.uniform(k[1], minval=d0, maxval=d1)
        cur_mean = jnp.stack([speed, direction]).astype(f32)
        # start in the stationary distribution, so that a run has no transient
        sig = jnp.stack([c.speed_std * speed, jnp.asarray(math.radians(c.direction_std_deg))])
        cur_dev = (sig * jax.random.normal(k[2], (2,))).astype(f32)
    scale = jnp.ones((), f32)
    bias = jnp.zeros(10, f32)
    if dc.noise is not None:
        lo, hi = dc.noise.scale
        scale = _level(levels, "noise", jax.random.uniform(k[3], minval=lo, maxval=hi)).astype(f32)
        _, b_sig = dc.noise.sigmas()
        bias = (scale * jnp.asarray(b_sig) * jax.random.normal(k[4], (10,))).astype(f32)
    mism = jnp.zeros(4, f32)
    if dc.mismatch is not None:
        s = _level(levels, "mismatch", jnp.asarray(dc.mismatch.scale, f32))
        b = _level(levels, "buoyancy", jnp.asarray(dc.mismatch.buoyancy_offset, f32))
        u = jax.random.uniform(k[5], (4,), minval=-1.0, maxval=1.0)
        mism = (u * jnp.stack([s, s, s, b])).astype(f32)
    lag = jnp.zeros((), f32)
    n_delay = 0
    if dc.actuator is not None:
        lo, hi = dc.actuator.lag
        lag = _level(levels, "lag", jax.random.uniform(k[6], minval=lo, maxval=hi)).astype(f32)
        n_delay = dc.actuator.delay_steps(dt)
    return DisturbanceState(
        key=_pack_key(dkey),
        current_mean=cur_mean,
        current_dev=cur_dev,
        noise_scale=scale,
        bias=bias,
        mismatch=mism,
        lag=lag,
        tau_act=jnp.zeros(3, f32),
        delay=jnp.zeros((n_delay, 3), f32),
    )


def _stream(d: DisturbanceState, tag: int, step: Array) -> Array:
    return jax.random.fold_in(jax.random.fold_in(_unpack_key(d.key), tag), step)


def current_vector(dc: DisturbanceConfig, d: DisturbanceState, z: Array) -> Array:
    """The Gauss–Markov current [V_x, V_y, 0] at depth ``z`` (earth frame) [m/s]."""
    c = dc.current
    assert c is not None
    speed = jnp.clip(d.current_mean[0] + d.current_dev[0], *c.speed_limits)
    if c.profile_depth > 0:
        frac = jnp.clip((c.profile_depth - z) / c.profile_depth, 0.0, 1.0)
        speed = speed * frac ** (1.0 / 7.0)
    beta = d.current_mean[1] + d.current_dev[1]
    return jnp.stack([speed * jnp.cos(beta), speed * jnp.sin(beta), 0.0 * speed])


def advance(dc: DisturbanceConfig, d: DisturbanceState, step: Array, dt: float) -> DisturbanceState:
    """The processes one control step on (current and sensor-bias Gauss–Markov states)."""
    k = jax.random.split(_stream(d, _PROCESS, step), 2)
    if dc.current is not None:
        c = dc.current
        eps = jax.random.normal(k[0], (2,))
        sv = c.speed_std * d.current_mean[0]
        dev_v = gauss_markov_step(d.current_dev[0], sv, c.speed_time, dt, eps[0])
        dev_b = gauss_markov_step(d.current_dev[1], math.radians(c.direction_std_deg),
                                  c.direction_time, dt, eps[1])  # fmt: skip
        d = d._replace(current_dev=jnp.stack([dev_v, dev_b]).astype(jnp.float32))
    if dc.noise is not None:
        _, b_sig = dc.noise.sigmas()
        eps = jax.random.normal(k[1], (10,))
        bias = gauss_markov_step(d.bias, d.noise_scale * jnp.asarray(b_sig),
                                 dc.noise.bias_time, dt, eps)  # fmt: skip
        d = d._replace(bias=bias.astype(jnp.float32))
    return d


def measure(dc: DisturbanceConfig, d: DisturbanceState, eta: Array, nu: Array,
            step: Array) -> tuple[Array, Array]:  # fmt: skip
    """What the controller's sensors report of (eta, nu) at step ``step``."""
    from auvpf.guidance.los import wrap_angle

    assert dc.noise is not None
    n_sig, _ = dc.noise.sigmas()
    eps = jax.random.normal(_stream(d, _SENSOR, step), (10,))
    err = d.bias + d.noise_scale * jnp.asarray(n_sig) * eps
    eta_m = eta + err[:5]
    eta_m = eta_m.at[4].set(wrap_angle(eta_m[4]))
    return eta_m.astype(jnp.float32), (nu + err[5:]).astype(jnp.float32)


def actuate(d: DisturbanceState, tau: Array, dt: float) -> tuple[DisturbanceState, Array]:
    """Dead time then first-order lag of the filtered torques; returns the plant's torques.

    The lag is the exact discretisation of ``T_a tau_a' = tau_in - tau_a`` with the
    input held over the step: ``tau_a += a (tau_in - tau_a)``, ``a = 1 - exp(-dt / T_a)``,
    written ``(1 - a) tau_a + a tau_in`` so that T_a = 0 (a = 1) passes the input exactly.
    """
    if d.delay.shape[0] > 0:
        delayed = d.delay[0]
        delay = jnp.concatenate([d.delay[1:], tau[None]], axis=0)
    else:
        delayed, delay = tau, d.delay
    a = 1.0 - jnp.exp(-dt / d.lag)  # lag 0: exp(-inf) = 0, a = 1
    out = ((1.0 - a) * d.tau_act + a * delayed).astype(jnp.float32)
    return d._replace(tau_act=out, delay=delay), out


def check_current(current: Any, name: str = "task config: current") -> None:
    """Refuse a current outside :data:`MAX_CURRENT_HORIZONTAL` / :data:`MAX_CURRENT_VERTICAL`."""
    vx, vy, vz = (float(c) for c in current)
    horizontal = math.hypot(vx, vy)
    if horizontal > MAX_CURRENT_HORIZONTAL:
        raise ConfigError(
            f"{name} = {tuple(current)!r}: a horizontal current of {horizontal:g} m/s is outside "
            f"the physical range (at most {MAX_CURRENT_HORIZONTAL:g} m/s)"
        )
    if abs(vz) > MAX_CURRENT_VERTICAL:
        raise ConfigError(
            f"{name} = {tuple(current)!r}: a vertical current of {vz:g} m/s is outside the "
            f"physical range (|V_z| at most {MAX_CURRENT_VERTICAL:g} m/s)"
        )
