"""Waypoint files: the paper's path and clear errors for bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auvpf.guidance import (
    PathFileError,
    load_waypoints,
    paper_path,
    path_length,
    validate_waypoints,
)


def test_paper_path_is_table_3_start_then_table_4():
    wp = paper_path()
    assert wp.shape == (11, 3)
    np.testing.assert_array_equal(wp[0], [200, 0, 80])
    np.testing.assert_array_equal(wp[1], [100, 70, 45])
    np.testing.assert_array_equal(wp[-1], [320, 40, 40])
    assert path_length(wp) == pytest.approx(1285.5, abs=0.5)  # docs/model.md: about 1,286 m


@pytest.mark.parametrize("fmt", ["csv", "yaml", "json"])
def test_each_format_loads_the_same_path(tmp_path, fmt):
    rows = [[0, 0, 10], [50, 20, 15.5], [100, 0, 20]]
    path = tmp_path / f"p.{fmt}"
    if fmt == "csv":
        path.write_text("x,y,z\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    elif fmt == "yaml":
        path.write_text("waypoints:\n" + "".join(f"  - [{r[0]}, {r[1]}, {r[2]}]\n" for r in rows))
    else:
        path.write_text(json.dumps(rows))
    np.testing.assert_array_equal(load_waypoints(path), np.array(rows, dtype=float))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("x,y,z\n0,0,0\n", "at least two points"),
        ("x,y,z\n0,0,0\n1,2\n", "row 2 has 2 columns"),
        ("x,y\n0,0\n1,1\n", "line 1 must be the header 'x,y,z'"),
        ("x,y,z\n0,0,0\n1,nan,2\n", "row 2 has a non-finite value"),
        ("x,y,z\n0,0,0\n5,5,5\n5,5,5\n", "row 3 repeats row 2"),
        ("x,y,z\n0,0,0\n1,a,2\n", "row 2 is not numeric"),
    ],
)
def test_bad_csv_files_name_the_file_and_row(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PathFileError) as exc:
        load_waypoints(path)
    assert str(path) in str(exc.value) and message in str(exc.value)


def test_bad_json_and_yaml_files(tmp_path):
    p = tmp_path / "a.json"
    p.write_text("[[0, 0, 0], [1, 2, 3, 4]]")
    with pytest.raises(PathFileError, match=r"a\.json: row 2 must be \[x, y, z\]"):
        load_waypoints(p)
    p = tmp_path / "b.json"
    p.write_text("{not json")
    with pytest.raises(PathFileError, match="not valid JSON"):
        load_waypoints(p)
    p = tmp_path / "c.yaml"
    p.write_text("paths:\n  - [0, 0, 0]\n")
    with pytest.raises(PathFileError, match="unknown key 'paths'"):
        load_waypoints(p)
    p = tmp_path / "d.txt"
    p.write_text("0 0 0\n")
    with pytest.raises(PathFileError, match="unknown path file type"):
        load_waypoints(p)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_waypoints(tmp_path / "missing.csv")


# coordinates where the float32 state cannot move the vehicle
def test_utm_scale_coordinates_are_refused_naming_row_axis_and_value(tmp_path):
    from auvpf.guidance.path import MAX_COORDINATE

    f = tmp_path / "utm.csv"
    f.write_text("x,y,z\n5500000,300000,20\n5500100,300000,20\n")
    with pytest.raises(PathFileError) as exc:
        load_waypoints(f)
    msg = str(exc.value)
    assert msg.startswith(f"{f}: row 1 has x = 5500000 m, beyond ±{MAX_COORDINATE:g} m")
    assert "local frame" in msg and "[5500000.0, 300000.0, 20.0]" in msg
    with pytest.raises(PathFileError, match=r"row 2 has z = -20000 m"):
        validate_waypoints([[0, 0, 10], [0, 0, -20_000]])


def test_the_vehicle_moves_the_same_at_the_coordinate_limit_as_at_the_origin():
    """What the limit protects: at 9 km from the origin a step of the float32 state is
    resolved to within 1 % (at UTM scale the vehicle does not move at all)."""
    import gymnasium as gym

    import auvpf  # noqa: F401

    def travelled(x0):
        env = gym.make("auvpf/PathFollowing-v0", waypoints=[[x0, 0, 20], [x0 + 500, 0, 20]],
                       max_episode_steps=300)  # fmt: skip
        env.reset(seed=0, options={"psi": 0.0, "theta": 0.0, "u": 1.0, "u_d": 1.0})
        for _ in range(300):
            _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0], np.float32))
        return info["eta"][0] - x0

    near, far = travelled(0.0), travelled(9_000.0)
    assert near > 40.0  # about 48 m in 30 s at 5 N of thrust
    assert abs(far - near) / near < 0.01
