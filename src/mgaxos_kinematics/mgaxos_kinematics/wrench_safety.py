"""The wearer's sensors and the safety decisions on them, without ROS (issue 24, "Safety").

A person is strapped into the arm, so the wrench inputs decide when it must not move:

* :func:`read_wrench_message` checks one ``geometry_msgs/msg/WrenchStamped``-like message
  (duck-typed: ``header.frame_id``, ``header.stamp.sec / .nanosec``, ``wrench.force.x..z``,
  ``wrench.torque.x..z``) and refuses it with :class:`WrenchRejected` naming the field: a wrong
  frame (``header.frame_id 'mgaxos_link4' is not 'mgaxos_upper_arm_sensor'``: the sensor's
  ``SENSOR_LINKS`` name), a bad stamp or one too far ahead of this node's clock, a non-number
  or non-finite value (``wrench.force.y is not finite``), an absurd magnitude (beyond the
  sensors' range: a broken cable or a wrong scale, or a sensor at its stop).
* :class:`WrenchFreshness`: per sensor the time of the last accepted reading; older than
  ``timeout`` (or none yet), the node **holds** the arm (zero velocity) as it does for stale
  joint states, and moves again by itself when the readings are back; the reason names the
  sensor.
* :class:`ProtectiveStop`: a **latch**, set when a sensor's force or torque exceeds its
  protective threshold, with the reason (sensor, value, threshold): zero velocity until
  :meth:`ProtectiveStop.resume`, which is refused while the wrench is still above it.
* :class:`WrenchInputs` holds the three latest readings with the above, as the wearer node
  uses them; a reading refused as beyond the sensors' range also latches the stop (it may be
  a real over-force at a sensor's stop, and a refused reading alone would only hold the arm
  until the next good one).

**What the stop checks, and why.** The compensated wrench of :class:`~.wrench_chain.
WrenchChain` (``chain.compensated_magnitudes``): the reading after bias removal and gravity
compensation, before the low-pass, the deadband and the saturation. That is the best estimate
of the force between the wearer and the arm: the raw reading would count the sensor's offset
and the cuff's weight as a force on the person, the filter delays and lowers a peak (an 8 ms
lag at 20 Hz), and the saturation clips at 100 N, below the thresholds, so a check after it
would never trip. No debounce: one sample over the threshold latches.

**Defaults and their reasons** (:class:`SafetyConfig`; the node parameters
``protective_stop.*`` and ``sensors.*``):

* protective force thresholds, upper arm 150 N, forearm 160 N, handle 140 N: the quasi-static
  contact limits of ISO/TS 15066:2016 (Table A.2: upper arm and elbow 150 N, lower arm and
  wrist 160 N, hand and fingers 140 N; the values as recalled here: check them against the
  standard). A cuff spreads its force over more skin than the standard's contact, so this is
  conservative there. They are well below the sensors' range (MAX_SENSOR_FORCE, 500 N) and
  above what a wearer does on purpose: the simulated wearer saturates at 60 N, and a firm
  push while guiding an arm is a few tens of newtons (an assumption). A wearer pushing hard
  into a virtual wall can reach them: the stop then latches, the safe side.
* protective torque thresholds, 15 / 16 / 14 N m: the force thresholds at a lever of 0.1 m,
  about a cuff's half length or a hand's grip (an assumption: the standard gives no torques),
  above a forearm's voluntary pronation torque of a few N m and below the sensors' 50 N m.
* ``sensors.timeout`` 0.05 s: five periods of a 100 Hz sensor stream, fifty at 1 kHz; half
  the joint-state timeout, since a haptic loop acts on these readings directly.
* ``sensors.max_stamp_lead`` 0.1 s: the sensors are on the control computer, on its clock; a
  stamp further ahead is a broken driver or clock (and would hide later readings as out of
  order). ``sensors.max_stamp_age`` 0.5 s (0: not checked): a reading that old when it arrives
  was held up somewhere and is not what the arm feels now.

Times: ``now`` arguments are on one monotonic clock [s] (receive times: freshness);
``stamp_now`` is this node's clock in the stamps' time base [s] (ROS time: stamp checks).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .dh import SENSOR_LINKS, SENSOR_NAMES
from .wrench_chain_config import (
    DEFAULT_STOP_FORCE,
    DEFAULT_STOP_TORQUE,
    MessageLimits,
    ProtectiveStopConfig,
    SafetyConfig,
    WrenchConfigError,
    _number,
)

__all__ = [
    "DEFAULT_STOP_FORCE",
    "DEFAULT_STOP_TORQUE",
    "MessageLimits",
    "ProtectiveStop",
    "ProtectiveStopConfig",
    "SafetyConfig",
    "WrenchFreshness",
    "WrenchInputs",
    "WrenchRejected",
    "read_wrench_message",
]

_INDEX = {name: i for i, name in enumerate(SENSOR_NAMES)}
_PARTS = (("force", "N"), ("torque", "N m"))


# ============================================================================ messages
class WrenchRejected(ValueError):
    """A sensor message is refused: ``sensor``, ``field`` (the message field), ``reason``;
    ``out_of_range``: refused for a magnitude beyond the sensors' range."""

    def __init__(self, sensor: str, field_name: str, reason: str,
                 out_of_range: bool = False) -> None:
        super().__init__(f"{sensor}: {field_name} {reason}")
        self.sensor, self.field, self.reason = sensor, field_name, reason
        self.out_of_range = out_of_range


def _get(obj, path: str, sensor: str):
    for part in path.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise WrenchRejected(sensor, path, "is missing") from None
    return obj


def _value(obj, name: str, path: str, sensor: str) -> float:
    try:
        v = getattr(obj, name)
    except AttributeError:
        raise WrenchRejected(sensor, path, "is missing") from None
    if type(v) is not float:  # the usual case is a float: the checks below are for the rest
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
            raise WrenchRejected(sensor, path, f"is not a number: {v!r}")
        try:
            v = float(v)
        except OverflowError:
            raise WrenchRejected(sensor, path, "is not finite (beyond any float)") from None
    if not math.isfinite(v):
        raise WrenchRejected(sensor, path, f"is not finite ({v})")
    return v


def _stamp(msg, sensor: str) -> float:
    stamp = _get(msg, "header.stamp", sensor)
    sec, nsec = _get(stamp, "sec", sensor), _get(stamp, "nanosec", sensor)
    ok = all(isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))
             for v in (sec, nsec))
    if not ok or sec < 0 or not 0 <= nsec < 1_000_000_000:
        raise WrenchRejected(sensor, "header.stamp", f"is not a valid time ({sec!r}, {nsec!r})")
    return int(sec) + 1e-9 * int(nsec)


def read_wrench_message(msg, sensor: str, limits: MessageLimits | None = None, *,
                        stamp_now: float | None = None,
                        previous_stamp: float | None = None) -> tuple[float, tuple[float, ...]]:
    """Check a WrenchStamped-like message of ``sensor`` (a SENSOR_NAMES name).

    Checks, in order (the first failure is raised): ``header.frame_id`` is the sensor's
    SENSOR_LINKS name; ``header.stamp`` is a valid time, and unless it is zero (unstamped,
    e.g. ``ros2 topic pub``): with ``stamp_now`` given, at most ``max_stamp_lead`` ahead of it
    and (``max_stamp_age`` > 0) at most that old; not older than ``previous_stamp`` (the last
    accepted reading's); each of the six values a finite number; |f| <= ``max_force``, |m| <=
    ``max_torque``.

    Returns:
        (stamp [s], (fx, fy, fz, mx, my, mz) [N, N m], sensor frame).

    Raises:
        WrenchRejected: naming the sensor and the field, e.g. ``forearm: wrench.force.y is
            not finite (nan)``; ``out_of_range`` set for an absurd magnitude.
    """
    if sensor not in SENSOR_LINKS:
        raise ValueError(f"unknown sensor {sensor!r} (known: {', '.join(SENSOR_NAMES)})")
    lim = limits if limits is not None else _DEFAULT_LIMITS
    try:  # the usual message, read at once (several thousand a second)
        h, w = msg.header, msg.wrench
        frame, sec, nsec = h.frame_id, h.stamp.sec, h.stamp.nanosec
        f, t = w.force, w.torque
        fx, fy, fz, mx, my, mz = f.x, f.y, f.z, t.x, t.y, t.z
        usual = frame == SENSOR_LINKS[sensor] and type(sec) is int and type(nsec) is int \
            and sec >= 0 and 0 <= nsec < 1_000_000_000 \
            and type(fx) is type(fy) is type(fz) is type(mx) is type(my) is type(mz) is float \
            and math.isfinite(fx + fy + fz + mx + my + mz)
    except AttributeError:
        usual = False
    if usual:
        stamp = sec + 1e-9 * nsec
    else:  # the same checks, one by one, to name the field at fault
        stamp, (fx, fy, fz, mx, my, mz) = _read_slowly(msg, sensor)
    if stamp > 0.0:
        _check_stamp(stamp, sensor, lim, stamp_now, previous_stamp)
    if fx * fx + fy * fy + fz * fz > lim.max_force * lim.max_force:
        raise WrenchRejected(sensor, "wrench.force", f"|f| = {math.hypot(fx, fy, fz):.1f} N "
                             f"exceeds sensors.max_force {lim.max_force:g} N: an absurd "
                             "reading", out_of_range=True)
    if mx * mx + my * my + mz * mz > lim.max_torque * lim.max_torque:
        raise WrenchRejected(sensor, "wrench.torque", f"|m| = {math.hypot(mx, my, mz):.1f} "
                             f"N m exceeds sensors.max_torque {lim.max_torque:g} N m: an "
                             "absurd reading", out_of_range=True)
    return stamp, (fx, fy, fz, mx, my, mz)


def _read_slowly(msg, sensor: str) -> tuple[float, tuple[float, ...]]:
    """Frame, stamp and values of a message, checked one by one (WrenchRejected naming the
    first field at fault, in the order of read_wrench_message's docstring)."""
    frame = _get(msg, "header.frame_id", sensor)
    if frame != SENSOR_LINKS[sensor]:
        raise WrenchRejected(sensor, "header.frame_id", f"{frame!r} is not "
                             f"{SENSOR_LINKS[sensor]!r}")
    stamp = _stamp(msg, sensor)
    force = _get(msg, "wrench.force", sensor)
    torque = _get(msg, "wrench.torque", sensor)
    values = tuple(_value(force, k, f"wrench.force.{k}", sensor) for k in "xyz") + \
        tuple(_value(torque, k, f"wrench.torque.{k}", sensor) for k in "xyz")
    return stamp, values


def _check_stamp(stamp: float, sensor: str, lim: MessageLimits, stamp_now: float | None,
                 previous_stamp: float | None) -> None:
    if stamp_now is not None and stamp - stamp_now > lim.max_stamp_lead:
        raise WrenchRejected(sensor, "header.stamp", f"is {stamp - stamp_now:.3f} s ahead "
                             f"of this node's clock (sensors.max_stamp_lead "
                             f"{lim.max_stamp_lead:g} s)")
    if stamp_now is not None and lim.max_stamp_age > 0.0 \
            and stamp_now - stamp > lim.max_stamp_age:
        raise WrenchRejected(sensor, "header.stamp", f"is {stamp_now - stamp:.3f} s old "
                             f"(sensors.max_stamp_age {lim.max_stamp_age:g} s)")
    if previous_stamp is not None and stamp < previous_stamp:
        raise WrenchRejected(sensor, "header.stamp", f"is older than the previous "
                             f"reading's ({stamp:.9f} s < {previous_stamp:.9f} s)")


_DEFAULT_LIMITS = MessageLimits()


# ============================================================================ freshness
class WrenchFreshness:
    """Per sensor the time [s, monotonic] of the last accepted reading.

    ``fresh(now)`` is False when any sensor has none or one older than ``timeout`` [s];
    :meth:`stale` names them.
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = _number(timeout, "sensors.timeout", 0.0, math.inf, low_open=True,
                               unit="s")
        self.times = [-math.inf] * len(SENSOR_NAMES)

    def accept(self, sensor: str, now: float) -> None:
        self.times[_INDEX[sensor]] = now

    def reset(self) -> None:
        """Forget every reading (as at the start)."""
        self.times = [-math.inf] * len(SENSOR_NAMES)

    def fresh(self, now: float) -> bool:
        return now - min(self.times) <= self.timeout

    def stale(self, now: float) -> str | None:
        """Why the readings are not fresh (every stale sensor named), or None."""
        if self.fresh(now):
            return None
        parts = []
        for name, t in zip(SENSOR_NAMES, self.times, strict=True):
            if t == -math.inf:
                parts.append(f"no {name} wrench received yet")
            elif now - t > self.timeout:
                parts.append(f"the {name} wrench is {now - t:.3f} s old")
        return f"{'; '.join(parts)} (sensors.timeout {self.timeout:g} s)"


# ============================================================================ protective stop
class ProtectiveStop:
    """The protective stop's latch over the compensated wrench (see the module docstring).

    Each period :meth:`check` takes the (3, 2) |f| [N], |m| [N m] of the compensated wrench
    (``WrenchChain.compensated_magnitudes``): the first value above its threshold (or not a
    number) latches the stop with the reason, e.g. ``forearm force 183.2 N above its
    protective threshold 160 N (protective_stop.forearm.force)``. Keep checking while it is
    latched: :meth:`resume` decides on the last values checked, and refuses while one is still
    above its threshold.
    """

    def __init__(self, config: ProtectiveStopConfig | None = None) -> None:
        self.config = c = config if config is not None else ProtectiveStopConfig()
        self._limits = [v for n in SENSOR_NAMES for v in (c.force[n], c.torque[n])]
        self._last = [0.0] * len(self._limits)
        self.latched = False
        self.reason: str | None = None
        #: times the stop latched since it was made
        self.trips = 0

    def over(self, values=None) -> str | None:
        """The first threshold exceeded by ``values`` (flat |f|, |m| per sensor; default the
        last checked), or None."""
        values = self._last if values is None else values
        for i, (v, limit) in enumerate(zip(values, self._limits, strict=True)):
            if not v <= limit:
                name = SENSOR_NAMES[i // 2]
                what, unit = _PARTS[i % 2]
                return (f"{name} {what} {v:.1f} {unit} above its protective threshold "
                        f"{limit:g} {unit} (protective_stop.{name}.{what})")
        return None

    def check(self, magnitudes) -> bool:
        """Latch if a magnitude (3, 2) exceeds its threshold; returns whether latched."""
        values = np.ravel(magnitudes).tolist()
        if len(values) != len(self._limits):
            raise ValueError(f"magnitudes (3, 2) expected, got {np.shape(magnitudes)}")
        self._last = values
        if not self.latched:
            for v, limit in zip(values, self._limits, strict=True):
                if not v <= limit:
                    self.trip(self.over(values))
                    break
        return self.latched

    def trip(self, reason: str) -> None:
        """Latch with ``reason`` (kept if already latched: the first cause is what counts)."""
        if not self.latched:
            self.latched, self.reason = True, reason
            self.trips += 1

    def resume(self) -> str | None:
        """Release the latch: None if released (or not latched), else why not."""
        if not self.latched:
            return None
        over = self.over()
        if over is not None:
            return f"resume refused: {over}, still"
        self.latched, self.reason = False, None
        return None


# ============================================================================ the inputs
class WrenchInputs:
    """The three sensors' latest readings and the decisions on them, for the wearer node.

    Per message, :meth:`on_message` (refused ones raise WrenchRejected, counted; the reading
    before stays, and ages). Per control period: :meth:`gate` (None: the arm may move; else
    the reason for zero velocity), the chain on ``raw``, then :meth:`check` with the chain's
    ``compensated_magnitudes``, stopped or not. :meth:`resume` releases a protective stop.

    Attributes:
        raw: (3, 6) the last accepted reading of each sensor [N, N m], sensor frames.
        rejected: per sensor, messages refused; last_rejection: the last reason.
    """

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = c = config if config is not None else SafetyConfig()
        self.raw = np.zeros((len(SENSOR_NAMES), 6))
        self.freshness = WrenchFreshness(c.timeout)
        self.stop = ProtectiveStop(c.protective_stop)
        self.rejected = [0] * len(SENSOR_NAMES)
        self.last_rejection: str | None = None
        self._stamps: list[float | None] = [None] * len(SENSOR_NAMES)
        self._out_of_range = [False] * len(SENSOR_NAMES)

    def on_message(self, sensor: str, msg, now: float, stamp_now: float | None = None) -> None:
        """Check and keep one message of ``sensor``, received at ``now`` [s, monotonic];
        ``stamp_now``: this node's clock in the stamps' time base (None: no stamp checks).

        Raises:
            WrenchRejected: naming the field. One beyond the sensors' range also latches the
                protective stop.
        """
        if sensor not in _INDEX:
            raise ValueError(f"unknown sensor {sensor!r} (known: {', '.join(SENSOR_NAMES)})")
        i = _INDEX[sensor]
        try:
            stamp, values = read_wrench_message(msg, sensor, self.config.messages,
                                                stamp_now=stamp_now,
                                                previous_stamp=self._stamps[i])
        except WrenchRejected as exc:
            self.rejected[i] += 1
            self.last_rejection = str(exc)
            if exc.out_of_range:
                self._out_of_range[i] = True
                self.stop.trip(f"{exc} (refused: a sensor at its stop may be a real "
                               "over-force)")
            raise
        self.raw[i] = values
        if stamp > 0.0:
            self._stamps[i] = stamp
        self._out_of_range[i] = False
        self.freshness.accept(sensor, now)

    def gate(self, now: float) -> str | None:
        """Why the arm must not move now (protective stop first, then stale readings)."""
        if self.stop.latched:
            return f"protective stop: {self.stop.reason} (call ~/resume to release)"
        return self.freshness.stale(now)

    def check(self, magnitudes) -> bool:
        """The protective stop's check of this period's compensated |f|, |m| (3, 2)."""
        return self.stop.check(magnitudes)

    def resume(self, now: float) -> str | None:
        """Release a protective stop: None if released (or none latched), else why not:
        a sensor's last reading was beyond its range, a sensor is stale (the last values
        checked would not be the wrench now), or a wrench is still above its threshold."""
        if not self.stop.latched:
            return None
        for name, bad in zip(SENSOR_NAMES, self._out_of_range, strict=True):
            if bad:
                return f"resume refused: the last {name} reading was beyond the sensors' range"
        stale = self.freshness.stale(now)
        if stale is not None:
            return f"resume refused: {stale}"
        return self.stop.resume()

    def reconfigure(self, config: SafetyConfig) -> None:
        """New limits, timeout and thresholds at once; the readings, their times and a latched
        stop (with its reason) are kept."""
        if not isinstance(config, SafetyConfig):
            raise WrenchConfigError("config", f"must be a SafetyConfig, got {config!r}")
        stop = ProtectiveStop(config.protective_stop)
        stop.latched, stop.reason, stop.trips = self.stop.latched, self.stop.reason, \
            self.stop.trips
        stop._last = self.stop._last
        freshness = WrenchFreshness(config.timeout)
        freshness.times = self.freshness.times
        self.config, self.stop, self.freshness = config, stop, freshness
