"""The MGAXOS Denavit-Hartenberg table: the one source of truth for the arm's geometry.

Everything geometric in this project (forward kinematics, Jacobians, the URDF, the ROS
parameter defaults) is derived from :func:`dh_table` and the constants below. Nothing else
may restate them.

Convention: modified (Craig) D-H, Table I of the paper,

    T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i),

with joint variables q_i = theta_i (no offsets). Units: metres and radians. Frame 0 is the
base frame fixed to the user's back: z0 up, -y0 forward, the arm is a right arm (x < 0).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

import numpy as np

N_JOINTS = 8

#: Fixed lengths of the MGA Exoskeleton, Section II [m].
L1 = 0.1736
L2 = 0.1612
#: Offset between the two wrist axes, Section II [m].
LW = 0.005

#: Home pose of Table I [rad]: the arm hangs straight down (a Type 1 singularity).
HOME_POSE = np.deg2rad([-30.0, 0.0, -105.0, -90.0, 0.0, 90.0, 90.0, 0.0])
#: Ready pose [rad]: home with the elbow flexed 60 deg and the upper arm rotated 30 deg, well
#: away from every singularity and joint limit; the default start of simulations and tests.
READY_POSE_DEG = (-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0)
READY_POSE = np.deg2rad(READY_POSE_DEG)

#: Anatomical joint names in joint order (joint i drives theta_i).
JOINT_NAMES: tuple[str, ...] = (
    "scapula_elevation",
    "shoulder_abduction",
    "shoulder_flexion",
    "shoulder_rotation",
    "elbow_flexion",
    "forearm_pronation",
    "wrist_flexion",
    "wrist_deviation",
)

#: Angle of the first shoulder axis from vertical, Section II [rad].
SHOULDER_AXIS_TILT = math.radians(30.0)


#: No passive link of an arm exoskeleton is longer than this [m]; longer values are refused
#: even with allow_out_of_range (they are typing errors, and would overflow the kinematics).
MAX_LINK_LENGTH = 1.0


class LinkLengthError(ValueError):
    """A passive link length is invalid (non-finite, non-positive or out of its range)."""


@dataclass(frozen=True)
class LengthRange:
    """Adjustment range of one passive prismatic link [m]."""

    low: float
    high: float

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high


#: Passive link ranges of Section II [m].
LENGTH_RANGES: dict[str, LengthRange] = {
    "scapula": LengthRange(0.136, 0.212),
    "upper_arm": LengthRange(0.304, 0.360),
    "forearm": LengthRange(0.237, 0.333),
    "hand": LengthRange(0.043, 0.097),
}


@dataclass(frozen=True)
class LinkLengths:
    """The four passive link lengths Ls, Lu, Lf, Lh [m].

    The defaults are the paper's simulation lengths (Section VII). Lu = 0.30 and Lf = 0.35 lie
    outside the stated adjustment ranges, so a model built from them must be created with
    ``allow_out_of_range=True`` (see :func:`validate_lengths`).
    """

    scapula: float = 0.20
    upper_arm: float = 0.30
    forearm: float = 0.35
    hand: float = 0.05

    @classmethod
    def paper_simulation(cls) -> LinkLengths:
        """Ls = 0.20, Lu = 0.30, Lf = 0.35, Lh = 0.05 m (Section VII)."""
        return cls()

    @classmethod
    def mid_range(cls) -> LinkLengths:
        """The middle of every adjustment range: a valid set for an average adult."""
        return cls(**{n: 0.5 * (r.low + r.high) for n, r in LENGTH_RANGES.items()})

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def validate_lengths(lengths: LinkLengths, allow_out_of_range: bool = False) -> list[str]:
    """Check passive lengths; return warnings for tolerated out-of-range values.

    Non-finite, non-positive or absurd (> MAX_LINK_LENGTH) lengths are always refused. A
    length outside its adjustment range is refused unless ``allow_out_of_range`` is set, in
    which case a warning naming it is returned instead.

    Raises:
        LinkLengthError: naming the offending length.
    """
    warnings: list[str] = []
    for name, rng in LENGTH_RANGES.items():
        value = getattr(lengths, name)
        try:
            value = float(value)
        except (TypeError, ValueError) as exc:
            raise LinkLengthError(f"link length '{name}' is not a number: {value!r}") from exc
        if not math.isfinite(value) or value <= 0.0 or value > MAX_LINK_LENGTH:
            raise LinkLengthError(
                f"link length '{name}' must be finite, > 0 and <= {MAX_LINK_LENGTH} m, "
                f"got {value}"
            )
        if not rng.contains(value):
            msg = (
                f"link length '{name}' = {value:.4f} m is outside its adjustment range "
                f"[{rng.low:.3f}, {rng.high:.3f}] m"
            )
            if not allow_out_of_range:
                raise LinkLengthError(msg + " (pass allow_out_of_range=True to accept it)")
            warnings.append(msg)
    return warnings


@dataclass(frozen=True)
class DHRow:
    """One row of the modified D-H table: alpha_{i-1} [rad], a_{i-1} [m], d_i [m]."""

    alpha: float
    a: float
    d: float


def scapula_offsets(scapula: float, l1: float = L1, l2: float = L2) -> tuple[float, float]:
    """Row 2 of Table I: (a_1, d_2) from Ls, with Lsg and beta of the table's footnote [m]."""
    lsg = math.hypot(scapula, l1 - l2)
    beta = math.acos(scapula / lsg)
    return -lsg * math.cos(SHOULDER_AXIS_TILT + beta), lsg * math.sin(SHOULDER_AXIS_TILT + beta)


def dh_table(
    lengths: LinkLengths, l1: float = L1, l2: float = L2, wrist_offset: float = LW
) -> tuple[DHRow, ...]:
    """Table I of the paper for the given passive lengths: 8 rows, joint 1 first."""
    a1, d2 = scapula_offsets(lengths.scapula, l1, l2)
    lu, lf = lengths.upper_arm, lengths.forearm
    deg = math.radians
    return (
        DHRow(deg(-90.0), 0.0, 0.0),
        DHRow(deg(90.0), a1, d2),
        DHRow(deg(-90.0), 0.0, 0.0),
        DHRow(deg(90.0), 0.0, lu / math.cos(deg(45.0))),
        DHRow(deg(-45.0), 0.0, -lu),
        DHRow(deg(90.0), 0.0, lf),
        DHRow(deg(90.0), 0.0, 0.0),
        DHRow(deg(90.0), wrist_offset, 0.0),
    )


def link_transform(row: DHRow, theta: float) -> np.ndarray:
    """T_{i-1,i} (4x4) of one modified D-H row at joint angle ``theta`` [rad]."""
    ca, sa = math.cos(row.alpha), math.sin(row.alpha)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, row.a],
            [st * ca, ct * ca, -sa, -sa * row.d],
            [st * sa, ct * sa, ca, ca * row.d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


# ============================================================================ force sensors
#: The three six-axis force/torque sensors of the MGA (paper, Section VIII), proximal first.
SENSOR_NAMES: tuple[str, ...] = ("upper_arm", "forearm", "handle")

#: D-H frame each sensor is fixed to: the upper-arm cuff rides link 4 (after humeral
#: rotation), the forearm cuff link 6 (after pronation, so that the wearer's pronation effort
#: reaches joint 6), the handle sensor link 8 (the handle).
SENSOR_FRAMES: dict[str, int] = {"upper_arm": 4, "forearm": 6, "handle": 8}

#: Link of each sensor in the generated URDF (urdf.py), fixed to its D-H link at the sensor
#: origin with the link's axes, and so the frame_id of its readings: one name everywhere.
SENSOR_LINKS: dict[str, str] = {
    "upper_arm": "mgaxos_upper_arm_sensor",
    "forearm": "mgaxos_forearm_sensor",
    "handle": "mgaxos_handle_sensor",
}

#: Largest force [N] and torque [N m] a sensor reading may report: beyond them a reading is
#: absurd (a broken cable, a wrong scale), not a person, and is refused. Six-axis sensors of
#: this size saturate at a few hundred newtons.
MAX_SENSOR_FORCE = 500.0
MAX_SENSOR_TORQUE = 50.0


class SensorPlacementError(ValueError):
    """A force sensor placement is invalid; the message names the field."""


@dataclass(frozen=True)
class SensorPlacement:
    """Where one force/torque sensor sits on its link.

    The sensor's origin is ``along`` of the way along its limb segment, from the proximal
    joint point to the distal one (upper arm: shoulder S to elbow E; forearm: E to wrist W;
    handle: o_8 to the handle point H), plus ``offset`` [m] in the link's D-H frame
    (SENSOR_FRAMES). Its axes are those of that frame, so a wrench it reports is in the link
    frame. A fraction rather than metres, so that a cuff stays on the limb when the passive
    lengths are adjusted to a wearer.

    Attributes:
        along: fraction of the segment length from its proximal point, in [0, 1].
        offset: (x, y, z) [m] in the link frame, each within +/- MAX_SENSOR_OFFSET.
    """

    along: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validated(self, name: str) -> SensorPlacement:
        """A copy with floats, or SensorPlacementError naming ``'<name>'.along`` / ``.offset``.

        Only real numbers count: a string ("0.5"), a boolean or None is a typing error in a
        configuration, not a placement, and is refused rather than converted.
        """
        along = _real(self.along, f"sensor '{name}'.along")
        if not (math.isfinite(along) and 0.0 <= along <= 1.0):
            raise SensorPlacementError(f"sensor '{name}'.along must be in [0, 1], got {along}")
        what = f"sensor '{name}'.offset"
        if isinstance(self.offset, (str, bytes)):
            raise SensorPlacementError(f"{what} must be 3 numbers (x, y, z) [m], "
                                       f"got {self.offset!r}")
        try:
            values = list(self.offset)
        except TypeError as exc:
            raise SensorPlacementError(f"{what} must be 3 numbers (x, y, z) [m], "
                                       f"got {self.offset!r}") from exc
        if len(values) != 3:
            raise SensorPlacementError(f"{what} must be 3 numbers (x, y, z) [m], "
                                       f"got {len(values)}: {self.offset!r}")
        offset = tuple(_real(v, f"{what}[{i}]") for i, v in enumerate(values))
        if not all(math.isfinite(v) and abs(v) <= MAX_SENSOR_OFFSET for v in offset):
            raise SensorPlacementError(
                f"{what} must be 3 finite values within +/-"
                f"{MAX_SENSOR_OFFSET} m, got {self.offset}")
        return SensorPlacement(along, offset)


def _real(value, what: str) -> float:
    """float(value) for a real number (not a bool, a string or None), else the error naming
    ``what``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise SensorPlacementError(f"{what} must be a number, got {value!r}")
    return float(value)


#: A sensor's origin lies at most this far off its limb segment [m].
MAX_SENSOR_OFFSET = 0.15

#: Default placements: the cuffs at the middle of the upper arm and 60 % down the forearm
#: (where an orthosis straps a limb: its muscle belly, clear of the joints), the handle
#: sensor at the handle point, so that the handle wrench is the wrench of tasks 2 and 3.
DEFAULT_SENSORS: dict[str, SensorPlacement] = {
    "upper_arm": SensorPlacement(0.5),
    "forearm": SensorPlacement(0.6),
    "handle": SensorPlacement(1.0),
}


def segment_points(name: str, rows: tuple[DHRow, ...], hand: float) -> tuple:
    """(proximal, distal) points [m] of sensor ``name``'s limb segment, in its link frame.

    From the D-H rows (modified convention, frame k's origin is o_k): the upper arm runs from
    S = o_3 = o_4 - d_4 z_4 to E = o_5; the forearm from E = o_6 - d_6 z_6 to W = o_6; the
    handle from o_8 to H = o_8 + Lh x_8.
    """
    zero = np.zeros(3)
    if name == "upper_arm":
        r5 = rows[4]
        elbow = np.array([r5.a, -math.sin(r5.alpha) * r5.d, math.cos(r5.alpha) * r5.d])
        return np.array([0.0, 0.0, -rows[3].d]), elbow
    if name == "forearm":
        return np.array([0.0, 0.0, -rows[5].d]), zero
    if name == "handle":
        return zero, np.array([hand, 0.0, 0.0])
    raise SensorPlacementError(f"unknown sensor '{name}' (known: {', '.join(SENSOR_NAMES)})")


def sensor_origins(
    placements: dict[str, SensorPlacement], rows: tuple[DHRow, ...], hand: float
) -> np.ndarray:
    """(3, 3) origin of each sensor (SENSOR_NAMES order) in its link frame [m].

    Raises:
        SensorPlacementError: for a missing, unknown or invalid placement.
    """
    unknown = set(placements) - set(SENSOR_NAMES)
    if unknown:
        raise SensorPlacementError(f"unknown sensors {sorted(unknown, key=repr)} "
                                   f"(known: {', '.join(SENSOR_NAMES)})")
    out = np.empty((len(SENSOR_NAMES), 3))
    for i, name in enumerate(SENSOR_NAMES):
        if name not in placements:
            raise SensorPlacementError(f"no placement for sensor '{name}'")
        if not isinstance(placements[name], SensorPlacement):
            raise SensorPlacementError(f"sensor '{name}': the placement must be a "
                                       f"SensorPlacement, got {placements[name]!r}")
        p = placements[name].validated(name)
        a, b = segment_points(name, rows, hand)
        out[i] = a + p.along * (b - a) + np.array(p.offset)
    return out
