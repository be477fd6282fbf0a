"""Sweeps of ``auvpf train`` configs × seeds on Optuna (``auvpf sweep``; docs/sweeps.md).

Optuna is an optional extra (``pip install 'auvpf[sweep]'``); importing this package
does not import it.
"""

from auvpf.sweep.spec import COMPLETION_WEIGHT, SweepSpec, objective_value, read_sweep

__all__ = ["COMPLETION_WEIGHT", "SweepSpec", "objective_value", "read_sweep"]
