"""Trained policies as plain data, and their inference with NumPy alone.

A policy is two files with one stem::

    policy.npz    actor weights: layer{i}/kernel (in, out) and layer{i}/bias (out,), float32
    policy.json   metadata: format, version, algorithm, backend, network shape and
                  activations, observation maxima, action limits, task config,
                  package version and the SHA-256 of the .npz

The actor is ``tanh(W_n relu(... relu(W_1 obs + b_1) ...) + b_n)``; its output in
[-1, 1]^3 is the env's action (mapped onto [tau_min, tau_max] by the env).
:meth:`Policy.predict` evaluates it in float64 and returns float32: a float32
evaluation depends on the BLAS kernel that the batch shape selects (for the
shipped policies a batch and a single observation differ by up to 1e-4), while
the float64 one rounds to the same float32 action whatever the batch unless a
float64 last-bit difference lands on a float32 rounding boundary (promised: one
float32 step; observed: equal), and the evaluation engine's JAX version of it
(:mod:`auvpf.control.functional`) agrees with it to one float32 step (the last bit
on the machines measured). Nothing here imports JAX or pickle: a controller runs
with NumPy only.

:func:`load_policy` takes the ``.npz``, the ``.json``, a run folder (its final
``policy.json``) or the name of a policy shipped in ``auvpf/data/policies/``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from auvpf.mlp import ACTIVATIONS, check_activation, forward

__all__ = [
    "POLICY_FORMAT",
    "POLICY_VERSION",
    "Policy",
    "PolicyError",
    "available_policies",
    "load_policy",
    "policy_from_layers",
    "save_policy",
]

POLICY_FORMAT = "auvpf-policy"
POLICY_VERSION = 1
_SHIPPED = Path(__file__).resolve().parent.parent / "data" / "policies"
#: ``weights`` of a policy.json: the name of a file beside it, never a path
_PLAIN_NPZ = re.compile(r"[^/\\.][^/\\]*\.npz")


class PolicyError(ValueError):
    """A policy file that is missing, truncated, corrupt, foreign or mismatched."""


class Policy:
    """A deterministic MLP policy with the Stable-Baselines3 ``predict`` interface.

    Parameters
    ----------
    layers : sequence of (kernel, bias)
        Kernels of shape (in, out) and biases (out,), input layer first.
    meta : dict
        The policy metadata (see the module docstring).
    """

    def __init__(self, layers: Sequence[tuple[np.ndarray, np.ndarray]], meta: dict[str, Any]):
        self.layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in layers]
        self._layers64 = [(w.astype(np.float64), b.astype(np.float64)) for w, b in self.layers]
        self.meta = dict(meta)
        #: the policy.json it was loaded from (None: built in memory)
        self.source: str | None = None
        net = self.meta["network"]
        self.hidden_activation = check_activation(net.get("activation", "relu"))
        self.output_activation = check_activation(net.get("output_activation", "tanh"))
        self.obs_size = int(self.layers[0][0].shape[0])
        self.action_size = int(self.layers[-1][0].shape[1])

    @property
    def algorithm(self) -> str:
        """``"td3"`` or ``"ddpg"`` (or what the metadata says)."""
        return str(self.meta.get("algorithm", "unknown"))

    @property
    def obs_max(self) -> dict[str, float]:
        """The observation maxima (eq. 11) the policy was trained with."""
        return dict(self.meta.get("obs_max", {}))

    @property
    def task_overrides(self) -> dict[str, Any]:
        """The controller-side task settings it was trained with (observation, θ_d limit).

        An evaluation builds this policy's env with them (see
        ``auvpf.tasks.config.CONTROLLER_FIELDS``); a policy from before they
        existed has none (the paper's observation and guidance).
        """
        from auvpf.tasks.config import CONTROLLER_FIELDS, ConfigError, import_plugins
        from auvpf.tasks.observations import OBSERVATIONS

        task = self.meta.get("task", {})
        cfg = task.get("config", {}) if isinstance(task, dict) else {}
        cfg = cfg if isinstance(cfg, dict) else {}
        out = {k: cfg[k] for k in CONTROLLER_FIELDS if k in cfg}
        where = self.source or "policy"
        if "plugins" in out:  # the modules that register its observation, if a plugin's
            try:
                import_plugins(out["plugins"], f"{where}: task.config")
            except ConfigError as exc:
                raise PolicyError(str(exc)) from None
            out["plugins"] = tuple(out["plugins"])
        # the observation the metadata names (at the top, in the task config or both) must
        # be one auvpf knows, and the two must agree: an unknown one is refused, not ignored
        top = self.meta.get("observation")
        name = out.get("observation", "paper")  # what the evaluation builds
        for given in (top, name):
            if given is not None and (not isinstance(given, str) or given not in OBSERVATIONS):
                raise PolicyError(
                    f"{where}: observation = {given!r} is not an observation auvpf knows "
                    f"(known: {', '.join(sorted(OBSERVATIONS))})"
                )
        if top is not None and top != name:
            raise PolicyError(
                f"{where}: observation = {top!r} disagrees with task.config.observation = {name!r}"
            )
        return out

    def __repr__(self) -> str:
        shape = [self.obs_size, *(w.shape[1] for w, _ in self.layers)]
        return f"Policy(algorithm={self.algorithm!r}, layers={shape})"

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Action for one observation (obs_size,) or a batch (N, obs_size).

        Returns ``(action, None)`` like Stable-Baselines3; the policy is deterministic,
        so ``deterministic=False`` gives the same action. The observation is taken as
        float32 and the network evaluated in float64 (module docstring).
        """
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim not in (1, 2) or x.shape[-1] != self.obs_size:
            raise ValueError(
                f"observation has shape {x.shape}; the policy expects ({self.obs_size},) or "
                f"(N, {self.obs_size}) (build its environment with auvpf.make_env(ENV_ID, "
                "policy), which applies the task settings it was trained for)"
            )
        y = forward(self._layers64, x.astype(np.float64), self.hidden_activation,
                    self.output_activation)  # fmt: skip
        return y.astype(np.float32), None

    def __call__(self, obs: Any) -> np.ndarray:
        return self.predict(obs)[0]


def _network_meta(layers: Sequence[tuple[Any, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """The ``network`` entry of a policy's metadata: its shape and activations."""
    sizes = [int(np.shape(layers[0][0])[0]), *(int(np.shape(w)[1]) for w, _ in layers)]
    return {
        "type": "mlp",
        "layer_sizes": sizes,
        "hidden": sizes[1:-1],
        "activation": "relu",
        "output_activation": "tanh",
        **meta.get("network", {}),
    }


def policy_from_layers(layers: Sequence[tuple[Any, Any]], meta: dict[str, Any]) -> Policy:
    """The :class:`Policy` that :func:`save_policy` then :func:`load_policy` would give,
    without writing files (used to validate a training actor in memory)."""
    return Policy(layers, {**meta, "network": _network_meta(layers, meta)})


def save_policy(
    path: str | Path,
    layers: Sequence[tuple[Any, Any]],
    meta: dict[str, Any],
    *,
    fault: str | None = None,
) -> Path:
    """Write ``<stem>.npz`` and ``<stem>.json`` (atomically); returns the ``.json`` path.

    ``meta`` should hold at least ``algorithm``; ``format``, ``version``, ``network``
    shape and the checksum are filled in here. Each file goes through
    :func:`auvpf.storage.atomic_write` (a temporary file, ``fsync``, ``os.replace``),
    the weights first: a crash leaves each file old or new, never partial, and a
    crash between the two leaves a ``.json`` whose checksum does not match the new
    weights, which :func:`load_policy` refuses. ``fault`` names the fault points
    ``<fault>-npz-*`` and ``<fault>-json-*`` (:func:`auvpf.storage.fault_point`).
    """
    from auvpf.storage import atomic_write

    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".npz", ".json") else path
    stem.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(layers):
        arrays[f"layer{i}/kernel"] = np.asarray(w, np.float32)
        arrays[f"layer{i}/bias"] = np.asarray(b, np.float32)
    for key, a in arrays.items():  # nothing non-finite is written as a model
        if not np.isfinite(a).all():
            raise PolicyError(
                f"{stem}.npz: {key} holds non-finite values (NaN or inf); not written"
            )
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    blob = buf.getvalue()
    network = _network_meta(layers, meta)
    full = {
        "format": POLICY_FORMAT,
        "version": POLICY_VERSION,
        **meta,
        "network": network,
        "weights": stem.name + ".npz",
        "sha256": hashlib.sha256(blob).hexdigest(),
    }
    for ext, data in ((".npz", blob), (".json", json.dumps(full, indent=1) + "\n")):
        atomic_write(stem.with_suffix(ext), data, fault=f"{fault}-{ext[1:]}" if fault else None)
    return stem.with_suffix(".json")


def available_policies() -> list[str]:
    """Names of the policies shipped in ``auvpf/data/policies/``."""
    return sorted(p.stem for p in _SHIPPED.glob("*.npz")) if _SHIPPED.is_dir() else []


def resolve_policy_files(path: str | Path) -> tuple[Path, Path]:
    """The ``(.npz, .json)`` files of a policy given as a file, a run folder or a shipped
    name (the ``.npz`` is the name's guess; the ``.json`` names the real one)."""
    p = Path(path)
    if p.is_dir():
        if not (p / "policy.json").is_file():
            raise PolicyError(f"{p}: no policy.json in this folder (is it a finished run?)")
        p = p / "policy.json"
    elif not p.exists():
        name = str(path)
        if p.suffix in ("", ".npz") and "/" not in name and os.sep not in name:
            shipped = _SHIPPED / f"{p.stem}.npz"
            if shipped.is_file():
                return shipped, shipped.with_suffix(".json")
            raise PolicyError(
                f"no policy file or shipped policy named '{name}' "
                f"(shipped policies: {available_policies() or 'none'})"
            )
        raise PolicyError(f"{p}: no such policy file")
    if p.suffix not in (".npz", ".json"):
        raise PolicyError(f"{p}: a policy is a .npz with a .json beside it (got '{p.suffix}')")
    npz, js = p.with_suffix(".npz"), p.with_suffix(".json")
    if not js.is_file():
        raise PolicyError(f"{js}: the policy metadata file is missing")
    return npz, js


def load_policy(path: str | Path) -> Policy:
    """Load a policy from its ``.npz``/``.json``, a run folder or a shipped name.

    Raises
    ------
    PolicyError
        Naming the problem: missing, truncated or corrupt file, not an auvpf policy
        (foreign), or weights that do not match the metadata (mismatched).
    """
    npz_guess, js = resolve_policy_files(path)
    try:
        meta = json.loads(js.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        raise PolicyError(f"{js}: corrupt policy metadata (not valid JSON: {exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise PolicyError(
            f"{js}: foreign file, not an auvpf policy (format "
            f"{meta.get('format') if isinstance(meta, dict) else None!r})"
        )
    if meta.get("version") != POLICY_VERSION:
        raise PolicyError(
            f"{js}: policy format version {meta.get('version')} is not "
            f"supported (expected {POLICY_VERSION})"
        )
    weights = meta.get("weights", npz_guess.name)
    if not (isinstance(weights, str) and _PLAIN_NPZ.fullmatch(weights)):
        raise PolicyError(
            f"{js}: weights = {weights!r}: expected the name of a .npz file beside it, not a path"
        )
    net = meta.get("network", {})
    sizes = net.get("layer_sizes") if isinstance(net, dict) else None
    if not (
        isinstance(sizes, list)
        and len(sizes) >= 2
        and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= 100_000 for n in sizes)
    ):
        raise PolicyError(
            f"{js}: network = {net!r}: expected a table with layer_sizes, a list of at least "
            "two positive integers"
        )
    npz = js.parent / weights
    if not npz.is_file():
        raise PolicyError(f"{npz}: the policy weights file is missing")
    blob = npz.read_bytes()
    if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
        raise PolicyError(
            f"{npz}: truncated or corrupt weights (SHA-256 does not match "
            f"{js.name}; {len(blob)} bytes)"
        )
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError) as exc:
        raise PolicyError(f"{npz}: corrupt weights file ({exc})") from exc
    layers = []
    for i in range(len(sizes) - 1):
        w, b = arrays.get(f"layer{i}/kernel"), arrays.get(f"layer{i}/bias")
        if w is None or b is None:
            raise PolicyError(f"{npz}: mismatched with {js.name}: layer {i} is missing")
        if w.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
            raise PolicyError(
                f"{npz}: mismatched with {js.name}: layer {i} has kernel {w.shape} and bias "
                f"{b.shape}, the metadata says ({sizes[i]}, {sizes[i + 1]})"
            )
        for what, a in (("kernel", w), ("bias", b)):
            if a.dtype.kind != "f":  # complex, integer, object: not a float network
                raise PolicyError(
                    f"{npz}: layer{i}/{what} has dtype {a.dtype}; a policy's weights are real "
                    "floats"
                )
            if not np.isfinite(a).all():
                raise PolicyError(
                    f"{npz}: layer{i}/{what} holds {int(np.size(a) - np.isfinite(a).sum())} "
                    "non-finite value(s) (NaN or inf); a policy's weights must be finite"
                )
        layers.append((w, b))
    if not layers or len(arrays) != 2 * len(layers):
        raise PolicyError(
            f"{npz}: mismatched with {js.name}: {len(arrays)} arrays for layer sizes {sizes}"
        )
    for key in ("activation", "output_activation"):
        act = net.get(key, "relu")
        if not isinstance(act, str) or act not in ACTIVATIONS:
            raise PolicyError(f"{js}: unknown {key} {act!r}")
    task = meta.get("task", {})
    if not isinstance(task, dict) or not isinstance(task.get("config", {}), dict):
        raise PolicyError(f"{js}: task = {task!r}: expected a table (kind, config)")
    policy = Policy(layers, meta)
    policy.source = str(js)
    return policy
