"""The wearer's wrenches from sensor readings to the controller: the signal chain, without ROS.

Three six-axis sensors (:mod:`.sensors`; ``SENSOR_NAMES`` order: upper_arm, forearm, handle)
report, each in its own frame and about its own origin, ``[fx, fy, fz, mx, my, mz]`` [N, N m].
:class:`WrenchChain` turns one (3, 6) reading per control period into what
:class:`~mgaxos_kinematics.wearer.WearerController` consumes, through five stages, in order:

1. :class:`Tare` (bias removal): ``bias`` (3, 6) subtracted; a tare averages N samples at rest.
2. :class:`GravityCompensation`: the weight of each cuff (the mass between the sensor and the
   wearer) at the current pose, subtracted.
3. :class:`LowPass`: first order, cutoff [Hz], exact for the sample's own interval dt.
4. :class:`Deadband`: continuous magnitude deadband of the force and of the torque.
5. :class:`Saturation`: magnitude clip of the force and of the torque.

**What a sensor reads.** The sensor sits between the arm's link and its cuff (or handle) and
reports the wrench the cuff side applies to the arm side. With the cuff at rest (its
acceleration neglected: a few hundred grams at well under 1 g), the cuff is in equilibrium
under the wearer's wrench, its weight and the sensor's reaction, so

    reading = bias + wearer's wrench on the cuff + weight of the cuff,

all at the sensor origin, in the sensor frame. The cuff's weight is an extra wrench to
remove: f_g = R^T (m g), m_g = c x f_g, with R = R_0k the sensor's axes in the base frame
(:func:`~mgaxos_kinematics.sensors.sensor_kinematics`, ``SensorKinematics.rotations``), g =
(0, 0, -GRAVITY) in the base frame (z0 up) and c the cuff's centre of mass in the sensor
frame [m]. What remains after stages 1-2, the *compensated* wrench (``chain.compensated``), is
the wearer's wrench on the arm, the force on the person with its sign reversed: the
protective stop checks it (:mod:`.wrench_safety`) before the filter delays, the deadband
shrinks and the saturation clips it.

**Tare and gravity together.** A tare taken at some pose also sees the cuff's weight at that
pose. The tare therefore averages the readings *minus the cuff weight at each sample's pose*,
so that ``bias`` is the sensor's offset alone and stays right at every other pose (a plain
average would hold the weight at the tare pose, and compensating it again would count it twice
there and wrongly elsewhere). Tare and gravity are both subtractions, so their order does not
change the output; the chain keeps the mean gravity direction of the last tare, and a change of
the cuff masses (:meth:`WrenchChain.reconfigure`) re-expresses the bias for the new masses
(bias_new = bias + W_old(u) - W_new(u), W linear in the mean direction u), so that a mass set
after the tare does not need a new one.

The settings, their defaults and the reasons for them: :mod:`.wrench_chain_config`; the
checks of the sensor messages, their freshness and the protective stop: :mod:`.wrench_safety`.
It runs at up to 1 kHz: every stage works in place on buffers allocated once, and with numba
a steady period is one kernel call (:mod:`.wrench_chain_kernels`, mirroring the stages' numpy
code, the reference; about 4 us for the three sensors on this project's 2-core machine,
against about 37 us for the numpy stages). Units: SI (N, N m, m, kg, s, Hz).
"""

from __future__ import annotations

import time

import numpy as np

from . import _compiled, wrench_chain_kernels
from .dh import SENSOR_NAMES
from .sensors import N_SENSORS, WrenchError
from .wrench_chain_config import (
    GRAVITY,
    ChainConfig,
    CuffMass,
    DeadbandConfig,
    GravityConfig,
    LowPassConfig,
    SaturationConfig,
    TareConfig,
    WrenchConfigError,
)
from .wrench_chain_stages import (
    Deadband,
    GravityCompensation,
    LowPass,
    Saturation,
    Tare,
    TareResult,
    _magnitudes,
    _row_name,
)

__all__ = [
    "GRAVITY",
    "ChainConfig",
    "CuffMass",
    "Deadband",
    "DeadbandConfig",
    "GravityCompensation",
    "GravityConfig",
    "LowPass",
    "LowPassConfig",
    "Saturation",
    "SaturationConfig",
    "Tare",
    "TareConfig",
    "TareResult",
    "WrenchChain",
    "WrenchConfigError",
]


# ============================================================================ the chain
def _levels(config: ChainConfig) -> np.ndarray:
    """(4,) deadband force, torque, saturation force, torque: the kernel's parameters."""
    d, s = config.deadband, config.saturation
    return np.array([d.force, d.torque, s.force, s.torque])


class WrenchChain:
    """tare -> gravity -> low-pass -> deadband -> saturation, one (3, 6) reading per call.

    Args:
        config: the settings (default ChainConfig()), validated when it was made.
        compiled: run a steady period (filter started, no tare under way) as one compiled
            kernel (wrench_chain_kernels.chain_step; None: when numba is installed), else
            the stages' numpy code, its reference.

    Buffers overwritten at each :meth:`process` (copy what must outlive a period):
        compensated: (3, 6) the reading minus the bias and the cuff weights: the wearer's
            wrench on the arm (what the protective stop checks, unfiltered);
            compensated_magnitudes: (3, 2) its |f| [N] and |m| [N m].
        output: (3, 6) the processed wrench, for WearerController.step (also returned).
        magnitudes: (3, 2) |f| [N] and |m| [N m] of ``output``.

    While a tare collects (:meth:`start_tare`, :attr:`taring`) the output goes on with the
    previous bias; the node holds the arm meanwhile (the tare refuses if it moves).
    """

    def __init__(self, config: ChainConfig | None = None, compiled: bool | None = None) -> None:
        config = ChainConfig() if config is None else config
        if not isinstance(config, ChainConfig):
            raise WrenchConfigError("config", f"must be a ChainConfig, got {config!r}")
        if compiled and not _compiled.AVAILABLE:
            raise RuntimeError(f"compiled=True but numba is unavailable: "
                               f"{_compiled.UNAVAILABLE_REASON}")
        self.compiled = _compiled.AVAILABLE if compiled is None else bool(compiled)
        self.config = config
        self.tare = Tare(config.tare)
        self.gravity = GravityCompensation(config.gravity)
        self.lowpass = LowPass(config.lowpass)
        self.deadband = Deadband(config.deadband)
        self.saturation = Saturation(config.saturation)
        self._levels = _levels(config)
        self.compensated = np.zeros((N_SENSORS, 6))
        self.compensated_magnitudes = np.zeros((N_SENSORS, 2))
        self._comp3 = self.compensated.reshape(N_SENSORS, 2, 3)
        self.output = np.zeros((N_SENSORS, 6))
        self.magnitudes = np.zeros((N_SENSORS, 2))
        self._out3 = self.output.reshape(N_SENSORS, 2, 3)
        self._sq = np.zeros((N_SENSORS, 2, 3))
        self._sample = np.zeros((N_SENSORS, 6))
        self._down_sum = np.zeros((N_SENSORS, 3))
        #: (3, 3) mean third row of R over the last successful tare (None: bias set directly)
        self.tare_direction: np.ndarray | None = None
        self._tare_result: TareResult | None = None

    # -- tare ------------------------------------------------------------------------------
    @property
    def taring(self) -> bool:
        return self.tare.collecting

    def start_tare(self) -> None:
        """Begin a tare over the next ``tare.samples`` calls of :meth:`process` (their
        ``arm_speed`` must be given); :meth:`take_tare_result` tells how it ended."""
        self.tare.start()
        self._down_sum[...] = 0.0

    def take_tare_result(self) -> TareResult | None:
        """The result of a tare that ended since the last call (then None until the next)."""
        result, self._tare_result = self._tare_result, None
        return result

    def set_bias(self, bias) -> None:
        """Set the bias directly (a stored tare): taken as the sensors' offset alone."""
        self.tare.set_bias(bias)
        self.tare_direction = None

    # -- configuration ---------------------------------------------------------------------
    def reconfigure(self, config: ChainConfig) -> None:
        """Switch to ``config`` at once (all stages, or nothing if it is not a ChainConfig).

        Kept: the bias (re-expressed for new cuff masses when the last tare's gravity
        direction is known, see the module docstring) and the filter's state. A tare under
        way is cancelled (its result says so).
        """
        if not isinstance(config, ChainConfig):
            raise WrenchConfigError("config", f"must be a ChainConfig, got {config!r}")
        bias = self.tare.bias.copy()
        gravity = GravityCompensation(config.gravity)
        d = self.tare_direction
        if d is not None and config.gravity != self.config.gravity:
            bias += self.gravity.weight_of_direction(d) - gravity.weight_of_direction(d)
        tare = Tare(config.tare, bias)
        lowpass = LowPass(config.lowpass,
                          self.lowpass.state if self.lowpass.started else None)
        deadband, saturation = Deadband(config.deadband), Saturation(config.saturation)
        cancelled = self.tare.cancel("cancelled: the chain was reconfigured during the tare")
        if cancelled is not None:
            self._tare_result = cancelled
        self.config, self.tare, self.gravity, self.lowpass = config, tare, gravity, lowpass
        self.deadband, self.saturation, self._levels = deadband, saturation, _levels(config)

    def reset(self) -> None:
        """Forget the filter's state (after a gap in the readings): the next reading starts
        it. The bias stays."""
        self.lowpass.reset()

    def warm_up(self) -> float:
        """Compile the kernel (or load it from numba's cache) on scratch arrays, leaving the
        chain as it is; the time it took [s]. Call it before the control loop starts: the
        first steady period would otherwise stall the loop for the compilation (seconds)."""
        t0 = time.perf_counter()
        if self.compiled:
            z = np.zeros((N_SENSORS, 6))
            R = np.broadcast_to(np.eye(3), (N_SENSORS, 3, 3)).copy()
            wrench_chain_kernels.chain_step(z, R, z.copy(), self.gravity._A, z.copy(),
                                            self._levels, 0.5, z.copy(),
                                            np.zeros((N_SENSORS, 2)), z.copy(),
                                            np.zeros((N_SENSORS, 2)))
        return time.perf_counter() - t0

    # -- the period ------------------------------------------------------------------------
    def process(self, raw, rotations: np.ndarray, dt: float, arm_speed=None) -> np.ndarray:
        """The processed wrench (3, 6) of one reading.

        Args:
            raw: (3, 6) readings [N, N m], sensor frames (validated ones: see
                :mod:`.wrench_safety` for the messages' checks).
            rotations: (3, 3, 3) the sensors' axes R_0k at the reading's pose
                (``SensorKinematics.rotations``).
            dt: [s] since the previous reading (the filter's interval), finite and >= 0.
            arm_speed: the arm's largest joint speed [rad/s] (or the joint velocities); needed
                while a tare collects, else ignored.

        Returns:
            ``self.output``.

        Raises:
            WrenchError: a wrong shape or a non-finite value (naming the sensor and field);
                ValueError: a bad dt. The filter and the tare are left as they were (only
                ``compensated`` may hold the refused values).
        """
        if type(raw) is not np.ndarray or raw.dtype != np.float64:
            raw = np.asarray(raw, dtype=float)
        if type(rotations) is not np.ndarray or rotations.dtype != np.float64:
            rotations = np.asarray(rotations, dtype=float)
        if raw.shape != (N_SENSORS, 6) or rotations.shape != (N_SENSORS, 3, 3):
            raise WrenchError(f"readings (3, 6) and rotations (3, 3, 3) expected, got "
                              f"{raw.shape} and {rotations.shape}")
        a = self.lowpass.gain(dt)
        if self.compiled and self.lowpass.started and not self.tare.collecting:
            if wrench_chain_kernels.chain_step(
                    raw, rotations, self.tare.bias, self.gravity._A, self.lowpass.state,
                    self._levels, a, self.compensated, self.compensated_magnitudes,
                    self.output, self.magnitudes) >= 0:
                self._refuse_non_finite(raw, rotations)
            return self.output
        x = self.compensated
        weight = self.gravity.weight(rotations)
        np.subtract(raw, self.tare.bias, out=x)
        np.subtract(x, weight, out=x)
        if not np.isfinite(x).all():
            self._refuse_non_finite(raw, rotations)
        if self.tare.collecting:
            self._tare_sample(raw, weight, rotations, arm_speed)
        _magnitudes(self._comp3, self._sq, self.compensated_magnitudes)
        out = self.output
        out[...] = x
        self.lowpass.apply(out, dt, a)
        n = _magnitudes(self._out3, self._sq, self.magnitudes)
        self.deadband.apply(out, n)
        self.saturation.apply(out, n)
        return out

    def _tare_sample(self, raw, weight, rotations, arm_speed) -> None:
        s = self._sample
        np.subtract(raw, weight, out=s)
        self._down_sum += rotations[:, 2, :]
        result = self.tare.add(s, arm_speed)
        if result is None:
            return
        self._tare_result = result
        if result.ok:
            self.tare_direction = self._down_sum / result.samples
            np.subtract(s, self.tare.bias, out=self.compensated)

    def _refuse_non_finite(self, raw: np.ndarray, rotations: np.ndarray) -> None:
        bad = ~np.isfinite(raw.ravel())
        if bad.any():
            raise WrenchError(f"{_row_name(int(np.flatnonzero(bad)[0]))} is not finite")
        bad = ~np.isfinite(rotations[:, 2, :]).all(axis=1)
        if bad.any():
            s = int(np.flatnonzero(bad)[0])
            raise WrenchError(f"the {SENSOR_NAMES[s]} sensor's rotation is not finite")
        s = int(np.flatnonzero(~np.isfinite(self.compensated).all(axis=1))[0])
        raise WrenchError(f"the {SENSOR_NAMES[s]} wrench overflows after the bias and the "
                          "cuff weight are removed")
