"""URDF of the MGA Exoskeleton generated from the one D-H source of truth (:mod:`.dh`).

Nothing geometric is typed in here: the joint origins come from :func:`~.dh.dh_table` for the
given passive lengths, the limits from :class:`~.limits.JointLimits`, the joint names from
:data:`~.dh.JOINT_NAMES`. ``robot_state_publisher`` turns ``/joint_states`` into TF with it,
so RViz shows the arm.

Chain (modified D-H, T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i)):
RotZ(theta) and TransZ(d) commute, so T_{i-1,i} = [RotX(alpha) TransX(a) TransZ(d)] RotZ(theta):
revolute joint i has the fixed origin RotX(alpha_{i-1}) TransX(a_{i-1}) TransZ(d_i), i.e.
``xyz = (a, -sin(alpha) d, cos(alpha) d)``, ``rpy = (alpha, 0, 0)``, and turns about its z
axis. Link ``mgaxos_link<i>`` is then exactly D-H frame i, ``mgaxos_base`` is frame 0, and a
fixed joint puts ``mgaxos_handle`` at Lh along x8 (the handle point p_h, orientation R_08).
Each force/torque sensor is a link too (``dh.SENSOR_LINKS``: ``mgaxos_upper_arm_sensor``,
``mgaxos_forearm_sensor``, ``mgaxos_handle_sensor``), on a fixed joint ``<sensor>_sensor_mount``
from its D-H link (``dh.SENSOR_FRAMES``) at the sensor origin of the given placements, rpy 0:
the sensor's axes are its link's, as its readings are. Units: metres, radians.

Command line (prints the URDF on stdout; ``mgaxos-urdf`` is the same)::

    python3 -m mgaxos_kinematics.urdf        # the paper's lengths, with an out-of-range warning
    python3 -m mgaxos_kinematics.urdf --lengths 0.20 0.30 0.35 0.05 --allow-out-of-range
    python3 -m mgaxos_kinematics.urdf --lengths 0.17 0.33 0.28 0.07
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np

from .dh import (
    DEFAULT_SENSORS,
    JOINT_NAMES,
    L1,
    L2,
    LENGTH_RANGES,
    LW,
    SENSOR_FRAMES,
    SENSOR_LINKS,
    SENSOR_NAMES,
    LinkLengthError,
    LinkLengths,
    SensorPlacement,
    dh_table,
    sensor_origins,
    validate_lengths,
)
from .limits import JointLimits

__all__ = ["BASE_LINK", "HANDLE_LINK", "SENSOR_LINKS", "build_urdf", "link_name", "main"]

#: Root link: D-H frame 0, the frame of every task command.
BASE_LINK = "mgaxos_base"
#: Handle link: at Lh along x8 from the origin of frame 8, axes of frame 8.
HANDLE_LINK = "mgaxos_handle"

_RADIUS = 0.015  # visual radius of the link cylinders [m]


def link_name(i: int) -> str:
    """Name of the link carrying D-H frame ``i`` (0 = base)."""
    return BASE_LINK if i == 0 else f"mgaxos_link{i}"


def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" if abs(float(v)) > 1e-15 else "0" for v in values)


def _segment_visual(parent: ET.Element, vector: np.ndarray, colour: str) -> None:
    """A cylinder from the link origin to ``vector`` (link frame) for RViz."""
    length = float(np.linalg.norm(vector))
    if length < 1e-6:
        return
    u = vector / length
    # rotate z onto u: pitch about y then yaw about z (URDF rpy = fixed X, Y, Z)
    pitch = math.acos(max(-1.0, min(1.0, float(u[2]))))
    yaw = math.atan2(float(u[1]), float(u[0]))
    vis = ET.SubElement(parent, "visual")
    ET.SubElement(vis, "origin", xyz=_fmt(0.5 * vector), rpy=_fmt((0.0, pitch, yaw)))
    geo = ET.SubElement(vis, "geometry")
    ET.SubElement(geo, "cylinder", radius=f"{_RADIUS:g}", length=f"{length:.12g}")
    ET.SubElement(vis, "material", name=colour)


def _joint_visual(parent: ET.Element) -> None:
    vis = ET.SubElement(parent, "visual")
    ET.SubElement(vis, "origin", xyz="0 0 0", rpy="0 0 0")
    geo = ET.SubElement(vis, "geometry")
    ET.SubElement(geo, "sphere", radius=f"{1.4 * _RADIUS:g}")
    ET.SubElement(vis, "material", name="joint")


def build_urdf(
    lengths: LinkLengths | None = None,
    *,
    allow_out_of_range: bool = False,
    limits: JointLimits | None = None,
    name: str = "mgaxos",
    l1: float = L1,
    l2: float = L2,
    wrist_offset: float = LW,
    sensors: dict[str, SensorPlacement] | None = None,
) -> str:
    """The URDF (XML text) of the exoskeleton for the passive ``lengths`` [m].

    Args:
        lengths: Ls, Lu, Lf, Lh; the paper's simulation set if None.
        allow_out_of_range: accept lengths outside their adjustment ranges.
        limits: joint limits written into the revolute joints (default JointLimits()).
        name: robot name.
        sensors: force/torque sensor placements by name (default dh.DEFAULT_SENSORS), as
            given to ExoskeletonModel: each becomes the link SENSOR_LINKS[name].

    Raises:
        LinkLengthError: for invalid lengths (as the model would).
        SensorPlacementError: for a missing, unknown or invalid placement (as the model).
    """
    lengths = LinkLengths() if lengths is None else lengths
    validate_lengths(lengths, allow_out_of_range)
    limits = JointLimits() if limits is None else limits
    rows = dh_table(lengths, l1, l2, wrist_offset)
    origins = sensor_origins(DEFAULT_SENSORS if sensors is None else sensors, rows,
                             lengths.hand)

    robot = ET.Element("robot", name=name)
    robot.append(ET.Comment(
        " Generated by mgaxos_kinematics.urdf from the modified D-H table (dh.py) for "
        f"Ls={lengths.scapula} Lu={lengths.upper_arm} Lf={lengths.forearm} "
        f"Lh={lengths.hand} m. Do not edit. "
    ))
    for mat, rgba in (("link", "0.55 0.6 0.7 1"), ("joint", "0.9 0.45 0.1 1"),
                      ("handle", "0.2 0.7 0.3 1"), ("sensor", "0.85 0.2 0.2 1")):
        m = ET.SubElement(robot, "material", name=mat)
        ET.SubElement(m, "color", rgba=rgba)

    # Origin of frame i+1 in frame i, independent of theta_{i+1}: (a_i, -s d, c d).
    def offset(row) -> np.ndarray:
        return np.array([row.a, -math.sin(row.alpha) * row.d, math.cos(row.alpha) * row.d])

    links = [ET.SubElement(robot, "link", name=link_name(0))]
    _segment_visual(links[0], offset(rows[0]), "link")
    for i, row in enumerate(rows, start=1):
        link = ET.SubElement(robot, "link", name=link_name(i))
        _joint_visual(link)
        if i < len(rows):
            _segment_visual(link, offset(rows[i]), "link")
        else:
            _segment_visual(link, np.array([lengths.hand, 0.0, 0.0]), "handle")
        links.append(link)
        joint = ET.SubElement(robot, "joint", name=JOINT_NAMES[i - 1], type="revolute")
        ET.SubElement(joint, "parent", link=link_name(i - 1))
        ET.SubElement(joint, "child", link=link_name(i))
        ET.SubElement(joint, "origin", xyz=_fmt(offset(row)), rpy=_fmt((row.alpha, 0.0, 0.0)))
        ET.SubElement(joint, "axis", xyz="0 0 1")
        # effort is required by the URDF schema; torques are not modelled here
        ET.SubElement(
            joint, "limit",
            lower=f"{limits.lower[i - 1]:.12g}", upper=f"{limits.upper[i - 1]:.12g}",
            velocity=f"{limits.max_velocity[i - 1]:.12g}", effort="0",
        )
    handle = ET.SubElement(robot, "link", name=HANDLE_LINK)
    vis = ET.SubElement(handle, "visual")
    geo = ET.SubElement(vis, "geometry")
    ET.SubElement(geo, "box", size="0.03 0.03 0.03")
    ET.SubElement(vis, "material", name="handle")
    fixed = ET.SubElement(robot, "joint", name="handle_mount", type="fixed")
    ET.SubElement(fixed, "parent", link=link_name(len(rows)))
    ET.SubElement(fixed, "child", link=HANDLE_LINK)
    ET.SubElement(fixed, "origin", xyz=_fmt((lengths.hand, 0.0, 0.0)), rpy="0 0 0")
    for sensor, origin in zip(SENSOR_NAMES, origins, strict=True):
        link = ET.SubElement(robot, "link", name=SENSOR_LINKS[sensor])
        vis = ET.SubElement(link, "visual")
        geo = ET.SubElement(vis, "geometry")
        ET.SubElement(geo, "box", size="0.02 0.02 0.01")
        ET.SubElement(vis, "material", name="sensor")
        mount = ET.SubElement(robot, "joint", name=f"{sensor}_sensor_mount", type="fixed")
        ET.SubElement(mount, "parent", link=link_name(SENSOR_FRAMES[sensor]))
        ET.SubElement(mount, "child", link=SENSOR_LINKS[sensor])
        ET.SubElement(mount, "origin", xyz=_fmt(origin), rpy="0 0 0")

    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    """``mgaxos-urdf`` (or ``python3 -m mgaxos_kinematics.urdf``): print the URDF.

    Without ``--lengths`` it uses the paper's simulation lengths, two of which are outside
    the adjustment ranges: accepted, with a warning on stderr. Lengths given on the command
    line outside their ranges need ``--allow-out-of-range``. Exit status 0, or 2 with a
    one-line error.
    """
    defaults = LinkLengths()
    ranges = ", ".join(f"{n} {r.low}-{r.high}" for n, r in LENGTH_RANGES.items())
    parser = argparse.ArgumentParser(
        prog="mgaxos-urdf",
        description="Print the MGA Exoskeleton URDF generated from the D-H table "
                    "(also: python3 -m mgaxos_kinematics.urdf).",
    )
    parser.add_argument(
        "--lengths", nargs=4, type=float, metavar=("LS", "LU", "LF", "LH"), default=None,
        help="passive lengths scapula, upper arm, forearm, hand [m] (default: the paper's "
             f"simulation set {defaults.scapula} {defaults.upper_arm} {defaults.forearm} "
             f"{defaults.hand}, accepted with a warning although Lu and Lf are outside their "
             f"ranges; ranges: {ranges})",
    )
    parser.add_argument("--allow-out-of-range", action="store_true",
                        help="accept --lengths outside their adjustment ranges (with a warning)")
    parser.add_argument("--name", default="mgaxos", help="robot name (default: mgaxos)")
    parser.add_argument("-o", "--output", help="write to this file instead of stdout")
    args = parser.parse_args(argv)
    if args.lengths is None:
        lengths, allow = defaults, True
        why = "the default lengths are the paper's simulation set; give --lengths for an arm"
    else:
        lengths, allow = LinkLengths(*args.lengths), args.allow_out_of_range
        why = "accepted with --allow-out-of-range"
    try:
        for warning in validate_lengths(lengths, allow):
            print(f"mgaxos-urdf: warning: {warning} ({why})", file=sys.stderr)
        text = build_urdf(lengths, allow_out_of_range=allow, name=args.name)
    except LinkLengthError as exc:
        print(f"mgaxos-urdf: error: {exc}; on the command line: --allow-out-of-range",
              file=sys.stderr)
        return 2
    if args.output:
        try:
            with open(args.output, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as exc:
            print(f"mgaxos-urdf: error: -o {args.output}: {exc.strerror or exc}",
                  file=sys.stderr)
            return 2
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
