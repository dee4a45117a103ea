"""Pure-Python logic of the MGAXOS ROS 2 nodes (no rclpy): the TPIK node's brain.

``tpik_node`` is a thin rclpy adapter over :class:`TpikCore`; everything that decides what a
joint is told to do lives here and is unit-tested without ROS (tests/test_node_logic.py):

* :func:`command_to_targets`: validation and conversion of a duck-typed
  ``mgaxos_msgs/msg/TaskCommand``-like object into :class:`~mgaxos_kinematics.tasks.TaskTargets`;
  a malformed command raises :class:`CommandRejected` naming the offending field.
* :func:`joint_state_to_configuration`: a ``sensor_msgs/JointState``-like (names, positions) into
  the 8 joint angles in :data:`~mgaxos_kinematics.dh.JOINT_NAMES` order.
* :class:`TpikCore`: the freshness gate (no command yet / command older than
  ``command_timeout`` / joint states older than ``joint_state_timeout`` -> hold, i.e. zero
  velocity), the stop latch, the solver call and the last safety check of every velocity
  vector before it is published (:func:`safe_velocities`).
* Time across two computers (the command stamps come from the command computer's clock):
  *staleness* is judged by receive time on this node's monotonic clock (``command_timeout``),
  *ordering* by the sender's stamps (a stamp older than the last accepted one is rejected),
  and the *skew* between the two clocks by ``stamp_skew_tolerance``: a stamped command whose
  stamp differs from this node's clock by more than it, either way, is refused
  (:class:`ClockSkew`) and the node holds with a status message that starts with ``clock
  skew:``; from half of it a command is tracked and the status message says ``clock skew:``
  too. Never a silent freeze: while commands are being refused, the hold's status message
  says why (docs/two_machines.md).
* :class:`LogThrottle`: rate-limited logging with a count of what was suppressed.
* Parameters: :class:`ParamSpec` (name, default, description, range, unit) for every node
  parameter, :func:`tpik_param_specs` (defaults taken from ``dh.py``, ``limits.py`` and
  :class:`~mgaxos_kinematics.tpik.TpikConfig`, never restated), and
  :func:`build_tpik_settings`, which validates a WHOLE parameter set and builds the new
  :class:`TpikSettings` (config, limits, model, solver) or raises :class:`ParameterError`; the
  node swaps settings in one assignment, so a change applies all-or-nothing.

Units: SI (m, rad, s) unless a name says otherwise; vectors in the base frame 0
(``mgaxos_base``). Times passed to :class:`TpikCore` are from a monotonic clock [s].
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import so3
from .dh import JOINT_NAMES, LENGTH_RANGES, N_JOINTS, READY_POSE, LinkLengthError, LinkLengths
from .limits import JointLimits
from .model import SEW_REFERENCE, ExoskeletonModel
from .tasks import TASK_NAMES, TaskTargets
from .tpik import TpikConfig, TpikResult, TpikSolver

__all__ = [
    "BASE_FRAME_ID",
    "STATUS_TASK_NAMES",
    "ClockSkew",
    "CommandRejected",
    "LogThrottle",
    "ParamSpec",
    "ParameterError",
    "TickOutput",
    "TpikCore",
    "TpikSettings",
    "ValidatedCommand",
    "build_tpik_settings",
    "command_to_targets",
    "joint_state_to_configuration",
    "merge_parameters",
    "safe_velocities",
    "status_fields",
    "tpik_param_specs",
]

#: Frame every task command must be expressed in (TaskCommand.BASE_FRAME_ID).
BASE_FRAME_ID = "mgaxos_base"

# Node states, mirroring the constants of mgaxos_msgs/msg/TpikStatus.msg (a ROS test checks
# that they agree).
STATE_HOLD_NO_COMMAND = 0
STATE_HOLD_STALE_COMMAND = 1
STATE_HOLD_STALE_JOINT_STATES = 2
STATE_TRACKING = 3
STATE_STOPPED = 4
STATE_ERROR = 5
STATE_NAMES = {
    STATE_HOLD_NO_COMMAND: "HOLD_NO_COMMAND",
    STATE_HOLD_STALE_COMMAND: "HOLD_STALE_COMMAND",
    STATE_HOLD_STALE_JOINT_STATES: "HOLD_STALE_JOINT_STATES",
    STATE_TRACKING: "TRACKING",
    STATE_STOPPED: "STOPPED",
    STATE_ERROR: "ERROR",
}

#: Task names as published in TpikStatus.task_names (the TaskCommand field names), by the
#: library's task name (TASK_NAMES).
STATUS_TASK_NAMES: dict[str, str] = {
    "scapula": "scapula",
    "position": "handle_position",
    "rotation": "handle_rotation",
    "sew": "sew",
}
_TASK_ALIASES = {**{n: n for n in TASK_NAMES}, **{v: k for k, v in STATUS_TASK_NAMES.items()}}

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
#: Fraction of ``stamp_skew_tolerance`` from which a tracked command's skew is named in the
#: status message (a warning: the clocks are drifting apart).
SKEW_WARNING_FRACTION = 0.5

#: Upper bound a joint velocity limit parameter may be set to [rad/s] (a person is inside).
MAX_JOINT_SPEED_CAP = 3.0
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


# ============================================================================ logging
class LogThrottle:
    """At most one message per ``period`` [s] per key; counts what it suppressed.

    ``check(key, now)`` returns None when the message must be suppressed, else the number of
    messages suppressed for that key since the last one let through (to append to it).
    """

    def __init__(self, period: float = 1.0) -> None:
        if not (math.isfinite(period) and period >= 0.0):
            raise ValueError(f"period must be finite and >= 0 s, got {period}")
        self.period = float(period)
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def check(self, key: str, now: float) -> int | None:
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        self._last[key] = now
        return self._suppressed.pop(key, 0)


class CallbackLoad:
    """Callbacks run and time spent per input, for the line a node logs on exit.

    ``add(key, count, seconds)`` after each callback (``count`` messages handled in
    ``seconds`` [s]); :meth:`summary` gives one line, e.g. ``callback load over 30.0 s:
    task_command 3012 x, 41 us each, 0.4 %; timer 3000 x, 310 us each, 3.1 %``.

    Args:
        clock: a monotonic clock [s] (``time.monotonic`` in the nodes).
    """

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._start = clock()
        self._load: dict[str, list[float]] = {}

    def add(self, key: str, count: int, seconds: float) -> None:
        entry = self._load.setdefault(key, [0, 0.0])
        entry[0] += count
        entry[1] += seconds

    def totals(self) -> dict[str, tuple[int, float]]:
        """key -> (count, seconds) so far."""
        return {k: (int(n), float(s)) for k, (n, s) in self._load.items()}

    def summary(self) -> str:
        wall = max(self._clock() - self._start, 1e-9)
        parts = [
            f"{key} {int(n)} x, {1e6 * s / n:.0f} us each, {100 * s / wall:.1f} %"
            for key, (n, s) in self._load.items() if n
        ]
        return f"callback load over {wall:.1f} s: " + ("; ".join(parts) or "none")


# ============================================================================ parameters
class ParameterError(ValueError):
    """A parameter set is invalid; the message names the parameter(s)."""


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: the contract the adapter turns into a ParameterDescriptor.

    Attributes:
        name: parameter name (dots for groups, e.g. ``manipulability_bound.position``).
        default: default value; its type is the parameter's type (float, int, bool, str,
            list of float, list of str). None: declared by ``type_name`` only (optional).
        description: what it is, with its unit.
        low, high: inclusive numeric range (scalars only), or None.
        read_only: cannot be changed at run time.
        type_name: "double", "integer", "bool", "string", "double_array", "string_array";
            inferred from ``default`` when not given.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    type_name: str = ""

    def __post_init__(self) -> None:
        if not self.type_name:
            object.__setattr__(self, "type_name", _type_name(self.default))

    def check(self, value) -> Any:
        """``value`` converted to this parameter's Python type; ParameterError if it is not."""
        return _coerce(self, value)


def _type_name(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)) and value:
        if all(isinstance(v, str) for v in value):
            return "string_array"
        if all(isinstance(v, float) for v in value):
            return "double_array"
    raise TypeError(f"cannot infer a parameter type from {value!r}")


def _coerce(spec: ParamSpec, value):
    name, kind = spec.name, spec.type_name
    if value is None:
        if spec.default is None:
            return None
        raise ParameterError(f"{name}: a value is required")
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"{name}: expected true or false, got {value!r}")
        return bool(value)
    if kind in ("double", "integer"):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise ParameterError(f"{name}: expected a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise ParameterError(f"{name}: must be finite, got {x}")
        if kind == "integer":
            if x != int(x):
                raise ParameterError(f"{name}: expected an integer, got {value!r}")
            x = int(x)
        if (spec.low is not None and x < spec.low) or (spec.high is not None and x > spec.high):
            raise ParameterError(f"{name}: {x} outside [{spec.low}, {spec.high}]")
        return x
    if kind == "string":
        if not isinstance(value, str):
            raise ParameterError(f"{name}: expected a string, got {value!r}")
        return value
    try:
        items = list(value)
    except TypeError:
        raise ParameterError(f"{name}: expected a list, got {value!r}") from None
    if kind == "string_array":
        if not all(isinstance(v, str) for v in items):
            raise ParameterError(f"{name}: expected a list of strings, got {value!r}")
        return items
    out = []
    for v in items:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
            raise ParameterError(f"{name}: expected a list of numbers, got {value!r}")
        if not math.isfinite(float(v)):
            raise ParameterError(f"{name}: must be finite, got {value!r}")
        out.append(float(v))
    return out


def merge_parameters(
    specs: Iterable[ParamSpec], current: Mapping[str, Any], changes: Mapping[str, Any]
) -> dict[str, Any]:
    """The whole parameter set after ``changes``, every value type-checked against its spec.

    Raises:
        ParameterError: for an unknown name or a value of the wrong type / out of its range.
    """
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(changes) - set(by_name))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown}")
    merged = {}
    for name, spec in by_name.items():
        value = changes[name] if name in changes else current.get(name, spec.default)
        merged[name] = spec.check(value)
    return merged


def _joint_param(joint: str, what: str) -> str:
    return f"joints.{joint}.{what}"


def tpik_param_specs() -> list[ParamSpec]:
    """The TPIK node's parameters; defaults from dh.py, limits.py and TpikConfig."""
    cfg = TpikConfig()
    lengths = LinkLengths()
    lim = JointLimits()
    specs = [
        ParamSpec("rate_hz", 1.0 / cfg.dt, "control rate [Hz]; the solver's dt = 1 / rate_hz",
                  1.0, 1000.0),
        ParamSpec("command_timeout", 0.2,
                  "hold (zero velocity) when the last valid task command is older than this [s]",
                  0.005, 10.0),
        ParamSpec("joint_state_timeout", 0.1,
                  "hold (zero velocity) when the last joint state is older than this [s]",
                  0.005, 10.0),
        ParamSpec("stamp_skew_tolerance", MAX_STAMP_LEAD,
                  "largest difference between a task command's stamp (the sender's clock) and "
                  "this node's clock, either way [s]: beyond it commands are refused as clock "
                  "skew (hold, status message 'clock skew: ...'); from half of it they are "
                  "tracked with that message", 0.001, 3600.0),
        ParamSpec("gain", cfg.gain, "task error feedback gain K [1/s] (paper: 10)", 0.0, 1000.0),
        ParamSpec("priority", list(cfg.priority),
                  "task names, highest priority first (scapula, position|handle_position, "
                  "rotation|handle_rotation, sew); tasks left out are disabled"),
        ParamSpec("reconstruction", cfg.reconstruction,
                  "enable task reconstruction at the manipulability bounds (Section VI)"),
        ParamSpec("manipulability_source", cfg.manipulability_source,
                  "'projected' (m of J_i N_{i-1}) or 'task' (m of J_i)"),
        ParamSpec("singular_value_cutoff", cfg.singular_value_cutoff,
                  "absolute singular-value cut-off of the pseudo-inverses", 1e-12, 0.1),
        ParamSpec("sew_fade_low", cfg.sew_fade[0],
                  "SEW conditioning below which the SEW task is off [1]", 0.0, 1.0),
        ParamSpec("sew_fade_high", cfg.sew_fade[1],
                  "SEW conditioning above which the SEW task is fully on [1]", 0.0, 1.0),
        ParamSpec("sew_reference", list(SEW_REFERENCE),
                  "SEW reference vector v, base frame [1] (normalised; default -z0, gravity)"),
        ParamSpec("allow_out_of_range", False,
                  "accept link lengths outside their adjustment ranges (the paper's Lu, Lf)"),
        ParamSpec("joint_limit_margin", float(lim.margin),
                  "the solver never commands a joint closer than this to a hard stop [rad]",
                  0.0, 0.5),
    ]
    for i, task in enumerate(TASK_NAMES):
        specs.append(ParamSpec(
            f"manipulability_bound.{task}", float(cfg.manipulability_bounds[i]),
            f"manipulability bound m_bar of the {task} task (0 = unbounded) "
            f"[{'m^3' if task == 'position' else '1'}]", 0.0, 10.0))
        specs.append(ParamSpec(
            f"transition_bound.{task}", float(cfg.transition_bounds[i]),
            f"width of the transition region above the {task} task's bound (same unit)",
            0.0, 10.0))
    for name, rng in LENGTH_RANGES.items():
        specs.append(ParamSpec(
            f"link_lengths.{name}", float(getattr(lengths, name)),
            f"passive {name} length [m] (adjustment range {rng.low}-{rng.high} m)", 0.01, 1.0))
    for i, joint in enumerate(JOINT_NAMES):
        specs.append(ParamSpec(_joint_param(joint, "lower"), float(lim.lower[i]),
                               f"lower hard stop of {joint} [rad]", -2 * math.pi, 2 * math.pi))
        specs.append(ParamSpec(_joint_param(joint, "upper"), float(lim.upper[i]),
                               f"upper hard stop of {joint} [rad]", -2 * math.pi, 2 * math.pi))
        specs.append(ParamSpec(_joint_param(joint, "max_velocity"), float(lim.max_velocity[i]),
                               f"velocity limit of {joint} [rad/s]", 1e-3, MAX_JOINT_SPEED_CAP))
    return specs


@dataclass(frozen=True)
class TpikSettings:
    """Everything the TPIK node runs with, built and validated as one unit.

    Attributes:
        values: the parameter values it was built from (name -> value).
        rate_hz: control rate [Hz]; command_timeout, joint_state_timeout,
            stamp_skew_tolerance: [s].
        config: solver settings (dt = 1 / rate_hz); limits: joint limits; model: kinematics.
        solver: a TpikSolver on ``model`` with ``config``.
        warnings: tolerated problems (lengths outside their ranges) to log.
    """

    values: dict[str, Any]
    rate_hz: float
    command_timeout: float
    joint_state_timeout: float
    config: TpikConfig
    limits: JointLimits
    model: ExoskeletonModel
    solver: TpikSolver
    warnings: tuple[str, ...] = ()
    stamp_skew_tolerance: float = MAX_STAMP_LEAD


def build_tpik_settings(values: Mapping[str, Any]) -> TpikSettings:
    """Validate a whole TPIK parameter set and build its settings (nothing is applied here).

    ``values`` maps every name of :func:`tpik_param_specs` to a value (missing names take the
    default).

    Raises:
        ParameterError: naming the parameter(s) at fault.
    """
    specs = tpik_param_specs()
    v = merge_parameters(specs, {}, values)
    prio = []
    for name in v["priority"]:
        if name not in _TASK_ALIASES:
            raise ParameterError(
                f"priority: unknown task {name!r} (allowed: {sorted(_TASK_ALIASES)})"
            )
        prio.append(_TASK_ALIASES[name])
    if len(set(prio)) != len(prio):
        raise ParameterError(f"priority: a task is listed twice: {v['priority']}")
    if v["manipulability_source"] not in ("projected", "task"):
        raise ParameterError(
            "manipulability_source: must be 'projected' or 'task', got "
            f"{v['manipulability_source']!r}"
        )
    if not v["sew_fade_low"] < v["sew_fade_high"]:
        raise ParameterError(
            f"sew_fade_low ({v['sew_fade_low']}) must be < sew_fade_high ({v['sew_fade_high']})"
        )
    lower = [v[_joint_param(j, "lower")] for j in JOINT_NAMES]
    upper = [v[_joint_param(j, "upper")] for j in JOINT_NAMES]
    vmax = [v[_joint_param(j, "max_velocity")] for j in JOINT_NAMES]
    for j, lo, hi in zip(JOINT_NAMES, lower, upper, strict=True):
        if not lo < hi:
            raise ParameterError(
                f"joints.{j}.lower ({lo}) must be < joints.{j}.upper ({hi}) [rad]"
            )
    try:
        limits = JointLimits(lower=np.array(lower), upper=np.array(upper),
                             max_velocity=np.array(vmax), margin=v["joint_limit_margin"])
    except ValueError as exc:
        raise ParameterError(f"joints.* / joint_limit_margin: {exc}") from None
    try:
        config = TpikConfig(
            dt=1.0 / v["rate_hz"],
            gain=v["gain"],
            priority=tuple(prio),
            manipulability_bounds=tuple(v[f"manipulability_bound.{t}"] for t in TASK_NAMES),
            transition_bounds=tuple(v[f"transition_bound.{t}"] for t in TASK_NAMES),
            reconstruction=v["reconstruction"],
            manipulability_source=v["manipulability_source"],
            singular_value_cutoff=v["singular_value_cutoff"],
            sew_fade=(v["sew_fade_low"], v["sew_fade_high"]),
            joint_limits=True,
            velocity_limits=True,
        )
    except ValueError as exc:
        raise ParameterError(f"solver parameters: {exc}") from None
    lengths = LinkLengths(**{n: v[f"link_lengths.{n}"] for n in LENGTH_RANGES})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = ExoskeletonModel(
                lengths, allow_out_of_range=v["allow_out_of_range"],
                sew_reference=v["sew_reference"], limits=limits,
            )
        except LinkLengthError as exc:
            raise ParameterError(f"link_lengths.*: {exc}") from None
        except ValueError as exc:
            raise ParameterError(f"sew_reference: {exc}") from None
    return TpikSettings(
        values=v,
        rate_hz=v["rate_hz"],
        command_timeout=v["command_timeout"],
        joint_state_timeout=v["joint_state_timeout"],
        config=config,
        limits=limits,
        model=model,
        solver=TpikSolver(model, config),
        warnings=tuple(str(w.message) for w in caught),
        stamp_skew_tolerance=v["stamp_skew_tolerance"],
    )


# ============================================================================ the core
@dataclass
class TickOutput:
    """What one control cycle publishes.

    Attributes:
        velocities: (8,) joint velocity command [rad/s], joint order; zeros when holding.
        state: one of the STATE_* constants; message: its detail.
        result: the solver's result when it ran (None when holding).
    """

    velocities: np.ndarray
    state: int
    message: str
    result: TpikResult | None = None

    @property
    def holding(self) -> bool:
        return not np.any(self.velocities)


@dataclass
class _JointSample:
    q: np.ndarray
    time: float


class TpikCore:
    """The TPIK node without ROS: latest command, latest joint state, stop latch, solver.

    Args:
        settings: initial settings (see :func:`build_tpik_settings`).

    All ``now`` arguments are times [s] on one monotonic clock (the node uses
    ``time.monotonic()``). The freshness gate of :meth:`tick`, in order:
    stopped -> STATE_STOPPED; no or stale joint state -> STATE_HOLD_STALE_JOINT_STATES;
    no valid command (since start or since the last resume) -> STATE_HOLD_NO_COMMAND; last
    valid command older than ``command_timeout`` -> STATE_HOLD_STALE_COMMAND; else the solver
    runs -> STATE_TRACKING (or STATE_ERROR with zero velocity if it refused its inputs).

    A hold for want of a valid command names the commands being refused meanwhile (their
    count since the last valid one, and the last reason): a refusal for clock skew puts
    ``clock skew: ...`` first in the status message. A tracked command whose stamp is off this
    node's clock by more than ``SKEW_WARNING_FRACTION`` of ``stamp_skew_tolerance`` is tracked
    with a ``clock skew: ...`` status message.
    """

    def __init__(self, settings: TpikSettings) -> None:
        self.settings = settings
        self.command: ValidatedCommand | None = None
        self.command_time = -math.inf
        self.joint_state: _JointSample | None = None
        self.stopped = False
        self.rejected_commands = 0
        self.accepted_commands = 0
        self.last_rejection: str | None = None
        #: refusals since the last valid command, and the last one (receive time, exception)
        self.rejected_since_valid = 0
        self._refusal: tuple[float, CommandRejected] | None = None
        #: stamp minus this node's clock of the command in force [s] (None: not known)
        self.command_skew: float | None = None

    # -- inputs ---------------------------------------------------------------------------
    def on_command(self, msg, now: float, stamp_now: float | None = None) -> ValidatedCommand:
        """Validate and keep a task command; a bad one leaves the previous one in force.

        ``stamp_now``: this node's clock in the time base of the command stamps [s] (ROS
        time), for the clock skew check (None: not checked).

        Raises:
            CommandRejected: naming the field (the rejection counter is incremented);
                :class:`ClockSkew` for a stamp beyond ``stamp_skew_tolerance``.
        """
        previous = self.command.stamp if self.command is not None else None
        try:
            cmd = command_to_targets(msg, self.settings.limits, previous_stamp=previous,
                                     stamp_now=stamp_now,
                                     stamp_skew_tolerance=self.settings.stamp_skew_tolerance)
        except CommandRejected as exc:
            self.rejected_commands += 1
            self.rejected_since_valid += 1
            self.last_rejection = str(exc)
            self._refusal = (now, exc)
            raise
        skew = None if stamp_now is None or cmd.stamp == 0.0 else cmd.stamp - stamp_now
        if self.command is not None and cmd.stamp == 0.0:
            # unstamped: keep the ordering reference of the last stamped command
            cmd = ValidatedCommand(cmd.targets, self.command.stamp, cmd.active)
        self.command = cmd
        self.command_time = now
        self.command_skew = skew
        self.accepted_commands += 1
        self.rejected_since_valid = 0
        return cmd

    def on_joint_state(self, names, positions, now: float) -> np.ndarray:
        """Keep a joint state; a bad one is dropped (ValueError) and the old one ages out."""
        q = joint_state_to_configuration(names, positions)
        self.joint_state = _JointSample(q, now)
        return q

    def stop(self) -> None:
        """Latch the stop: zero velocity on every joint until :meth:`resume`."""
        self.stopped = True

    def resume(self) -> None:
        """Release the stop. The command in force before it is dropped: the arm moves again
        only on a task command received after the resume."""
        self.stopped = False
        self.command = None if self.command is None else ValidatedCommand(
            TaskTargets(), self.command.stamp, dict.fromkeys(TASK_NAMES, False)
        )
        self.command_time = -math.inf

    def apply(self, settings: TpikSettings) -> None:
        """Switch to new settings (one assignment: the next tick uses all of them)."""
        self.settings = settings

    def warm_up(self) -> float:
        """Solve once, all four tasks active, at READY_POSE; returns the time it took [s].

        The first solve of a process compiles the numba kernels (seconds) or loads them from
        their cache: done here, before the control timer starts, the first control cycle with
        a real command is as fast as every other one instead of stalling the loop (and aging
        every input past its timeout). A solver of its own is used, so the settings' solver
        keeps no memory of this step.
        """
        s = self.settings
        t0 = time.perf_counter()
        fk = s.model.forward(READY_POSE)
        sew = s.model.sew(READY_POSE)
        targets = TaskTargets(
            scapula=float(READY_POSE[0]),
            handle_position=fk.handle_position,
            handle_rotation=fk.handle_rotation,
            sew_angle=sew.angle if sew.defined else None,
        )
        TpikSolver(s.model, s.config).step(READY_POSE, targets)
        return time.perf_counter() - t0

    # -- the control cycle ----------------------------------------------------------------
    def gate(self, now: float) -> tuple[int, str] | None:
        """The hold state and reason if the solver must not run now, else None."""
        s = self.settings
        if self.stopped:
            return STATE_STOPPED, "stopped by the stop service (call ~/resume to release)"
        if self.joint_state is None:
            return STATE_HOLD_STALE_JOINT_STATES, "no joint state received yet"
        age = now - self.joint_state.time
        if age > s.joint_state_timeout:
            return (STATE_HOLD_STALE_JOINT_STATES,
                    f"joint states are {age:.3f} s old (timeout {s.joint_state_timeout} s)")
        if self.command is None or self.command_time == -math.inf:
            return STATE_HOLD_NO_COMMAND, self._refused("no valid task command received yet")
        age = now - self.command_time
        if age > s.command_timeout:
            return (STATE_HOLD_STALE_COMMAND, self._refused(
                f"last task command is {age:.3f} s old (timeout {s.command_timeout} s)"))
        return None

    def _refused(self, hold: str) -> str:
        """A hold's status message with the commands refused since the last valid one."""
        if not self.rejected_since_valid or self._refusal is None:
            return hold
        n = self.rejected_since_valid
        exc = self._refusal[1]
        what = f"{n} task command{'s' if n > 1 else ''} refused since the last valid one"
        if isinstance(exc, ClockSkew):
            return f"{exc.reason}: {what}; {hold}"
        return f"{hold}; {what}, the last: {exc}"

    def _skew_warning(self) -> str:
        """``clock skew: ...`` if the command in force is off by half the tolerance, or ''."""
        tol = self.settings.stamp_skew_tolerance
        skew = self.command_skew
        if skew is None or abs(skew) < SKEW_WARNING_FRACTION * tol:
            return ""
        return skew_text(skew, tol) + ": tracking; synchronise the clocks (chrony / NTP)"

    def tick(self, now: float) -> TickOutput:
        """One control cycle at time ``now``: never raises, never returns an unsafe vector."""
        zeros = np.zeros(N_JOINTS)
        try:
            hold = self.gate(now)
            if hold is not None:
                return TickOutput(zeros, *hold)
            s = self.settings
            result = s.solver.step(self.joint_state.q, self.command.targets)
            if not result.ok:
                return TickOutput(zeros, STATE_ERROR, f"solver refused: {result.error}", result)
            v, problem = safe_velocities(result.joint_velocities, s.limits.max_velocity)
            if problem is not None:
                return TickOutput(zeros, STATE_ERROR, f"{problem}; holding", result)
            parts = ["hold command (no task active)"] if self.command.is_hold else []
            skew = self._skew_warning()
            return TickOutput(v, STATE_TRACKING, "; ".join([*parts, skew] if skew else parts),
                              result)
        except Exception as exc:  # a control cycle must never crash the node
            return TickOutput(zeros, STATE_ERROR, f"internal error: {type(exc).__name__}: {exc}")


def status_fields(out: TickOutput, core: TpikCore) -> dict[str, Any]:
    """TpikStatus field values (except the header) for one cycle's output.

    Per-task arrays follow the priority order in force; manipulability, bounds and errors are
    NaN for a task that the solver did not evaluate this cycle.
    """
    cfg = core.settings.config
    prio = list(cfg.priority)
    idx = [TASK_NAMES.index(t) for t in prio]
    res = out.result
    nan = float("nan")
    active = core.command.active if core.command is not None else {}

    def per_task(arr, default):
        if res is None or arr is None:
            return [default] * len(idx)
        return [float(arr[i]) if not isinstance(default, bool) else bool(arr[i]) for i in idx]

    scale = 1.0 if res is None else float(res.velocity_scale)
    return {
        "state": int(out.state),
        "message": out.message,
        "task_names": [STATUS_TASK_NAMES[t] for t in prio],
        "manipulability": per_task(None if res is None else res.manipulability, nan),
        "manipulability_bound": [float(cfg.manipulability_bounds[i]) for i in idx],
        "transition_bound": [float(cfg.transition_bounds[i]) for i in idx],
        "reconstructing": per_task(None if res is None else res.reconstructing, False),
        "task_active": [bool(active.get(t, False)) and out.state == STATE_TRACKING
                        for t in prio],
        "task_error": per_task(None if res is None else res.task_error_norms, nan),
        "velocity_saturated": bool(res is not None and res.velocity_saturated),
        "joint_limit_active": bool(res is not None and bool(np.any(res.joint_limited))),
        "velocity_scale": scale if math.isfinite(scale) else 0.0,
        "solve_time": 0.0 if res is None else float(res.solve_time),
        "rejected_commands": int(core.rejected_commands),
    }

