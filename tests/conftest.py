"""Fixtures shared by the test packages."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture
def fresh_python() -> Callable[[str, Path], str]:
    """``run(code, pythonpath)``: ``code`` in a fresh interpreter with only ``pythonpath`` on
    PYTHONPATH (JAX on the CPU); its stdout, after asserting that it exited with 0."""

    def run(code: str, pythonpath: Path) -> str:
        env = {"PYTHONPATH": str(pythonpath), "PATH": "/usr/bin:/bin", "JAX_PLATFORMS": "cpu"}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, check=False)  # fmt: skip
        assert out.returncode == 0, out.stderr[-2000:]
        return out.stdout

    return run
