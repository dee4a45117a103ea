"""Settings of the teleoperation logic (no rclpy): the config, the gamepad mapping and the
node's parameters, validated as a whole.

:func:`teleop_param_specs` lists the teleop node's parameters (defaults from
:class:`TeleopConfig`, :class:`JoyMapping` and mgaxos_kinematics.dh);
:func:`build_teleop_settings` validates a parameter set into :class:`TeleopSettings` (config
and kinematic model).

Units: SI (m, rad, s); frames ``mgaxos_base`` (frame 0) and ``mgaxos_handle`` (frame 8).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    MAX_ANGULAR_RATE,
    MAX_LINEAR_RATE,
    STATUS_TASK_NAMES,
)
from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengthError, LinkLengths
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.node_params import ParameterError, ParamSpec, merge_parameters
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.urdf import HANDLE_LINK

from .. import rhythm as rhythm_module

__all__ = [
    "HANDLE_FRAME_ID",
    "INPUT_FRAMES",
    "JOY_CHANNELS",
    "JoyMapping",
    "TeleopConfig",
    "TeleopSettings",
    "build_teleop_settings",
    "model_from_parameters",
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
#: Scapula modes.
SCAPULA_MODES = ("rhythm", "rate")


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
