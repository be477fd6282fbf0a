"""Fixtures of the training tests: ``auvpf train`` in a child process, and what its run
folder holds."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest


class TrainCli:
    """``auvpf train`` in a fresh interpreter on this checkout's ``src`` (single-threaded
    XLA, a JAX compilation cache under the test's folder), and readers of its outputs."""

    def __init__(self, tmp: Path) -> None:
        src = str(Path(__file__).resolve().parents[2] / "src")
        self.env = {
            **{k: v for k, v in os.environ.items() if k != "AUVPF_FAULT"},
            "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]),
            "JAX_COMPILATION_CACHE_DIR": str(tmp / "jax-cache"),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
            "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false",
        }

    def run(self, *args: str, fault: str | None = None) -> subprocess.CompletedProcess:
        """``auvpf train ARGS`` (with ``$AUVPF_FAULT = fault`` when given)."""
        env = {**self.env, "AUVPF_FAULT": fault} if fault else self.env
        cmd = [sys.executable, "-m", "auvpf.cli", "train", *args]
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)

    @staticmethod
    def arrays(path: Path) -> dict[str, np.ndarray]:
        """Every array of a ``.npz`` file."""
        with np.load(path) as d:
            return {k: d[k] for k in d.files}

    @staticmethod
    def rows(path: Path, keep: tuple[str, ...]) -> list[list[Any]]:
        """The ``keep`` columns of every row of an episode log."""
        with open(path, newline="") as fh:
            return [[r[k] for k in keep] for r in csv.DictReader(fh)]


@pytest.fixture
def train_cli(tmp_path: Path) -> TrainCli:
    """:class:`TrainCli` with its compilation cache in ``tmp_path``."""
    return TrainCli(tmp_path)
