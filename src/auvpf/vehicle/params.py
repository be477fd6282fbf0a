"""Typed, frozen vehicle parameters and their loader.

A vehicle is described by one TOML file with the sections ``[body]``,
``[added_mass]``, ``[damping]``, ``[lift]`` and ``[limits]`` (see the shipped
``remus100.toml``, where every value carries its source). The loader rejects
a malformed file, a missing or unknown field and a non-finite or physically
impossible value with a :class:`VehicleParamsError` that names the file, the
field and the value.
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from auvpf.mapping import ConfigError, check_ranges, dataclass_from_mapping, ranged

__all__ = [
    "VehicleParams",
    "VehicleParamsError",
    "available_vehicles",
    "default_vehicle",
    "load_vehicle",
]


class VehicleParamsError(ConfigError):
    """A vehicle parameter file or value is invalid (a :class:`~auvpf.mapping.ConfigError`)."""


#: section name -> field names (the file layout); the order is the dataclass order
SECTIONS: dict[str, tuple[str, ...]] = {
    "body": ("weight", "buoyancy", "gravity", "z_g", "I_y", "I_z"),
    "added_mass": (
        "X_udot", "Y_vdot", "Z_wdot", "M_qdot", "N_rdot", "Y_rdot", "Z_qdot", "M_wdot", "N_vdot",
    ),
    "damping": ("X_uu", "Y_vv", "Z_ww", "Y_rr", "Z_qq", "M_ww", "N_vv", "M_qq", "N_rr"),
    "lift": (
        "Y_uv", "Z_uw", "M_uw", "N_uv", "Y_ur", "Z_uq", "M_uq", "N_ur",
        "X_wq", "X_vr", "X_qq", "X_rr",
    ),
    "limits": ("tau_u_min", "tau_u_max", "tau_q_min", "tau_q_max", "tau_r_min", "tau_r_max"),
}  # fmt: skip


#: the file layout as dataclasses (one per section, every field a required number),
#: parsed by :func:`auvpf.mapping.dataclass_from_mapping`
_SECTION_TYPES: dict[str, type] = {
    section: dataclasses.make_dataclass(f"_{section}", [(n, float) for n in names], frozen=True)
    for section, names in SECTIONS.items()
}
_VehicleFile = dataclasses.make_dataclass(
    "_VehicleFile",
    [*_SECTION_TYPES.items(), ("name", str | None, dataclasses.field(default=None))],
    frozen=True,
)


#: the largest magnitude of a hydrodynamic coefficient (added mass, damping, lift)
MAX_COEFFICIENT = 1e8
#: the largest magnitude of an actuator limit [N, N m]
MAX_LIMIT = 1e6
#: the largest thrust limit |tau_u| as a multiple of the vehicle's weight W [1], and
#: torque limits |tau_q|, |tau_r| as a multiple of W [m]: an AUV's thrust and fin torques
#: are a small fraction of its weight (REMUS 100: 10 N and 5 N m against 299 N); a
#: tau_u_max of 1e6 N moved it 2.2 km in one 0.1 s step
MAX_THRUST_PER_WEIGHT = 1.0

# the fields' ranges: an underwater vehicle on Earth, from a REMUS (300 N) to a large AUV;
# the physical signs (Fossen 2021; Prestero 2001): the added mass of each axis is positive
# (its derivative X_udot, ... is <= 0), and the quadratic damping of each axis on itself and
# the cross-flow lift on sway and heave oppose the motion (< 0); a wrong sign feeds energy
# in and the state diverges
_C = MAX_COEFFICIENT


def _coefficient() -> Any:
    return ranged(lo=-_C, hi=_C)


def _added_mass() -> Any:
    return ranged(lo=-_C, hi=0.0, why="an added-mass derivative: the fluid adds mass")


def _dissipative() -> Any:
    return ranged(lo=-_C, hi=0.0, hi_open=True, why="damping opposes the motion")


def _limit(unit: str) -> Any:
    return ranged(lo=-MAX_LIMIT, hi=MAX_LIMIT, unit=unit)


@dataclass(frozen=True)
class VehicleParams:
    """Coefficients of the 5-DOF model M nu' + C(nu) nu + D(nu) nu + g(eta) = tau.

    Symbols follow Prestero (2001) and Fossen (2021); units are SI, with the
    origin at the centre of buoyancy. ``X_uu`` stands for X_{u|u|} and so on.
    The object is frozen and hashable, so it can be a static argument of
    ``jax.jit``.
    """

    name: str
    # body
    weight: float = ranged(lo=1e-3, hi=1e6, unit="N", why="up to a 100 t vehicle")  # W
    buoyancy: float = ranged(lo=0.0, hi=1.5e6, unit="N", lo_open=True)  # B
    gravity: float = ranged(lo=9.7, hi=9.9, unit="m/s^2", why="on Earth")  # g
    z_g: float = ranged(lo=-5.0, hi=5.0, unit="m", why="CG below CB")
    I_y: float = ranged(lo=1e-6, hi=1e8, unit="kg m^2")
    I_z: float = ranged(lo=1e-6, hi=1e8, unit="kg m^2")
    # added mass
    X_udot: float = _added_mass()
    Y_vdot: float = _added_mass()
    Z_wdot: float = _added_mass()
    M_qdot: float = _added_mass()
    N_rdot: float = _added_mass()
    Y_rdot: float = _coefficient()
    Z_qdot: float = _coefficient()
    M_wdot: float = _coefficient()
    N_vdot: float = _coefficient()
    # quadratic damping
    X_uu: float = _dissipative()
    Y_vv: float = _dissipative()
    Z_ww: float = _dissipative()
    Y_rr: float = _coefficient()
    Z_qq: float = _coefficient()
    M_ww: float = _coefficient()
    N_vv: float = _coefficient()
    M_qq: float = _dissipative()
    N_rr: float = _dissipative()
    # lift and added-mass cross terms
    Y_uv: float = _dissipative()
    Z_uw: float = _dissipative()
    M_uw: float = _coefficient()
    N_uv: float = _coefficient()
    Y_ur: float = _coefficient()
    Z_uq: float = _coefficient()
    M_uq: float = _coefficient()
    N_ur: float = _coefficient()
    X_wq: float = _coefficient()
    X_vr: float = _coefficient()
    X_qq: float = _coefficient()
    X_rr: float = _coefficient()
    # actuator limits
    tau_u_min: float = _limit("N")
    tau_u_max: float = _limit("N")
    tau_q_min: float = _limit("N m")
    tau_q_max: float = _limit("N m")
    tau_r_min: float = _limit("N m")
    tau_r_max: float = _limit("N m")

    def __post_init__(self) -> None:
        _validate(self, source="<VehicleParams>")

    # ------------------------------------------------------------------ derived
    @property
    def mass(self) -> float:
        """m = W / g [kg]."""
        return self.weight / self.gravity

    @property
    def tau_min(self) -> tuple[float, float, float]:
        """Lower limits of [tau_u, tau_q, tau_r] [N, N m, N m]."""
        return (self.tau_u_min, self.tau_q_min, self.tau_r_min)

    @property
    def tau_max(self) -> tuple[float, float, float]:
        """Upper limits of [tau_u, tau_q, tau_r] [N, N m, N m]."""
        return (self.tau_u_max, self.tau_q_max, self.tau_r_max)

    @property
    def tau_scale(self) -> tuple[float, float, float]:
        """Largest magnitude of each control channel, used to normalise tau."""
        return tuple(
            max(abs(lo), abs(hi)) for lo, hi in zip(self.tau_min, self.tau_max, strict=True)
        )  # type: ignore[return-value]

    def replace(self, **changes: Any) -> VehicleParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The file layout: ``{"name": ..., section: {field: value}}``."""
        out: dict[str, Any] = {"name": self.name}
        for section, names in SECTIONS.items():
            out[section] = {n: getattr(self, n) for n in names}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> VehicleParams:
        """Build from the file layout, rejecting missing and unknown fields."""
        try:
            parsed = dataclass_from_mapping(_VehicleFile, data, source)
        except ConfigError as exc:
            raise VehicleParamsError(str(exc)) from None
        name = parsed.name if parsed.name is not None else Path(source).stem
        values: dict[str, Any] = {"name": name}
        for section in SECTIONS:
            values.update(dataclasses.asdict(getattr(parsed, section)))
        try:
            return cls(**values)
        except VehicleParamsError as exc:
            raise VehicleParamsError(str(exc).replace("<VehicleParams>", source)) from None


def _section_of(name: str) -> str:
    for section, names in SECTIONS.items():
        if name in names:
            return section
    return "?"


def _validate(p: VehicleParams, source: str) -> None:
    def bad(name: str, why: str) -> VehicleParamsError:
        return VehicleParamsError(
            f"{source}: field {_section_of(name)}.{name} = {getattr(p, name)!r} {why}"
        )

    for section, names in SECTIONS.items():
        try:
            check_ranges(p, source, section, only=names)
        except ConfigError as exc:
            raise VehicleParamsError(str(exc)) from None
    # the rules that tie fields together
    if not 0.5 * p.weight <= p.buoyancy <= 1.5 * p.weight:
        raise bad("buoyancy", f"is outside [0.5, 1.5] x the weight {p.weight:g} N (a vehicle "
                              "that dives and surfaces is nearly neutrally buoyant)")  # fmt: skip
    for n in ("tau_u_min", "tau_u_max", "tau_q_min", "tau_q_max", "tau_r_min", "tau_r_max"):
        cap = MAX_THRUST_PER_WEIGHT * p.weight
        if abs(getattr(p, n)) > cap:
            unit = "N" if n.startswith("tau_u") else "N m"
            raise bad(n, f"is beyond the physical range ±{cap:g} {unit} (the vehicle's weight "
                         f"W = {p.weight:g} N{'' if unit == 'N' else ' times 1 m'}; an AUV's "
                         "thrust and fin torques are a small fraction of it)")  # fmt: skip
    for lo, hi in (
        ("tau_u_min", "tau_u_max"),
        ("tau_q_min", "tau_q_max"),
        ("tau_r_min", "tau_r_max"),
    ):
        if not getattr(p, lo) < getattr(p, hi):
            raise VehicleParamsError(
                f"{source}: limits.{lo} = {getattr(p, lo)!r} must be below "
                f"limits.{hi} = {getattr(p, hi)!r}"
            )
    m = p.weight / p.gravity
    # the mass matrix M = M_RB + M_A must be positive definite (block by block)
    if m - p.X_udot <= 0:
        raise bad("X_udot", f"makes the surge mass m - X_udot = {m - p.X_udot:.4g} non-positive")
    blocks = (
        ("Y_vdot", "N_rdot", "I_z", m - p.Y_vdot, p.I_z - p.N_rdot, -p.Y_rdot, -p.N_vdot,
         ("Y_rdot", "N_vdot")),
        ("Z_wdot", "M_qdot", "I_y", m - p.Z_wdot, p.I_y - p.M_qdot, -p.Z_qdot, -p.M_wdot,
         ("Z_qdot", "M_wdot")),
    )  # fmt: skip
    for lin, rot, inertia, a, d, b, c, cross in blocks:
        if a <= 0:
            raise bad(lin, f"makes the mass m - {lin} = {a:.4g} non-positive")
        if d <= 0:
            raise bad(rot, f"makes the inertia {inertia} - {rot} = {d:.4g} non-positive")
        sym = 0.5 * (b + c)
        if a * d - sym * sym <= 0:
            raise VehicleParamsError(
                f"{source}: fields added_mass.{cross[0]} = {getattr(p, cross[0])!r} and "
                f"added_mass.{cross[1]} = {getattr(p, cross[1])!r} couple the axes so strongly "
                f"that the mass matrix M = M_RB + M_A is not positive definite "
                f"(({a:.4g})({d:.4g}) - ({sym:.4g})^2 <= 0)"
            )


def available_vehicles() -> list[str]:
    """Names of the parameter files shipped with auvpf."""
    root = resources.files("auvpf.vehicle").joinpath("data")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


@functools.cache
def default_vehicle() -> VehicleParams:
    """The shipped REMUS 100 (``load_vehicle()``), parsed once: the home of the default
    actuator limits (``tau_min``, ``tau_max``, ``tau_scale``) wherever a caller gives none."""
    return load_vehicle()


def load_vehicle(spec: str | Path | VehicleParams = "remus100") -> VehicleParams:
    """Load vehicle parameters.

    Parameters
    ----------
    spec
        A shipped vehicle's name (``"remus100"``), the path of a TOML file in
        the same layout, or a :class:`VehicleParams` (returned as is).

    Raises
    ------
    VehicleParamsError
        The file is malformed, or a field is missing, unknown, non-finite or
        impossible; the message names the file, the field and the value.
    FileNotFoundError
        ``spec`` is neither a shipped name nor an existing file.
    """
    if isinstance(spec, VehicleParams):
        return spec
    text_spec = str(spec)
    if text_spec in available_vehicles():
        res = resources.files("auvpf.vehicle").joinpath("data", f"{text_spec}.toml")
        return _parse_toml(res.read_text(encoding="utf-8"), source=f"{text_spec}.toml")
    path = Path(text_spec)
    if not path.is_file():
        raise FileNotFoundError(
            f"vehicle {text_spec!r}: no such file, and not a shipped vehicle "
            f"(shipped: {', '.join(available_vehicles())})"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise VehicleParamsError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None
    return _parse_toml(text, source=str(path))


def _parse_toml(text: str, source: str) -> VehicleParams:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleParamsError(f"{source}: not valid TOML: {exc}") from None
    return VehicleParams.from_dict(data, source=source)
