"""The campaign's circle primitive (the library's primitives have no circle)."""

from __future__ import annotations

import math

import numpy as np

from mgaxos_trajectory.primitives import (
    MAX_POSITION,
    TrajectoryError,
    _finite_scalar,
    _finite_vector,
)


class CircularMove:
    """Handle moving on a circle, base frame 0 [m, rad, s].

    p(t) = c + r (cos th u + sin th w), v(t) = r dth/dt (-sin th u + cos th w), with
    th = angular_rate * clip(t - start_time, 0, duration) [rad], u = (start - c) / r and
    w = n x u (n the unit normal): the motion starts at ``start``, turns about ``normal``
    (right-hand rule; a negative rate turns the other way) and holds its end point after
    ``duration`` (rate 0 outside the motion). ``center`` is first moved along the normal into
    the plane through ``start``, so r is the distance from ``start`` to the axis.

    Args:
        start: (3,) start position [m].
        center: (3,) a point of the circle's axis [m].
        normal: (3,) axis direction, non-zero.
        angular_rate: dth/dt [rad/s], non-zero.
        duration: [s] > 0, or None for an unbounded motion (turning forever).
        start_time: [s].

    Raises:
        TrajectoryError: naming the offending field (non-finite, zero normal or rate, zero
            radius, or a speed or turn angle that overflows).
    """

    def __init__(self, start, center, normal, angular_rate, duration=None, *,
                 start_time=0.0) -> None:
        self.start = _finite_vector(start, "start")
        center = _finite_vector(center, "center")
        for name, v in (("start", self.start), ("center", center)):
            if np.max(np.abs(v)) > MAX_POSITION:  # the bounds of the library's primitives
                raise TrajectoryError(f"{name} must be within {MAX_POSITION} m, got {v}")
        n = _finite_vector(normal, "normal")
        nn = math.hypot(*n)
        if not (math.isfinite(nn) and nn > 0.0):
            raise TrajectoryError(f"normal must be a non-zero finite vector, got {normal!r}")
        n = n / nn
        self.rate = _finite_scalar(angular_rate, "angular_rate")
        if self.rate == 0.0:
            raise TrajectoryError("angular_rate must be non-zero (use a hold)")
        self.start_time = _finite_scalar(start_time, "start_time")
        with np.errstate(over="ignore", invalid="ignore"):
            r0 = self.start - center
            if not np.all(np.isfinite(r0)):
                raise TrajectoryError("center is too far from start (overflow)")
            self.center = center + n * float(r0 @ n)
            r0 = self.start - self.center
        self.radius = math.hypot(*r0)
        if not (math.isfinite(self.radius) and self.radius > 1e-9):
            raise TrajectoryError(f"center must lie off start (radius {self.radius} m)")
        self.u = r0 / self.radius
        self.w = np.cross(n, self.u)
        self.normal = n
        if not math.isfinite(self.radius * self.rate):
            raise TrajectoryError("angular_rate * radius (the speed) must be finite")
        self._period = 2.0 * math.pi / abs(self.rate)
        if duration is None:
            self.duration = None
            self._end = None
        else:
            T = _finite_scalar(duration, "duration")
            if T <= 0.0:
                raise TrajectoryError(f"duration must be > 0 s, got {T}")
            if not math.isfinite(self.rate * T):
                raise TrajectoryError("angular_rate * duration (the turn angle) must be finite")
            self.duration = T
            self._end = self._point(self._angle(T))

    @property
    def speed(self) -> float:
        """Path speed r |dth/dt| [m/s]."""
        return self.radius * abs(self.rate)

    @property
    def end_time(self) -> float:
        return math.inf if self.duration is None else self.start_time + self.duration

    def _angle(self, elapsed: float) -> float:
        """Turn angle [rad] after ``elapsed`` seconds, reduced modulo one turn (no overflow)."""
        return self.rate * math.fmod(elapsed, self._period)

    def _point(self, th: float) -> np.ndarray:
        return self.center + self.radius * (math.cos(th) * self.u + math.sin(th) * self.w)

    def sample(self, t: float, q=None, qd=None) -> tuple[np.ndarray, np.ndarray]:
        t = float(t)
        if not math.isfinite(t):
            raise TrajectoryError(f"t must be finite, got {t}")
        elapsed = t - self.start_time
        if not math.isfinite(elapsed):  # t and start_time of opposite signs near 1e308
            elapsed = math.fmod(t, self._period) - math.fmod(self.start_time, self._period)
            if t < self.start_time:
                elapsed = -abs(elapsed) - 1.0
        if elapsed <= 0.0:
            return self.start.copy(), np.zeros(3)
        if self.duration is not None and elapsed >= self.duration:
            return self._end.copy(), np.zeros(3)
        th = self._angle(elapsed)
        c, s = math.cos(th), math.sin(th)
        return self._point(th), (self.radius * self.rate) * (c * self.w - s * self.u)

