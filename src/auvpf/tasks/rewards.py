"""The reward as a registry of weighted terms (eqs. 14-16, Table 1; docs/model.md).

Each :class:`RewardTerm` names itself, its group (``path_following`` r_pf or
``smoothing`` r_s), its weight (a field of :class:`RewardWeights`, with its
default and meaning) and a pure function of the step's :class:`RewardInputs`
that returns the unweighted penalty; the term is ``-weight * penalty``. The
groups are the sums of their terms in registry order, and the reward is
r_pf + r_s. Everything else is derived from :data:`REWARD_TERMS`:

- :class:`RewardWeights`, the frozen dataclass of the weights that task configs
  parse (``[task.reward]``);
- :data:`TERM_NAMES`, the order of ``info["reward_terms"]`` in the Gymnasium
  envs, the packed step (:mod:`auvpf.tasks.layout`) and the trajectory CSVs.

A new term is one entry here (docs/extending.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

from auvpf.mapping import ranged

__all__ = [
    "PATH_DISTANCE_CAP",
    "REWARD_GROUPS",
    "REWARD_TERMS",
    "TERM_NAMES",
    "RewardInputs",
    "RewardTerm",
    "RewardWeights",
    "reward_terms",
]


class RewardInputs(NamedTuple):
    """What a reward term may read at a step (float32 JAX scalars / vectors)."""

    theta_e: Any  # pitch error θ_e [rad]
    psi_e: Any  # heading error ψ_e [rad]
    u_e: Any  # surge speed error u_e [m/s]
    tau_n: Any  # (3,) applied torques divided by their limits [1]
    dtau_n: Any  # (3,) their change over the step, per second [1/s]
    correction: Any  # (3,) residual mode: the applied action minus the base PID's [1]; else 0
    path_error: Any = 0.0  # 3D distance to the path's polyline [m]; 0 unless c_path > 0


@dataclasses.dataclass(frozen=True)
class RewardTerm:
    """One weighted term of the reward."""

    name: str
    group: str
    """``path_following`` (r_pf, eq. 14) or ``smoothing`` (r_s, eq. 15)."""
    weight: str
    """Name of its weight in :class:`RewardWeights`."""
    default: float
    """The weight's default (Table 1)."""
    doc: str
    penalty: Callable[[RewardInputs], Any]
    """The unweighted penalty; the term is ``-weight * penalty``."""


def _atan2(x: Any) -> Any:
    import jax.numpy as jnp

    return jnp.arctan(x**2)


def _abs(x: Any) -> Any:
    import jax.numpy as jnp

    return jnp.abs(x)


#: the path-distance term's penalty stops growing here [m]
PATH_DISTANCE_CAP = 10.0


def _cap(x: Any) -> Any:
    import jax.numpy as jnp

    return jnp.minimum(jnp.abs(x), PATH_DISTANCE_CAP)


#: the groups, in the order they are summed into the reward
REWARD_GROUPS = ("path_following", "smoothing")

REWARD_TERMS: tuple[RewardTerm, ...] = (
    RewardTerm("linear", "path_following", "k_pf", 3.0,
               "Linear path-following weight on |θ_e| + |ψ_e| + |u_e|.",
               lambda x: _abs(x.theta_e) + _abs(x.psi_e) + _abs(x.u_e)),
    RewardTerm("theta_atan", "path_following", "k1", 10.0, "Weight of atan(θ_e²).",
               lambda x: _atan2(x.theta_e)),
    RewardTerm("psi_atan", "path_following", "k2", 10.0, "Weight of atan(ψ_e²).",
               lambda x: _atan2(x.psi_e)),
    RewardTerm("u_atan", "path_following", "k3", 30.0, "Weight of atan(u_e²).",
               lambda x: _atan2(x.u_e)),
    RewardTerm("tau_q", "smoothing", "c1", 0.1,
               "Smoothing weight on |τ_q| + |τ_q'| (τ normalised by its limit, τ' per second).",
               lambda x: _abs(x.tau_n[1]) + _abs(x.dtau_n[1])),
    RewardTerm("tau_r", "smoothing", "c2", 0.1, "Smoothing weight on |τ_r| + |τ_r'|.",
               lambda x: _abs(x.tau_n[2]) + _abs(x.dtau_n[2])),
    # beyond the paper (default 0: the reward is eq. 16 exactly): the rate half of c1, c2
    # alone, and the size of a residual controller's correction (docs/model.md)
    RewardTerm("tau_rate", "smoothing", "c_rate", 0.0,
               "Weight on |τ_q'| + |τ_r'| alone (the rate half of c1, c2).",
               lambda x: _abs(x.dtau_n[1]) + _abs(x.dtau_n[2])),
    RewardTerm("correction", "smoothing", "c_res", 0.0,
               "Weight on the residual correction's |Δa_q| + |Δa_r| (action units; "
               "0 unless ``task.residual`` > 0).",
               lambda x: _abs(x.correction[1]) + _abs(x.correction[2])),
    RewardTerm("path_distance", "path_following", "c_path", 0.0,
               "Weight on the 3D distance to the path (the metrics' path error), per metre, "
               f"capped at {PATH_DISTANCE_CAP:g} m; sharp at zero error, unlike the angle terms.",
               lambda x: _cap(x.path_error)),
)  # fmt: skip


def _check(terms: tuple[RewardTerm, ...]) -> None:
    names = [t.name for t in terms]
    weights = [t.weight for t in terms]
    for label, values in (("term name", names), ("weight", weights)):
        seen = {v for v in values if values.count(v) > 1}
        if seen:
            raise ValueError(f"reward registry: {label} {sorted(seen)[0]!r} is used twice")
    bad = [t.name for t in terms if t.group not in REWARD_GROUPS]
    if bad:
        raise ValueError(f"reward registry: term {bad[0]!r} has no known group {REWARD_GROUPS}")
    clash = set(names) & set(REWARD_GROUPS)
    if clash:
        raise ValueError(f"reward registry: term name {sorted(clash)[0]!r} is a group's name")


_check(REWARD_TERMS)

#: ``info["reward_terms"]`` keys in order: the groups, then every term
TERM_NAMES: tuple[str, ...] = (*REWARD_GROUPS, *(t.name for t in REWARD_TERMS))

#: the largest reward weight [1]: one step's penalty is at most a few units, so a larger
#: weight would outweigh the failure penalty (``TaskConfig.failure_penalty``) in one step
MAX_WEIGHT = 1e4

RewardWeights = dataclasses.make_dataclass(
    "RewardWeights",
    [(t.weight, float, ranged(t.default, 0.0, MAX_WEIGHT)) for t in REWARD_TERMS],
    frozen=True,
)
RewardWeights.__module__ = __name__
RewardWeights.__doc__ = "Weights of the reward terms, eqs. (14)-(15), Table 1:\n\n" + "\n".join(
    f"- ``{t.weight}`` = {t.default:g}: {t.doc}" for t in REWARD_TERMS
)


def reward_terms(weights: Any, inputs: RewardInputs) -> tuple[Any, dict[str, Any]]:
    """``(reward, terms)``: the float32 reward and every group and term by name
    (:data:`TERM_NAMES` order)."""
    import jax.numpy as jnp

    terms = {t.name: -getattr(weights, t.weight) * t.penalty(inputs) for t in REWARD_TERMS}
    groups: dict[str, Any] = {}
    for g in REWARD_GROUPS:
        total = None
        for t in REWARD_TERMS:
            if t.group == g:
                total = terms[t.name] if total is None else total + terms[t.name]
        groups[g] = jnp.zeros((), jnp.float32) if total is None else total
    reward = None
    for g in REWARD_GROUPS:
        reward = groups[g] if reward is None else reward + groups[g]
    return jnp.asarray(reward).astype(jnp.float32), {**groups, **terms}
