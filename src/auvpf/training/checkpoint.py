"""Checkpoints of the whole trainer state as plain data (``.npz`` + JSON, no pickle).

A checkpoint of one seed is two files in its folder::

    checkpoint-<global_step>.npz   every leaf of the Carry, named by its pytree path
    checkpoint.json                metadata; names the .npz and holds its SHA-256

Both are written to a temporary name and moved into place with ``os.replace``;
the JSON goes last, so it always names a complete ``.npz`` (the commit point),
and the previous ``.npz`` is deleted only afterwards. Loading needs a template
carry of the right structure (built from the same config and task); every leaf
is checked for presence, shape and dtype.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "flatten_named",
    "load_checkpoint",
    "read_checkpoint_meta",
    "save_checkpoint",
]

CHECKPOINT_FORMAT = "auvpf-trainer-checkpoint"
CHECKPOINT_VERSION = 1
META_NAME = "checkpoint.json"


class CheckpointError(ValueError):
    """A checkpoint that is missing, truncated, corrupt or does not match the run."""


def flatten_named(tree: Any) -> dict[str, np.ndarray]:
    """``{pytree path: numpy array}`` of every leaf."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(path): np.asarray(leaf) for path, leaf in leaves}


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def save_checkpoint(folder: str | Path, tree: Any, meta: dict[str, Any]) -> Path:
    """Write ``tree`` (a Carry of one seed) and ``meta`` atomically into ``folder``.

    Returns the path of the JSON file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, **flatten_named(tree))
    blob = buf.getvalue()
    name = f"checkpoint-{int(meta['global_step'])}.npz"
    _atomic_write(folder / name, blob)
    old = None
    if (folder / META_NAME).is_file():
        try:
            old = json.loads((folder / META_NAME).read_text()).get("arrays")
        except (OSError, ValueError):
            old = None
    full = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        **meta,
        "arrays": name,
        "sha256": hashlib.sha256(blob).hexdigest(),
    }
    _atomic_write(folder / META_NAME, (json.dumps(full, indent=1) + "\n").encode())
    if old and old != name and (folder / old).is_file():
        (folder / old).unlink()
    return folder / META_NAME


def read_checkpoint_meta(folder: str | Path) -> dict[str, Any]:
    """The metadata of the checkpoint in ``folder`` (raises CheckpointError if none)."""
    path = Path(folder) / META_NAME
    if not path.is_file():
        raise CheckpointError(f"no checkpoint in {folder} ({META_NAME} is missing)")
    try:
        meta = json.loads(path.read_text())
    except ValueError as exc:
        raise CheckpointError(f"{path}: corrupt checkpoint metadata ({exc})") from exc
    if meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not an auvpf trainer checkpoint")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {meta.get('version')} is not "
            f"supported (expected {CHECKPOINT_VERSION})"
        )
    return meta


def load_checkpoint(folder: str | Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """Load the checkpoint in ``folder`` into the structure of ``template``.

    Returns ``(tree, meta)``; raises :class:`CheckpointError` naming what is wrong.
    """
    folder = Path(folder)
    meta = read_checkpoint_meta(folder)
    npz = folder / meta["arrays"]
    if not npz.is_file():
        raise CheckpointError(f"{npz}: checkpoint arrays are missing")
    blob = npz.read_bytes()
    if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
        raise CheckpointError(f"{npz}: truncated or corrupt (SHA-256 does not match)")
    with np.load(io.BytesIO(blob), allow_pickle=False) as data:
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
                f"{npz}: array {name} has shape {arr.shape} {arr.dtype}, the run expects "
                f"{ref.shape} {ref.dtype} (different config?)"
            )
        leaves.append(jnp.array(arr))
    return jax.tree_util.tree_unflatten(treedef, leaves), meta
