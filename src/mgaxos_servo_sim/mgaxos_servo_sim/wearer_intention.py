"""The simulated wearer's intention: a motor plan for the human hand, segment by segment.

An :class:`Intention` is what the person wants to do, as a sequence of :class:`Segment` s from
t = 0: a ``reach`` moves the hand from where the previous segment left it (the start pose for
the first) to a target in a minimum-jerk motion over ``duration`` [s]; a ``hold`` keeps every
target where it is. Before t = 0 the plan holds its start, after its last segment its end.

Minimum jerk (Flash & Hogan 1985): with x = (t - t0) / T in [0, 1] the profile is
s(x) = 10 x^3 - 15 x^4 + 6 x^5, zero velocity and acceleration at both ends, peak speed 1.875
times the average. Every target of a reach moves with the same s:

- hand position p(t) = p0 + s (p1 - p0) (a straight line) [m];
- hand orientation R(t) = exp(s w) R0, w = log(R1 R0^T) (the slerp), default R1 = R0;
- SEW (swivel) angle phi(t) = phi0 + s (phi1 - phi0) [rad], default phi1 = phi0 (held);
- scapula elevation xi(t) = xi0 + s (xi1 - xi0) [rad], default xi1 = xi0 (held).

Targets are absolute (``to``, ``rotation``, ``sew_angle``, ``scapula``) or relative to the
segment's start (``by``, ``rotate_by``, ``sew_by``, ``scapula_by``); at most one of each pair.
Frames and units: base frame 0 of :mod:`mgaxos_kinematics.dh` (z0 up, -y0 forward, the right
arm at x < 0), metres, radians (degrees in dictionaries: keys ``*_deg``). An absolute SEW
target is reached the short way round (wrapped to (-pi, pi] from the segment's start).

:meth:`Intention.plan` resolves the segments against the wearer's arm at its start pose (hand
position and orientation, SEW angle, scapula angle) into a :class:`MotorPlan` and checks every
hand target against the arm's reach, |p - S| < Lu + Lf + Lw + Lh (S the shoulder at the
segment's scapula angle; Lw the wrist offset, so a straight arm's hand is at the limit) and
every scapula target against the scapula joint's range.

Dictionary (YAML) form, :meth:`Intention.from_dict`::

    name: hand-to-mouth            # optional
    segments:
      - {type: reach, to: [-0.05, -0.22, 0.21], duration: 1.5,
         rotate_by_deg: [0, 0, 30], sew_angle_deg: 20}
      - {type: hold, duration: 1.0}
      - {type: reach, by: [0.0, 0.05, -0.2], duration: 1.2, scapula_by_deg: 5}

Keys of a reach: ``type``, ``duration`` [s] (required); ``to`` or ``by`` (3 numbers [m]);
``rotation_deg`` (the absolute hand orientation R = exp(r) as a rotation vector [deg], base
frame) or ``rotate_by_deg`` (R1 = exp(r) R0); ``sew_angle_deg`` or ``sew_by_deg``;
``scapula_deg`` or ``scapula_by_deg``. A hold takes ``type`` and ``duration`` only. Anything
else is refused with :class:`IntentionError` naming the field, e.g. ``segments[2].to must be
3 numbers``. Named intentions (hand-to-mouth, ...) are in :mod:`.wearer_cases`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.model import ExoskeletonModel, as_configuration
from mgaxos_kinematics.tasks import TaskTargets

__all__ = [
    "MAX_COORDINATE",
    "MAX_SEGMENT_DURATION",
    "SEGMENT_TYPES",
    "Intention",
    "IntentionError",
    "MotorPlan",
    "Segment",
    "arm_reach",
    "min_jerk",
]

SEGMENT_TYPES = ("reach", "hold")
#: Longest segment [s] (one day): longer ones are typing errors.
MAX_SEGMENT_DURATION = 86400.0
#: Largest coordinate of a target or displacement [m]: beyond it a value is a typing error
#: (the reach check refuses anything the arm cannot reach anyway).
MAX_COORDINATE = 10.0

_PAIRS = (("to", "by"), ("rotation", "rotate_by"), ("sew_angle", "sew_by"),
          ("scapula", "scapula_by"))
#: Dictionary keys of a reach, in the order to_dict writes them: key -> (attribute, degrees).
_DICT_KEYS = {
    "to": ("to", False), "by": ("by", False),
    "rotation_deg": ("rotation", True), "rotate_by_deg": ("rotate_by", True),
    "sew_angle_deg": ("sew_angle", True), "sew_by_deg": ("sew_by", True),
    "scapula_deg": ("scapula", True), "scapula_by_deg": ("scapula_by", True),
}


class IntentionError(ValueError):
    """An intention is refused; the message names the field."""


def min_jerk(x: float) -> tuple[float, float, float]:
    """The minimum-jerk profile at x (clamped to [0, 1]): s, ds/dx, d2s/dx2.

    s = 10 x^3 - 15 x^4 + 6 x^5; s(0) = 0, s(1) = 1, and both derivatives vanish at 0 and 1.
    """
    x = 0.0 if x <= 0.0 else 1.0 if x >= 1.0 else float(x)
    x2 = x * x
    return (x2 * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x2 * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


def _number(value, name: str) -> float:
    if isinstance(value, bool):
        raise IntentionError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise IntentionError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise IntentionError(f"{name} must be finite, got {x}")
    return x


def _vec3(value, name: str, limit: float = MAX_COORDINATE) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") \
            or len(value) != 3:
        raise IntentionError(f"{name} must be 3 numbers, got {value!r}")
    out = tuple(_number(v, f"{name}[{i}]") for i, v in enumerate(value))
    if max(abs(v) for v in out) > limit:
        raise IntentionError(f"{name} must lie within +/-{limit:g}, got {list(out)}")
    return out


def _rotation(value, name: str) -> np.ndarray:
    """A rotation: a rotation vector [rad] (3 numbers) or a proper 3x3 rotation matrix."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise IntentionError(f"{name} must be a rotation vector (3 numbers) or a 3x3 "
                             f"rotation matrix, got {value!r}") from None
    if arr.shape == (3,):
        return so3.exp(_vec3(arr.tolist(), name, limit=4.0 * math.pi))
    if arr.shape != (3, 3) or not so3.is_rotation(arr):
        raise IntentionError(f"{name} must be a rotation vector (3 numbers) or a finite proper "
                             f"3x3 rotation matrix, got shape {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class Segment:
    """One segment of an intention (see the module docstring for the motion).

    Attributes:
        type: "reach" or "hold".
        duration: [s], in (0, MAX_SEGMENT_DURATION].
        to / by: hand position target [m] / displacement from the segment's start [m].
        rotation: absolute hand orientation R_h, a rotation vector [rad] or a 3x3 matrix
            (stored as the matrix); rotate_by: rotation vector [rad], base frame, R1 = exp R0.
        sew_angle / sew_by: SEW angle target / change [rad].
        scapula / scapula_by: scapula elevation target / change [rad].
    A hold takes no targets; a reach with none is a hold.
    """

    type: str
    duration: float
    to: tuple[float, float, float] | None = None
    by: tuple[float, float, float] | None = None
    rotation: np.ndarray | None = None
    rotate_by: tuple[float, float, float] | None = None
    sew_angle: float | None = None
    sew_by: float | None = None
    scapula: float | None = None
    scapula_by: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.type not in SEGMENT_TYPES:
            raise IntentionError(f"type must be one of {', '.join(SEGMENT_TYPES)}, "
                                 f"got {self.type!r}")
        duration = _number(self.duration, "duration")
        if not 0.0 < duration <= MAX_SEGMENT_DURATION:
            raise IntentionError(f"duration must be > 0 and <= {MAX_SEGMENT_DURATION:g} s, "
                                 f"got {duration}")
        set_(self, "duration", duration)
        given = [name for pair in _PAIRS for name in pair if getattr(self, name) is not None]
        if self.type == "hold" and given:
            raise IntentionError(f"a hold takes no targets, got {', '.join(given)}")
        for a, b in _PAIRS:
            if a in given and b in given:
                raise IntentionError(f"give at most one of {a}, {b}")
        for name in ("to", "by"):
            if getattr(self, name) is not None:
                set_(self, name, _vec3(getattr(self, name), name))
        if self.rotation is not None:
            set_(self, "rotation", _rotation(self.rotation, "rotation"))
        if self.rotate_by is not None:
            set_(self, "rotate_by", _vec3(self.rotate_by, "rotate_by", limit=4.0 * math.pi))
        for name in ("sew_angle", "sew_by", "scapula", "scapula_by"):
            value = getattr(self, name)
            if value is not None:
                x = _number(value, name)
                if abs(x) > 4.0 * math.pi:
                    raise IntentionError(f"{name} must lie within +/-4 pi rad, got {x}")
                set_(self, name, x)

    @classmethod
    def reach(cls, duration: float, to=None, **targets) -> Segment:
        """A reach (keyword targets as the attributes)."""
        return cls("reach", duration, to=to, **targets)

    @classmethod
    def hold(cls, duration: float) -> Segment:
        return cls("hold", duration)

    def to_dict(self) -> dict:
        """The dictionary form (degrees for angles; see the module docstring)."""
        out: dict = {"type": self.type, "duration": self.duration}
        for key, (attr, degrees) in _DICT_KEYS.items():
            value = getattr(self, attr)
            if value is None:
                continue
            if attr == "rotation":
                value = so3.log(value)
            if degrees:
                value = np.rad2deg(value).tolist() if np.ndim(value) else math.degrees(value)
            out[key] = list(value) if isinstance(value, tuple) else value
        return out


def _segment_from_dict(data, where: str) -> Segment:
    if not isinstance(data, Mapping):
        raise IntentionError(f"{where} must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - {"type", "duration", *_DICT_KEYS})
    if unknown:
        raise IntentionError(f"{where}: unknown keys {unknown} (known: type, duration, "
                             f"{', '.join(_DICT_KEYS)})")
    for key in ("type", "duration"):
        if key not in data:
            raise IntentionError(f"{where}.{key} is missing")
    kind = data["type"]
    if kind not in SEGMENT_TYPES:
        raise IntentionError(f"{where}.type must be one of {', '.join(SEGMENT_TYPES)}, "
                             f"got {kind!r}")
    keys = list(_DICT_KEYS)
    for a, b in zip(keys[::2], keys[1::2], strict=True):
        if a in data and b in data:
            raise IntentionError(f"{where}: give at most one of {a}, {b}")
    duration = _number(data["duration"], f"{where}.duration")
    targets = {}
    for key, (attr, degrees) in _DICT_KEYS.items():
        if key not in data:
            continue
        if kind == "hold":
            raise IntentionError(f"{where}.{key}: a hold takes no targets")
        value = data[key]
        if attr in ("to", "by", "rotation", "rotate_by"):
            value = _vec3(value, f"{where}.{key}",
                          limit=720.0 if degrees else MAX_COORDINATE)
            value = tuple(math.radians(v) for v in value) if degrees else value
        else:
            value = math.radians(_number(value, f"{where}.{key}"))
        targets[attr] = value
    try:
        return Segment(kind, duration, **targets)
    except IntentionError as exc:  # the duration's range
        raise IntentionError(f"{where}.{exc}") from None


@dataclass(frozen=True)
class Intention:
    """The wearer's motor plan as segments from t = 0 (see the module docstring).

    Attributes:
        segments: one or more :class:`Segment` (a list is accepted and stored as a tuple).
        name: a label for logs and reports.
    """

    segments: tuple[Segment, ...]
    name: str = "intention"

    def __post_init__(self) -> None:
        if isinstance(self.segments, (str, bytes, Mapping)) or \
                not isinstance(self.segments, Sequence):
            raise IntentionError("segments must be a list of segments")
        segments = tuple(self.segments)
        if not segments:
            raise IntentionError("segments must not be empty")
        for i, seg in enumerate(segments):
            if not isinstance(seg, Segment):
                raise IntentionError(f"segments[{i}] must be a Segment, got "
                                     f"{type(seg).__name__}")
        if not isinstance(self.name, str):
            raise IntentionError(f"name must be a string, got {self.name!r}")
        object.__setattr__(self, "segments", segments)

    @property
    def duration(self) -> float:
        """Total duration of the segments [s]."""
        return math.fsum(s.duration for s in self.segments)

    @classmethod
    def from_dict(cls, data) -> Intention:
        """An intention from its dictionary (YAML) form; IntentionError naming the field."""
        if not isinstance(data, Mapping):
            raise IntentionError(f"an intention must be a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - {"name", "segments"})
        if unknown:
            raise IntentionError(f"unknown keys {unknown} (known: name, segments)")
        if "segments" not in data:
            raise IntentionError("segments is missing")
        segments = data["segments"]
        if isinstance(segments, (str, bytes, Mapping)) or not isinstance(segments, Sequence):
            raise IntentionError("segments must be a list of mappings")
        parsed = [_segment_from_dict(s, f"segments[{i}]") for i, s in enumerate(segments)]
        return cls(tuple(parsed), **({"name": data["name"]} if "name" in data else {}))

    def to_dict(self) -> dict:
        return {"name": self.name, "segments": [s.to_dict() for s in self.segments]}

    def plan(self, model: ExoskeletonModel, start_q) -> MotorPlan:
        """Resolve the segments on the arm ``model`` starting at joint angles ``start_q``.

        Raises:
            IntentionError: a hand target beyond the arm's reach, a scapula target outside the
                scapula joint's range, or a SEW target relative to an undefined start angle
                (naming ``segments[i].<field>``).
        """
        return MotorPlan(self, model, as_configuration(start_q, "start_q"))


def arm_reach(model: ExoskeletonModel) -> float:
    """Distance [m] from the shoulder S to the hand point of the straight arm,
    Lu + Lf + Lw + Lh."""
    lengths = model.lengths
    return lengths.upper_arm + lengths.forearm + model.wrist_offset + lengths.hand


@dataclass
class _Ends:
    """Start and end values of one segment while a plan is resolved."""

    p0: np.ndarray
    p1: np.ndarray
    R0: np.ndarray
    R1: np.ndarray
    phi0: float
    phi1: float
    xi0: float
    xi1: float
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))


class MotorPlan:
    """An :class:`Intention` resolved on an arm: the intended task values at any time t [s].

    Built by :meth:`Intention.plan`. Sampling is cheap (a bisection and scalar profile math)
    so that it can run at every simulation step.
    """

    def __init__(self, intention: Intention, model: ExoskeletonModel, q: np.ndarray) -> None:
        self.intention = intention
        kin = model.evaluate(q[None])
        phi = float(kin.sew_angle[0])
        self.reach = arm_reach(model)
        ends = self._resolve(model, q, kin.handle_position[0].copy(),
                             kin.handle_rotation[0].copy(), phi, float(q[0]))
        durations = [s.duration for s in intention.segments]
        starts = np.concatenate(([0.0], np.cumsum(durations)))
        self._t0 = starts[:-1].tolist()
        self._T = durations
        self.duration = float(starts[-1])
        self._p0 = np.array([e.p0 for e in ends])
        self._dp = np.array([e.p1 - e.p0 for e in ends])
        self._R0 = np.array([e.R0 for e in ends])
        self._w = np.array([e.w for e in ends])
        self._turns = [bool(np.any(e.w)) for e in ends]
        self._phi0 = [e.phi0 for e in ends]
        self._dphi = [e.phi1 - e.phi0 for e in ends]
        self._xi0 = [e.xi0 for e in ends]
        self._dxi = [e.xi1 - e.xi0 for e in ends]
        self.sew_defined = math.isfinite(phi) or any(math.isfinite(v) for v in self._phi0)

    def _resolve(self, model, q, p, R, phi, xi) -> list[_Ends]:
        lo, hi = float(model.limits.lower[0]), float(model.limits.upper[0])
        shoulders: dict[float, np.ndarray] = {}

        def shoulder(angle: float) -> np.ndarray:
            if angle not in shoulders:
                qs = q.copy()
                qs[0] = angle
                shoulders[angle] = model.evaluate(qs[None]).frames[0, 2, :3, 3].copy()
            return shoulders[angle]

        out = []
        for i, seg in enumerate(self.intention.segments):
            where = f"segments[{i}]"
            e = _Ends(p, p.copy(), R, R, phi, phi, xi, xi)
            if seg.scapula is not None or seg.scapula_by is not None:
                e.xi1 = seg.scapula if seg.scapula is not None else xi + seg.scapula_by
                name = "scapula" if seg.scapula is not None else "scapula_by"
                if not lo <= e.xi1 <= hi:
                    raise IntentionError(
                        f"{where}.{name}: scapula angle {math.degrees(e.xi1):.1f} deg outside "
                        f"the joint's range [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg")
            if seg.to is not None or seg.by is not None:
                e.p1 = np.array(seg.to) if seg.to is not None else p + np.array(seg.by)
                dist = float(np.linalg.norm(e.p1 - shoulder(e.xi1)))
                if not dist < self.reach:
                    name = "to" if seg.to is not None else "by"
                    raise IntentionError(
                        f"{where}.{name}: the hand target is {dist:.3f} m from the shoulder, "
                        f"beyond the arm's reach {self.reach:.3f} m")
            if seg.rotation is not None or seg.rotate_by is not None:
                e.R1 = seg.rotation if seg.rotation is not None \
                    else so3.exp(seg.rotate_by) @ R
                e.w = so3.log(e.R1 @ R.T)
            if seg.sew_angle is not None or seg.sew_by is not None:
                if not math.isfinite(phi):
                    name = "sew_angle" if seg.sew_angle is not None else "sew_by"
                    if seg.sew_by is not None:
                        raise IntentionError(
                            f"{where}.{name}: the SEW angle is undefined at the segment's "
                            "start (a straight arm), so a change of it means nothing")
                    e.phi0 = phi = seg.sew_angle  # no start to move from: a step to it
                e.phi1 = (phi + so3.wrap_angle(seg.sew_angle - phi) if seg.sew_angle is not
                          None else phi + seg.sew_by)
            out.append(e)
            p, R, phi, xi = e.p1, e.R1, e.phi1, e.xi1
        return out

    def _locate(self, t: float) -> tuple[int, float]:
        """(segment index, profile value s) at time t [s]."""
        if t <= 0.0:
            return 0, 0.0
        if t >= self.duration:
            return len(self._T) - 1, 1.0
        k = bisect.bisect_right(self._t0, t) - 1
        return k, min_jerk((t - self._t0[k]) / self._T[k])[0]

    def _rotation_at(self, k: int, s: float) -> np.ndarray:
        if not self._turns[k]:
            return self._R0[k]
        return so3.exp(s * self._w[k]) @ self._R0[k]

    def hand_position(self, t: float) -> np.ndarray:
        """Intended hand position p(t) [m], base frame (a fresh array)."""
        k, s = self._locate(t)
        return self._p0[k] + s * self._dp[k]

    def hand_rotation(self, t: float) -> np.ndarray:
        """Intended hand orientation R(t) (3, 3), base frame."""
        k, s = self._locate(t)
        return self._rotation_at(k, s).copy()

    def sew_angle(self, t: float) -> float:
        """Intended SEW angle [rad] (NaN while it is undefined and untargeted)."""
        k, s = self._locate(t)
        return self._phi0[k] + s * self._dphi[k]

    def scapula(self, t: float) -> float:
        """Intended scapula elevation [rad]."""
        k, s = self._locate(t)
        return self._xi0[k] + s * self._dxi[k]

    def targets(self, t: float, dt: float) -> TaskTargets:
        """Task targets at t for a step to t + dt: the values at t and, as feed-forward
        rates, the secants (x(t + dt) - x(t)) / dt, so that a step that starts on the path
        ends on it (up to the solver's linearization)."""
        k0, s0 = self._locate(t)
        k1, s1 = self._locate(t + dt)
        p0 = self._p0[k0] + s0 * self._dp[k0]
        p1 = self._p0[k1] + s1 * self._dp[k1]
        R0 = self._rotation_at(k0, s0)
        if k0 == k1:
            w = ((s1 - s0) / dt) * self._w[k0] if self._turns[k0] else np.zeros(3)
        else:
            w = so3.log(self._rotation_at(k1, s1) @ R0.T) / dt
        phi0 = self._phi0[k0] + s0 * self._dphi[k0]
        phi1 = self._phi0[k1] + s1 * self._dphi[k1]
        xi0 = self._xi0[k0] + s0 * self._dxi[k0]
        xi1 = self._xi0[k1] + s1 * self._dxi[k1]
        sew = phi0 == phi0  # not NaN: defined or targeted
        return TaskTargets(
            scapula=xi0, handle_position=p0, handle_rotation=R0,
            sew_angle=phi0 if sew else None,
            scapula_rate=(xi1 - xi0) / dt, handle_linear_velocity=(p1 - p0) / dt,
            handle_angular_velocity=w, sew_rate=(phi1 - phi0) / dt if sew else 0.0,
        )
