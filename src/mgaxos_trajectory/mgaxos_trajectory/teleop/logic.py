"""Pure-Python logic of the teleoperation node (no rclpy): hand controllers -> task targets.

The paper's Fig. 8 and Section VII: "Input task commands are issued by hand controllers or a
graphical interface on the Command Computer". This module turns velocity inputs into the
absolute targets of a ``TaskCommand``, which the TPIK node already tracks:

* handle velocity (``geometry_msgs/TwistStamped`` or ``Twist``): linear [m/s] and angular
  [rad/s] velocity of the handle, in the base frame ``mgaxos_base`` (frame 0) or in the handle
  frame ``mgaxos_handle`` (frame 8, axes of R_h); any other frame is refused;
* SEW angle rate and scapula rate (``std_msgs/Float64`` ``data``) [rad/s];
* a gamepad (``sensor_msgs/Joy``) through a :class:`JoyMapping`: axis indices and per-axis
  scales, and a dead-man button that must be held for the gamepad to command anything.

Each input is a *channel* with the time it was last received; a channel older than
``input_timeout`` contributes nothing. At every tick (``rate_hz``) the fresh channels are
summed, clamped to the speed limits (``max_linear_speed`` ... ``max_scapula_rate``, direction
kept) and integrated into the targets handle_position p_d [m], handle_rotation R_d
(R_d <- exp(w dt) R_d, w in the base frame), sew_angle phi_d [rad] and scapula xi_d [rad]; the
rates themselves are sent as feed-forward. By default (``scapula_mode = "rhythm"``) the scapula
target is not integrated from an input but follows the scapulohumeral rhythm of
:mod:`mgaxos_trajectory.rhythm` evaluated on the measured arm, approached at most at
``max_scapula_rate``.

**No input, no motion.** Before the first input, after the last fresh channel times out, and
when a malformed input arrives (it also drops its channel at once), every target is *frozen*
at the measured pose with zero rates: the arm holds where it is, and the rhythm does not move
the scapula either. Joint states older than ``joint_state_timeout`` freeze the targets too (the
pose cannot be measured); they are re-anchored at the measured pose when joint states return.

**Anti-windup** (the integrated target must not run away from an arm that cannot follow).
Two mechanisms, per task, both switched off only by ``anti_windup = False`` (for comparison
runs, never on a person):

1. *Re-anchoring.* While a task is held back, the part of its target the arm did not execute
   is dropped: the target is put back on the measured value and this period's input is not
   integrated into it; it still goes to the solver as the feed-forward rate, which the TPIK
   reconstruction executes where it can (along the boundary) and removes where it cannot (into
   it). Integrating it on top of the re-anchored value instead would leave a lead of one
   period, v dt, and the solver's error term K v dt^2 would drive every unblocked direction
   (1 + K dt) = 1.1 times too fast. A task counts as held back
   when it is being moved (non-zero rate) and the TPIK status says it is being reconstructed
   (``TpikStatus.reconstructing``: at its manipulability boundary), or a joint limit is active
   (``joint_limit_active``, for every task: a locked joint blocks unknown task directions),
   or its lead |target - measured| exceeds ``error_bound`` (a backstop that needs no status:
   velocity saturation, a lagging servo, a lost status topic). Re-anchoring the whole lead,
   not only its component along the input, is deliberate: the arm's deficit builds up in the
   blocked direction, which the status does not give (the boundary normal is the solver's)
   and which for a diagonal push differs from the input direction; dropping only the input
   component would let the rest wind up. Because the target then sits on the measured pose,
   reversing the input moves the target, and with it the arm, back at once: the solver's
   reconstruction never blocks motion that raises the manipulability.
2. *Lead clamp.* Whatever the status says, no target may lead its measured value by more than
   ``max_lead`` (re-anchoring keeps it far below; the clamp bounds the worst case, e.g. a
   status that never comes, a task dragged away by a higher-priority one while not being
   moved, or a stall of this node).

Measured on scenario A (``tests/test_teleop.py``, ``docs/teleop.md``): pushing into the
workspace boundary for 10 s and reversing, the handle starts back 1 control period later with
anti-windup, hundreds of periods later without it.

Refusals: NaN/inf, an absurd magnitude (above node_logic's ``MAX_LINEAR_RATE`` = 1 m/s or
``MAX_ANGULAR_RATE`` = 2 pi rad/s, the bounds of a valid TaskCommand's rates), a wrong frame
id, a Joy message too short for the mapping or with a button value other than 0/1, raise
:class:`InputRejected` naming the field; the channel is dropped, nothing reaches the targets.
Every produced target is within the TaskCommand validity envelope (scapula within joint 1's
safe range, |p_d| <= MAX_TARGET_DISTANCE), and the node checks each outgoing message with the
TPIK node's own validation (:func:`checked_command`).

Units: SI (m, rad, s); vectors and rotations in the base frame 0 (``mgaxos_base``) unless a
name says otherwise. Times passed in are from one monotonic clock [s].
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengthError, LinkLengths
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.node_logic import (
    BASE_FRAME_ID,
    MAX_ANGULAR_RATE,
    MAX_LINEAR_RATE,
    MAX_TARGET_DISTANCE,
    STATUS_TASK_NAMES,
    CommandRejected,
    ParameterError,
    ParamSpec,
    ValidatedCommand,
    command_to_targets,
    merge_parameters,
)
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.urdf import HANDLE_LINK

from .. import rhythm as rhythm_module
from ..goal_logic import targets_to_command

__all__ = [
    "ACTIVE",
    "FROZEN",
    "HANDLE_FRAME_ID",
    "JOY_CHANNELS",
    "STALE_JOINT_STATES",
    "WAITING",
    "InputRejected",
    "JoyMapping",
    "TeleopConfig",
    "TeleopLogic",
    "TeleopOutput",
    "TeleopSettings",
    "as_twist",
    "blank_command",
    "build_teleop_settings",
    "checked_command",
    "model_from_parameters",
    "status_from_result",
    "teleop_param_specs",
]

#: Frame of handle-frame inputs: the URDF's handle link (axes of D-H frame 8, origin p_h).
HANDLE_FRAME_ID = HANDLE_LINK
#: Frames an input may be expressed in.
INPUT_FRAMES = (BASE_FRAME_ID, HANDLE_FRAME_ID)
#: Rate channels a gamepad axis can drive: handle linear (m/s) and angular (rad/s) velocity
#: components in the mapping's frame, the SEW rate and the scapula rate [rad/s].
JOY_CHANNELS = ("linear_x", "linear_y", "linear_z", "angular_x", "angular_y", "angular_z",
                "sew", "scapula")
#: Parameter / message names of the tasks (TaskCommand fields), by library task name.
TASK_FIELDS = STATUS_TASK_NAMES
_FROM_STATUS = {v: k for k, v in STATUS_TASK_NAMES.items()}
#: |axis| above 1 by more than this is refused (joy drivers report [-1, 1]).
_AXIS_TOLERANCE = 1e-3
#: Targets stay this far inside MAX_TARGET_DISTANCE [m] (the TPIK node refuses beyond it).
_DISTANCE_MARGIN = 1e-3
#: Scapula modes.
SCAPULA_MODES = ("rhythm", "rate")

# States of the output.
WAITING = "waiting"  #: no joint state yet: nothing is published
FROZEN = "frozen"  #: no fresh input: targets frozen at the measured pose, rates 0
ACTIVE = "active"  #: integrating the inputs
STALE_JOINT_STATES = "stale_joint_states"  #: joint states too old: targets frozen


class InputRejected(CommandRejected):
    """A teleoperation input is malformed or absurd; ``field`` names the offending field."""


# ============================================================================ configuration
@dataclass(frozen=True)
class JoyMapping:
    """How a ``sensor_msgs/Joy`` message becomes rates.

    Attributes:
        deadman_button: index of the button that must be held (value 1) for the gamepad to
            command anything; -1 disables the gamepad (the default: no mapping loaded).
        axes: axis index per channel of :data:`JOY_CHANNELS` (-1: not mapped), in that order.
        scales: rate at full deflection per channel [m/s for linear_*, rad/s for the others];
            the sign sets the direction (e.g. stick up = +1 on the forward = -y0 axis needs a
            negative linear_y scale in ``mgaxos_base``).
        deadzone: |axis| below this reads as 0; above it the axis is rescaled so that full
            deflection still gives the full scale [1].
        frame_id: frame of the linear and angular channels (``mgaxos_base`` or
            ``mgaxos_handle``).
    """

    deadman_button: int = -1
    axes: tuple[int, ...] = (-1,) * len(JOY_CHANNELS)
    scales: tuple[float, ...] = (0.0,) * len(JOY_CHANNELS)
    deadzone: float = 0.05
    frame_id: str = BASE_FRAME_ID

    def __post_init__(self) -> None:
        if len(self.axes) != len(JOY_CHANNELS) or len(self.scales) != len(JOY_CHANNELS):
            raise ValueError(f"joy mapping needs {len(JOY_CHANNELS)} axes and scales")
        if self.frame_id not in INPUT_FRAMES:
            raise ValueError(f"joy.frame_id must be one of {INPUT_FRAMES}, got "
                             f"{self.frame_id!r}")
        if self.enabled and self.deadman_button < 0:
            raise ValueError("joy.deadman_button: a gamepad mapping needs a dead-man button "
                             "(an axis is mapped)")
        used = [a for a in self.axes if a >= 0]
        if len(used) != len(set(used)):
            raise ValueError(f"joy.axis.*: an axis is mapped twice: {list(self.axes)}")

    @property
    def enabled(self) -> bool:
        """True if any axis is mapped."""
        return any(a >= 0 for a in self.axes)

    @property
    def axes_needed(self) -> int:
        """Smallest ``len(axes)`` of a Joy message this mapping can read."""
        return max(self.axes) + 1

    @property
    def buttons_needed(self) -> int:
        """Smallest ``len(buttons)`` of a Joy message this mapping can read."""
        return self.deadman_button + 1


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of the teleoperation logic (validated by :func:`build_teleop_settings`).

    Per-task tuples are in TASK_NAMES order (scapula, handle position, handle rotation, SEW).

    Attributes:
        rate_hz: integration and publish rate [Hz].
        input_timeout: a channel older than this contributes nothing; no fresh channel at all
            freezes the targets at the measured pose [s].
        joint_state_timeout: older joint states freeze the targets [s].
        status_timeout: an older TPIK status counts as absent (no task reconstructing) [s].
        unstamped_frame_id: frame of the unstamped Twist input.
        max_linear_speed: handle speed limit [m/s]; max_angular_speed: handle angular speed
            limit [rad/s]; max_sew_rate, max_scapula_rate: [rad/s]. Each input and their sum
            are scaled down to them (direction kept).
        anti_windup: re-anchoring and lead clamp (module docstring); off only for comparison.
        max_lead: largest |target - measured| per task [rad, m, rad, rad]. The TPIK closes the
            loop with gain K = 10/s, so a lead L asks for up to K L of catch-up speed: the
            defaults keep K max_lead at about the speed limits (0.2 rad/s, 0.1 m/s, 0.5 rad/s,
            0.5 rad/s), i.e. the worst catch-up is no faster than the operator may command.
        error_bound: lead above which a moving task counts as held back [rad, m, rad, rad];
            half of max_lead, above the lead of normal tracking (speed limit x ~30 ms of
            transport and servo lag).
        scapula_mode: "rhythm" (scapulohumeral rhythm, the default) or "rate" (integrate the
            scapula rate input).
        rhythm_gain [rad/rad], rhythm_reference [rad], rhythm_offset [rad]: the rhythm map
            xi = offset + gain (elevation - reference) (defaults: rhythm.py's).
        joy: the gamepad mapping.
    """

    rate_hz: float = 100.0
    input_timeout: float = 0.3
    joint_state_timeout: float = 0.5
    status_timeout: float = 0.5
    unstamped_frame_id: str = BASE_FRAME_ID
    max_linear_speed: float = 0.1
    max_angular_speed: float = 0.5
    max_sew_rate: float = 0.5
    max_scapula_rate: float = 0.2
    anti_windup: bool = True
    max_lead: tuple[float, ...] = (0.02, 0.01, 0.05, 0.05)
    error_bound: tuple[float, ...] = (0.01, 0.005, 0.025, 0.025)
    scapula_mode: str = "rhythm"
    rhythm_gain: float = rhythm_module.DEFAULT_GAIN
    rhythm_reference: float = rhythm_module.DEFAULT_REFERENCE
    rhythm_offset: float = rhythm_module.DEFAULT_OFFSET
    joy: JoyMapping = field(default_factory=JoyMapping)

    @property
    def period(self) -> float:
        """Nominal tick period [s]."""
        return 1.0 / self.rate_hz


_SPEED_PARAMS = (
    ("max_linear_speed", "handle speed limit [m/s]", MAX_LINEAR_RATE),
    ("max_angular_speed", "handle angular speed limit [rad/s]", MAX_ANGULAR_RATE),
    ("max_sew_rate", "SEW angle rate limit [rad/s]", MAX_ANGULAR_RATE),
    ("max_scapula_rate", "scapula rate limit [rad/s] (also the rhythm's approach rate)",
     MAX_ANGULAR_RATE),
)


def _task_unit(task: str) -> str:
    return "m" if task == "position" else "rad"


def teleop_param_specs() -> list[ParamSpec]:
    """Parameters of the teleop node; defaults from TeleopConfig, JoyMapping and dh.py."""
    cfg = TeleopConfig()
    joy = cfg.joy
    lengths = LinkLengths()
    specs = [
        ParamSpec("rate_hz", cfg.rate_hz, "integration and task command publish rate [Hz]",
                  1.0, 1000.0),
        ParamSpec("input_timeout", cfg.input_timeout,
                  "no input for this long: targets frozen at the measured pose, rates 0 [s]",
                  0.01, 5.0),
        ParamSpec("joint_state_timeout", cfg.joint_state_timeout,
                  "joint states older than this freeze the targets [s]", 0.01, 10.0),
        ParamSpec("status_timeout", cfg.status_timeout,
                  "a TPIK status older than this counts as absent [s]", 0.01, 10.0),
        ParamSpec("unstamped_frame_id", cfg.unstamped_frame_id,
                  f"frame of the unstamped Twist input ({' or '.join(INPUT_FRAMES)})"),
    ]
    for name, what, cap in _SPEED_PARAMS:
        specs.append(ParamSpec(name, getattr(cfg, name), what, 1e-3, cap))
    specs += [
        ParamSpec("anti_windup", cfg.anti_windup,
                  "re-anchor held-back targets and clamp their lead (false only for "
                  "comparison runs, never on a person)"),
        ParamSpec("scapula_mode", cfg.scapula_mode,
                  "scapula target: 'rhythm' (scapulohumeral rhythm of the measured arm) or "
                  "'rate' (integrate the scapula rate input)"),
        ParamSpec("rhythm.gain", cfg.rhythm_gain,
                  "rhythm: d(xi)/d(upper-arm elevation) [rad/rad]", -rhythm_module.MAX_GAIN,
                  rhythm_module.MAX_GAIN),
        ParamSpec("rhythm.reference", cfg.rhythm_reference,
                  "rhythm: elevation at which xi = rhythm.offset [rad]", -math.pi, math.pi),
        ParamSpec("rhythm.offset", cfg.rhythm_offset,
                  "rhythm: xi at the reference elevation [rad]", -math.pi, math.pi),
    ]
    for i, task in enumerate(TASK_NAMES):
        unit = _task_unit(task)
        top = 0.5 if task == "position" else math.pi
        specs.append(ParamSpec(
            f"max_lead.{TASK_FIELDS[task]}", float(cfg.max_lead[i]),
            f"largest lead of the {TASK_FIELDS[task]} target over its measured value [{unit}]",
            1e-4, top))
        specs.append(ParamSpec(
            f"error_bound.{TASK_FIELDS[task]}", float(cfg.error_bound[i]),
            f"lead above which a moving {TASK_FIELDS[task]} target is re-anchored [{unit}]",
            1e-4, top))
    specs += [
        ParamSpec("joy.deadman_button", joy.deadman_button,
                  "gamepad button that must be held to command (-1: gamepad off)", -1, 127),
        ParamSpec("joy.deadzone", joy.deadzone, "gamepad axis dead zone [1]", 0.0, 0.9),
        ParamSpec("joy.frame_id", joy.frame_id,
                  f"frame of the gamepad's linear and angular rates ({' or '.join(INPUT_FRAMES)})"),
    ]
    for i, ch in enumerate(JOY_CHANNELS):
        linear = ch.startswith("linear")
        cap = MAX_LINEAR_RATE if linear else MAX_ANGULAR_RATE
        unit = "m/s" if linear else "rad/s"
        specs.append(ParamSpec(f"joy.axis.{ch}", joy.axes[i],
                               f"gamepad axis driving {ch} (-1: none)", -1, 127))
        specs.append(ParamSpec(f"joy.scale.{ch}", float(joy.scales[i]),
                               f"{ch} at full deflection of its axis [{unit}] (sign: direction)",
                               -cap, cap))
    specs.append(ParamSpec("allow_out_of_range", False,
                           "model: accept link lengths outside their adjustment ranges"))
    for name in LENGTH_RANGES:
        specs.append(ParamSpec(f"link_lengths.{name}", float(getattr(lengths, name)),
                               f"model: passive {name} length [m] (the TPIK node's)", 0.01, 1.0))
    return specs


@dataclass(frozen=True)
class TeleopSettings:
    """A validated parameter set: the values, the config and the kinematic model."""

    values: dict[str, Any]
    config: TeleopConfig
    model: ExoskeletonModel
    warnings: tuple[str, ...] = ()


def build_teleop_settings(values: Mapping[str, Any]) -> TeleopSettings:
    """Validate a whole teleop parameter set (missing names take their defaults).

    Raises:
        ParameterError: naming the parameter(s) at fault.
    """
    v = merge_parameters(teleop_param_specs(), {}, values)
    for name in ("unstamped_frame_id", "joy.frame_id"):
        if v[name] not in INPUT_FRAMES:
            raise ParameterError(f"{name}: must be one of {list(INPUT_FRAMES)}, got {v[name]!r}")
    if v["scapula_mode"] not in SCAPULA_MODES:
        raise ParameterError(f"scapula_mode: must be one of {list(SCAPULA_MODES)}, got "
                             f"{v['scapula_mode']!r}")
    for task in TASK_NAMES:
        f = TASK_FIELDS[task]
        if not v[f"error_bound.{f}"] <= v[f"max_lead.{f}"]:
            raise ParameterError(f"error_bound.{f} ({v[f'error_bound.{f}']}) must be <= "
                                 f"max_lead.{f} ({v[f'max_lead.{f}']})")
    try:
        joy = JoyMapping(
            deadman_button=v["joy.deadman_button"],
            axes=tuple(v[f"joy.axis.{c}"] for c in JOY_CHANNELS),
            scales=tuple(v[f"joy.scale.{c}"] for c in JOY_CHANNELS),
            deadzone=v["joy.deadzone"],
            frame_id=v["joy.frame_id"],
        )
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    config = TeleopConfig(
        rate_hz=v["rate_hz"], input_timeout=v["input_timeout"],
        joint_state_timeout=v["joint_state_timeout"], status_timeout=v["status_timeout"],
        unstamped_frame_id=v["unstamped_frame_id"],
        **{name: v[name] for name, _, _ in _SPEED_PARAMS},
        anti_windup=v["anti_windup"],
        max_lead=tuple(v[f"max_lead.{TASK_FIELDS[t]}"] for t in TASK_NAMES),
        error_bound=tuple(v[f"error_bound.{TASK_FIELDS[t]}"] for t in TASK_NAMES),
        scapula_mode=v["scapula_mode"], rhythm_gain=v["rhythm.gain"],
        rhythm_reference=v["rhythm.reference"], rhythm_offset=v["rhythm.offset"], joy=joy,
    )
    model, warned = model_from_parameters(v)
    return TeleopSettings(v, config, model, warned)


def model_from_parameters(values: Mapping[str, Any]) -> tuple[ExoskeletonModel, tuple[str, ...]]:
    """The kinematic model of validated ``link_lengths.*`` and ``allow_out_of_range``
    parameter values [m], with the warnings it raised (lengths outside their ranges).

    Raises:
        ParameterError: naming ``link_lengths.*``.
    """
    lengths = LinkLengths(**{n: values[f"link_lengths.{n}"] for n in LENGTH_RANGES})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = ExoskeletonModel(lengths, allow_out_of_range=values["allow_out_of_range"])
        except LinkLengthError as exc:
            raise ParameterError(f"link_lengths.*: {exc}") from None
    return model, tuple(str(w.message) for w in caught)


# ============================================================================ input parsing
def _norm(x) -> float:
    """Euclidean norm of a short vector (numpy's per-call cost dominates at this size)."""
    x = np.asarray(x, dtype=float)
    return math.sqrt(float(x @ x))


def _number(value, name: str) -> float:
    """A finite float, else InputRejected naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise InputRejected(name, f"expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise InputRejected(name, f"not finite ({x})")
    return x


def _vector3(obj, path: str) -> np.ndarray:
    try:
        return np.array([_number(getattr(obj, k), f"{path}.{k}") for k in "xyz"])
    except AttributeError:
        raise InputRejected(path, "missing field") from None


def _bounded_norm(x: np.ndarray, absurd: float, limit: float, name: str, unit: str
                  ) -> tuple[np.ndarray, bool]:
    """``x`` scaled down to |x| <= ``limit`` (and whether it was); InputRejected above
    ``absurd``."""
    n = _norm(x)
    if n > absurd:
        raise InputRejected(name, f"|{name}| = {n:.4g} {unit} is absurd (more than "
                                  f"{absurd:.4g} {unit}): refused")
    if n > limit:
        return x * (limit / n), True
    return x, False


@dataclass
class _Channel:
    """One input source's latest valid value (linear, angular in ``frame``)."""

    linear: np.ndarray
    angular: np.ndarray
    sew: float
    scapula: float
    frame: str
    time: float


_ZERO3 = np.zeros(3)


# ============================================================================ outputs
@dataclass
class TeleopOutput:
    """What one tick produces.

    Attributes:
        targets: the targets and feed-forward rates to publish (None: publish nothing).
        state: WAITING, FROZEN, ACTIVE or STALE_JOINT_STATES.
        held: per library task name, True where anti-windup re-anchored the target this tick.
        lead: per library task name, |target - measured| after this tick [m or rad] (NaN
            where the task has no target or no measured value).
    """

    targets: TaskTargets | None
    state: str
    held: dict[str, bool] = field(default_factory=dict)
    lead: dict[str, float] = field(default_factory=dict)


@dataclass
class _Measured:
    """The measured task values at the latest joint state (phi NaN where undefined)."""

    xi: float
    p: np.ndarray
    R: np.ndarray
    phi: float


# ============================================================================ the logic
class TeleopLogic:
    """Teleoperation without ROS: channels in, anti-windup integration, targets out.

    Args:
        model: kinematic model of the arm (the TPIK node's lengths).
        config: settings; see :class:`TeleopConfig`.

    Counters: ``rejected_inputs`` (refused messages), ``clamped_inputs`` (scaled to a speed
    limit); ``last_rejection`` is the message of the last refusal.
    """

    def __init__(self, model: ExoskeletonModel, config: TeleopConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else TeleopConfig()
        self._rhythm = self._make_rhythm()
        self._channels: dict[str, _Channel] = {}
        self._q: np.ndarray | None = None
        self._q_time = -math.inf
        self._status: tuple[dict[str, bool], bool] | None = None
        self._status_time = -math.inf
        self._targets: TaskTargets | None = None  # absolute targets, rates 0
        self._anchor_pending = True
        self._last_tick: float | None = None
        self.state = WAITING
        self.rejected_inputs = 0
        self.clamped_inputs = 0
        self.last_rejection: str | None = None

    def _make_rhythm(self) -> rhythm_module.ScapulohumeralRhythm:
        c = self.config
        return rhythm_module.ScapulohumeralRhythm(
            self.model, gain=c.rhythm_gain, reference=c.rhythm_reference,
            offset=c.rhythm_offset)

    def apply(self, settings: TeleopSettings) -> None:
        """Switch to new settings; a new model re-anchors the targets at the next tick."""
        if settings.model is not self.model:
            self.model = settings.model
            self._anchor_pending = True
        self.config = settings.config
        self._rhythm = self._make_rhythm()

    # -- inputs ---------------------------------------------------------------------------
    def _refuse(self, channel: str, exc: InputRejected) -> None:
        """Count a refusal and drop the channel: a broken sender stops what it drove."""
        self._channels.pop(channel, None)
        self.rejected_inputs += 1
        self.last_rejection = f"{channel}: {exc}"

    def _store(self, channel: str, ch: _Channel) -> None:
        self._channels[channel] = ch

    def on_twist(self, msg, now: float, *, stamped: bool = True,
                 channel: str | None = None) -> None:
        """A ``TwistStamped``-like (``stamped``) or ``Twist``-like message.

        A stamped twist's ``header.frame_id`` says its frame; an unstamped one is in
        ``unstamped_frame_id``. The stamp is not used (arrival time counts).

        Raises:
            InputRejected: wrong frame, non-finite or absurd values (the channel is dropped).
        """
        c = self.config
        channel = channel or ("handle_twist" if stamped else "handle_twist_unstamped")
        try:
            if stamped:
                try:
                    frame, twist, prefix = msg.header.frame_id, msg.twist, "twist."
                except AttributeError:
                    raise InputRejected("header", "missing field") from None
                if frame not in INPUT_FRAMES:
                    raise InputRejected("header.frame_id",
                                        f"expected one of {list(INPUT_FRAMES)}, got {frame!r}")
            else:
                frame, twist, prefix = c.unstamped_frame_id, msg, ""
            v = _vector3(getattr(twist, "linear", None), prefix + "linear")
            w = _vector3(getattr(twist, "angular", None), prefix + "angular")
            v, cv = _bounded_norm(v, MAX_LINEAR_RATE, c.max_linear_speed, prefix + "linear",
                                  "m/s")
            w, cw = _bounded_norm(w, MAX_ANGULAR_RATE, c.max_angular_speed,
                                  prefix + "angular", "rad/s")
        except InputRejected as exc:
            self._refuse(channel, exc)
            raise
        self.clamped_inputs += int(cv) + int(cw)
        self._store(channel, _Channel(v, w, 0.0, 0.0, frame, now))

    def _on_scalar(self, msg, now: float, channel: str, limit: float) -> float:
        try:
            try:
                x = _number(msg.data, "data")
            except AttributeError:
                raise InputRejected("data", "missing field") from None
            arr, clamped = _bounded_norm(np.array([x]), MAX_ANGULAR_RATE, limit, "data",
                                         "rad/s")
        except InputRejected as exc:
            self._refuse(channel, exc)
            raise
        self.clamped_inputs += int(clamped)
        return float(arr[0])

    def on_sew_rate(self, msg, now: float) -> None:
        """A ``std_msgs/Float64``-like SEW angle rate [rad/s]; InputRejected if bad."""
        x = self._on_scalar(msg, now, "sew_rate", self.config.max_sew_rate)
        self._store("sew_rate", _Channel(_ZERO3, _ZERO3, x, 0.0, BASE_FRAME_ID, now))

    def on_scapula_rate(self, msg, now: float) -> None:
        """A ``std_msgs/Float64``-like scapula rate [rad/s] (used in scapula_mode 'rate')."""
        x = self._on_scalar(msg, now, "scapula_rate", self.config.max_scapula_rate)
        self._store("scapula_rate", _Channel(_ZERO3, _ZERO3, 0.0, x, BASE_FRAME_ID, now))

    def on_joy(self, msg, now: float) -> None:
        """A ``sensor_msgs/Joy``-like message, read through the mapping.

        With the dead-man button released the gamepad channel is dropped (no input).

        Raises:
            InputRejected: arrays too short for the mapping, non-finite or |axis| > 1 values,
                button values other than 0 and 1 (the channel is dropped).
        """
        joy = self.config.joy
        if not joy.enabled:
            return
        try:
            try:
                axes, buttons = list(msg.axes), list(msg.buttons)
            except (AttributeError, TypeError):
                raise InputRejected("axes", "missing axes or buttons") from None
            if len(buttons) < joy.buttons_needed:
                raise InputRejected(
                    "buttons", f"{len(buttons)} entries, the mapping reads index "
                               f"{joy.deadman_button} (dead-man button)")
            if len(axes) < joy.axes_needed:
                ch = JOY_CHANNELS[joy.axes.index(joy.axes_needed - 1)]
                raise InputRejected(
                    "axes", f"{len(axes)} entries, the mapping reads index "
                            f"{joy.axes_needed - 1} ({ch})")
            for i, b in enumerate(buttons):
                if isinstance(b, (bool, np.bool_)) or b not in (0, 1):
                    raise InputRejected(f"buttons[{i}]", f"expected 0 or 1, got {b!r}")
            rates = np.zeros(len(JOY_CHANNELS))
            for k, idx in enumerate(joy.axes):
                if idx < 0:
                    continue
                a = _number(axes[idx], f"axes[{idx}]")
                if abs(a) > 1.0 + _AXIS_TOLERANCE:
                    raise InputRejected(f"axes[{idx}]", f"{a:.4g} outside [-1, 1]")
                mag = max(0.0, min(1.0, abs(a)) - joy.deadzone) / (1.0 - joy.deadzone)
                rates[k] = math.copysign(mag, a) * joy.scales[k]
        except InputRejected as exc:
            self._refuse("joy", exc)
            raise
        if buttons[joy.deadman_button] != 1:
            self._channels.pop("joy", None)
            return
        c = self.config
        v, cv = _bounded_norm(rates[0:3], math.inf, c.max_linear_speed, "", "")
        w, cw = _bounded_norm(rates[3:6], math.inf, c.max_angular_speed, "", "")
        sew = max(-c.max_sew_rate, min(c.max_sew_rate, rates[6]))
        xi = max(-c.max_scapula_rate, min(c.max_scapula_rate, rates[7]))
        self.clamped_inputs += int(cv) + int(cw) + int(sew != rates[6]) + int(xi != rates[7])
        self._store("joy", _Channel(v, w, sew, xi, joy.frame_id, now))

    def on_joint_state(self, q, now: float) -> None:
        """The measured joint angles [rad] (8, joint order; already validated)."""
        self._q = np.array(q, dtype=float)
        self._q_time = now

    def on_solver_status(self, reconstructing: Mapping[str, bool], joint_limit_active: bool,
                         now: float) -> None:
        """The TPIK solver's flags: reconstructing per library task name, joint limit."""
        self._status = ({t: bool(reconstructing.get(t, False)) for t in TASK_NAMES},
                        bool(joint_limit_active))
        self._status_time = now

    def on_status(self, msg, now: float) -> None:
        """A ``TpikStatus``-like message (task_names, reconstructing, joint_limit_active).

        Raises:
            InputRejected: arrays of different lengths or an unknown task name (ignored).
        """
        try:
            names, recon = list(msg.task_names), list(msg.reconstructing)
            limit = msg.joint_limit_active
        except (AttributeError, TypeError):
            raise InputRejected("task_names", "missing fields") from None
        if len(names) != len(recon):
            raise InputRejected("reconstructing",
                                f"{len(recon)} entries for {len(names)} task names")
        unknown = [n for n in names if n not in _FROM_STATUS]
        if unknown:
            raise InputRejected("task_names", f"unknown tasks {unknown}")
        self.on_solver_status({_FROM_STATUS[n]: bool(r) for n, r in zip(names, recon,
                                                                        strict=True)},
                              bool(limit), now)

    # -- helpers --------------------------------------------------------------------------
    def _measure(self, q: np.ndarray) -> _Measured:
        kin = self.model.evaluate(q[None])
        return _Measured(float(q[0]), kin.handle_position[0].copy(),
                         kin.handle_rotation[0].copy(), float(kin.sew_angle[0]))

    def _anchor(self, m: _Measured) -> None:
        """Freeze every target at the measured pose (the SEW target only where phi is
        defined)."""
        lim = self.model.limits
        self._targets = TaskTargets(
            scapula=min(max(m.xi, float(lim.safe_lower[0])), float(lim.safe_upper[0])),
            handle_position=_within_reach(m.p),
            handle_rotation=m.R.copy(),
            sew_angle=m.phi if math.isfinite(m.phi) else None,
        )
        self._anchor_pending = False

    def _inputs(self, now: float, R: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray,
                                                           float, float]:
        """(any fresh channel, v [m/s], w [rad/s], sew rate, scapula rate), base frame,
        summed over the fresh channels and clamped to the speed limits."""
        c = self.config
        v = np.zeros(3)
        w = np.zeros(3)
        sew = xi = 0.0
        fresh = False
        for ch in self._channels.values():
            if now - ch.time > c.input_timeout:
                continue
            fresh = True
            if ch.frame == HANDLE_FRAME_ID:
                v += R @ ch.linear
                w += R @ ch.angular
            else:
                v += ch.linear
                w += ch.angular
            sew += ch.sew
            xi += ch.scapula
        v, _ = _bounded_norm(v, math.inf, c.max_linear_speed, "", "")
        w, _ = _bounded_norm(w, math.inf, c.max_angular_speed, "", "")
        sew = max(-c.max_sew_rate, min(c.max_sew_rate, sew))
        xi = max(-c.max_scapula_rate, min(c.max_scapula_rate, xi))
        return fresh, v, w, sew, xi

    def _status_flags(self, now: float) -> tuple[dict[str, bool], bool]:
        if self._status is None or now - self._status_time > self.config.status_timeout:
            return dict.fromkeys(TASK_NAMES, False), False
        return self._status

    def _leads(self, m: _Measured) -> dict[str, float]:
        t = self._targets
        out = dict.fromkeys(TASK_NAMES, math.nan)
        if t is None:
            return out
        out["scapula"] = abs(t.scapula - m.xi)
        out["position"] = _norm(t.handle_position - m.p)
        out["rotation"] = _norm(so3.rotation_error(t.handle_rotation, m.R))
        if t.sew_angle is not None and math.isfinite(m.phi):
            out["sew"] = abs(so3.wrap_angle(t.sew_angle - m.phi))
        return out

    def frozen_targets(self) -> TaskTargets | None:
        """Targets at the latest measured pose with zero rates (None before any joint state);
        what to send last, e.g. on shutdown, so that the arm stops where it is."""
        if self._q is None:
            return None
        self._anchor(self._measure(self._q))
        self.state = FROZEN
        return _copy(self._targets)

    # -- the tick -------------------------------------------------------------------------
    def tick(self, now: float) -> TeleopOutput:
        """Integrate the inputs over the time since the last tick (at most two periods)."""
        c = self.config
        last, self._last_tick = self._last_tick, now
        dt = c.period if last is None else min(max(now - last, 0.0), 2.0 * c.period)
        if self._q is None:
            self.state = WAITING
            return TeleopOutput(None, WAITING)
        if now - self._q_time > c.joint_state_timeout:
            self._anchor_pending = True
            self.state = STALE_JOINT_STATES
            return TeleopOutput(_copy(self._targets), STALE_JOINT_STATES)
        m = self._measure(self._q)
        fresh, v, w, sew_rate, xi_rate = self._inputs(now, m.R)
        if self._anchor_pending or self._targets is None or (not fresh and self.state == ACTIVE):
            self._anchor(m)  # first joint state, joint states back, or input timeout
        if not fresh:
            self.state = FROZEN
            return TeleopOutput(_copy(self._targets), FROZEN, dict.fromkeys(TASK_NAMES, False),
                                self._leads(m))
        self.state = ACTIVE
        t = self._targets
        if t.sew_angle is None and math.isfinite(m.phi):
            t.sew_angle = m.phi  # phi became defined again: start from where it is
        if c.scapula_mode == "rhythm":
            goal = self._rhythm.sample(0.0, self._q)[0]
            step = max(-c.max_scapula_rate * dt, min(c.max_scapula_rate * dt, goal - t.scapula))
            xi_rate = step / dt if dt > 0.0 else 0.0
        recon, joint_limit = self._status_flags(now)
        leads = self._leads(m)
        held = dict.fromkeys(TASK_NAMES, False)
        rates = {"scapula": xi_rate, "position": v, "rotation": w, "sew": sew_rate}
        for i, task in enumerate(TASK_NAMES):
            if task == "sew" and (t.sew_angle is None or not math.isfinite(m.phi)):
                rates["sew"] = 0.0  # phi undefined (straight arm): hold the SEW target
                continue
            moving = bool(np.any(rates[task]))
            held[task] = c.anti_windup and moving and (
                recon[task] or joint_limit or leads[task] > c.error_bound[i])
            if held[task]:  # re-anchor; this period's input goes as feed-forward only
                _set(t, task, _value(task, m))
            else:
                _set(t, task, _advance(task, _get(t, task), rates[task], dt))
            if c.anti_windup:
                _set(t, task, _clamp_lead(task, _get(t, task), _value(task, m), c.max_lead[i]))
        # the validity envelope of a TaskCommand
        lim = self.model.limits
        lo, hi = float(lim.safe_lower[0]), float(lim.safe_upper[0])
        if not lo <= t.scapula <= hi:
            t.scapula = min(max(t.scapula, lo), hi)
            rates["scapula"] = 0.0
        t.handle_position = _within_reach(t.handle_position)
        out = _copy(t)
        out.scapula_rate = float(rates["scapula"])
        out.handle_linear_velocity = np.array(rates["position"], dtype=float)
        out.handle_angular_velocity = np.array(rates["rotation"], dtype=float)
        out.sew_rate = float(rates["sew"])
        return TeleopOutput(out, ACTIVE, held, self._leads(m))


# ============================================================================ task algebra
def _value(task: str, m: _Measured):
    return {"scapula": m.xi, "position": m.p, "rotation": m.R, "sew": m.phi}[task]


_ATTR = {"scapula": "scapula", "position": "handle_position", "rotation": "handle_rotation",
         "sew": "sew_angle"}


def _get(t: TaskTargets, task: str):
    return getattr(t, _ATTR[task])


def _set(t: TaskTargets, task: str, value) -> None:
    setattr(t, _ATTR[task], value.copy() if isinstance(value, np.ndarray) else float(value))


def _advance(task: str, target, rate, dt: float):
    """The target moved by ``rate`` [m/s or rad/s] for ``dt`` [s] (rotation: base frame)."""
    if task == "position":
        return target + np.asarray(rate) * dt
    if task == "rotation":
        return so3.exp(np.asarray(rate) * dt) @ target
    if task == "sew":
        return so3.wrap_angle(target + rate * dt)
    return target + rate * dt


def _clamp_lead(task: str, target, measured, max_lead: float):
    """``target`` moved toward ``measured`` so that it leads it by at most ``max_lead``."""
    if task == "position":
        d = target - measured
        n = _norm(d)
        return target if n <= max_lead else measured + d * (max_lead / n)
    if task == "rotation":
        e = so3.rotation_error(target, measured)
        n = _norm(e)
        return target if n <= max_lead else so3.exp(e * (max_lead / n)) @ measured
    d = so3.wrap_angle(target - measured) if task == "sew" else target - measured
    if abs(d) <= max_lead:
        return target
    out = measured + math.copysign(max_lead, d)
    return so3.wrap_angle(out) if task == "sew" else out


def _within_reach(p: np.ndarray) -> np.ndarray:
    """``p`` [m] pulled inside the TaskCommand envelope |p| <= MAX_TARGET_DISTANCE."""
    n = _norm(p)
    r = MAX_TARGET_DISTANCE - _DISTANCE_MARGIN
    return p * (r / n) if n > r else p.copy()


def _copy(t: TaskTargets | None) -> TaskTargets | None:
    """Absolute targets of ``t`` with zero rates (independent arrays)."""
    if t is None:
        return None
    return TaskTargets(scapula=t.scapula, handle_position=t.handle_position.copy(),
                       handle_rotation=t.handle_rotation.copy(), sew_angle=t.sew_angle)


# ============================================================================ messages
def blank_command() -> SimpleNamespace:
    """A TaskCommand-like object with every field zero (the in-process runner and tests use
    it where the node uses ``mgaxos_msgs/msg/TaskCommand``)."""
    def vec(*keys):
        return SimpleNamespace(**dict.fromkeys(keys, 0.0))

    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id=""),
        scapula_elevation=0.0, handle_position=vec("x", "y", "z"),
        handle_orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0), sew_angle=0.0,
        scapula_rate=0.0, handle_linear_velocity=vec("x", "y", "z"),
        handle_angular_velocity=vec("x", "y", "z"), sew_rate=0.0,
        scapula_active=False, handle_position_active=False, handle_rotation_active=False,
        sew_active=False,
    )


def checked_command(targets: TaskTargets, msg, limits) -> ValidatedCommand:
    """Fill the TaskCommand-like ``msg`` in place (frame ``mgaxos_base``; the stamp is the
    caller's) from ``targets`` and check it with the TPIK node's own validation.

    Returns what the TPIK node will make of it; raises :class:`CommandRejected` (naming the
    field) if it would refuse it, so that such a message is never sent.
    """
    msg.header.frame_id = BASE_FRAME_ID
    targets_to_command(targets, msg)
    return command_to_targets(msg, limits)


def status_from_result(result) -> tuple[dict[str, bool], bool]:
    """The TPIK status flags (reconstructing per task, joint limit) of a TpikResult, as the
    node receives them in TpikStatus."""
    return ({t: bool(result.reconstructing[i]) for i, t in enumerate(TASK_NAMES)},
            bool(np.any(result.joint_limited)))


def as_twist(linear: Sequence[float] = (0.0, 0.0, 0.0),
             angular: Sequence[float] = (0.0, 0.0, 0.0),
             frame_id: str | None = BASE_FRAME_ID) -> SimpleNamespace:
    """A TwistStamped-like (``frame_id`` given) or Twist-like (``frame_id`` None) object, for
    plain callers (the in-process runner, tests)."""
    def vec(values):
        x, y, z = (float(c) for c in values)
        return SimpleNamespace(x=x, y=y, z=z)

    twist = SimpleNamespace(linear=vec(linear), angular=vec(angular))
    if frame_id is None:
        return twist
    return SimpleNamespace(header=SimpleNamespace(frame_id=frame_id), twist=twist)
