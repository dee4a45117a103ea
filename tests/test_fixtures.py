"""Virtual fixtures (fixtures.py): geometry, the wall's barrier, and refusals of bad files."""

from __future__ import annotations

import numpy as np
import pytest

from mgaxos_kinematics.fixtures import (
    FixtureError,
    fixtures_from_dict,
    load_fixtures,
)

WALL = {"type": "wall", "point": [0.0, 0.0, 0.1], "normal": [0.0, 0.0, -2.0]}


def test_wall_barrier_never_lets_the_command_cross_and_pushes_out():
    fx = fixtures_from_dict([dict(WALL, approach_time=0.05)])
    dt = 0.01
    p = np.array([0.0, 0.0, 0.0])
    # pushed up at 1 m/s: the approach slows so that the plane is never crossed
    for _ in range(200):
        target, v, _ = fx.constrain(p, p.copy(), np.array([0.0, 0.0, 1.0]))
        p = p + v * dt
        assert p[2] < 0.1
    assert p[2] > 0.1 - 1e-6
    # inside it (a disturbance), the rate is pushed out and the target put back outside
    inside = np.array([0.0, 0.0, 0.11])
    target, v, blocked = fx.constrain(inside, inside.copy(), np.zeros(3))
    assert blocked and v[2] == pytest.approx(-0.01 / 0.05) and target[2] == pytest.approx(0.1)
    # moving away from it is never blocked
    _, v, blocked = fx.constrain(p, p.copy(), np.array([0.3, 0.0, -0.5]))
    assert not blocked and np.allclose(v, [0.3, 0.0, -0.5])
    # a lagging servo's coasting counts: 5 mm to go, 6 mm still carried
    _, v, blocked = fx.constrain(np.array([0.0, 0.0, 0.095]), np.zeros(3),
                                 np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.006]))
    assert blocked and v[2] < 0.0


def test_guidance_force_is_perpendicular_to_the_path_and_local():
    fx = fixtures_from_dict([{"type": "guidance", "points": [[0, 0, 0], [0, 0, 0.2],
                                                             [0.2, 0, 0.2]],
                              "stiffness": 100.0, "damping": 10.0, "reach": 0.05}])
    f = fx.guidance_force(np.array([0.01, 0.0, 0.1]), np.array([0.0, 0.0, 0.3]))
    assert np.allclose(f, [-1.0, 0.0, 0.0])  # spring back to the line, nothing along it
    f = fx.guidance_force(np.array([0.0, 0.0, 0.1]), np.array([0.2, 0.0, 0.0]))
    assert np.allclose(f, [-2.0, 0.0, 0.0])  # damping across the line
    f = fx.guidance_force(np.array([0.1, 0.0, 0.21]), np.zeros(3))
    assert np.allclose(f, [0.0, 0.0, -1.0])  # the second segment is the nearer one
    assert not fx.guidance_force(np.array([0.1, 0.0, 0.1]), np.zeros(3)).any()  # too far


def test_slow_zone_cap():
    fx = fixtures_from_dict({"fixtures": [
        {"type": "slow_zone", "center": [0, 0, 0], "radius": 0.1, "max_speed": 0.05},
        {"type": "slow_zone", "center": [0.05, 0, 0], "radius": 0.1, "max_speed": 0.02}]})
    assert fx.speed_cap(np.array([-0.08, 0.0, 0.0])) == 0.05
    assert fx.speed_cap(np.array([0.06, 0.0, 0.0])) == 0.02
    assert fx.speed_cap(np.array([0.5, 0.0, 0.0])) == np.inf
    assert fx.names == ("slow_zone0", "slow_zone1")


def test_load_fixtures_from_yaml(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text("fixtures:\n  - {type: wall, point: [0, -0.45, 0], normal: [0, 1, 0]}\n"
                    "  - {type: guidance, name: line, points: [[0, 0, 0], [0, 0, 0.1]]}\n")
    fx = load_fixtures(path)
    assert len(fx.walls) == 1 and len(fx.paths) == 1 and fx.names == ("wall0", "line")
    assert np.allclose(fx.walls[0].normal, [0.0, 1.0, 0.0])
    assert not fixtures_from_dict({"fixtures": None})


@pytest.mark.parametrize("data, message", [
    ([{"type": "door"}], r"fixtures\[0\]\.type"),
    ([WALL, {"type": "wall", "point": [0, 0, 0], "normal": [0, 0, 0]}],
     r"fixtures\[1\]\.normal"),
    ([{"type": "wall", "point": [0, "a", 0], "normal": [0, 0, 1]}], r"fixtures\[0\]\.point"),
    ([{"type": "wall", "point": [0, 0, 5], "normal": [0, 0, 1]}], "beyond"),
    ([{"type": "wall", "point": [0, 0, 0], "normal": "up"}], "normal"),
    ([dict(WALL, approach_time=-1)], "approach_time"),
    ([dict(WALL, colour="red")], "unknown keys"),
    ([{"type": "guidance", "points": [[0, 0, 0]]}], "at least 2"),
    ([{"type": "guidance", "points": [[0, 0, 0], [0, 0, 0]]}], "coincide"),
    ([{"type": "guidance", "points": [[0, 0, 0], [0, 0, float("nan")]]}],
     r"points\[1\]"),
    ([{"type": "guidance", "points": [[0, 0, 0], [0, 0, 1]], "stiffness": 1e9}],
     "stiffness"),
    ([{"type": "slow_zone", "center": [0, 0, 0], "radius": 0.1}], "max_speed"),
    ([{"type": "slow_zone", "center": [0, 0, 0], "radius": -1, "max_speed": 0.1}],
     "radius"),
    ("wall", "must be a list"),
    ({"walls": []}, "unknown keys"),
    ([3], "must be a mapping"),
])
def test_bad_fixtures_are_refused_naming_the_field(data, message):
    with pytest.raises(FixtureError, match=message):
        fixtures_from_dict(data)


def test_bad_fixture_files_name_the_file(tmp_path):
    with pytest.raises(FixtureError, match=r"missing\.yaml"):
        load_fixtures(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("fixtures: [\n")
    with pytest.raises(FixtureError, match="not valid YAML"):
        load_fixtures(bad)
    bad.write_text("fixtures:\n  - {type: wall, point: [0, 0], normal: [0, 0, 1]}\n")
    with pytest.raises(FixtureError, match=r"bad.yaml: fixtures\[0\]\.point"):
        load_fixtures(bad)
