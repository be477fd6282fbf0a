"""Vehicle parameter files: shipped defaults and rejection of bad files."""

from __future__ import annotations

import math

import pytest

from auvpf.vehicle import VehicleParams, VehicleParamsError, available_vehicles, load_vehicle
from auvpf.vehicle.params import SECTIONS

REMUS = load_vehicle("remus100")


def write_toml(tmp_path, data, name="v.toml"):
    lines = [f'name = "{data.get("name", "test")}"']
    for section in SECTIONS:
        if section not in data:
            continue
        lines.append(f"[{section}]")
        for k, v in data[section].items():
            lines.append(f"{k} = {v}")
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_shipped_remus100_has_spec_values():
    assert "remus100" in available_vehicles()
    assert REMUS.mass == pytest.approx(299.0 / 9.81)
    assert REMUS.Z_ww == -1310.0 and REMUS.Y_vv == -1310.0
    assert REMUS.buoyancy == REMUS.weight
    assert REMUS.tau_min == (0.0, -5.0, -5.0) and REMUS.tau_max == (10.0, 5.0, 5.0)


def test_round_trip_through_a_user_file(tmp_path):
    path = write_toml(tmp_path, REMUS.to_dict())
    assert load_vehicle(path) == REMUS


def test_params_are_hashable_and_frozen():
    assert hash(REMUS) == hash(load_vehicle("remus100"))
    with pytest.raises(AttributeError):
        REMUS.weight = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("section", "field", "value", "message"),
    [
        (
            "body",
            "weight",
            -1.0,
            "body.weight = -1.0 is out of range: must be in [0.001, 1000000] N",
        ),
        ("body", "I_y", 0.0, "body.I_y = 0.0 is out of range: must be in [1e-06, 1e+08] kg m^2"),
        ("body", "z_g", "nan", "body.z_g = nan is out of range: must be in [-5, 5] m"),
        ("limits", "tau_q_min", 6.0, "limits.tau_q_min = 6.0 must be below limits.tau_q_max"),
        ("added_mass", "X_udot", 100.0, "added_mass.X_udot"),
        # physical ranges: a 1e9 N buoyancy on a 299 N vehicle, gravity off Earth, ...
        (
            "body",
            "buoyancy",
            1e9,
            "body.buoyancy = 1000000000.0 is out of range: must be in (0, 1500000] N",
        ),
        (
            "body",
            "buoyancy",
            1000.0,
            "body.buoyancy = 1000.0 is outside [0.5, 1.5] x the weight 299 N",
        ),
        (
            "body",
            "gravity",
            98.1,
            "body.gravity = 98.1 is out of range: must be in [9.7, 9.9] m/s^2 (on Earth)",
        ),
        ("body", "z_g", 40.0, "body.z_g = 40.0 is out of range: must be in [-5, 5] m"),
        (
            "damping",
            "Y_rr",
            1e12,
            "damping.Y_rr = 1000000000000.0 is out of range: must be in [-1e+08, 1e+08]",
        ),
        (
            "limits",
            "tau_u_max",
            1e9,
            "limits.tau_u_max = 1000000000.0 is out of range: must be in [-1000000, 1000000] N",
        ),
    ],
)
def test_impossible_values_are_rejected_naming_file_field_value(tmp_path, section, field, value,
                                                                message):  # fmt: skip
    data = REMUS.to_dict()
    data[section][field] = value
    path = write_toml(tmp_path, data)
    with pytest.raises(VehicleParamsError) as exc:
        load_vehicle(path)
    assert str(path) in str(exc.value)
    assert message in str(exc.value)


def test_unknown_and_missing_fields_are_rejected(tmp_path):
    data = REMUS.to_dict()
    data["damping"]["X_uuu"] = 1.0
    with pytest.raises(
        VehicleParamsError, match=r"a\.toml: unknown key 'damping\.X_uuu' \(known keys: X_"
    ):
        load_vehicle(write_toml(tmp_path, data, "a.toml"))
    data = REMUS.to_dict()
    del data["lift"]["M_uw"]
    with pytest.raises(VehicleParamsError, match=r"b\.toml: missing key 'lift\.M_uw'"):
        load_vehicle(write_toml(tmp_path, data, "b.toml"))
    data = REMUS.to_dict()
    del data["limits"]
    with pytest.raises(VehicleParamsError, match=r"c\.toml: missing table 'limits'"):
        load_vehicle(write_toml(tmp_path, data, "c.toml"))


def test_malformed_toml_and_non_numbers_are_rejected(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[body\nweight = 1\n")
    with pytest.raises(VehicleParamsError, match=r"bad\.toml: not valid TOML"):
        load_vehicle(bad)
    data = REMUS.to_dict()
    data["body"]["weight"] = '"heavy"'
    with pytest.raises(VehicleParamsError, match=r"body\.weight must be a number"):
        load_vehicle(write_toml(tmp_path, data))


def test_missing_file_names_the_shipped_vehicles(tmp_path):
    with pytest.raises(FileNotFoundError, match="remus100"):
        load_vehicle(tmp_path / "nope.toml")


def test_direct_construction_is_validated():
    with pytest.raises(VehicleParamsError, match="tau_u_min"):
        REMUS.replace(tau_u_min=10.0)
    assert math.isclose(REMUS.replace(buoyancy=306.0).buoyancy, 306.0)
    assert isinstance(REMUS, VehicleParams)


# a vehicle file outside physical ranges is refused, naming the right field
@pytest.mark.parametrize(
    ("section", "field", "value", "message"),
    [
        (
            "damping",
            "X_uu",
            1.62,
            "damping.X_uu = 1.62 is out of range: must be in [-1e+08, 0) (damping opposes",
        ),
        ("damping", "Z_ww", 0.0, "damping.Z_ww = 0.0 is out of range: must be in [-1e+08, 0)"),
        ("damping", "N_rr", 94.0, "damping.N_rr = 94.0 is out of range: must be in [-1e+08, 0)"),
        ("lift", "Y_uv", 28.6, "lift.Y_uv = 28.6 is out of range: must be in [-1e+08, 0)"),
        (
            "added_mass",
            "N_rdot",
            4.88,
            "added_mass.N_rdot = 4.88 is out of range: must be in [-1e+08, 0] (an added-mass",
        ),
        (
            "added_mass",
            "Z_wdot",
            1.0,
            "added_mass.Z_wdot = 1.0 is out of range: must be in [-1e+08, 0]",
        ),
    ],
)
def test_wrong_sign_coefficients_are_refused(tmp_path, section, field, value, message):
    data = REMUS.to_dict()
    data[section][field] = value
    path = write_toml(tmp_path, data)
    with pytest.raises(VehicleParamsError) as exc:
        load_vehicle(path)
    assert str(exc.value) == f"{path}: field {message}" or message in str(exc.value)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize(
    ("pair", "other_block"),
    [(("Y_rdot", "N_vdot"), ("Z_qdot", "M_wdot")), (("Z_qdot", "M_wdot"), ("Y_rdot", "N_vdot"))],
)
def test_a_non_positive_definite_mass_matrix_blames_the_coupling_terms(tmp_path, pair,
                                                                        other_block):  # fmt: skip
    data = REMUS.to_dict()
    for name in pair:
        data["added_mass"][name] = -60.0
    path = write_toml(tmp_path, data)
    with pytest.raises(VehicleParamsError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert f"added_mass.{pair[0]} = -60.0" in msg and f"added_mass.{pair[1]} = -60.0" in msg
    assert "not positive definite" in msg
    # not blamed on a coefficient that is fine (the old message named Y_vdot / Z_wdot)
    assert "Y_vdot" not in msg and "Z_wdot" not in msg
    assert other_block[0] not in msg


def test_a_non_utf8_vehicle_file_names_the_file(tmp_path):
    path = tmp_path / "v.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(VehicleParamsError, match=r"v\.toml: not UTF-8 text \(byte 0xe9"):
        load_vehicle(path)
