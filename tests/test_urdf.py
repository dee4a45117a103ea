"""The generated URDF against the kinematic model: forward kinematics computed from the URDF
joints (origins and axes chained with numpy) equals the model's frames, and the force sensor
links the poses of sensors.sensor_kinematics."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import paper_model, random_configurations

from mgaxos_kinematics.dh import (
    DEFAULT_SENSORS,
    JOINT_NAMES,
    SENSOR_FRAMES,
    SENSOR_NAMES,
    LinkLengthError,
    LinkLengths,
    SensorPlacement,
    SensorPlacementError,
)
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.sensors import SENSOR_LINKS, sensor_kinematics
from mgaxos_kinematics.urdf import BASE_LINK, HANDLE_LINK, build_urdf, link_name, main

SRC = Path(__file__).resolve().parents[1] / "src" / "mgaxos_kinematics"


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF rpy: fixed-axis roll about X, then pitch about Y, then yaw about Z."""
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()])


def urdf_frames(urdf: str, q: dict[str, float]) -> dict[str, np.ndarray]:
    """World (root link) pose of every link, from the URDF's joints only."""
    root = ET.fromstring(urdf)
    joints = {}
    for j in root.findall("joint"):
        joints[j.find("child").get("link")] = j
    links = [link.get("name") for link in root.findall("link")]
    roots = [n for n in links if n not in joints]
    assert len(roots) == 1, f"one root link expected, got {roots}"
    poses = {roots[0]: np.eye(4)}

    def pose(name: str) -> np.ndarray:
        if name in poses:
            return poses[name]
        j = joints[name]
        origin = j.find("origin")
        T = np.eye(4)
        T[:3, :3] = _rpy(*_floats(origin.get("rpy") if origin is not None else None, "0 0 0"))
        T[:3, 3] = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        M = np.eye(4)
        if j.get("type") in ("revolute", "continuous"):
            axis = _floats(j.find("axis").get("xyz") if j.find("axis") is not None else None,
                           "1 0 0")
            M[:3, :3] = _axis_angle(axis, q[j.get("name")])
        elif j.get("type") != "fixed":
            raise AssertionError(f"unexpected joint type {j.get('type')}")
        poses[name] = pose(j.find("parent").get("link")) @ T @ M
        return poses[name]

    for n in links:
        pose(n)
    return poses


@pytest.fixture(scope="module")
def paper_urdf() -> str:
    return build_urdf(LinkLengths(), allow_out_of_range=True)


def test_structure(paper_urdf):
    root = ET.fromstring(paper_urdf)
    revolute = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == list(JOINT_NAMES)
    lim = JointLimits()
    for i, j in enumerate(revolute):
        limit = j.find("limit")
        assert float(limit.get("lower")) == pytest.approx(lim.lower[i])
        assert float(limit.get("upper")) == pytest.approx(lim.upper[i])
        assert float(limit.get("velocity")) == pytest.approx(lim.max_velocity[i])
    names = {link.get("name") for link in root.findall("link")}
    assert {BASE_LINK, HANDLE_LINK, *(link_name(i) for i in range(1, 9)),
            *SENSOR_LINKS.values()} == names


def test_sensor_links_hang_from_their_dh_links_on_fixed_joints(paper_urdf):
    assert set(SENSOR_LINKS) == set(SENSOR_NAMES)
    assert len(set(SENSOR_LINKS.values())) == len(SENSOR_NAMES)
    root = ET.fromstring(paper_urdf)
    origins = paper_model().sensor_origins
    for s, name in enumerate(SENSOR_NAMES):
        (joint,) = [j for j in root.findall("joint")
                    if j.find("child").get("link") == SENSOR_LINKS[name]]
        assert joint.get("type") == "fixed"
        assert joint.find("parent").get("link") == link_name(SENSOR_FRAMES[name])
        origin = joint.find("origin")
        np.testing.assert_allclose(_floats(origin.get("xyz"), ""), origins[s], atol=1e-12)
        assert not _floats(origin.get("rpy"), "0 0 0").any()


OFFSET_SENSORS = {
    "upper_arm": SensorPlacement(0.2, (0.05, -0.04, 0.03)),
    "forearm": SensorPlacement(0.9, (0.0, 0.06, -0.02)),
    "handle": SensorPlacement(0.5, (-0.01, 0.0, 0.04)),
}


@pytest.mark.parametrize("sensors", [None, OFFSET_SENSORS], ids=["default", "offset"])
@pytest.mark.parametrize("lengths", [LinkLengths(), LinkLengths.mid_range(),
                                     LinkLengths(0.14, 0.36, 0.24, 0.09)])
def test_urdf_sensor_links_are_the_models_sensor_frames(lengths, sensors, rng):
    """The sensor links' poses chained from the URDF equal sensor_kinematics' origins and
    axes (the frame a reading's wrench is expressed in)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's Lu, Lf are outside their ranges
        model = ExoskeletonModel(lengths, allow_out_of_range=True, sensors=sensors)
    urdf = build_urdf(lengths, allow_out_of_range=True, sensors=sensors)
    for q in random_configurations(model, rng, 10, margin_deg=0.0):
        sk = sensor_kinematics(model, q=q)
        frames = urdf_frames(urdf, dict(zip(JOINT_NAMES, q, strict=True)))
        for s, name in enumerate(SENSOR_NAMES):
            pose = frames[SENSOR_LINKS[name]]
            np.testing.assert_allclose(pose[:3, 3], sk.positions[s], atol=1e-10, err_msg=name)
            np.testing.assert_allclose(pose[:3, :3], sk.rotations[s], atol=1e-10,
                                       err_msg=name)


def test_sensor_placements_are_validated():
    with pytest.raises(SensorPlacementError, match=r"'forearm'\.along"):
        build_urdf(LinkLengths.mid_range(),
                   sensors={**DEFAULT_SENSORS, "forearm": SensorPlacement(1.5)})
    with pytest.raises(SensorPlacementError, match="handle"):
        build_urdf(LinkLengths.mid_range(),
                   sensors={n: DEFAULT_SENSORS[n] for n in ("upper_arm", "forearm")})


@pytest.mark.parametrize("lengths", [LinkLengths(), LinkLengths.mid_range(),
                                     LinkLengths(0.14, 0.36, 0.24, 0.09)])
def test_urdf_forward_kinematics_equals_the_model(lengths, rng):
    model = (paper_model() if lengths == LinkLengths()
             else ExoskeletonModel(lengths, compiled=False))
    urdf = build_urdf(lengths, allow_out_of_range=True)
    for q in random_configurations(model, rng, 25, margin_deg=0.0):
        fk = model.forward(q)
        frames = urdf_frames(urdf, dict(zip(JOINT_NAMES, q, strict=True)))
        for i in range(1, 9):
            np.testing.assert_allclose(frames[link_name(i)], fk.frames[i], atol=1e-10,
                                       err_msg=f"frame {i}")
        handle = frames[HANDLE_LINK]
        np.testing.assert_allclose(handle[:3, 3], fk.handle_position, atol=1e-10)
        np.testing.assert_allclose(handle[:3, :3], fk.handle_rotation, atol=1e-10)


def test_visual_segments_end_on_the_next_joint(paper_urdf, rng):
    """Each link's cylinder runs from its origin to the next joint's origin (RViz picture)."""
    root = ET.fromstring(paper_urdf)
    model = paper_model()
    q = random_configurations(model, rng, 1)[0]
    frames = urdf_frames(paper_urdf, dict(zip(JOINT_NAMES, q, strict=True)))
    for i in range(1, 8):
        link = root.find(f"link[@name='{link_name(i)}']")
        for vis in link.findall("visual"):
            cyl = vis.find("geometry/cylinder")
            if cyl is None:
                continue
            o = vis.find("origin")
            T = np.eye(4)
            T[:3, :3] = _rpy(*_floats(o.get("rpy"), "0 0 0"))
            T[:3, 3] = _floats(o.get("xyz"), "0 0 0")
            end = frames[link_name(i)] @ T @ np.r_[0.0, 0.0, 0.5 * float(cyl.get("length")), 1]
            np.testing.assert_allclose(end[:3], frames[link_name(i + 1)][:3, 3], atol=1e-9)


def test_lengths_are_validated():
    with pytest.raises(LinkLengthError, match="upper_arm"):
        build_urdf(LinkLengths())
    with pytest.raises(LinkLengthError):
        build_urdf(LinkLengths(hand=-0.05), allow_out_of_range=True)
    build_urdf(LinkLengths.mid_range())


def test_cli(capsys, tmp_path):
    assert main(["--lengths", "0.17", "0.33", "0.28", "0.07"]) == 0
    text = capsys.readouterr().out
    ET.fromstring(text.split("\n", 1)[1])
    assert "Lh=0.07" in text
    assert main(["--lengths", "0.2", "0.3", "0.35", "0.05"]) == 2
    assert "--allow-out-of-range" in capsys.readouterr().err
    out = tmp_path / "mgaxos.urdf"
    assert main(["--allow-out-of-range", "-o", str(out)]) == 0
    assert out.read_text().startswith("<?xml")


def test_python_dash_m(tmp_path):
    env_path = str(SRC)
    res = subprocess.run(
        [sys.executable, "-m", "mgaxos_kinematics.urdf", "--lengths", "0.17", "0.33", "0.28",
         "0.07"],
        capture_output=True, text=True, env={"PYTHONPATH": env_path}, check=False, timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert "<robot name=\"mgaxos\">" in res.stdout
