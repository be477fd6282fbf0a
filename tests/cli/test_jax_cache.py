"""The command line keeps JAX's persistent compilation cache (``auvpf.cli.default_jax_cache``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from auvpf.cli import default_jax_cache


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    for var in ("AUVPF_JAX_CACHE", "JAX_COMPILATION_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert default_jax_cache() == str(tmp_path / ".cache" / "auvpf" / "jax")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_jax_cache() == str(tmp_path / "xdg" / "auvpf" / "jax")
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "/somewhere/jax")
    assert default_jax_cache() == "/somewhere/jax"  # the user's own choice wins
    monkeypatch.setenv("AUVPF_JAX_CACHE", str(tmp_path / "mine"))
    assert default_jax_cache() == str(tmp_path / "mine")
    monkeypatch.setenv("AUVPF_JAX_CACHE", "0")
    assert default_jax_cache() is None


def test_a_command_compiles_into_the_cache_and_the_next_one_reads_it(tmp_path):
    cache = tmp_path / "cache"
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "AUVPF_JAX_CACHE": str(cache),
           "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}  # fmt: skip
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    # JAX alone caches only compilations slower than 1 s; the command line caches every
    # one (this small command compiles faster than that on a fast machine)
    env.pop("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", None)
    cmd = [sys.executable, "-m", "auvpf.cli", "simulate", "--controller", "zero",
           "--steps", "50", "--out", str(tmp_path / "a")]  # fmt: skip
    first = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    entries = sorted(p.name for p in cache.iterdir())
    assert entries, "no compilation was cached"
    cmd[-1] = str(tmp_path / "b")
    second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    assert sorted(p.name for p in cache.iterdir()) == entries  # read, not compiled again
    off = {**env, "AUVPF_JAX_CACHE": "0"}
    cmd[-1] = str(tmp_path / "c")
    assert subprocess.run(cmd, env=off, capture_output=True, timeout=600).returncode == 0
    assert sorted(p.name for p in cache.iterdir()) == entries
