"""The operator's input channels of the teleoperation logic (no rclpy): validated, clamped.

:class:`TeleopInputs` takes the handle twist (stamped or not), the SEW and scapula rates and a
gamepad (through the :class:`~.settings.JoyMapping`); each is a *channel* with the time it was
last received, and :meth:`TeleopInputs._inputs` sums the fresh ones in the base frame, clamped
to the speed limits (direction kept).

Refusals: NaN/inf, an absurd magnitude (above the TPIK node's ``MAX_LINEAR_RATE`` = 1 m/s or
``MAX_ANGULAR_RATE`` = 2 pi rad/s, the bounds of a valid TaskCommand's rates), a wrong frame
id, a Joy message too short for the mapping or with a button value other than 0/1, raise
:class:`InputRejected` naming the field; the channel is dropped, nothing reaches the targets.
Every produced target is within the TaskCommand validity envelope (scapula within joint 1's
safe range, |p_d| <= MAX_TARGET_DISTANCE), and the node checks each outgoing message with the
TPIK node's own validation (:func:`~.logic.checked_command`).

Units and frames as in :mod:`mgaxos_trajectory.teleop` (SI; base frame 0 unless a name says
otherwise; times from one monotonic clock [s]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    MAX_ANGULAR_RATE,
    MAX_LINEAR_RATE,
    CommandRejected,
)

from .settings import HANDLE_FRAME_ID, INPUT_FRAMES, JOY_CHANNELS, TeleopConfig

__all__ = ["InputRejected", "TeleopInputs"]

#: |axis| above 1 by more than this is refused (joy drivers report [-1, 1]).
_AXIS_TOLERANCE = 1e-3


class InputRejected(CommandRejected):
    """A teleoperation input is malformed or absurd; ``field`` names the offending field."""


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


# ============================================================================ the channels
class TeleopInputs:
    """The operator's input channels (base of :class:`~.logic.TeleopLogic`).

    Args:
        config: settings (speed limits, input timeout, gamepad mapping); see
            :class:`~.settings.TeleopConfig`.

    It keeps the counters ``rejected_inputs``, ``clamped_inputs`` and ``last_rejection``.
    """

    def __init__(self, config: TeleopConfig) -> None:
        self.config = config
        self._channels: dict[str, _Channel] = {}
        self.rejected_inputs = 0
        self.clamped_inputs = 0
        self.last_rejection: str | None = None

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
