"""The five stages of the wrench chain (:mod:`.wrench_chain` explains the chain, the sensor
convention and how the tare and the gravity compensation fit together).

Each stage is a small class over (3, 6) arrays (SENSOR_NAMES order, [fx, fy, fz, mx, my, mz]
[N, N m], sensor frames), working in place on buffers allocated once; its settings are the
frozen dataclasses of :mod:`.wrench_chain_config`. This numpy code is the reference: without
numba the chain runs it, with numba a steady period runs as one kernel that mirrors it
(:mod:`.wrench_chain_kernels`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import wrench_chain_kernels
from .dh import SENSOR_NAMES
from .sensors import N_SENSORS, WrenchError
from .wrench_chain_config import (
    GRAVITY,
    DeadbandConfig,
    GravityConfig,
    LowPassConfig,
    SaturationConfig,
    TareConfig,
)

__all__ = [
    "Deadband",
    "GravityCompensation",
    "LowPass",
    "Saturation",
    "Tare",
    "TareResult",
]


_AXES = ("fx", "fy", "fz", "mx", "my", "mz")
_TINY = wrench_chain_kernels.TINY


def _row_name(index: int) -> str:
    s, a = divmod(index, 6)
    return f"{SENSOR_NAMES[s]}.{_AXES[a]}"


def _magnitudes(w3: np.ndarray, sq: np.ndarray, out: np.ndarray) -> np.ndarray:
    """|f| and |m| (3, 2) of the wrenches ``w3`` viewed as (3, 2, 3), into ``out``."""
    np.multiply(w3, w3, out=sq)
    np.add.reduce(sq, axis=2, out=out)
    return np.sqrt(out, out=out)


# ============================================================================ 1. tare
@dataclass(frozen=True)
class TareResult:
    """How a tare ended. ``bias``: the (3, 6) bias in force afterwards (the new one if ``ok``,
    else the previous one, kept); ``spread``: (3, 2) largest deviation of a sample's force and
    torque from their mean [N, N m] (None when refused before the end); ``samples``: taken."""

    ok: bool
    reason: str
    bias: np.ndarray
    samples: int
    spread: np.ndarray | None = None


class Tare:
    """Bias removal: ``apply`` subtracts ``bias`` (3, 6); a tare averages N samples into it.

    ``start()`` begins a collection; each :meth:`add` gives one sample (already minus the cuff
    weight at its pose, see :mod:`.wrench_chain`) with the arm's largest joint speed. The tare
    refuses, at the first sample that shows it, when a joint moves faster than
    ``max_joint_speed``, when a sample is not finite, and at the end when a sensor's samples
    spread more than ``max_spread_*`` (the wearer pushes) or their mean exceeds
    ``max_bias_*`` (a steady push): the previous bias is then kept. A refusal ends the
    collection; a new ``start()`` tries again.
    """

    def __init__(self, config: TareConfig | None = None,
                 bias: np.ndarray | None = None) -> None:
        self.config = config if config is not None else TareConfig()
        self.bias = np.zeros((N_SENSORS, 6))
        if bias is not None:
            self.set_bias(bias)
        self._samples = np.empty((self.config.samples, N_SENSORS, 6))
        self._count = 0
        self._collecting = False
        self.result: TareResult | None = None

    @property
    def collecting(self) -> bool:
        return self._collecting

    @property
    def count(self) -> int:
        """Samples collected so far in the current (or last) collection."""
        return self._count

    def set_bias(self, bias) -> None:
        """Set the bias directly (a stored tare), (3, 6) finite [N, N m]."""
        b = np.asarray(bias, dtype=float)
        if b.shape != (N_SENSORS, 6) or not np.isfinite(b).all():
            raise WrenchError(f"a bias must be (3, 6) finite numbers, got {bias!r}")
        self.bias[...] = b

    def start(self) -> None:
        """Begin collecting (a collection under way starts over)."""
        self._count = 0
        self._collecting = True

    def cancel(self, reason: str) -> TareResult | None:
        """End a collection under way as refused with ``reason`` (None if none was)."""
        return self._finish(False, reason) if self._collecting else None

    def _finish(self, ok: bool, reason: str, spread=None) -> TareResult:
        self._collecting = False
        if not ok:
            reason += "; the previous bias is kept"
        self.result = TareResult(ok, reason, self.bias.copy(), self._count, spread)
        return self.result

    def add(self, sample: np.ndarray, arm_speed) -> TareResult | None:
        """One sample (3, 6) [N, N m] at the arm's largest joint speed [rad/s] (a number, or
        the joint velocities): None while collecting, the result when the tare ends.

        Raises:
            RuntimeError: when no collection is under way (call start() first).
        """
        if not self._collecting:
            raise RuntimeError("no tare under way: call start() first")
        c = self.config
        if arm_speed is None:
            return self._finish(False, "refused: no joint speed given, so the arm is not "
                                "known to be at rest")
        speed = float(np.max(np.abs(arm_speed)))
        if not speed <= c.max_joint_speed:
            return self._finish(False, f"refused: the arm moved during the tare (joint speed "
                                f"{speed:.3g} rad/s > tare.max_joint_speed "
                                f"{c.max_joint_speed:g} rad/s)")
        buf = self._samples[self._count]
        buf[...] = sample
        if not np.isfinite(buf).all():
            bad = _row_name(int(np.flatnonzero(~np.isfinite(buf.ravel()))[0]))
            return self._finish(False, f"refused: {bad} is not finite")
        self._count += 1
        if self._count < c.samples:
            return None
        return self._conclude()

    def _conclude(self) -> TareResult:
        c = self.config
        samples = self._samples[:self._count]
        mean = samples.mean(axis=0)
        dev = np.linalg.norm((samples - mean).reshape(-1, N_SENSORS, 2, 3), axis=3)
        spread = dev.max(axis=0)
        size = np.linalg.norm(mean.reshape(N_SENSORS, 2, 3), axis=2)
        for s, name in enumerate(SENSOR_NAMES):
            for k, (what, unit) in enumerate((("force", "N"), ("torque", "N m"))):
                limit = getattr(c, f"max_spread_{what}")
                if spread[s, k] > limit:
                    return self._finish(False, f"refused: the {name} {what} varied by "
                                        f"{spread[s, k]:.3g} {unit} during the tare "
                                        f"(tare.max_spread_{what} {limit:g} {unit}): the "
                                        "wearer is pushing", spread)
                limit = getattr(c, f"max_bias_{what}")
                if size[s, k] > limit:
                    return self._finish(False, f"refused: the {name} {what} bias "
                                        f"{size[s, k]:.3g} {unit} exceeds tare.max_bias_{what} "
                                        f"{limit:g} {unit}: a steady push, not a sensor "
                                        "offset", spread)
        self.bias[...] = mean
        return self._finish(True, f"tared over {self._count} samples", spread)

    def apply(self, w: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``w - bias`` (3, 6), into ``out`` (default: in place)."""
        return np.subtract(w, self.bias, out=w if out is None else out)


# ============================================================================ 2. gravity
class GravityCompensation:
    """Removes each cuff's weight at the pose: w -= [f_g; c x f_g], f_g = m R^T g.

    With g = (0, 0, -GRAVITY), R^T g = -GRAVITY r where r is the third row of R (the base
    z0 axis in sensor coordinates), so the weight wrench is the row vector r A_s with the
    (3, 6) matrix A_s = -m GRAVITY [I | [c]x^T], built once: one small matmul per call.
    """

    def __init__(self, config: GravityConfig | None = None) -> None:
        self.config = config if config is not None else GravityConfig()
        A = np.zeros((N_SENSORS, 3, 6))
        for s, name in enumerate(SENSOR_NAMES):
            cuff = self.config.cuffs[name]
            cx, cy, cz = cuff.com
            skew = np.array([[0.0, -cz, cy], [cz, 0.0, -cx], [-cy, cx, 0.0]])
            A[s, :, :3] = np.eye(3)
            A[s, :, 3:] = skew.T
            A[s] *= -cuff.mass * GRAVITY
        self._A = A
        self._w = np.zeros((N_SENSORS, 1, 6))
        self._out = self._w.reshape(N_SENSORS, 6)

    def weight(self, rotations: np.ndarray) -> np.ndarray:
        """(3, 6) wrench of each cuff's weight, sensor frame, about the sensor origin, for the
        sensor axes ``rotations`` (3, 3, 3) (R_0k); a buffer overwritten at each call."""
        np.matmul(rotations[:, 2:3, :], self._A, out=self._w)
        return self._out

    def weight_of_direction(self, down: np.ndarray) -> np.ndarray:
        """(3, 6) cuff weights for ``down`` (3, 3): per sensor, the third row of R (or a mean
        of them); a fresh array."""
        return np.einsum("si,sij->sj", down, self._A)

    def apply(self, w: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """``w`` (3, 6) minus the cuff weights at ``rotations``, in place."""
        return np.subtract(w, self.weight(rotations), out=w)


# ============================================================================ 3. low-pass
class LowPass:
    """First-order low-pass y' = (x - y) / tau, tau = 1 / (2 pi fc), per component.

    Discretized exactly for an input held over the sample's interval dt: y += a (x - y), a =
    1 - exp(-dt / tau), so any sequence of intervals gives the continuous filter's response at
    the sample times (a step reaches 1 - 1/e at t = tau however it is sampled). The first
    sample after :meth:`reset` starts the state (no ramp from zero). dt = 0 leaves it as it
    is; cutoff 0 passes the input through (a = 1: the state follows it, so that a cutoff set
    later starts from the last input).
    """

    def __init__(self, config: LowPassConfig | None = None,
                 state: np.ndarray | None = None) -> None:
        self.config = config if config is not None else LowPassConfig()
        self._rate = 2.0 * math.pi * self.config.cutoff_hz  # 1 / tau [1/s]
        self.state = np.zeros((N_SENSORS, 6))
        self._tmp = np.zeros((N_SENSORS, 6))
        self._started = state is not None
        if state is not None:
            self.state[...] = state

    @property
    def started(self) -> bool:
        return self._started

    def reset(self) -> None:
        """Forget the state: the next sample starts it."""
        self._started = False

    def gain(self, dt: float) -> float:
        """a = 1 - exp(-dt / tau) of an interval ``dt`` [s] (1 with cutoff 0)."""
        if not (dt >= 0.0 and dt < math.inf):
            raise ValueError(f"dt must be finite and >= 0 s, got {dt}")
        return 1.0 if self._rate == 0.0 else -math.expm1(-self._rate * dt)

    def apply(self, w: np.ndarray, dt: float, gain: float | None = None) -> np.ndarray:
        """Filter ``w`` (3, 6) in place over the interval ``dt`` [s] since the last sample
        (``gain``: ``self.gain(dt)`` when the caller has it already)."""
        a = self.gain(dt) if gain is None else gain
        y = self.state
        if not self._started or a == 1.0:
            y[...] = w
            self._started = True
            return w
        t = self._tmp
        np.subtract(w, y, out=t)
        np.multiply(t, a, out=t)
        np.add(y, t, out=y)
        w[...] = y
        return w


# ============================================================================ 4-5. magnitudes
class _MagnitudeStage:
    """A stage that scales the force and the torque of each sensor by a factor of their
    magnitude. ``apply(w, norms)``: ``norms`` (3, 2) may carry |f|, |m| of ``w`` in (saves
    computing them) and carries the new ones out."""

    def __init__(self, force: float, torque: float) -> None:
        self._level = np.array([[force, torque]] * N_SENSORS)
        self._k = np.zeros((N_SENSORS, 2))
        self._k3 = self._k.reshape(N_SENSORS, 2, 1)
        self._sq = np.zeros((N_SENSORS, 2, 3))
        self._norms = np.zeros((N_SENSORS, 2))

    def _prepare(self, w: np.ndarray, norms: np.ndarray | None):
        w3 = w.reshape(N_SENSORS, 2, 3)
        if norms is None:
            norms = _magnitudes(w3, self._sq, self._norms)
        return w3, norms


class Deadband(_MagnitudeStage):
    """|v| <= d gives 0; above, v (|v| - d) / |v| (continuous: no jump at d), for the force
    and the torque of each sensor."""

    def __init__(self, config: DeadbandConfig | None = None) -> None:
        self.config = config if config is not None else DeadbandConfig()
        super().__init__(self.config.force, self.config.torque)

    def apply(self, w: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
        """Apply to ``w`` (3, 6) in place (see the class docstring for ``norms``)."""
        w3, n = self._prepare(w, norms)
        k = self._k
        np.subtract(n, self._level, out=k)
        np.maximum(k, 0.0, out=k)
        np.maximum(n, _TINY, out=n)
        np.divide(k, n, out=n)  # the factor, for the moment
        np.multiply(w3, n.reshape(N_SENSORS, 2, 1), out=w3)
        n[...] = k  # the new magnitudes
        return w


class Saturation(_MagnitudeStage):
    """|v| > s scales v to magnitude s (direction kept), for the force and the torque."""

    def __init__(self, config: SaturationConfig | None = None) -> None:
        self.config = config if config is not None else SaturationConfig()
        super().__init__(self.config.force, self.config.torque)

    def apply(self, w: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
        """Apply to ``w`` (3, 6) in place (see the class docstring for ``norms``)."""
        w3, n = self._prepare(w, norms)
        k = self._k
        np.maximum(n, _TINY, out=k)
        np.divide(self._level, k, out=k)
        np.minimum(k, 1.0, out=k)
        np.multiply(w3, self._k3, out=w3)
        np.minimum(n, self._level, out=n)
        return w
