"""The 5-DOF vehicle: parameters, dynamics, kinematics and the RK4 integrator.

The parameters (:mod:`auvpf.vehicle.params`) import no JAX, so that the NumPy-only
modules (the PID, the policy loader) read the vehicle's limits from them; the
dynamics (JAX) are imported when one of their names is first used.
"""

from typing import Any

from auvpf.vehicle.params import (
    VehicleParams,
    VehicleParamsError,
    available_vehicles,
    default_vehicle,
    load_vehicle,
)

_DYNAMICS = ("eta_dot", "nu_dot", "rk4_step", "state_derivative")

__all__ = [
    "VehicleParams",
    "VehicleParamsError",
    "available_vehicles",
    "default_vehicle",
    "eta_dot",
    "load_vehicle",
    "nu_dot",
    "rk4_step",
    "state_derivative",
]


def __getattr__(name: str) -> Any:
    if name in _DYNAMICS:
        from auvpf.vehicle import dynamics

        return getattr(dynamics, name)
    raise AttributeError(f"module 'auvpf.vehicle' has no attribute {name!r}")
