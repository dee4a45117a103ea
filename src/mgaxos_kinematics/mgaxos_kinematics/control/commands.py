"""What the TPIK node lets in and out: task commands, joint states, velocity vectors.

Everything here is pure Python (no rclpy) and unit-tested in tests/test_control.py:

* :func:`command_to_targets`: validation and conversion of a duck-typed
  ``mgaxos_msgs/msg/TaskCommand``-like object into :class:`~mgaxos_kinematics.tasks.TaskTargets`;
  a malformed command raises :class:`CommandRejected` naming the offending field. The other
  command senders (trajectory generator, teleop, console) check their own commands with it
  before they publish them.
* Time across two computers (the command stamps come from the command computer's clock):
  *ordering* is judged by the sender's stamps (a stamp older than the last accepted one is
  rejected) and the *skew* between the two clocks by ``stamp_skew_tolerance``: a stamped
  command whose stamp differs from this node's clock by more than it, either way, is refused
  (:class:`ClockSkew`, reason ``clock skew: ...``); docs/two_machines.md.
* :func:`joint_state_to_configuration`: a ``sensor_msgs/JointState``-like (names, positions)
  into the 8 joint angles in :data:`~mgaxos_kinematics.dh.JOINT_NAMES` order.
* :func:`safe_velocities`: the last safety check of every velocity vector before it is
  published.

Units: SI (m, rad, s) unless a name says otherwise; vectors in the base frame 0
(``mgaxos_base``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import so3
from ..dh import JOINT_NAMES, N_JOINTS
from ..limits import JointLimits
from ..tasks import TaskTargets

__all__ = [
    "BASE_FRAME_ID",
    "MAX_ANGULAR_RATE",
    "MAX_LINEAR_RATE",
    "MAX_STAMP_LEAD",
    "MAX_TARGET_DISTANCE",
    "STATUS_TASK_NAMES",
    "ClockSkew",
    "CommandRejected",
    "ValidatedCommand",
    "command_to_targets",
    "joint_state_to_configuration",
    "safe_velocities",
    "skew_text",
    "stamp_to_seconds",
]

#: Frame every task command must be expressed in (TaskCommand.BASE_FRAME_ID).
BASE_FRAME_ID = "mgaxos_base"

#: Task names as published in TpikStatus.task_names (the TaskCommand field names), by the
#: library's task name (TASK_NAMES).
STATUS_TASK_NAMES: dict[str, str] = {
    "scapula": "scapula",
    "position": "handle_position",
    "rotation": "handle_rotation",
    "sew": "sew",
}

#: Sanity bounds of a task command (far beyond anything the arm can do; a command past them
#: is a malformed one, not a request to saturate).
MAX_TARGET_DISTANCE = 2.0  # m, |p_h| from the base origin (the arm reaches < 1 m)
MAX_LINEAR_RATE = 1.0  # m/s
MAX_ANGULAR_RATE = 2.0 * math.pi  # rad/s, handle, scapula and SEW rates

#: Default of ``stamp_skew_tolerance``: the largest difference between a command's stamp and
#: this node's clock [s], either way. A command stamped in the future would become the
#: ordering reference and every later (correct) command would be rejected as out of order
#: until the clock caught up; one stamped far in the past is either from a clock that is off
#: or a command that was held up that long. The clocks of a two-machine split must agree to
#: better than this (NTP / chrony).
MAX_STAMP_LEAD = 1.0

#: Relative slack of the last check of a velocity against its limit (rounding of the scaling).
_VELOCITY_CHECK_SLACK = 1e-9

# ============================================================================ commands
class CommandRejected(ValueError):
    """A task command is malformed; ``field`` names the offending message field."""

    def __init__(self, field_name: str, reason: str) -> None:
        super().__init__(f"{field_name}: {reason}")
        self.field = field_name
        self.reason = reason


class ClockSkew(CommandRejected):
    """A command's stamp is further from this node's clock than the skew tolerance.

    ``offset``: stamp minus this node's clock [s] (> 0: the sender's clock is ahead);
    ``reason`` starts with ``clock skew:``.
    """

    def __init__(self, offset: float, tolerance: float) -> None:
        if offset > 0.0:
            text = f"{offset:.3f} s ahead of this node's clock"
        else:
            text = (f"{-offset:.3f} s behind this node's clock (or the command was held up "
                    "that long)")
        super().__init__("header.stamp", f"clock skew: command stamps {text} (tolerance "
                         f"{tolerance:g} s)")
        self.offset = offset
        self.tolerance = tolerance


def skew_text(offset: float, tolerance: float) -> str:
    """``clock skew: command stamps 0.600 s ahead of this node's clock (tolerance 1 s)``."""
    side = "ahead of" if offset >= 0.0 else "behind"
    return (f"clock skew: command stamps {abs(offset):.3f} s {side} this node's clock "
            f"(tolerance {tolerance:g} s)")


@dataclass(frozen=True)
class ValidatedCommand:
    """A task command that passed validation.

    Attributes:
        targets: the absolute targets and feed-forward rates (inactive tasks are None).
        stamp: header stamp [s] on the sender's clock (0.0 for an unstamped command).
        active: which tasks it commands, by library task name.
    """

    targets: TaskTargets
    stamp: float
    active: dict[str, bool]

    @property
    def is_hold(self) -> bool:
        """True if no task is active (the message's HOLD: zero joint velocity)."""
        return not any(self.active.values())


def _get(obj, path: str):
    cur = obj
    for part in path.split("."):
        try:
            cur = getattr(cur, part)
        except AttributeError:
            raise CommandRejected(path, "missing field") from None
    return cur


def _finite(obj, path: str) -> float:
    value = _get(obj, path)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise CommandRejected(path, f"expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise CommandRejected(path, f"not finite ({x})")
    return x


def _vec(obj, path: str, keys: str = "xyz") -> np.ndarray:
    return np.array([_finite(obj, f"{path}.{k}") for k in keys])


def _flag(obj, path: str) -> bool:
    value = _get(obj, path)
    if not isinstance(value, (bool, np.bool_)):
        raise CommandRejected(path, f"expected a bool, got {value!r}")
    return bool(value)


def stamp_to_seconds(stamp) -> float:
    """``builtin_interfaces/Time``-like (sec, nanosec) to seconds; raises CommandRejected."""
    sec, nsec = _get(stamp, "sec"), _get(stamp, "nanosec")
    if isinstance(sec, bool) or isinstance(nsec, bool):
        raise CommandRejected("header.stamp", "sec and nanosec must be integers")
    try:
        sec_i, nsec_i = int(sec), int(nsec)
    except (TypeError, ValueError, OverflowError):
        raise CommandRejected("header.stamp", f"bad stamp ({sec!r}, {nsec!r})") from None
    if sec_i != sec or nsec_i != nsec or not 0 <= nsec_i < 1_000_000_000:
        raise CommandRejected("header.stamp", f"bad stamp ({sec!r}, {nsec!r})")
    return sec_i + 1e-9 * nsec_i


def command_to_targets(
    msg,
    limits: JointLimits,
    *,
    frame_id: str = BASE_FRAME_ID,
    previous_stamp: float | None = None,
    stamp_now: float | None = None,
    stamp_skew_tolerance: float = MAX_STAMP_LEAD,
    quaternion_tolerance: float = so3.QUATERNION_TOLERANCE,
) -> ValidatedCommand:
    """Validate a TaskCommand-like object and convert it into task targets.

    Checks, in this order (the first failure is raised):

    1. ``header.frame_id`` equals ``frame_id`` (targets are absolute in the base frame);
    2. ``header.stamp`` is a valid, non-negative time; if ``stamp_now`` (the receiver's clock,
       same time base) is given, within ``stamp_skew_tolerance`` of it either way (else
       :class:`ClockSkew`, whose reason starts with ``clock skew:``); not older than
       ``previous_stamp`` (the stamp of the last accepted command). Equal stamps are
       accepted, and a zero stamp means "unstamped" and skips these checks (e.g. ``ros2 topic
       pub`` without a stamp);
    3. the ``*_active`` flags are bools;
    4. every numeric field is finite, active or not (a NaN anywhere means a broken sender);
    5. for the active tasks: scapula elevation within the joint-1 hard stops of ``limits``;
       handle position within ``MAX_TARGET_DISTANCE`` of the base origin; handle orientation a
       unit quaternion within ``quaternion_tolerance`` (it is then normalised); rates within
       ``MAX_LINEAR_RATE`` / ``MAX_ANGULAR_RATE``.

    Inactive tasks give None targets (their values and rates are ignored).

    Raises:
        CommandRejected: naming the field, e.g. ``handle_orientation: quaternion norm 0.5 ...``.
    """
    got = _get(msg, "header.frame_id")
    if got != frame_id:
        raise CommandRejected("header.frame_id", f"expected {frame_id!r}, got {got!r}")
    stamp = stamp_to_seconds(_get(msg, "header.stamp"))
    if stamp < 0.0:
        raise CommandRejected("header.stamp", f"negative stamp ({stamp:.9f} s)")
    if stamp > 0.0 and stamp_now is not None and abs(stamp - stamp_now) > stamp_skew_tolerance:
        raise ClockSkew(stamp - stamp_now, stamp_skew_tolerance)
    if stamp > 0.0 and previous_stamp is not None and stamp < previous_stamp:
        raise CommandRejected(
            "header.stamp",
            f"older than the previous command ({stamp:.9f} s < {previous_stamp:.9f} s)",
        )
    active = {
        "scapula": _flag(msg, "scapula_active"),
        "position": _flag(msg, "handle_position_active"),
        "rotation": _flag(msg, "handle_rotation_active"),
        "sew": _flag(msg, "sew_active"),
    }
    xi = _finite(msg, "scapula_elevation")
    p = _vec(msg, "handle_position")
    quat = _vec(msg, "handle_orientation", "xyzw")
    phi = _finite(msg, "sew_angle")
    xi_rate = _finite(msg, "scapula_rate")
    v = _vec(msg, "handle_linear_velocity")
    w = _vec(msg, "handle_angular_velocity")
    phi_rate = _finite(msg, "sew_rate")

    targets = TaskTargets()
    if active["scapula"]:
        lo, hi = float(limits.lower[0]), float(limits.upper[0])
        if not lo <= xi <= hi:
            raise CommandRejected(
                "scapula_elevation",
                f"{xi:.4f} rad outside the joint-1 limits [{lo:.4f}, {hi:.4f}] rad",
            )
        _rate_ok(xi_rate, MAX_ANGULAR_RATE, "scapula_rate", "rad/s")
        targets.scapula, targets.scapula_rate = xi, xi_rate
    if active["position"]:
        dist = float(np.linalg.norm(p))
        if dist > MAX_TARGET_DISTANCE:
            raise CommandRejected(
                "handle_position",
                f"{dist:.3f} m from the base origin, more than {MAX_TARGET_DISTANCE} m",
            )
        _rate_ok(float(np.linalg.norm(v)), MAX_LINEAR_RATE, "handle_linear_velocity", "m/s")
        targets.handle_position, targets.handle_linear_velocity = p, v
    if active["rotation"]:
        try:
            R = so3.quaternion_to_matrix(quat, tol=quaternion_tolerance)
        except ValueError as exc:
            raise CommandRejected("handle_orientation", str(exc)) from None
        _rate_ok(float(np.linalg.norm(w)), MAX_ANGULAR_RATE, "handle_angular_velocity", "rad/s")
        targets.handle_rotation, targets.handle_angular_velocity = R, w
    if active["sew"]:
        _rate_ok(phi_rate, MAX_ANGULAR_RATE, "sew_rate", "rad/s")
        targets.sew_angle, targets.sew_rate = so3.wrap_angle(phi), phi_rate
    return ValidatedCommand(targets=targets, stamp=stamp, active=active)


def _rate_ok(value: float, bound: float, name: str, unit: str) -> None:
    if abs(value) > bound:
        raise CommandRejected(name, f"|{name}| = {abs(value):.4g} {unit} exceeds {bound:.4g}")


# ============================================================================ joint states
def joint_state_to_configuration(
    names: Sequence[str], positions: Sequence[float], joint_names: Sequence[str] = JOINT_NAMES
) -> np.ndarray:
    """Joint angles [rad] in ``joint_names`` order from a JointState's names and positions.

    Extra joints are ignored (another device may share /joint_states).

    Raises:
        ValueError: names and positions of different lengths, a joint missing or listed twice,
            or a non-finite position (the message names the joint).
    """
    names = list(names)
    positions = list(positions)
    if len(names) != len(positions):
        raise ValueError(f"{len(names)} joint names but {len(positions)} positions")
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in index:
            raise ValueError(f"joint {n!r} listed twice")
        index[n] = i
    q = np.empty(len(joint_names))
    for k, n in enumerate(joint_names):
        if n not in index:
            raise ValueError(f"joint {n!r} missing from the joint state")
        x = float(positions[index[n]])
        if not math.isfinite(x):
            raise ValueError(f"joint {n!r} position is not finite ({x})")
        q[k] = x
    return q


# ============================================================================ safety
def safe_velocities(velocities, max_velocity) -> tuple[np.ndarray, str | None]:
    """The last check before a velocity vector is published.

    Returns ``(velocities, None)`` if they are 8 finite numbers within ``max_velocity``
    [rad/s] (with a 1e-9 relative slack for rounding), else ``(zeros, reason)``.
    """
    vmax = np.asarray(max_velocity, dtype=float)
    try:
        v = np.array(velocities, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return np.zeros(N_JOINTS), "joint velocities are not numbers"
    if v.shape != (N_JOINTS,):
        return np.zeros(N_JOINTS), f"joint velocity vector has {v.size} entries, not {N_JOINTS}"
    if not np.isfinite(v).all():
        return np.zeros(N_JOINTS), "non-finite joint velocity"
    over = np.abs(v) > vmax * (1.0 + _VELOCITY_CHECK_SLACK)
    if over.any():
        bad = [JOINT_NAMES[i] for i in np.flatnonzero(over)]
        return np.zeros(N_JOINTS), f"joint velocity over its limit on {bad}"
    return v, None
