"""A trained policy as an ONNX graph: raw measurements in, torques in N and N m out.

The graph computes, for a batch of N observations (docs/deploy.md)::

    x        = float32(observation / divisors)    eq. (11), rounded as the env rounds it
    action   = tanh(W_n relu(... relu(W_1 x + b_1) ...) + b_n)      the actor, in [-1, 1]^3
    tau_cmd  = tau_min + (clip(action, -1, 1) + 1) / 2 (tau_max - tau_min)      eq. (12)
    tau      = (1 - alpha) filter_state + alpha tau_cmd                          eq. (13)

Inputs ``observation`` (N, n), the entries of the observation variant in their
units (un-normalised), and ``filter_state`` (N, 3), the torques applied at the
previous control step (zeros at the start). Outputs ``tau`` (N, 3), the torques to
apply now [N, N m, N m]; ``filter_state_next``, equal to ``tau``, to feed back at
the next step; and ``action`` (N, 3), the policy's normalised output (what the
Gymnasium env's ``step`` takes; the env applies eqs. 12-13 itself).

``alpha = dt / (T_f + dt)`` per channel (1, i.e. no filter, on τ_u unless the
policy's task filtered it; 1 on every channel when T_f = 0). The divisors are the
float32 values the env divides by. By default (``precision="float64"``) every
input, output and operation is float64 and the normalised observation is rounded
to float32 before the network, exactly as the env's observation is, so the graph
equals :meth:`auvpf.control.policy.Policy.predict` (which evaluates in float64) on
the env's observations to about 1e-14. ``precision="float32"`` makes everything
float32, for runtimes without double; its rounding moves the actions by up to
about 1e-4.

The model's metadata (``onnx`` ``metadata_props``) holds the observation variant,
its entry names, units and divisors, the torque limits, Δt, T_f, alpha, the
SHA-256 of the policy's ``.npz`` and ``.json`` and the whole contract as JSON
under ``auvpf.contract``.

Building needs ``onnx``; running an exported file (:class:`OnnxController`) needs
``onnxruntime``. Neither is imported by ``import auvpf``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.control.policy import Policy, PolicyError, load_policy
from auvpf.mlp import layer_activations

__all__ = [
    "CONTRACT_FORMAT",
    "CONTRACT_VERSION",
    "OnnxController",
    "build_onnx_model",
    "deployment_contract",
    "export_onnx",
    "read_contract",
]

CONTRACT_FORMAT = "auvpf-onnx-policy"
CONTRACT_VERSION = 1
OPSET = 17
IR_VERSION = 8  # onnxruntime >= 1.10 reads it
PRECISIONS = ("float64", "float32")


def _need(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f'{module} is not installed; install the extra: pip install "auvpf[onnx]"'
        ) from None


def _task_config(policy: Policy, where: str) -> Any:
    """The task configuration the policy was trained with (its metadata)."""
    from auvpf.tasks.config import ConfigError, TaskConfig, from_mapping

    cfg = policy.meta.get("task", {}).get("config")
    if cfg is None:
        return TaskConfig()
    try:
        return from_mapping(dict(cfg), where=f"{where}: task.config")
    except ConfigError as exc:
        raise PolicyError(str(exc)) from None


def _limits(policy: Policy, where: str) -> tuple[np.ndarray, np.ndarray]:
    lim = policy.meta.get("action_limits")
    if lim is None:
        from auvpf.vehicle.params import load_vehicle

        v = load_vehicle("remus100")
        return np.asarray(v.tau_min, float), np.asarray(v.tau_max, float)
    try:
        lo = np.asarray(lim["tau_min"], dtype=float)
        hi = np.asarray(lim["tau_max"], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyError(f"{where}: action_limits is malformed ({exc})") from None
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo + hi)) or np.any(lo >= hi):
        raise PolicyError(
            f"{where}: action_limits tau_min = {lo.tolist()}, tau_max = {hi.tolist()} "
            "must be 3 finite numbers each with tau_min < tau_max"
        )
    return lo, hi


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def deployment_contract(policy: Policy, files: dict[str, Path] | None = None) -> dict[str, Any]:
    """What the exported graph computes and expects (the ``auvpf.contract`` metadata).

    Parameters
    ----------
    policy : Policy
        A loaded policy.
    files : dict, optional
        ``{"npz": path, "json": path}`` of the policy, whose SHA-256 are recorded.
    """
    from auvpf.tasks.observations import get_observation, obs_divisors

    where = str(files["json"]) if files else repr(policy)
    config = _task_config(policy, where)
    variant = policy.task_overrides.get("observation", config.observation)
    residual = policy.task_overrides.get("residual", config.residual)
    if float(residual) > 0:
        raise PolicyError(
            f"{where}: residual = {residual!r}: "
            "a residual policy's torques need the LOS + PID it corrects, which the exported "
            "graph does not hold; run it with auvpf (docs/model.md, Residual control)"
        )
    if variant != config.observation:
        config = config.replace(observation=variant)
    obs = get_observation(variant)
    if obs.size != policy.obs_size:
        raise PolicyError(
            f"{where}: the network takes {policy.obs_size} inputs but observation "
            f"{variant!r} has {obs.size}"
        )
    recorded = policy.meta.get("obs_names")
    if recorded is not None and list(recorded) != list(obs.names):
        raise PolicyError(
            f"{where}: obs_names {list(recorded)} differ from observation {variant!r}'s "
            f"{list(obs.names)}"
        )
    if policy.obs_max:
        from auvpf.tasks.config import ObservationScale

        config = config.replace(obs_max=ObservationScale(**policy.obs_max))
    lo, hi = _limits(policy, where)
    tau_scale = np.maximum(np.abs(lo), np.abs(hi))
    # the divisors the variant declares (Observation.scale), which the env divides its raw
    # entries by in float32: by the float32 roundings of these (π as 3.1415927...)
    try:
        declared = obs_divisors(obs, config.obs_max, tau_scale)
    except ValueError as exc:
        raise PolicyError(f"{where}: {exc}; this variant cannot be exported") from None
    divisors = [float(np.float32(d)) for d in declared]
    alpha = float(config.filter_alpha)
    alphas = [alpha if config.filter_surge else 1.0, alpha, alpha]
    contract: dict[str, Any] = {
        "format": CONTRACT_FORMAT,
        "version": CONTRACT_VERSION,
        "algorithm": policy.algorithm,
        "observation": variant,
        "obs_names": list(obs.names),
        "obs_units": list(obs.units),
        "obs_divisors": divisors,
        "action_names": ["tau_u", "tau_q", "tau_r"],
        "action_units": ["N", "N m", "N m"],
        "tau_min": lo.tolist(),
        "tau_max": hi.tolist(),
        "dt": float(config.dt),
        "filter_time_constant": float(config.filter_time_constant),
        "filter_surge": bool(config.filter_surge),
        "filter_alpha": alphas,
        "lookahead": float(config.lookahead),
        "switch_radius": float(config.switch_radius),
        "waypoint_switching": str(config.waypoint_switching),
        "theta_d_max": float(config.theta_d_max),
        "guidance": str(config.guidance),
        "guidance_gain": float(config.guidance_gain),
        "turn_speed": None if config.turn_speed is None else float(config.turn_speed),
        "turn_angle": float(config.turn_angle),
        "turn_preview": float(config.turn_preview),
        "package_version": str(policy.meta.get("package_version", "")),
        "weights_sha256": str(policy.meta.get("sha256", "")),
    }
    sonar = _sonar_contract(variant, list(obs.names), config)
    if sonar is not None:
        contract["sonar"] = sonar
    if files:
        contract["policy_files"] = {k: Path(p).name for k, p in files.items()}
        contract["policy_sha256"] = {k: _sha256(Path(p)) for k, p in files.items()}
    return contract


def _sonar_contract(variant: str, names: list[str], config: Any) -> dict[str, Any] | None:
    """The sonar's part of the contract for a variant with sonar cells (else None): where
    its cells sit in the observation, what each holds, and the sonar that measures them
    (docs/obstacles.md, *Sonar*)."""
    from auvpf.tasks.sonar import SONAR_VARIANTS, pool_matrix, ray_directions

    pooled = SONAR_VARIANTS.get(variant)
    if pooled is None:
        return None
    sc = config.sonar
    first = names.index("sonar_r0c0")
    member = pool_matrix(tuple(sc.rays), tuple(pooled))
    return {
        "first_index": first,
        "cells": int(pooled[0] * pooled[1]),
        "pooled": [int(pooled[0]), int(pooled[1])],
        "order": "row-major: rows from up to down, columns from port to starboard, "
        "entry first_index + row * pooled[1] + column",
        "value": "the smallest range of the rays in the cell divided by range_m "
        "(dimensionless, 1 = nothing within range_m)",
        "fov_deg": [float(v) for v in sc.fov_deg],
        "range_m": float(sc.range_m),
        "rays": [int(v) for v in sc.rays],
        "noise_m": float(sc.noise_m),
        "ray_directions_body": ray_directions(sc).round(9).tolist(),
        "cell_rays": [np.flatnonzero(row).tolist() for row in member],
    }


def build_onnx_model(policy: Policy, contract: dict[str, Any], precision: str = "float64") -> Any:
    """The ONNX ``ModelProto`` of ``policy`` under ``contract`` (module docstring)."""
    onnx = _need("onnx")
    from onnx import TensorProto, helper, numpy_helper

    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
    np_t = np.float64 if precision == "float64" else np.float32
    onnx_t = TensorProto.DOUBLE if precision == "float64" else TensorProto.FLOAT
    n_obs = policy.obs_size
    inits: list[Any] = []

    def const(name: str, value: Any) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=np_t), name))
        return name

    # the normalised observation rounded to float32, as the env's (so the network sees the
    # env's numbers): in float64 the quotient is rounded once more, to float32
    nodes = [helper.make_node("Div", ["observation", const("divisors", contract["obs_divisors"])],
                              ["obs_q"])]  # fmt: skip
    if precision == "float64":
        nodes += [
            helper.make_node("Cast", ["obs_q"], ["obs_n"], to=TensorProto.FLOAT),
            helper.make_node("Cast", ["obs_n"], ["h0"], to=onnx_t),
        ]
    else:
        nodes.append(helper.make_node("Identity", ["obs_q"], ["h0"]))
    x = "h0"
    ops = {"relu": "Relu", "tanh": "Tanh", "identity": None}
    plan = layer_activations(len(policy.layers), policy.hidden_activation,
                             policy.output_activation)  # fmt: skip
    for i, ((w, b), name) in enumerate(zip(policy.layers, plan, strict=True)):
        act = ops[name]
        lin = f"lin{i}"
        nodes.append(
            helper.make_node(
                "Gemm", [x, const(f"layer{i}/kernel", w), const(f"layer{i}/bias", b)], [lin]
            )
        )
        x = lin
        if act is not None:
            nodes.append(helper.make_node(act, [lin], [f"act{i}"]))
            x = f"act{i}"
    lo = np.asarray(contract["tau_min"], float)
    hi = np.asarray(contract["tau_max"], float)
    alpha = np.asarray(contract["filter_alpha"], float)
    nodes += [
        helper.make_node("Identity", [x], ["action"]),
        helper.make_node("Clip", [x, const("minus_one", -1.0), const("one", 1.0)], ["a_clip"]),
        helper.make_node("Add", ["a_clip", "one"], ["a_plus"]),
        helper.make_node("Mul", ["a_plus", const("half_range", 0.5 * (hi - lo))], ["a_span"]),
        helper.make_node("Add", ["a_span", const("tau_min", lo)], ["tau_cmd"]),
        helper.make_node("Mul", ["filter_state", const("one_minus_alpha", 1.0 - alpha)], ["keep"]),
        helper.make_node("Mul", ["tau_cmd", const("alpha", alpha)], ["new"]),
        helper.make_node("Add", ["keep", "new"], ["tau"]),
        helper.make_node("Identity", ["tau"], ["filter_state_next"]),
    ]
    f32 = onnx_t  # every input and output has the graph's precision
    graph = helper.make_graph(
        nodes,
        f"auvpf_{contract['algorithm']}_{contract['observation']}",
        [
            helper.make_tensor_value_info("observation", f32, ["N", n_obs]),
            helper.make_tensor_value_info("filter_state", f32, ["N", 3]),
        ],
        [
            helper.make_tensor_value_info("tau", f32, ["N", 3]),
            helper.make_tensor_value_info("filter_state_next", f32, ["N", 3]),
            helper.make_tensor_value_info("action", f32, ["N", 3]),
        ],
        initializer=inits,
        doc_string=(
            "observation (raw, units in metadata obs_units) -> tau [N, N m, N m]; "
            "filter_state = the tau of the previous step (zeros at start); see docs/deploy.md"
        ),
    )
    model = helper.make_model(
        graph,
        producer_name="auvpf",
        producer_version=contract.get("package_version") or "",
        opset_imports=[helper.make_opsetid("", OPSET)],
        ir_version=IR_VERSION,
        doc_string=f"auvpf {contract['algorithm']} policy, observation {contract['observation']}",
    )
    props = {
        "auvpf.contract": json.dumps({**contract, "precision": precision}),
        "observation": contract["observation"],
        "obs_names": json.dumps(contract["obs_names"]),
        "obs_units": json.dumps(contract["obs_units"]),
        "obs_divisors": json.dumps(contract["obs_divisors"]),
        "tau_min": json.dumps(contract["tau_min"]),
        "tau_max": json.dumps(contract["tau_max"]),
        "dt": repr(contract["dt"]),
        "filter_time_constant": repr(contract["filter_time_constant"]),
        "filter_alpha": json.dumps(contract["filter_alpha"]),
    }
    for k, v in (contract.get("policy_sha256") or {}).items():
        props[f"policy_sha256_{k}"] = v
    helper.set_model_props(model, props)
    onnx.checker.check_model(model)
    return model


def _policy_files(spec: str | Path) -> dict[str, Path]:
    from auvpf.control.policy import resolve_policy_files

    npz, js = resolve_policy_files(spec)
    meta_weights = json.loads(js.read_text()).get("weights")
    if meta_weights:
        npz = js.parent / meta_weights
    return {"npz": npz, "json": js}


def export_onnx(
    spec: str | Path, out: str | Path, *, precision: str = "float64", overwrite: bool = False
) -> dict[str, Any]:
    """Export the policy ``spec`` (shipped name, run folder, ``.npz`` or ``.json``) to ``out``.

    Writes ``out`` atomically (:func:`auvpf.storage.atomic_write`); refuses an
    existing ``out`` unless ``overwrite``. Returns the contract.
    """
    from auvpf.storage import atomic_write

    _need("onnx")
    out = Path(out)
    if out.suffix != ".onnx":
        raise ValueError(f"--out {out}: the file name must end with .onnx")
    if out.is_dir():
        raise ValueError(f"--out {out}: is a folder; give a file name ending with .onnx")
    if out.exists() and not overwrite:
        raise ValueError(f"--out {out}: the file exists; pass --overwrite to replace it")
    if not out.parent.is_dir():
        above = next((p for p in out.parents if p.exists()), None)
        if above is not None and not above.is_dir():
            raise ValueError(f"--out {out}: {above} is a file, not a folder")
        raise FileNotFoundError(f"--out {out}: the folder {out.parent} does not exist")
    policy = load_policy(spec)
    files = _policy_files(spec)
    contract = deployment_contract(policy, files)
    model = build_onnx_model(policy, contract, precision)
    atomic_write(out, model.SerializeToString())
    return {**contract, "precision": precision}


def read_contract(session_or_path: Any) -> dict[str, Any]:
    """The ``auvpf.contract`` metadata of an exported file or an onnxruntime session."""
    sess = session_or_path
    if not hasattr(sess, "get_modelmeta"):
        ort = _need("onnxruntime")
        sess = ort.InferenceSession(str(session_or_path), providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    if "auvpf.contract" not in meta:
        raise ValueError(f"{session_or_path}: not an auvpf export (no auvpf.contract metadata)")
    contract = json.loads(meta["auvpf.contract"])
    if contract.get("format") != CONTRACT_FORMAT:
        raise ValueError(f"{session_or_path}: foreign contract format {contract.get('format')!r}")
    return contract


class OnnxController:
    """Runs an exported file with onnxruntime, keeping the filter state.

    :meth:`step` is the deployment call (raw observation in, torques out);
    :meth:`predict` lets :func:`auvpf.evaluation.rollout` drive a Gymnasium env
    with it: it takes the env's normalised observation, multiplies it back by the
    divisors and returns the graph's ``action`` (the env applies eqs. 12-13 itself;
    the graph's own ``tau`` is kept in :attr:`taus` for comparison).
    """

    def __init__(self, path: str | Path) -> None:
        ort = _need("onnxruntime")
        self.path = Path(path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        self.session = ort.InferenceSession(
            str(self.path), opts, providers=["CPUExecutionProvider"]
        )
        self.contract = read_contract(self.session)
        self.dtype = np.float64 if self.contract.get("precision") == "float64" else np.float32
        self.divisors = np.asarray(self.contract["obs_divisors"], dtype=self.dtype)
        self.state = np.zeros((1, 3), self.dtype)
        self.taus: list[np.ndarray] = []

    def reset(self) -> None:
        """Zero the filter state (the env's applied torques start at zero)."""
        self.state = np.zeros((1, 3), self.dtype)
        self.taus = []

    def run(self, raw_obs: Any, filter_state: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One graph call on a batch: ``(tau, filter_state_next, action)``."""
        obs = np.asarray(raw_obs, dtype=self.dtype)
        if obs.ndim == 1:
            obs = obs[None]
        n = len(self.contract["obs_names"])
        if obs.ndim != 2 or obs.shape[1] != n:
            raise ValueError(
                f"{self.path}: observation has shape {obs.shape}; the graph takes ({n},) or "
                f"(N, {n}): {', '.join(self.contract['obs_names'])}"
            )
        feed = {"observation": obs, "filter_state": np.asarray(filter_state, self.dtype)}
        tau, nxt, action = self.session.run(["tau", "filter_state_next", "action"], feed)
        return tau, nxt, action

    def step(self, raw_obs: Any) -> np.ndarray:
        """Torques [N, N m, N m] for one raw observation; advances the filter state."""
        tau, self.state, _ = self.run(raw_obs, self.state)
        return tau[0]

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The normalised action for one env observation (Gymnasium loop)."""
        raw = np.asarray(obs, dtype=np.float32).astype(self.dtype) * self.divisors
        tau, self.state, action = self.run(raw, self.state)
        self.taus.append(tau[0])
        return action[0].astype(np.float32), None
