"""Shared fixtures: a short path file the PID completes in about two minutes of sim time."""

from __future__ import annotations

import pytest

SHORT_PATH = "x,y,z\n0,0,20\n60,0,26\n60,40,26\n"


@pytest.fixture
def short_path_file(tmp_path):
    """A three-point CSV path (about 100 m) with a descent and a 90 degree turn."""
    p = tmp_path / "short.csv"
    p.write_text(SHORT_PATH)
    return p
