"""Checkpoints of the whole trainer state as plain data (``.npz`` + JSON, no pickle).

A checkpoint of one seed is two files in its folder::

    checkpoint-<global_step>.npz   every leaf of the Carry, named by its pytree path
    checkpoint.json                metadata; names the .npz and holds its SHA-256

and the one before it is kept as the fallback::

    checkpoint.prev.json           the previous checkpoint.json (names its own .npz)

Every file is written to a temporary name, ``fsync``'ed and moved into place with
``os.replace`` (:func:`auvpf.storage.atomic_write`). The order makes a kill at any
moment harmless: the new ``.npz`` first, then the new ``checkpoint.json`` (the
commit point), then the replaced ``checkpoint.json`` (if it was intact) becomes
``checkpoint.prev.json``; only then are ``.npz`` files that neither JSON names
deleted. So two distinct intact checkpoints exist at every moment (after the
second one), and a ``.npz`` that a JSON names is never overwritten.

Loading takes the newest checkpoint that is intact (metadata readable, arrays
present, SHA-256 matching) and falls back to the previous one otherwise. It needs
a template carry of the right structure (built from the same config and task);
every leaf is checked for presence, shape and dtype.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from auvpf.storage import atomic_write

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "StoredCheckpoint",
    "check_recorded_config",
    "config_difference",
    "find_checkpoints",
    "flatten_named",
    "load_checkpoint",
    "read_checkpoint_meta",
    "restore_checkpoint",
    "save_checkpoint",
]

CHECKPOINT_FORMAT = "auvpf-trainer-checkpoint"
CHECKPOINT_VERSION = 1
META_NAME = "checkpoint.json"
PREV_NAME = "checkpoint.prev.json"


class CheckpointError(ValueError):
    """A checkpoint that is missing, truncated, corrupt or does not match the run."""


@dataclass(frozen=True)
class StoredCheckpoint:
    """One intact checkpoint on disk: its JSON file, metadata and verified arrays."""

    path: Path
    meta: dict[str, Any]
    blob: bytes

    @property
    def global_step(self) -> int:
        return int(self.meta["global_step"])


def flatten_named(tree: Any) -> dict[str, np.ndarray]:
    """``{pytree path: numpy array}`` of every leaf."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in leaves}


def _parse_meta(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint metadata ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not an auvpf trainer checkpoint")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {meta.get('version')} is not "
            f"supported (expected {CHECKPOINT_VERSION})"
        )
    for key in ("arrays", "sha256", "global_step", "part"):
        if key not in meta:
            raise CheckpointError(f"{path}: corrupt checkpoint metadata (no '{key}')")
    return meta


def _intact(path: Path) -> StoredCheckpoint:
    """The checkpoint whose metadata is ``path``, verified; raises CheckpointError."""
    meta = _parse_meta(path)
    npz = path.parent / str(meta["arrays"])
    if not npz.is_file():
        raise CheckpointError(f"{npz}: checkpoint arrays are missing")
    blob = npz.read_bytes()
    if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
        raise CheckpointError(f"{npz}: truncated or corrupt (SHA-256 does not match)")
    return StoredCheckpoint(path, meta, blob)


def find_checkpoints(folder: str | Path) -> tuple[list[StoredCheckpoint], list[str]]:
    """The intact checkpoints of ``folder``, newest first, and what is wrong with the others."""
    folder = Path(folder)
    good: list[StoredCheckpoint] = []
    problems: list[str] = []
    for name in (META_NAME, PREV_NAME):
        path = folder / name
        if not path.is_file():
            continue
        try:
            good.append(_intact(path))
        except (CheckpointError, OSError) as exc:
            problems.append(str(exc))
    return good, problems


def _newest(folder: Path, step: int | None = None) -> StoredCheckpoint:
    good, problems = find_checkpoints(folder)
    if step is not None:
        good = [c for c in good if c.global_step == step]
    if good:
        return good[0]
    if not problems and step is None:
        raise CheckpointError(f"no checkpoint in {folder} ({META_NAME} is missing)")
    where = f" at global step {step}" if step is not None else ""
    raise CheckpointError(
        f"no intact checkpoint{where} in {folder}: " + ("; ".join(problems) or "none found")
    )


def config_difference(recorded: Any, current: Any, prefix: str = "") -> tuple[str, Any, Any] | None:
    """The first dotted key at which two plain-data configs differ, with both values (a
    key missing on one side has the value ``None`` there); None when they are equal."""
    if isinstance(recorded, dict) and isinstance(current, dict):
        for key in [*current, *(k for k in recorded if k not in current)]:
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in recorded or key not in current:
                return name, recorded.get(key), current.get(key)
            found = config_difference(recorded[key], current[key], name)
            if found is not None:
                return found
        return None
    return None if recorded == current else (prefix or "config", recorded, current)


def check_recorded_config(
    folder: str | Path, current: dict[str, Any], normalize: Any, where: str
) -> None:
    """Refuse to resume ``folder`` under a config other than the one its checkpoints
    were written under (``checkpoint.json``, ``checkpoint.prev.json`` and the parts'
    ``part<N>/checkpoint.json`` each record it).

    ``current`` is the resolved config (plain data) the resume would use, ``normalize``
    maps a recorded config to the same form (it fills in defaults of fields added
    since); ``where`` names the config file in the error. A checkpoint whose metadata is
    unreadable is left to the resume's own checks.

    Raises
    ------
    CheckpointError
        One line naming the file, the field and both values.
    """
    folder = Path(folder)
    for meta_path in (folder / META_NAME, folder / PREV_NAME,
                      *(folder / f"part{p}" / META_NAME for p in (1, 2))):  # fmt: skip
        if not meta_path.is_file():
            continue
        try:
            recorded = _parse_meta(meta_path).get("config")
        except (CheckpointError, OSError):
            continue
        if not isinstance(recorded, dict):
            continue
        try:
            recorded = normalize(recorded)
        except (TypeError, ValueError) as exc:
            raise CheckpointError(
                f"{meta_path}: its recorded config is not a valid config ({exc})"
            ) from None
        found = config_difference(recorded, current)
        if found is not None:
            key, was, now = found
            raise CheckpointError(
                f"{where}: {key} = {now!r} differs from {key} = {was!r}, under which "
                f"{meta_path} was written; --resume continues a run under its own config "
                "(restore the field, or start a new run with --out)"
            )


def _next_name(folder: Path, step: int, taken: set[str]) -> str:
    name, k = f"checkpoint-{step}.npz", 1
    while name in taken:
        name, k = f"checkpoint-{step}-{k}.npz", k + 1
    return name


def save_checkpoint(folder: str | Path, tree: Any, meta: dict[str, Any]) -> Path:
    """Write ``tree`` (a Carry of one seed) and ``meta`` atomically into ``folder``.

    The checkpoint it replaces becomes the fallback (``checkpoint.prev.json``) if it
    is intact. Returns the path of the JSON file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **flatten_named(tree))
    blob = buf.getvalue()
    try:
        current: StoredCheckpoint | None = _intact(folder / META_NAME)
    except (CheckpointError, OSError):
        current = None
    named: dict[str, str | None] = {}
    for json_name in (META_NAME, PREV_NAME):
        try:
            named[json_name] = str(_parse_meta(folder / json_name)["arrays"])
        except (CheckpointError, OSError):
            named[json_name] = None
    prev_arrays = named[PREV_NAME]
    name = _next_name(folder, int(meta["global_step"]), set(named.values()) - {None})
    atomic_write(folder / name, blob, fault="checkpoint-npz")
    full = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        **meta,
        "arrays": name,
        "sha256": hashlib.sha256(blob).hexdigest(),
    }
    old_meta = current.path.read_bytes() if current is not None else None
    atomic_write(folder / META_NAME, json.dumps(full, indent=1) + "\n", fault="checkpoint-json")
    if old_meta is not None and current is not None:  # the replaced one is the fallback now
        atomic_write(folder / PREV_NAME, old_meta, fault="checkpoint-prev")
        prev_arrays = str(current.meta["arrays"])
    keep = {name, prev_arrays}
    for old in folder.glob("checkpoint-*.npz"):
        if old.name not in keep:
            old.unlink(missing_ok=True)
    return folder / META_NAME


def read_checkpoint_meta(folder: str | Path) -> dict[str, Any]:
    """The metadata of the newest intact checkpoint in ``folder`` (CheckpointError if none)."""
    return _newest(Path(folder)).meta


def restore_checkpoint(ckpt: StoredCheckpoint, template: Any) -> Any:
    """The arrays of ``ckpt`` in the structure of ``template`` (checked leaf by leaf)."""
    npz = ckpt.path.parent / str(ckpt.meta["arrays"])
    with np.load(io.BytesIO(ckpt.blob), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for path, ref in paths:
        name = jax.tree_util.keystr(path)
        if name not in arrays:
            raise CheckpointError(f"{npz}: array {name} is missing (different agent or task?)")
        arr = arrays[name]
        ref = np.asarray(ref)
        if arr.shape != ref.shape or arr.dtype != ref.dtype:
            raise CheckpointError(
                f"{npz}: was written under another agent or task: its array {name} is "
                f"{'x'.join(map(str, arr.shape)) or 'a scalar'} {arr.dtype}, where this run's "
                f"config makes {'x'.join(map(str, ref.shape)) or 'a scalar'} {ref.dtype} "
                "(another network size, observation or buffer size)"
            )
        leaves.append(jnp.array(arr))
    return jax.tree_util.tree_unflatten(treedef, leaves)


def load_checkpoint(
    folder: str | Path, template: Any, step: int | None = None
) -> tuple[Any, dict[str, Any]]:
    """Load the newest intact checkpoint in ``folder`` (or the one at ``step``).

    Returns ``(tree, meta)``; raises :class:`CheckpointError` naming what is wrong.
    """
    ckpt = _newest(Path(folder), step)
    return restore_checkpoint(ckpt, template), ckpt.meta
