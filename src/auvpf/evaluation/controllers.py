"""The controllers an evaluation runs: resolved from a name or a file, grouped by seed,
fitted to a scenario's vehicle and checked against its environment.

:mod:`auvpf.evaluation.comparison`, :mod:`~auvpf.evaluation.engine`,
:mod:`~auvpf.evaluation.robustness` and :mod:`~auvpf.evaluation.scoring` all use these;
they live below all four so that none of them imports another for them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from auvpf.evaluation.rollout import Policy

__all__ = [
    "PolicyGroup",
    "check_compatible",
    "controller_task",
    "fit_pid",
    "parse_named_policy",
    "resolve_controller",
    "resolve_policy",
]


def resolve_policy(spec: str) -> Policy:
    """A controller from ``pid``, ``pid-ilos``, ``pid-alos``, ``pid:GAINS.json``, ``mpc``,
    ``mpc:OPTIONS.json`` (:mod:`auvpf.control.mpc`), ``pid-avoid``, ``pid-avoid:OPTIONS.json``
    (:mod:`auvpf.control.avoid`), a saved policy or a shipped policy name.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        When it cannot be loaded (the message says why).
    """
    from auvpf.control.pid import PID_VARIANTS, load_pid

    if spec in PID_VARIANTS:
        return load_pid(spec)
    if spec.startswith("pid:"):
        return load_pid(spec[4:])
    if spec == "pid-avoid" or spec.startswith("pid-avoid:"):
        from auvpf.control.avoid import load_avoid

        return load_avoid(spec[10:] if spec.startswith("pid-avoid:") else None)  # type: ignore[return-value]
    if spec == "mpc" or spec.startswith("mpc:"):
        from auvpf.control.mpc import load_mpc

        return load_mpc(spec[4:] if spec.startswith("mpc:") else None)  # type: ignore[return-value]
    try:
        from auvpf.control.policy import load_policy
    except ImportError as exc:
        raise ValueError(f"policy {spec}: learned policies cannot be loaded here ({exc})") from None
    try:
        policy = load_policy(spec)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"policy {spec!r}: {exc} (or use 'pid')") from None
    except Exception as exc:  # a corrupt or foreign file can fail in many ways
        raise ValueError(f"policy {spec}: cannot load ({type(exc).__name__}: {exc})") from None
    if not callable(getattr(policy, "predict", None)):
        raise ValueError(f"policy {spec}: the loaded object has no predict(obs, deterministic)")
    return policy


class PolicyGroup:
    """Several policies evaluated as one controller (e.g. the seeds of one method).

    Parameters
    ----------
    members : sequence of Policy
        The policies, evaluated in order on every run of the scenario.
    specs : sequence of str, optional
        Where each member came from (recorded in ``metrics.json``).
    """

    def __init__(self, members: Any, specs: Any = None) -> None:
        self.members = list(members)
        if not self.members:
            raise ValueError("a policy group needs at least one member")
        self.specs = [str(s) for s in specs] if specs is not None else None
        if self.specs is not None and len(self.specs) != len(self.members):
            raise ValueError("a policy group needs one spec per member")

    def labels(self) -> list[str]:
        """Member labels used in run ids: ``s0``, ``s1``, …"""
        return [f"s{j}" for j in range(len(self.members))]


def resolve_controller(spec: str) -> Policy | PolicyGroup:
    """:func:`resolve_policy`, or a :class:`PolicyGroup` for comma-joined specs."""
    parts = [p.strip() for p in spec.split(",")]
    if len(parts) == 1:
        return resolve_policy(spec)
    if not all(parts):
        raise ValueError(f"controller {spec!r}: an empty entry in a comma-separated group")
    members = [resolve_policy(p) for p in parts]
    _check_group(spec, parts, members)
    return PolicyGroup(members, parts)


def _identity(policy: Any, spec: str) -> str:
    """What makes two members the same controller: a learned policy's weights (their
    SHA-256, so a copy or a symlink alias is the same), else the spec and its gains."""
    digest = (getattr(policy, "meta", None) or {}).get("sha256")
    if isinstance(digest, str):
        return f"weights {digest}"
    gains = getattr(policy, "gains", None)
    return f"{type(policy).__name__} {gains!r} {controller_task(policy)!r}"


def _kind(policy: Any) -> tuple[str, str, str]:
    """The kind of controller a group's members must share (the seeds of one method):
    its class, its algorithm and its task settings."""
    algo = str(getattr(policy, "algorithm", ""))
    return type(policy).__name__, algo, repr(sorted(controller_task(policy).items()))


def _check_group(spec: str, parts: list[str], members: list[Any]) -> None:
    """A group's members are distinct seeds of one kind of controller: the same policy
    twice (a symlink or a copy too) would count one seed as two, and unlike controllers
    (a PID and a learned policy, TD3 and DDPG) are not seeds of one method."""
    seen: dict[str, str] = {}
    for part, member in zip(parts, members, strict=True):
        key = _identity(member, part)
        if key in seen:
            raise ValueError(
                f"controller {spec!r}: {part!r} is the same policy as {seen[key]!r}; a group's "
                "members are distinct seeds (one counted twice would narrow the interval)"
            )
        seen[key] = part
    kinds = [_kind(m) for m in members]
    for part, kind in zip(parts[1:], kinds[1:], strict=True):
        if kind != kinds[0]:
            what = next(w for w, a, b in zip(("class", "algorithm", "task settings"), kind,
                                             kinds[0], strict=True) if a != b)  # fmt: skip
            raise ValueError(
                f"controller {spec!r}: {part!r} differs from {parts[0]!r} in its {what}; a "
                "group pools the seeds of one method (compare unlike controllers as NAME=... "
                "entries of their own)"
            )


def parse_named_policy(text: str) -> tuple[str, str]:
    """``NAME=PATH|pid`` → (name, spec); a bare ``pid`` is named ``pid``."""
    if "=" not in text:
        from auvpf.control.pid import PID_VARIANTS

        if text in PID_VARIANTS:
            return text, text
        if text.startswith("pid:"):
            return "pid", text
        if text == "mpc" or text.startswith("mpc:"):
            return "mpc", text
        if text == "pid-avoid" or text.startswith("pid-avoid:"):
            return "pid-avoid", text
        raise ValueError(f"controller {text!r}: expected NAME=PATH or NAME=pid")
    from auvpf.storage import check_name

    name, spec = text.split("=", 1)
    # the name is a folder of the output (runs/<name>/): a plain name, never '..' or a path
    return check_name(name.strip(), "controller name"), spec.strip()


def controller_task(policy: Any) -> dict[str, Any]:
    """A controller's own task settings (observation variant, θ_d limit); {} for the PID."""
    return dict(getattr(policy, "task_overrides", None) or {})


def fit_pid(controller: Any, scenario: Any) -> Any:
    """The PID of ``controller`` (or of a group's members) rebuilt for a scenario with its
    own vehicle (:meth:`~auvpf.control.pid.PidPolicy.for_core`: its limits, same gains);
    anything else, and every controller of a scenario on the default vehicle, unchanged."""
    from auvpf.control.pid import PidPolicy

    if "vehicle" not in scenario.env_kwargs:
        return controller
    if isinstance(controller, PolicyGroup):
        members = [fit_pid(m, scenario) for m in controller.members]
        return PolicyGroup(members, controller.specs)
    if isinstance(controller, PidPolicy):
        return PidPolicy.for_core(scenario.make_core(controller_task(controller)), controller.gains)
    from auvpf.control.avoid import AvoidPolicy

    if isinstance(controller, AvoidPolicy):
        return controller.for_core(scenario.make_core(controller_task(controller)))
    return controller


def _residual_text(residual: float, surge: Any) -> str:
    """``residual = r`` (and ``, residual_surge = r_u`` where the surge bound is its own)."""
    text = f"residual = {float(residual):g}"
    return text if surge is None else f"{text}, residual_surge = {float(surge):g}"


def _check_fixed_fields(name: str, policy: Any, core: Any) -> None:
    """Refuse a learned policy trained under another value of a field the scenario cannot
    follow (``auvpf.tasks.config.FIXED_CONTROLLER_FIELDS``: its control step Δt)."""
    from auvpf.tasks.config import FIXED_CONTROLLER_FIELDS

    meta = getattr(policy, "meta", None)
    task = meta.get("task") if isinstance(meta, Mapping) else None
    cfg = task.get("config") if isinstance(task, Mapping) else None
    if core is None or not isinstance(cfg, Mapping):
        return
    where = getattr(policy, "source", None) or "policy"
    for key in FIXED_CONTROLLER_FIELDS:
        if key not in cfg:
            continue
        got, want = cfg[key], getattr(core.config, key)
        if isinstance(got, bool) or not isinstance(got, int | float) or abs(got - want) > 1e-12:
            raise ValueError(
                f"controller {name}: {where} was trained with task.{key} = {got!r}, but the "
                f"scenario steps at {key} = {want!r} (a policy acts at its own control step, "
                "which the scenario cannot follow: retrain it at the scenario's, or run it in "
                "an env built with its own)"
            )


def check_compatible(name: str, policy: Any, env: Any) -> None:
    """Refuse a policy whose recorded observation maxima differ from the env's (eq. 11),
    whose control step Δt differs from the scenario's, or a PID whose observation maxima,
    torque limits or Δt differ from the env's.

    ``env`` is an environment or its task core.

    A saved policy records the ``obs_max`` it was trained with; fed a
    differently normalised observation it would act on wrong numbers.
    """
    from auvpf.control.pid import PidPolicy
    from auvpf.tasks.core import TaskCore

    recorded = getattr(policy, "obs_max", None)
    core = env if isinstance(env, TaskCore) else getattr(env.unwrapped, "core", None)
    from auvpf.control.avoid import AvoidPolicy

    if isinstance(policy, PidPolicy | AvoidPolicy):
        why = policy.mismatch(core) if core is not None else None
        if why is not None:
            fix = "PidPolicy.for_core" if isinstance(policy, PidPolicy) else "AvoidPolicy.for_core"
            raise ValueError(f"controller {name}: {why} (build it with {fix})")
        return
    _check_fixed_fields(name, policy, core)
    limits = (getattr(policy, "meta", None) or {}).get("action_limits")
    if core is not None and isinstance(limits, Mapping):
        for key in ("tau_min", "tau_max"):
            want = [float(v) for v in getattr(core.vehicle, key)]
            got = limits.get(key)
            if got is not None and (
                len(got) != len(want)
                or any(abs(float(g) - w) > 1e-6 for g, w in zip(got, want, strict=True))
            ):
                raise ValueError(
                    f"controller {name}: trained for {key} = {list(got)}, but the scenario's "
                    f"vehicle has {key} = {want} (retrain it for this vehicle)"
                )
    overrides = getattr(policy, "task_overrides", None)
    overrides = overrides if isinstance(overrides, Mapping) else {}
    want_r = float(overrides.get("residual", 0.0))
    want_s = overrides.get("residual_surge")
    have_s = core.config.residual_surge if core is not None else None
    if core is not None and (
        abs(want_r - float(core.config.residual)) > 1e-12
        or (want_s is None) != (have_s is None)
        or (want_s is not None and abs(float(want_s) - float(have_s)) > 1e-12)
    ):
        raise ValueError(
            f"controller {name}: trained with {_residual_text(want_r, want_s)} (a correction "
            f"of the LOS + PID's action), but the environment has "
            f"{_residual_text(core.config.residual, have_s)}"
            " (build it with the controller's task settings: Scenario.make_env(controller_task))"
        )
    size = getattr(policy, "obs_size", None)
    if core is not None and isinstance(size, int) and size != core.obs_size:
        raise ValueError(
            f"controller {name}: takes {size} observations, but the environment's "
            f"observation {core.config.observation!r} has {core.obs_size}"
        )
    if not isinstance(recorded, Mapping) or not recorded or core is None:
        return
    used = core.config.obs_max
    bad = {k: (v, getattr(used, k)) for k, v in recorded.items()
           if hasattr(used, k) and abs(float(v) - float(getattr(used, k))) > 1e-9}  # fmt: skip
    if bad:
        k, (v, u) = next(iter(bad.items()))
        raise ValueError(f"controller {name}: trained with obs_max.{k} = {v}, "
                         f"but the scenario's environment uses {u}")  # fmt: skip
