"""What a lagging joint velocity servo still does after a command: the solver's model of it.

The TPIK solver commands joint velocities; a real servo follows them with a lag. The servo
is described by two datasheet figures, the same model as ``mgaxos_servo_sim.servo`` (which
this module must not import: the simulator depends on this package), per joint:

    dv/dt = clip((u - v) / tau, -a, a)     (tau > 0)
    dv/dt = a sign(u - v) until v = u       (tau = 0 with an acceleration limit a)
    v = u                                   (tau = 0, no acceleration limit: ideal servo)

with ``u`` the commanded velocity [rad/s], ``v`` the servo's velocity [rad/s], ``tau`` the
time constant [s] and ``a`` the acceleration limit [rad/s^2].

:class:`ServoLag` gives, per joint,

* :meth:`ServoLag.response`: the exact velocity and displacement after a time t with a
  constant command (used to predict the servo's velocity at the next control step from the
  commands the solver sent), and
* :meth:`ServoLag.carried`: the displacement the servo still makes if it is commanded zero
  from now on (the motion it carries). For a first-order servo it is ``tau v``; with an
  acceleration limit, ``sign(v) ((v^2 - (a tau)^2) / (2 a) + a tau^2)`` while ``|v| > a tau``.

Why the carried motion is what the guard must see: for a first-order servo, commanding the
change dq over one period dt (u = dq / dt) and zero afterwards moves the joint by exactly
``dq + tau v`` in total, whatever dq is. So the index the arm comes to rest at, the *rest
index* ``m + dm/dq . carried(v)``, changes by exactly ``dm/dq . dq`` per step (to first
order): guarding it keeps the index above its floor even when every joint locks at once and
the servo coasts on (see tpik.py). With an acceleration limit the relation holds for a zero
command and approximately otherwise.

:class:`ServoLagEstimator` identifies the time constant online from the joint velocities the
servo reports against the commands it was sent, when no datasheet figure is at hand.

Units: rad, rad/s, rad/s^2, s. Arrays are (8,) in joint order.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ServoLag", "ServoLagEstimator", "validate_servo_lag"]


def validate_servo_lag(time_constant, max_acceleration, n_joints: int = 8):
    """Checked ``(time_constant [s], max_acceleration [rad/s^2] or None)``.

    ``time_constant``: finite, in [0, 1] s. ``max_acceleration``: None (unlimited), or one
    number or ``n_joints`` numbers, each finite and > 0 (a tuple is returned for several).

    Raises:
        ValueError: naming the field and the value.
    """
    try:
        tau = float(time_constant)
    except (TypeError, ValueError):
        raise ValueError(
            f"servo_time_constant must be a number of seconds, got {time_constant!r}"
        ) from None
    if not (math.isfinite(tau) and 0.0 <= tau <= 1.0):
        raise ValueError(f"servo_time_constant must be finite and in [0, 1] s, got {tau}")
    acc = max_acceleration
    if acc is None:
        return tau, None
    values = acc if isinstance(acc, (list, tuple, np.ndarray)) else [acc]
    try:
        out = tuple(float(x) for x in values)
    except (TypeError, ValueError):
        raise ValueError(
            f"servo_max_acceleration must be None or numbers [rad/s^2], got {acc!r}"
        ) from None
    if len(out) not in (1, n_joints) or not all(math.isfinite(x) and x > 0.0 for x in out):
        raise ValueError(
            f"servo_max_acceleration must be None, or 1 or {n_joints} finite values > 0 "
            f"[rad/s^2], got {acc!r}"
        )
    return tau, (out[0] if len(out) == 1 else out)


class ServoLag:
    """A lagging velocity servo: time constant ``tau`` [s], acceleration limit ``acc``
    [rad/s^2] (None, one value or 8), checked by :func:`validate_servo_lag`."""

    def __init__(self, time_constant: float = 0.0, max_acceleration=None) -> None:
        tau, acc = validate_servo_lag(time_constant, max_acceleration)
        self.tau = tau
        self.acc = None if acc is None else np.broadcast_to(
            np.asarray(acc, dtype=float), (8,)).copy()
        #: True unless the servo is ideal (then nothing is carried and nothing lags).
        self.lags = tau > 0.0 or self.acc is not None
        self._decay: tuple[float, float] | None = None  # (t, exp(-t / tau)) cache

    def response(self, v0: np.ndarray, u: np.ndarray, t: float):
        """``(v(t), q(t) - q(0))`` from velocity ``v0`` with the constant command ``u`` for
        ``t`` >= 0 [s] (hard stops not considered)."""
        tau, acc = self.tau, self.acc
        if acc is None:
            if tau == 0.0:
                return u.copy(), u * t
            if self._decay is None or self._decay[0] != t:
                self._decay = (t, math.exp(-t / tau))
            e = self._decay[1]
            gap = v0 - u
            return u + gap * e, u * t + gap * (tau * (1.0 - e))
        err = u - v0
        sign = np.sign(err)
        t_ramp = np.maximum(np.abs(err) - acc * tau, 0.0) / acc
        t1 = np.minimum(t, t_ramp)
        v1 = v0 + sign * acc * t1
        dq = (v0 + 0.5 * sign * acc * t1) * t1
        t2 = t - t1
        if tau == 0.0:
            return np.where(t >= t_ramp, u, v1), dq + u * t2
        one_minus_e = -np.expm1(-t2 / tau)
        gap = v1 - u
        return u + gap * (1.0 - one_minus_e), dq + u * t2 + gap * (tau * one_minus_e)

    def next_velocity(self, v0: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """The velocity of :meth:`response` alone (what the solver needs each step)."""
        if self.acc is None and self.tau > 0.0:
            if self._decay is None or self._decay[0] != t:
                self._decay = (t, math.exp(-t / self.tau))
            return u + (v0 - u) * self._decay[1]
        return self.response(v0, u, t)[0]

    def carried(self, v: np.ndarray) -> np.ndarray:
        """Displacement [rad] the servo still makes from velocity ``v`` if commanded zero."""
        tau, acc = self.tau, self.acc
        if acc is None:
            return tau * v
        s = np.abs(v)
        knee = acc * tau  # below this speed the decay is exponential
        ramp = np.maximum(s * s - knee * knee, 0.0) / (2.0 * acc)
        return np.sign(v) * (ramp + np.minimum(s, knee) * tau)


class ServoLagEstimator:
    """Identifies a first-order servo's time constant online, from the joint velocities it
    reports (``/joint_states``) against the commands it was sent (plain Python + numpy).

    Over one period ``dt`` with the command u held, a first-order servo goes from v_k to
    v_{k+1} = u + (v_k - u) e, e = exp(-dt / tau). Recursive least squares with forgetting
    over every joint and step fits e to (v_{k+1} - u_k) against (v_k - u_k); samples where the
    servo is already on its command (|v_k - u_k| below ``min_gap``) carry no information and
    are skipped. Call :meth:`update` once per control period with the velocity measured at
    the start of the period and the command sent for it.

    Args:
        dt: control period [s], > 0.
        forgetting: weight of the past per update, in (0, 1] (0.995 at 100 Hz: a memory of
            about 2 s).
        min_gap: smallest |v - u| [rad/s] a sample must have to count.
        min_samples: informative samples needed before :attr:`time_constant` is given.
    """

    def __init__(self, dt: float, forgetting: float = 0.995, min_gap: float = 1e-3,
                 min_samples: int = 20) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and > 0 s, got {dt}")
        if not (math.isfinite(forgetting) and 0.0 < forgetting <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting}")
        if not (math.isfinite(min_gap) and min_gap > 0.0):
            raise ValueError(f"min_gap must be finite and > 0 rad/s, got {min_gap}")
        self.dt, self.forgetting, self.min_gap = float(dt), float(forgetting), float(min_gap)
        self.min_samples = int(min_samples)
        self.reset()

    def reset(self) -> None:
        """Forget everything (after a servo restart, a reconfiguration)."""
        self._sxx = self._sxy = 0.0
        self._samples = 0
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, measured_velocity, command) -> None:
        """One period: the velocity measured now [rad/s] and the command sent now [rad/s]
        (8 finite values each; ValueError otherwise, the estimate unchanged)."""
        v = np.asarray(measured_velocity, dtype=float)
        u = np.asarray(command, dtype=float)
        if v.shape != (8,) or u.shape != (8,):
            raise ValueError("measured_velocity and command must have 8 values each")
        if not (np.isfinite(v).all() and np.isfinite(u).all()):
            raise ValueError("measured_velocity and command must be finite")
        if self._previous is not None:
            v0, u0 = self._previous
            x, y = v0 - u0, v - u0
            use = np.abs(x) >= self.min_gap
            n = int(use.sum())
            if n:
                f = self.forgetting
                self._sxx = f * self._sxx + float(x[use] @ x[use])
                self._sxy = f * self._sxy + float(x[use] @ y[use])
                self._samples += n
        self._previous = (v, u)

    @property
    def decay(self) -> float | None:
        """The fitted e = exp(-dt / tau) per period, None until enough samples."""
        if self._samples < self.min_samples or self._sxx <= 0.0:
            return None
        return self._sxy / self._sxx

    @property
    def time_constant(self) -> float | None:
        """The identified time constant [s], in [0, 1]; None until enough samples."""
        e = self.decay
        if e is None:
            return None
        if e <= 0.0:
            return 0.0  # on the command within a period: as good as ideal
        if e >= 1.0:
            return 1.0
        return min(1.0, -self.dt / math.log(e))
