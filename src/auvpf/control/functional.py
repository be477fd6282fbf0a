"""Controllers as pure JAX functions of (params, observation, controller state).

The evaluation engine (:mod:`auvpf.evaluation.engine`) steps many runs at once
inside one jitted ``lax.scan``; a controller takes part in it as a
:class:`ControllerFn`, a frozen, hashable description of its structure
(usable as a static argument of ``jax.jit``) with

``init(params) -> state``
    the controller state at an episode start (the PID's integrators; an
    empty array for a memoryless MLP),
``apply(params, obs, state) -> (action, state)``
    one step: the action in [-1, 1]^3 for one observation,

and a pytree of plain arrays ``params`` per controller instance. Instances
with equal :class:`ControllerFn` stack their params along a leading axis and
run side by side (``jax.vmap``).

:func:`functional_controller` converts what it knows: an
:class:`auvpf.control.policy.Policy` (the MLP of a plain-data policy file, its
own ``predict`` not overridden) and a single-gain-set
:class:`auvpf.control.pid.PidPolicy`. Anything else (an object with only
``predict``) returns None and is run by the Gymnasium loop
(:func:`auvpf.evaluation.rollout`), which stays the reference.

Arithmetic: like the NumPy controllers they mirror (``Policy.predict`` and
``PidPolicy.predict``), the functions compute in float64 and return a float32
action, with the same operations in the same order; so an action is the
reference's to the last float32 bit in all but the rarest rounding ties, and a
closed loop, even a chattering one that amplifies every difference, follows
the reference's run. JAX runs float32 by default: the float64 parts are traced
inside ``jax.enable_x64(True)`` and the params and the controller state are
float64 arrays (made by :func:`device_params` and ``init``). This module
imports JAX; :mod:`auvpf.control.policy` does not.

An MLP may instead run in **float32** (``precision="float32"``, the evaluation
commands' ``--precision float32``): its params are float32 and every layer is a
float32 product, 1.4-2x faster per lane on a CPU core. Its action then
differs from ``Policy.predict`` by float32 rounding (at most 1e-3 per action
component and 99.9 % of them within 1e-4, tested on random observations over the
policies' range); a closed loop
that amplifies rounding no longer follows the reference's run bit for bit, so
the equivalence with the Gymnasium loop is tested in float64 only, and a
float32 run's metrics are tested within a stated tolerance of float64's
(docs/evaluation.md, *Precision*).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.control.pid import PID_OBS_NAMES
from auvpf.mlp import check_activation, forward
from auvpf.tasks.pid_law import pid_params as _pid_param_tuple
from auvpf.tasks.pid_law import pid_step

__all__ = [
    "ControllerFn",
    "device_params",
    "functional_controller",
    "mlp_fn",
    "pid_fn",
    "pid_params",
]

#: the arithmetic an MLP controller may run in (the PID always runs in float64)
PRECISIONS = ("float64", "float32")


@dataclass(frozen=True)
class ControllerFn:
    """The structure of a functional controller (hashable; see the module docstring).

    Attributes
    ----------
    kind : str
        ``"mlp"`` or ``"pid"``.
    obs_size : int
        Length of the observation it reads.
    static : tuple
        Structure constants: the MLP's layer sizes and activations, or the
        PID's actuator limits, observation maxima and step.
    """

    kind: str
    obs_size: int
    static: tuple

    def init(self, params: Any) -> Any:
        """Controller state at an episode start (float64)."""
        with jax.enable_x64(True):
            return jnp.zeros(3 if self.kind == "pid" else 0, jnp.float64)

    def apply(self, params: Any, obs: Any, state: Any) -> tuple[Any, Any]:
        """``(action, state)`` for one observation: a float32 action in [-1, 1]^3."""
        with jax.enable_x64(True):
            if self.kind == "mlp":
                return _mlp_apply(self.static, params, obs).astype(jnp.float32), state
            if self.kind == "pid":
                action, state = _pid_apply(self.static, params, obs, state)
                return action.astype(jnp.float32), state
        raise ValueError(f"controller kind {self.kind!r} is not known (known: mlp, pid)")


def device_params(params: Any) -> Any:
    """Params (NumPy) as JAX arrays for :meth:`ControllerFn.apply`: float32 arrays stay
    float32 (a float32 MLP's), anything else becomes float64."""

    def put(x: Any) -> Any:
        a = np.asarray(x)
        return jnp.asarray(a if a.dtype == np.float32 else a.astype(np.float64))

    with jax.enable_x64(True):
        return jax.tree_util.tree_map(put, params)


# ---------------------------------------------------------------------- MLP
def mlp_fn(
    sizes: tuple[int, ...], activation: str, output_activation: str, precision: str = "float64"
) -> ControllerFn:
    """The :class:`ControllerFn` of an MLP with these layer sizes and activations, run in
    ``precision`` (one of :data:`PRECISIONS`)."""
    check_activation(activation)
    check_activation(output_activation)
    check_precision(precision)
    return ControllerFn("mlp", int(sizes[0]), (tuple(int(s) for s in sizes), activation,
                                               output_activation, precision))  # fmt: skip


def check_precision(precision: str) -> str:
    """``precision`` itself, or a ValueError naming the known ones."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not known (known: {', '.join(PRECISIONS)})")
    return precision


def _mlp_apply(static: tuple, params: Any, obs: Any) -> Any:
    _, hidden, output, precision = static
    return forward(params, jnp.asarray(obs).astype(precision), hidden, output, jnp)


# ---------------------------------------------------------------------- PID
#: indices of the PID's inputs in the paper's observation (eq. 8)
_U, _Q, _R, _THETA_E, _PSI_E, _U_E = (PID_OBS_NAMES.index(k) for k in
                                      ("u", "q", "r", "theta_e", "psi_e", "u_e"))  # fmt: skip


def pid_fn(tau_min: Any, tau_max: Any, obs_max: Any = None, dt: float = 0.1) -> ControllerFn:
    """The :class:`ControllerFn` of the LOS + PID baseline (``PidPolicy``), with its actuator
    limits (``PidPolicy.tau_min``, ``tau_max``: the vehicle's)."""
    from auvpf.control.pid import DEFAULT_OBS_MAX

    om = DEFAULT_OBS_MAX if obs_max is None else obs_max
    static = (tuple(float(v) for v in tau_min), tuple(float(v) for v in tau_max),
              tuple(float(v) for v in om), float(dt))  # fmt: skip
    return ControllerFn("pid", 10, static)


def pid_params(gains: Any) -> np.ndarray:
    """The (10,) float64 parameter vector of one :class:`~auvpf.control.pid.PidGains`
    (layout: :data:`auvpf.tasks.pid_law.PID_PARAM_LAYOUT`)."""
    return np.asarray(_pid_param_tuple(gains), np.float64)


def _pid_apply(static: tuple, params: Any, obs: Any, integral: Any) -> tuple[Any, Any]:
    """One step of the three loops of :class:`~auvpf.control.pid.Pid` (:func:`pid_step`)."""
    tau_min, tau_max, obs_max, dt = static
    lo = jnp.asarray(tau_min, jnp.float64)
    hi = jnp.asarray(tau_max, jnp.float64)
    x = jnp.asarray(obs).astype(jnp.float64) * jnp.asarray(obs_max, jnp.float64)
    return pid_step(params, x[_U], x[_Q], x[_R], x[_THETA_E], x[_PSI_E], x[_U_E],
                    integral, lo, hi, dt)  # fmt: skip


# ---------------------------------------------------------------------- conversion
def functional_controller(
    policy: Any, precision: str = "float64"
) -> tuple[ControllerFn, Any] | None:
    """``(ControllerFn, params)`` of a controller the engine can run, else None.

    Known: :class:`~auvpf.control.policy.Policy` (plain-data MLP) and
    :class:`~auvpf.control.pid.PidPolicy` with one gain set, each with its own
    ``predict`` (a subclass that overrides it is run by its ``predict``), and the
    :class:`~auvpf.control.mpc.MpcPolicy` (a structure that reads the episode state,
    ``reads_state``; it runs in the engine only), and the sonar avoider
    :class:`~auvpf.control.avoid.AvoidPolicy` (``pid-avoid``, float64). An MLP runs in
    ``precision`` (see the module docstring); the PID always in float64; the MPC in
    float32, the core's.
    """
    check_precision(precision)
    from auvpf.control.mpc import MpcPolicy
    from auvpf.control.pid import PidGains, PidPolicy
    from auvpf.control.policy import Policy

    if isinstance(policy, MpcPolicy):
        return policy.functional()  # type: ignore[return-value]
    from auvpf.control.avoid import AvoidPolicy

    if isinstance(policy, AvoidPolicy) and type(policy).predict is AvoidPolicy.predict:
        return policy.functional()  # type: ignore[return-value]

    if isinstance(policy, Policy) and type(policy).predict is Policy.predict:
        sizes = (policy.obs_size, *(int(w.shape[1]) for w, _ in policy.layers))
        fn = mlp_fn(sizes, policy.hidden_activation, policy.output_activation, precision)
        params = tuple((np.asarray(w, precision), np.asarray(b, precision))
                       for w, b in policy.layers)  # fmt: skip
        return fn, params
    if (
        isinstance(policy, PidPolicy)
        and type(policy).predict is PidPolicy.predict
        and type(policy).torques is PidPolicy.torques
        and isinstance(policy.gains, PidGains)
    ):
        fn = pid_fn(policy.tau_min, policy.tau_max, policy.obs_max, policy.surge.dt)
        return fn, pid_params(policy.gains)
    return None
