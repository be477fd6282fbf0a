"""The 5-DOF vehicle: parameters, dynamics, kinematics and the RK4 integrator."""

from auvpf.vehicle.dynamics import eta_dot, nu_dot, rk4_step, state_derivative
from auvpf.vehicle.params import VehicleParams, VehicleParamsError, available_vehicles, load_vehicle

__all__ = [
    "VehicleParams",
    "VehicleParamsError",
    "available_vehicles",
    "eta_dot",
    "load_vehicle",
    "nu_dot",
    "rk4_step",
    "state_derivative",
]
