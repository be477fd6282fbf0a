"""docs/extending.md's recipes, run as they are written: the code blocks of the
observation and path-generator sections are appended to a copy of their file, and a
fresh interpreter builds a task core on the new piece."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def _block(heading: str) -> str:
    """The first ```python block under the ``## `` heading that starts with ``heading``."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split(f"\n## {heading}", 1)[1].split("\n## ", 1)[0]
    found = re.search(r"```python\n(.*?)```", section, re.S)
    assert found, f"docs/extending.md: no python block under {heading!r}"
    return found.group(1)


def _package_with(tmp_path: Path, file: str, code: str) -> Path:
    pkg = tmp_path / "src"
    shutil.copytree(ROOT / "src", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    target = pkg / "auvpf" / "tasks" / file
    target.write_text(target.read_text(encoding="utf-8") + "\n\n" + code, encoding="utf-8")
    return pkg


@pytest.mark.slow
def test_the_observation_recipe(tmp_path, fresh_python):
    """The ``invariant_zdot`` variant: 11 entries, ż = w cos θ divided by obs_max.w (the
    core's divisors), and it exports (its divisors are declared)."""
    pkg = _package_with(tmp_path, "observations.py", _block("A new observation variant"))
    code = (
        "import jax, jax.numpy as jnp\n"
        "from auvpf.tasks import TaskConfig, make_core\n"
        "core = make_core('path', TaskConfig(observation='invariant_zdot'))\n"
        "s, _ = core.reset(jax.random.key(0))\n"
        "s = s._replace(nu=jnp.array([1.0, 0.0, 0.2, 0.0, 0.0]),\n"
        "               eta=s.eta.at[3].set(0.3))\n"
        "print(core.obs_size, core.obs_names[-1], core.obs_divisors[-1],\n"
        "      float(core.observe(s)[-1]))\n"
    )
    size, name, div, zdot = fresh_python(code, pkg).split()
    assert (int(size), name, float(div)) == (11, "z_dot", 0.5)
    assert float(zdot) == pytest.approx(0.2 * math.cos(0.3) / 0.5, rel=1e-5)


@pytest.mark.slow
def test_the_path_generator_recipe(tmp_path, fresh_python):
    """The ``square`` generator: a closed square lap of 5 waypoints with a side in
    [50, 150] m, which the path task's reset puts in the state."""
    pkg = _package_with(tmp_path, "paths.py", _block("A new random-path generator"))
    code = (
        "import jax, numpy as np\n"
        "from auvpf.tasks import TaskConfig, from_mapping, make_core\n"
        "cfg = from_mapping({'paths': {'generator': 'square'}})\n"
        "s, _ = make_core('path', cfg).reset(jax.random.key(3))\n"
        "wp = np.asarray(s.waypoints)\n"
        "print(int(s.n_waypoints), *wp.ravel())\n"
    )
    out = [float(v) for v in fresh_python(code, pkg).split()]
    n, wp = int(out[0]), np.asarray(out[1:]).reshape(-1, 3)
    side = wp[1, 0] - wp[0, 0]
    assert n == 5 and 50.0 <= side <= 150.0
    want = [[0, 0, 30], [side, 0, 30], [side, side, 30], [0, side, 30], [0, 0, 30]]
    np.testing.assert_allclose(wp[:5], want, atol=1e-4)
