"""The settings of the wrench chain (:mod:`.wrench_chain`) and of its safety decisions
(:mod:`.wrench_safety`), validated when they are made.

Each stage has a frozen dataclass checked in ``__post_init__``; :class:`ChainConfig` holds the
five and checks what involves two of them. Every error is a :class:`WrenchConfigError` whose
``field`` is the node parameter's name (``tare.samples``, ``gravity.forearm.mass``,
``lowpass.cutoff_hz``, ...), so that a node refuses a parameter change naming it. The defaults
and their reasons are in each class's docstring, the safety ones in :mod:`.wrench_safety`'s
(the ones marked as assumptions are to be checked on the arm and its sensors). Units: SI (N,
N m, m, kg, s, Hz, rad/s).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from .dh import MAX_SENSOR_FORCE, MAX_SENSOR_TORQUE, SENSOR_NAMES
from .node_params import ParameterError

__all__ = [
    "DEFAULT_STOP_FORCE",
    "DEFAULT_STOP_TORQUE",
    "GRAVITY",
    "MAX_CUFF_COM",
    "MAX_CUFF_MASS",
    "MAX_TARE_SAMPLES",
    "ChainConfig",
    "CuffMass",
    "DeadbandConfig",
    "GravityConfig",
    "LowPassConfig",
    "MessageLimits",
    "ProtectiveStopConfig",
    "SafetyConfig",
    "SaturationConfig",
    "TareConfig",
    "WrenchConfigError",
]


#: Standard gravity [m/s^2]; the base frame's z0 points up, so g = (0, 0, -GRAVITY).
GRAVITY = 9.81
#: Largest cuff mass a configuration may give [kg] (a cuff, not a limb).
MAX_CUFF_MASS = 5.0
#: Largest distance of a cuff's centre of mass from its sensor, per axis [m].
MAX_CUFF_COM = 0.3
#: Most samples a tare may average (its buffer is allocated at configuration).
MAX_TARE_SAMPLES = 10_000


class WrenchConfigError(ParameterError):
    """A chain or safety setting is invalid; ``field`` names it as its node parameter."""

    def __init__(self, field_name: str, reason: str) -> None:
        super().__init__(f"{field_name}: {reason}")
        self.field = field_name
        self.reason = reason


def _number(value, name: str, low: float, high: float, *, low_open: bool = False,
            unit: str = "") -> float:
    """float(value) for a real number within [low, high] (``(low, high]`` if low_open)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise WrenchConfigError(name, f"must be a number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and (x > low if low_open else x >= low) and x <= high):
        side = "(" if low_open else "["
        raise WrenchConfigError(name, f"must be in {side}{low:g}, {high:g}] {unit}, got {x}")
    return x


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)


# ============================================================================ configuration
@dataclass(frozen=True)
class TareConfig:
    """How a tare averages and when it refuses (every field is a node parameter ``tare.*``).

    Attributes:
        samples: N, samples averaged (at 1 kHz, 200 take 0.2 s; sensor noise sigma falls to
            sigma / 14 in the bias).
        max_joint_speed: [rad/s] a sample with a faster joint refuses the tare (the arm is
            not at rest); 0.02 rad/s (about 1 deg/s) is above the velocity noise of a
            differentiated encoder at rest (an assumption; check on the arm).
        max_spread_force / max_spread_torque: [N, N m] largest deviation of one sample's
            force (torque) from the mean, per sensor: beyond it the wearer is pushing. It
            must exceed the sensor's noise peak, about 4 sigma over N samples (3 N / 0.3 N m
            for a sensor of 0.5 N / 0.05 N m noise: an assumption, set it from the datasheet).
        max_bias_force / max_bias_torque: [N, N m] a mean beyond it is a steady push, not a
            sensor offset (10 % of the sensors' range, MAX_SENSOR_FORCE / MAX_SENSOR_TORQUE:
            zero offsets of strain-gauge sensors stay below that; an assumption).
    """

    samples: int = 200
    max_joint_speed: float = 0.02
    max_spread_force: float = 3.0
    max_spread_torque: float = 0.3
    max_bias_force: float = 0.1 * MAX_SENSOR_FORCE
    max_bias_torque: float = 0.1 * MAX_SENSOR_TORQUE

    def __post_init__(self) -> None:
        n = self.samples
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral) \
                or not 1 <= n <= MAX_TARE_SAMPLES:
            raise WrenchConfigError("tare.samples", f"must be an integer in [1, "
                                    f"{MAX_TARE_SAMPLES}], got {n!r}")
        _set(self, "samples", int(n))
        for name, high, unit in (("max_joint_speed", 1.0, "rad/s"),
                                 ("max_spread_force", MAX_SENSOR_FORCE, "N"),
                                 ("max_spread_torque", MAX_SENSOR_TORQUE, "N m"),
                                 ("max_bias_force", MAX_SENSOR_FORCE, "N"),
                                 ("max_bias_torque", MAX_SENSOR_TORQUE, "N m")):
            _set(self, name, _number(getattr(self, name), f"tare.{name}", 0.0, high,
                                     low_open=True, unit=unit))


@dataclass(frozen=True)
class CuffMass:
    """What hangs on one sensor: mass [kg] and centre of mass (x, y, z) [m, sensor frame]."""

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def validated(self, sensor: str) -> CuffMass:
        """A copy with floats, or WrenchConfigError naming ``gravity.<sensor>.mass`` / ``.com``."""
        mass = _number(self.mass, f"gravity.{sensor}.mass", 0.0, MAX_CUFF_MASS, unit="kg")
        name = f"gravity.{sensor}.com"
        com = self.com
        if isinstance(com, (str, bytes)) or not hasattr(com, "__len__") or len(com) != 3:
            raise WrenchConfigError(name, f"must be 3 numbers (x, y, z) [m], got {com!r}")
        return CuffMass(mass, tuple(_number(v, f"{name}[{i}]", -MAX_CUFF_COM, MAX_CUFF_COM,
                                            unit="m") for i, v in enumerate(com)))


def _no_cuffs() -> dict[str, CuffMass]:
    return {n: CuffMass() for n in SENSOR_NAMES}


@dataclass(frozen=True)
class GravityConfig:
    """The cuff of each sensor: sensor name -> CuffMass (a sensor left out has none; an
    unknown name is refused).

    Default: no mass (compensation off). The cuffs are the hardware's: weigh them, or fit
    them from readings at several poses, and set ``gravity.<sensor>.mass`` / ``.com``. Until
    then a tare at the working pose removes the weight at that pose only (an error of up to
    m g sin(tilt) when the cuff tilts away from it).
    """

    cuffs: Mapping[str, CuffMass] = field(default_factory=_no_cuffs)

    def __post_init__(self) -> None:
        if not isinstance(self.cuffs, Mapping):
            raise WrenchConfigError("gravity", f"cuffs must map sensor names to CuffMass, "
                                    f"got {self.cuffs!r}")
        unknown = set(self.cuffs) - set(SENSOR_NAMES)
        if unknown:
            raise WrenchConfigError(f"gravity.{sorted(map(str, unknown))[0]}",
                                    f"unknown sensor (known: {', '.join(SENSOR_NAMES)})")
        cuffs = {}
        for name in SENSOR_NAMES:
            cuff = self.cuffs.get(name, CuffMass())
            if not isinstance(cuff, CuffMass):
                raise WrenchConfigError(f"gravity.{name}", f"must be a CuffMass, got {cuff!r}")
            cuffs[name] = cuff.validated(name)
        _set(self, "cuffs", cuffs)


@dataclass(frozen=True)
class LowPassConfig:
    """First-order low-pass: ``cutoff_hz`` [Hz] (0: no filtering) below the Nyquist frequency
    of the nominal ``sample_period`` [s] (the control period).

    20 Hz passes what a person does on purpose (voluntary force and motion stay below about
    10 Hz; physiological tremor is 4-12 Hz) and removes sensor noise and structural vibration
    above it, for a lag tau = 1 / (2 pi fc) of 8 ms: a stiff rendered wall wants less lag,
    a noisy sensor more filtering (an assumption to tune on the arm).
    """

    cutoff_hz: float = 20.0
    sample_period: float = 0.001

    def __post_init__(self) -> None:
        T = _number(self.sample_period, "lowpass.sample_period", 0.0, 1.0, low_open=True,
                    unit="s")
        nyquist = 0.5 / T
        fc = _number(self.cutoff_hz, "lowpass.cutoff_hz", 0.0, math.inf, unit="Hz")
        if fc >= nyquist:
            raise WrenchConfigError("lowpass.cutoff_hz", f"{fc:g} Hz is not below the Nyquist "
                                    f"frequency {nyquist:g} Hz of the sample period {T:g} s")
        _set(self, "sample_period", T)
        _set(self, "cutoff_hz", fc)


@dataclass(frozen=True)
class DeadbandConfig:
    """Magnitude deadband: |f| <= force [N] gives 0, above it |f| shrinks by ``force`` (no
    jump); the same for the torque [N m]. 1 N / 0.1 N m: above filtered sensor noise and a
    residual bias or cuff-weight error, far below what a wearer means (10-60 N): an
    assumption. 0 turns it off."""

    force: float = 1.0
    torque: float = 0.1

    def __post_init__(self) -> None:
        _set(self, "force", _number(self.force, "deadband.force", 0.0, 50.0, unit="N"))
        _set(self, "torque", _number(self.torque, "deadband.torque", 0.0, 5.0, unit="N m"))


@dataclass(frozen=True)
class SaturationConfig:
    """Magnitude clip of the processed force [N] and torque [N m]: the most the admittance is
    driven with. 100 N / 10 N m: above a firm push (the simulated wearer saturates at 60 N /
    5 N m), below the protective stop's thresholds (:mod:`.wrench_safety`)."""

    force: float = 100.0
    torque: float = 10.0

    def __post_init__(self) -> None:
        _set(self, "force", _number(self.force, "saturation.force", 0.0, MAX_SENSOR_FORCE,
                                    low_open=True, unit="N"))
        _set(self, "torque", _number(self.torque, "saturation.torque", 0.0,
                                     MAX_SENSOR_TORQUE, low_open=True, unit="N m"))


@dataclass(frozen=True)
class ChainConfig:
    """The whole chain's settings, checked as one set (a field's error names its parameter)."""

    tare: TareConfig = field(default_factory=TareConfig)
    gravity: GravityConfig = field(default_factory=GravityConfig)
    lowpass: LowPassConfig = field(default_factory=LowPassConfig)
    deadband: DeadbandConfig = field(default_factory=DeadbandConfig)
    saturation: SaturationConfig = field(default_factory=SaturationConfig)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            kind = f.default_factory
            if not isinstance(value, kind):
                raise WrenchConfigError(f.name, f"must be a {kind.__name__}, got {value!r}")
        for what, unit in (("force", "N"), ("torque", "N m")):
            sat, dead = getattr(self.saturation, what), getattr(self.deadband, what)
            if not sat > dead:
                raise WrenchConfigError(f"saturation.{what}", f"{sat:g} {unit} must exceed "
                                        f"deadband.{what} ({dead:g} {unit})")


# ============================================================================ safety
#: Protective thresholds by sensor [N] (ISO/TS 15066 Table A.2: wrench_safety's docstring).
DEFAULT_STOP_FORCE: dict[str, float] = {"upper_arm": 150.0, "forearm": 160.0, "handle": 140.0}
#: ... and [N m]: the force thresholds at a 0.1 m lever (an assumption).
DEFAULT_STOP_TORQUE: dict[str, float] = {"upper_arm": 15.0, "forearm": 16.0, "handle": 14.0}


@dataclass(frozen=True)
class MessageLimits:
    """What a sensor message may hold (node parameters ``sensors.*``): force [N] and torque
    [N m] magnitudes (beyond: absurd), stamp lead and age [s] (age 0: not checked)."""

    max_force: float = MAX_SENSOR_FORCE
    max_torque: float = MAX_SENSOR_TORQUE
    max_stamp_lead: float = 0.1
    max_stamp_age: float = 0.5

    def __post_init__(self) -> None:
        for name, low, high, unit, open_ in (
                ("max_force", 0.0, MAX_SENSOR_FORCE, "N", True),
                ("max_torque", 0.0, MAX_SENSOR_TORQUE, "N m", True),
                ("max_stamp_lead", 0.0, 10.0, "s", False),
                ("max_stamp_age", 0.0, 10.0, "s", False)):
            object.__setattr__(self, name, _number(getattr(self, name), f"sensors.{name}",
                                                   low, high, low_open=open_, unit=unit))


def _thresholds(values, what: str, high: float, unit: str) -> dict[str, float]:
    if not isinstance(values, Mapping):
        raise WrenchConfigError(f"protective_stop.{what}",
                                f"must map sensor names to numbers, got {values!r}")
    unknown = set(values) - set(SENSOR_NAMES)
    if unknown:
        raise WrenchConfigError(f"protective_stop.{sorted(map(str, unknown))[0]}.{what}",
                                f"unknown sensor (known: {', '.join(SENSOR_NAMES)})")
    missing = [n for n in SENSOR_NAMES if n not in values]
    if missing:
        raise WrenchConfigError(f"protective_stop.{missing[0]}.{what}", "missing")
    return {n: _number(values[n], f"protective_stop.{n}.{what}", 0.0, high, low_open=True,
                       unit=unit) for n in SENSOR_NAMES}


@dataclass(frozen=True)
class ProtectiveStopConfig:
    """Protective thresholds per sensor: force [N] and torque [N m] magnitudes."""

    force: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_STOP_FORCE))
    torque: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_STOP_TORQUE))

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _thresholds(self.force, "force", MAX_SENSOR_FORCE,
                                                      "N"))
        object.__setattr__(self, "torque", _thresholds(self.torque, "torque",
                                                       MAX_SENSOR_TORQUE, "N m"))


@dataclass(frozen=True)
class SafetyConfig:
    """The wrench inputs' safety settings, checked as one set: a protective threshold must be
    below the absurd-reading limit (no accepted reading could reach one at or above it).
    ``timeout`` [s] is the parameter ``sensors.timeout``."""

    messages: MessageLimits = field(default_factory=MessageLimits)
    timeout: float = 0.05
    protective_stop: ProtectiveStopConfig = field(default_factory=ProtectiveStopConfig)

    def __post_init__(self) -> None:
        for name, kind in (("messages", MessageLimits),
                           ("protective_stop", ProtectiveStopConfig)):
            if not isinstance(getattr(self, name), kind):
                raise WrenchConfigError(name, f"must be a {kind.__name__}, got "
                                        f"{getattr(self, name)!r}")
        object.__setattr__(self, "timeout", _number(self.timeout, "sensors.timeout", 0.001,
                                                    1.0, unit="s"))
        for what, unit in (("force", "N"), ("torque", "N m")):
            limit = getattr(self.messages, f"max_{what}")
            for name, value in getattr(self.protective_stop, what).items():
                if not value < limit:
                    raise WrenchConfigError(f"protective_stop.{name}.{what}",
                                            f"{value:g} {unit} must be below sensors.max_"
                                            f"{what} ({limit:g} {unit}), the absurd-reading "
                                            "limit")
