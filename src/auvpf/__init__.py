"""auvpf: 3D path following of an underactuated AUV with TD3 and 3D LOS guidance.

Importing the package registers the Gymnasium environments
``auvpf/AttitudeTracking-v0``, ``auvpf/PathFollowing-v0`` and
``auvpf/PaperPath-v0``.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

from auvpf.registration import register_envs as _register_envs

_register_envs()


def load_policy(path: Any) -> Any:
    """Load a trained policy (a file, a run folder or a shipped name); see
    :func:`auvpf.control.policy.load_policy`."""
    from auvpf.control.policy import load_policy as _load

    return _load(path)


__all__ = ["__version__", "load_policy"]
