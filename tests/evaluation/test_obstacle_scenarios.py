"""Scenario files with obstacles, ``--obstacles FILE`` and their refusals."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.evaluation.obstacle_scenarios import add_obstacles
from auvpf.evaluation.scenarios import make_scenario
from auvpf.guidance import paper_path
from auvpf.tasks.scene_file import SceneFileError, read_scene

SCENE = """\
waypoints:            # P0 first, as in a path file
  - [0, 0, 30]
  - [200, 0, 30]
obstacles:
  - {type: sphere, center: [100, 0, 30], radius: 8}
  - {type: cylinder, center: [150, 5], radius: 4, z: [0, 80]}   # vertical
seabed: 90
"""


def test_a_yaml_scenario_file_brings_its_obstacles_into_the_core(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(SCENE)
    sc = make_scenario(path)
    oc = sc.make_core().config.obstacles
    assert oc.spheres == ((100.0, 0.0, 30.0, 8.0),)
    assert oc.cylinders == ((150.0, 5.0, 4.0, 0.0, 80.0),)
    assert oc.seabed == 90.0
    np.testing.assert_array_equal(sc.make_core().fixed_waypoints, [[0, 0, 30], [200, 0, 30]])
    env = sc.make_env()
    try:
        assert env.unwrapped.core.config.obstacles == oc  # the env and the engine agree
    finally:
        env.close()
    assert sc.describe()["obstacles"] == {"spheres": 1, "cylinders": 1, "seabed_m": 90.0,
                                          "safety_radius_m": 1.0}  # fmt: skip


def test_the_same_scene_as_json(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps({
        "waypoints": [[0, 0, 30], [200, 0, 30]],
        "obstacles": [{"type": "sphere", "center": [100, 0, 30], "radius": 8}],
    }))  # fmt: skip
    oc = make_scenario(path).make_core().config.obstacles
    assert oc.spheres == ((100.0, 0.0, 30.0, 8.0),) and oc.seabed is None


def test_an_obstacle_free_scenario_is_described_as_before(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("x,y,z\n0,0,30\n200,0,30\n")
    sc = make_scenario(path)
    assert not sc.make_core().config.obstacles.active
    assert "obstacles" not in sc.describe()
    assert read_scene(path) is None


def test_obstacles_option_adds_a_scene_to_a_csv_a_scenario_file_and_a_family_suite(tmp_path):
    csv_path = tmp_path / "p.csv"
    csv_path.write_text("x,y,z\n0,0,30\n200,0,30\n")
    extra = tmp_path / "extra.yaml"
    extra.write_text("obstacles:\n  - {type: sphere, center: [50, 1, 30], radius: 3}\nseabed: 70\n")
    sc = add_obstacles(make_scenario(csv_path), extra)
    oc = sc.make_core().config.obstacles
    assert oc.spheres == ((50.0, 1.0, 30.0, 3.0),) and oc.seabed == 70.0
    assert sc.describe()["obstacles"]["file"] == str(extra)
    scene = tmp_path / "scene.yaml"
    scene.write_text(SCENE)
    both = add_obstacles(make_scenario(scene), extra).make_core().config.obstacles
    assert both.spheres == ((50.0, 1.0, 30.0, 3.0), (100.0, 0.0, 30.0, 8.0))
    assert len(both.cylinders) == 1 and both.seabed == 70.0  # the shallower seabed
    fam = add_obstacles(make_scenario("suite:families-val", seeds=1), extra)
    assert fam.parts and all(
        p.make_core().config.obstacles.spheres == ((50.0, 1.0, 30.0, 3.0),) for p in fam.parts
    )
    assert add_obstacles(make_scenario("paper"), None) == make_scenario("paper")


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ("{type: sphere, center: [1, 2, 3], radius: -2}",
         r"obstacles\[1\] \(sphere\): radius = -2"),
        ("{type: cone, center: [1, 2, 3], radius: 2}", r"obstacles\[1\]: type = 'cone'"),
        ("{type: cylinder, center: [1, 2, 3], radius: 2, z: [0, 9]}",
         r"obstacles\[1\] \(cylinder\): center = \[1, 2, 3\] must be \[n, e\]"),
        ("{type: cylinder, center: [1, 2], radius: 2, z: [9, 0]}",
         r"obstacles\[1\] \(cylinder\): z = \[9, 0\] must be two depths z0 < z1"),
        ("{type: sphere, center: [1, 2, .nan], radius: 2}", r"obstacles\[1\] \(sphere\): center"),
        ("{type: sphere, center: [1, 2, 3]}", r"obstacles\[1\] \(sphere\): missing field 'radius'"),
        ("{type: sphere, center: [1, 2, 3], radius: 2, colour: red}",
         r"obstacles\[1\] \(sphere\): unknown field 'colour'"),
    ],
)  # fmt: skip
def test_bad_entries_are_refused_naming_the_file_the_entry_and_the_field(tmp_path, entry, message):
    path = tmp_path / "bad.yaml"
    first = "{type: sphere, center: [9, 9, 9], radius: 1}"
    path.write_text(f"waypoints: [[0, 0, 30], [9, 0, 30]]\nobstacles:\n  - {first}\n  - {entry}\n")
    with pytest.raises(SceneFileError, match=message) as info:
        make_scenario(path).make_core()
    text = str(info.value)
    assert text.startswith(str(path)) and "\n" not in text


def test_bad_seabed_and_an_obstacles_file_without_obstacles_are_refused(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("waypoints: [[0, 0, 30], [200, 0, 30]]\nseabed: -5\n")
    with pytest.raises(SceneFileError, match=rf"{path}: seabed = -5 must be a depth"):
        read_scene(path)
    empty = tmp_path / "none.yaml"
    empty.write_text("waypoints: [[0, 0, 30], [200, 0, 30]]\n")
    with pytest.raises(SceneFileError, match="no 'obstacles:' or 'seabed:' key"):
        add_obstacles(make_scenario("paper"), empty)
    assert read_scene(empty) is None  # as a path file it is fine


def test_simulate_with_obstacles_runs_into_a_sphere_ahead_and_says_so(tmp_path, capsys):
    """``simulate --scenario paper --obstacles FILE``: full thrust straight north from the
    paper's start into a sphere 60 m ahead; the run ends as a collision at the safety radius."""
    p0 = paper_path()[0]
    c = p0 + np.array([60.0, 0.0, 0.0])
    scene = tmp_path / "ahead.yaml"
    scene.write_text(f"obstacles:\n  - {{type: sphere, center: {c.tolist()}, radius: 5}}\n")
    out = tmp_path / "sim"
    rc = main(["simulate", "--scenario", "paper", "--action", "1,0,0", "--steps", "2000",
               "--obstacles", str(scene), "--out", str(out)])  # fmt: skip
    assert rc == 0
    assert "collision" in capsys.readouterr().out
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    pos = np.array([[float(r[k]) for k in ("x", "y", "z")] for r in rows])
    clear = np.linalg.norm(pos - c, axis=1) - 5.0
    assert clear[-1] < 1.0 <= clear[-2]  # the default safety radius, 1 m
