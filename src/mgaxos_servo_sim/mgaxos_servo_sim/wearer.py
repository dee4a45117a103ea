"""A simulated wearer: the person inside the exoskeleton, and the wrenches its three sensors read.

Plain Python + numpy (no rclpy). The model has three parts.

**The wearer's arm.** An :class:`~mgaxos_kinematics.model.ExoskeletonModel` with the
exoskeleton's joint structure and passive lengths plus a fitting error ``length_error`` [m]
(scapula, upper arm, forearm, hand; each within +/- MAX_LENGTH_ERROR = 2 cm): the straps never
put the person's joints exactly on the exoskeleton's axes. Its joints have the exoskeleton's
position limits and a velocity limit ``max_velocity`` (default 3 rad/s, a brisk human reach).
It starts at the exoskeleton's joint angles ``start_q``.

**Its motion.** The wearer follows an :class:`~.wearer_intention.Intention` (minimum-jerk
reaches, holds; named ones in :mod:`.wearer_cases`): a :class:`TpikSolver` on the human arm
(no task reconstruction, gain ``gain`` [1/s], the human velocity limits) tracks the intended
hand position, orientation, SEW angle and scapula angle, and the joint rates are integrated
kinematically, q_h += qd_h dt, at each :meth:`SimulatedWearer.advance`. The person's arm is
not pushed back by the exoskeleton: whatever the exoskeleton does, the wearer moves as
intended and the cuffs stretch (up to the saturation below).

**The coupling** at each sensor i (upper-arm cuff, forearm cuff, handle; the placements of
:mod:`mgaxos_kinematics.dh` evaluated on both arms) is a 6-D spring-damper between the human's
cuff (point p_h, axes R_h, twist [v_h; w_h] = J_c,h(q_h) qd_h) and the exoskeleton's (p_e, R_e,
[v_e; w_e] = J_c(q_e) qd_e), base frame:

    f = k (p_h - p_e) + d (v_h - v_e)                               [N]
    m = R_e (K_r log(R_e^T R_h) + D_r R_e^T (w_h - w_e))            [N m]
      = K_r,0 log(R_h R_e^T) + D_r,0 (w_h - w_e),   K_r,0 = R_e K_r R_e^T,

each saturated in magnitude at ``max_force`` / ``max_torque`` (a person pushes at most so
hard; below that, soft tissue is a spring-damper). The wrench is that of the wearer ON the
exoskeleton at its sensor origin, in the exoskeleton's sensor frame (f_s = R_e^T f, m_s =
R_e^T m) as the sensor reads it (:mod:`mgaxos_kinematics.sensors`' convention).

Rotational coupling (a choice): K_r = k_tors u u^T + k_bend (I - u u^T) in the sensor frame,
u the limb axis (the sensor's segment, dh.segment_points: the upper arm S -> E, the forearm
E -> W = z_6, the handle o_8 -> H = x_8), D_r likewise. A cuff strapped round a limb resists
twist about the limb's axis through skin shear (about k r^2 = 3000 N/m x (4 cm)^2 ~ 5 N m/rad)
and hardly resists tilting (it rocks on the tissue; the two cuffs' forces carry the limb's
direction between them): :data:`CUFF_COUPLING` has k_tors 5 N m/rad and k_bend 0.5 N m/rad.
A hand grips the handle in every direction, about as stiff as a relaxed wrist:
:data:`HANDLE_COUPLING` has 10 N m/rad both ways. Dampings keep the 10 ms ratio d/k of the
translational default (30 N s/m over 3000 N/m).

**Sensor effects** (:class:`SensorEffects`, all off by default): the measured wrench is

    w_meas = lag(w_true) + bias + noise,

a first-order lag of time constant tau per sample of the period dt (y += (1 - exp(-dt/tau))
(w - y), from the first reading, so that the reading k samples after a step of the true
wrench is (1 - exp(-k dt / tau)) of it), a constant (3, 6) bias, and white Gaussian noise
from a seeded numpy Generator. Each :meth:`SimulatedWearer.wrenches` call is one sample.

Per step, a simulation calls ``wrenches(q_e, qd_e)`` (the wearer as it is now) and then
``advance(t, dt)`` (the wearer moves on); the human arm is evaluated once per step (the
solver's evaluation reuses the one the wrenches used), the exoskeleton once (none when the
caller passes its own ``exo_kin``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import (
    MAX_SENSOR_FORCE,
    MAX_SENSOR_TORQUE,
    N_JOINTS,
    SENSOR_FRAMES,
    SENSOR_NAMES,
    LinkLengths,
    segment_points,
)
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.model import ExoskeletonModel, KinematicsBatch, as_configuration
from mgaxos_kinematics.sensors import SensorKinematics, sensor_kinematics
from mgaxos_kinematics.tpik import TpikConfig, TpikResult, TpikSolver

from .wearer_cases import intention_from_dict
from .wearer_intention import Intention, IntentionError, MotorPlan

__all__ = [
    "CUFF_COUPLING",
    "DEFAULT_COUPLINGS",
    "HANDLE_COUPLING",
    "LENGTH_NAMES",
    "MAX_LENGTH_ERROR",
    "CuffCoupling",
    "SensorEffects",
    "SimulatedWearer",
    "WearerError",
    "cuff_states",
    "human_arm_model",
]

#: The passive lengths in the order of ``length_error``.
LENGTH_NAMES = ("scapula", "upper_arm", "forearm", "hand")
#: Largest fitting error of one passive length [m].
MAX_LENGTH_ERROR = 0.02
#: Default joint velocity limit of the human arm [rad/s].
DEFAULT_MAX_VELOCITY = 3.0
#: Default task gain of the human arm's tracking [1/s].
DEFAULT_GAIN = 20.0
#: Longest simulation step [s].
MAX_DT = 1.0

_N = len(SENSOR_NAMES)


class WearerError(ValueError):
    """A simulated-wearer parameter is refused; the message names the field."""


def _real(value, name: str) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise WearerError(f"{name} must be a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise WearerError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise WearerError(f"{name} must be finite, got {x}")
    return x


def _nonnegative(value, name: str) -> float:
    x = _real(value, name)
    if x < 0.0:
        raise WearerError(f"{name} must be >= 0, got {x}")
    return x


def _step(value, name: str) -> float:
    x = _real(value, name)
    if not 0.0 < x <= MAX_DT:
        raise WearerError(f"{name} must be > 0 and <= {MAX_DT:g} s, got {x}")
    return x


@dataclass(frozen=True)
class CuffCoupling:
    """The soft tissue between the wearer and one sensor (see the module docstring).

    Attributes:
        stiffness: translational k [N/m], >= 0 (soft tissue: about 1-10 kN/m).
        damping: translational d [N s/m], >= 0.
        torsional_stiffness / torsional_damping: about the limb axis [N m/rad, N m s/rad].
        bending_stiffness / bending_damping: about the axes across it [N m/rad, N m s/rad].
        max_force: saturation of |f| [N], in (0, MAX_SENSOR_FORCE].
        max_torque: saturation of |m| [N m], in (0, MAX_SENSOR_TORQUE].
    """

    stiffness: float = 3000.0
    damping: float = 30.0
    torsional_stiffness: float = 5.0
    torsional_damping: float = 0.05
    bending_stiffness: float = 0.5
    bending_damping: float = 0.005
    max_force: float = 60.0
    max_torque: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _nonnegative(getattr(self, f.name), f.name))
        for name, top in (("max_force", MAX_SENSOR_FORCE), ("max_torque", MAX_SENSOR_TORQUE)):
            value = getattr(self, name)
            if not 0.0 < value <= top:
                raise WearerError(f"{name} must be > 0 and <= {top:g} (what a sensor reading "
                                  f"may report), got {value}")


#: A cuff strapped round the upper arm or the forearm.
CUFF_COUPLING = CuffCoupling()
#: The hand's grip on the handle: stiff in rotation every way.
HANDLE_COUPLING = CuffCoupling(torsional_stiffness=10.0, torsional_damping=0.1,
                               bending_stiffness=10.0, bending_damping=0.1)
DEFAULT_COUPLINGS: dict[str, CuffCoupling] = {
    "upper_arm": CUFF_COUPLING, "forearm": CUFF_COUPLING, "handle": HANDLE_COUPLING,
}


@dataclass(frozen=True, eq=False)
class SensorEffects:
    """What the sensors add to the true wrench (all off by default).

    Attributes:
        force_noise_std: std of the white noise on each force component [N], >= 0.
        torque_noise_std: std of the noise on each torque component [N m], >= 0.
        bias: constant offset (3, 6) [N, N m] per sensor (SENSOR_NAMES order, sensor frame),
            or None (zero).
        time_constant: first-order lag tau [s], in [0, 10]; 0 = none.
        seed: seed of the noise Generator (int >= 0), or None for fresh entropy.
    """

    force_noise_std: float = 0.0
    torque_noise_std: float = 0.0
    bias: np.ndarray | None = None
    time_constant: float = 0.0
    seed: int | None = 0

    def __post_init__(self) -> None:
        for name in ("force_noise_std", "torque_noise_std", "time_constant"):
            object.__setattr__(self, name, _nonnegative(getattr(self, name), name))
        if self.time_constant > 10.0:
            raise WearerError(f"time_constant must be <= 10 s, got {self.time_constant}")
        if self.bias is not None:
            try:
                bias = np.array(self.bias, dtype=float)
            except (TypeError, ValueError):
                raise WearerError(f"bias must be {_N} x 6 numbers, got {self.bias!r}") from None
            if bias.shape != (_N, 6):
                raise WearerError(f"bias must have shape ({_N}, 6), got {bias.shape}")
            if not np.isfinite(bias).all():
                raise WearerError("bias must be finite")
            bias.setflags(write=False)
            object.__setattr__(self, "bias", bias)
        seed = self.seed
        if seed is not None and (isinstance(seed, (bool, np.bool_)) or not isinstance(
                seed, (int, np.integer)) or seed < 0):
            raise WearerError(f"seed must be an int >= 0 or None, got {seed!r}")


def _from_mapping(cls, value, name: str):
    """``cls(**value)`` for a mapping (YAML), ``value`` if already a ``cls``."""
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise WearerError(f"{name} must be a {cls.__name__} or a mapping, got "
                          f"{type(value).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(value) - known)
    if unknown:
        raise WearerError(f"{name}: unknown keys {unknown} (known: {', '.join(sorted(known))})")
    try:
        return cls(**value)
    except WearerError as exc:
        raise WearerError(f"{name}.{exc}") from None


def _couplings(value) -> dict[str, CuffCoupling]:
    if value is None:
        return dict(DEFAULT_COUPLINGS)
    if isinstance(value, CuffCoupling):
        return dict.fromkeys(SENSOR_NAMES, value)
    if not isinstance(value, Mapping):
        raise WearerError("couplings must be a CuffCoupling, or a mapping of sensor name "
                          f"({', '.join(SENSOR_NAMES)}) to one, got {type(value).__name__}")
    unknown = sorted(set(value) - set(SENSOR_NAMES))
    if unknown:
        raise WearerError(f"couplings: unknown sensors {unknown} (known: "
                          f"{', '.join(SENSOR_NAMES)})")
    out = dict(DEFAULT_COUPLINGS)
    for name, c in value.items():
        out[name] = _from_mapping(CuffCoupling, c, f"couplings.{name}")
    return out


def _length_error(value) -> tuple[float, ...]:
    if value is None:
        return (0.0,) * len(LENGTH_NAMES)
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(LENGTH_NAMES))
        if unknown:
            raise WearerError(f"length_error: unknown lengths {unknown} (known: "
                              f"{', '.join(LENGTH_NAMES)})")
        value = [value.get(n, 0.0) for n in LENGTH_NAMES]
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") \
            or len(value) != len(LENGTH_NAMES):
        raise WearerError(f"length_error must be {len(LENGTH_NAMES)} numbers [m] "
                          f"({', '.join(LENGTH_NAMES)}), got {value!r}")
    out = []
    for i, (v, n) in enumerate(zip(value, LENGTH_NAMES, strict=True)):
        x = _real(v, f"length_error[{i}] ({n})")
        if abs(x) > MAX_LENGTH_ERROR:
            raise WearerError(f"length_error[{i}] ({n}) must be within +/-"
                              f"{MAX_LENGTH_ERROR:g} m, got {x}")
        out.append(x)
    return tuple(out)


class _HumanArm(ExoskeletonModel):
    """The wearer's arm: an ExoskeletonModel that keeps its last single evaluation, so that
    the solver's evaluation at the configuration the wrenches were computed at is free."""

    _memo_key: bytes | None = None
    _memo: KinematicsBatch | None = None

    def evaluate(self, Q) -> KinematicsBatch:
        Q = np.asarray(Q, dtype=float)
        if Q.shape != (1, N_JOINTS):
            return super().evaluate(Q)
        key = Q.tobytes()
        if key != self._memo_key:
            self._memo = super().evaluate(Q)
            self._memo_key = key
        return self._memo


def human_arm_model(exo_model: ExoskeletonModel, length_error=None,
                    max_velocity: float = DEFAULT_MAX_VELOCITY) -> ExoskeletonModel:
    """The wearer's arm for the exoskeleton ``exo_model``: its lengths plus ``length_error``
    [m] (4 values, LENGTH_NAMES order, or a mapping by name; each within +/-
    MAX_LENGTH_ERROR), its joint structure, sensor placements, SEW reference and position
    limits, and the joint velocity limit ``max_velocity`` [rad/s]. Lengths outside the
    exoskeleton's adjustment ranges are accepted (a person is not adjusted)."""
    if not isinstance(exo_model, ExoskeletonModel):
        raise WearerError(f"exo_model must be an ExoskeletonModel, got "
                          f"{type(exo_model).__name__}")
    err = _length_error(length_error)
    vmax = _real(max_velocity, "max_velocity")
    if not 0.0 < vmax <= 20.0:
        raise WearerError(f"max_velocity must be > 0 and <= 20 rad/s, got {vmax}")
    ex = exo_model.lengths
    lengths = LinkLengths(*(getattr(ex, n) + e for n, e in zip(LENGTH_NAMES, err, strict=True)))
    lim = exo_model.limits
    limits = JointLimits(lim.lower, lim.upper, np.full(N_JOINTS, vmax), lim.margin)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # out-of-range lengths: not an adjustment here
        return _HumanArm(lengths, allow_out_of_range=True, sew_reference=exo_model.sew_reference,
                         l1=exo_model.l1, l2=exo_model.l2, wrist_offset=exo_model.wrist_offset,
                         limits=limits, compiled=exo_model.compiled, sensors=exo_model.sensors)


_LINKS = np.array([SENSOR_FRAMES[n] for n in SENSOR_NAMES])  # D-H frame of each sensor
#: _MOVES[i, j]: joint j (0-based) moves sensor i's link.
_MOVES = (np.arange(N_JOINTS)[None, :] < _LINKS[:, None]).astype(float)
#: A point fixed to each link k whose velocity the model's point Jacobians give
#: (KinematicsBatch.point_jacobians: 0 handle H, 1 shoulder S, 2 elbow E, 3 wrist W), from the
#: D-H table's structure: S = o_2 = o_3 rides links 1-3 (T_12's origin does not depend on
#: theta_2, and a_2 = d_3 = 0), E = o_5 links 4-5 (likewise), W = o_6 = o_7 links 6-7, H link 8.
_ANCHOR_POINT = {1: 1, 2: 1, 3: 1, 4: 2, 5: 2, 6: 3, 7: 3, 8: 0}
_ANCHORS = np.array([_ANCHOR_POINT[k] for k in _LINKS])
#: Row of each anchor in the (9, 4, 4) frames (its origin), or -1 for H.
_ANCHOR_FRAME = {0: -1, 1: 2, 2: 5, 3: 6}
_C1, _C2 = [1, 2, 0], [2, 0, 1]


def cuff_states(model: ExoskeletonModel, kin: KinematicsBatch, qd: np.ndarray):
    """The three sensors of ``model`` at the configuration of ``kin`` moving at joint rates
    ``qd`` [rad/s]: origins (3, 3) [m], axes (3, 3, 3) and twists (3, 6) [m/s; rad/s], base
    frame, SENSOR_NAMES order.

    The twists equal sensor_kinematics(model, kin).twists(qd) at a third of its cost (it forms
    the 6 x 8 Jacobians with np.cross): a sensor on link k turns at w_k = sum_{j<=k} qd_j z_j
    and its origin c moves at v = v_P + w_k x (c - P), P a point of the same link whose
    velocity v_P = J_P qd the model's point Jacobians give (_ANCHOR_POINT).
    """
    F = kin.frames[0]
    R = F[_LINKS, :3, :3]
    c = F[_LINKS, :3, 3] + (R @ model.sensor_origins[:, :, None])[..., 0]
    w = (_MOVES * qd) @ F[1:, :3, 2]
    JP = kin.point_jacobians[0]
    P = np.empty((_N, 3))
    for i, a in enumerate(_ANCHORS.tolist()):
        P[i] = kin.handle_position[0] if a == 0 else F[_ANCHOR_FRAME[a], :3, 3]
    r = c - P
    twist = np.empty((_N, 6))
    twist[:, :3] = (qd @ JP[_ANCHORS]) + w[:, _C1] * r[:, _C2] - w[:, _C2] * r[:, _C1]
    twist[:, 3:] = w
    return c, R, twist


def _joint_vector(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise WearerError(f"{name} must be {N_JOINTS} numbers, got {value!r}") from None
    if arr.shape != (N_JOINTS,):
        raise WearerError(f"{name} must have shape ({N_JOINTS},), got {arr.shape}")
    if not all(map(math.isfinite, arr.tolist())):
        raise WearerError(f"{name} must be finite, got {arr.tolist()}")
    return arr


class SimulatedWearer:
    """The person in the exoskeleton (see the module docstring for the model).

    Args:
        exo_model: the exoskeleton's model (its lengths, limits and sensor placements).
        intention: an :class:`Intention`, or its dictionary form: explicit segments
            (Intention.from_dict) or a named case (wearer_cases.intention_from_dict), built
            on the wearer's arm (so that a boundary reach is placed by the wearer's reach).
        start_q: (8,) joint angles [rad] of the exoskeleton at t = 0; the wearer starts there.
        length_error: fitting error of the passive lengths [m] (see human_arm_model).
        couplings: a CuffCoupling for all three sensors, or a mapping sensor name ->
            CuffCoupling (or its fields as a mapping); unnamed sensors take DEFAULT_COUPLINGS.
        effects: SensorEffects (or its fields as a mapping); None = none.
        dt: simulation step [s], in (0, 1]: the default step of advance() and the sensors'
            sample period (the lag).
        max_velocity: the human joints' velocity limit [rad/s].
        gain: the human arm's task tracking gain [1/s], with gain x dt <= 1.

    Raises:
        WearerError or IntentionError (both ValueError) naming the field.
    """

    def __init__(self, exo_model: ExoskeletonModel, intention, start_q, *, length_error=None,
                 couplings=None, effects=None, dt: float = 0.01,
                 max_velocity: float = DEFAULT_MAX_VELOCITY, gain: float = DEFAULT_GAIN) -> None:
        self.exo_model = exo_model
        self.human_model = human_arm_model(exo_model, length_error, max_velocity)
        self.length_error = _length_error(length_error)
        self.dt = _step(dt, "dt")
        gain = _nonnegative(gain, "gain")
        if gain * self.dt > 1.0:
            raise WearerError(f"gain x dt must be <= 1 (a discrete loop that does not "
                              f"overshoot), got {gain} 1/s x {self.dt} s")
        try:
            self._start = as_configuration(start_q, "start_q")
        except ValueError as exc:
            raise WearerError(str(exc)) from None
        if isinstance(intention, Mapping):  # a case is built on the wearer's own arm
            intention = intention_from_dict(intention, self.human_model, self._start)
        if not isinstance(intention, Intention):
            raise IntentionError(f"intention must be an Intention or a mapping, got "
                                 f"{type(intention).__name__}")
        self.intention = intention
        self.plan: MotorPlan = intention.plan(self.human_model, self._start)
        self.couplings = _couplings(couplings)
        self.effects = SensorEffects() if effects is None else _from_mapping(
            SensorEffects, effects, "effects")
        self._config = TpikConfig(dt=self.dt, gain=gain, reconstruction=False)
        self._set_coupling_arrays()
        fx = self.effects
        self._lag_gain = (1.0 if fx.time_constant == 0.0
                          else -math.expm1(-self.dt / fx.time_constant))
        self._noise = np.array([fx.force_noise_std] * 3 + [fx.torque_noise_std] * 3)
        self._noisy = bool(self._noise.any())
        self.reset()

    def _set_coupling_arrays(self) -> None:
        cs = [self.couplings[n] for n in SENSOR_NAMES]
        self._k = np.array([c.stiffness for c in cs])[:, None]
        self._d = np.array([c.damping for c in cs])[:, None]
        self._max_fm = np.array([[c.max_force, c.max_torque] for c in cs])
        model = self.exo_model
        self._Kr = np.empty((_N, 3, 3))
        self._Dr = np.empty((_N, 3, 3))
        for i, (name, c) in enumerate(zip(SENSOR_NAMES, cs, strict=True)):
            a, b = segment_points(name, model.dh, model.lengths.hand)
            u = (b - a) / np.linalg.norm(b - a)
            along, across = np.outer(u, u), np.eye(3) - np.outer(u, u)
            self._Kr[i] = c.torsional_stiffness * along + c.bending_stiffness * across
            self._Dr[i] = c.torsional_damping * along + c.bending_damping * across

    def reset(self) -> None:
        """Back to t = 0 at the start pose, at rest; sensor lag and noise restarted."""
        self._q = self._start.copy()
        self._qd = np.zeros(N_JOINTS)
        self._t = 0.0
        self._solver = TpikSolver(self.human_model, self._config)
        self._rng = np.random.default_rng(self.effects.seed)
        self._lag: np.ndarray | None = None
        self._last_true: np.ndarray | None = None
        self._last_step: TpikResult | None = None
        self._human: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ the human's motion
    def advance(self, t: float, dt: float | None = None) -> None:
        """Move the human arm from its state at time ``t`` [s] to ``t + dt`` (default the
        constructor's dt) along the intention."""
        dt = self.dt if dt is None else _step(dt, "dt")
        t = _real(t, "t")
        res = self._solver.step(self._q, self.plan.targets(t, dt), dt)
        self._last_step = res
        self._qd = res.joint_velocities
        self._q = self._q + self._qd * dt
        self._t = t + dt
        self._human = None

    def _human_cuffs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The human cuffs now (cuff_states): origins, axes, twists, base frame."""
        if self._human is None:
            kin = self.human_model.evaluate(self._q[None])
            self._human = cuff_states(self.human_model, kin, self._qd)
        return self._human

    # ------------------------------------------------------------------ the wrenches
    def true_wrenches(self, q_exo, qd_exo, exo_kin: KinematicsBatch | None = None) -> np.ndarray:
        """The coupling wrenches (3, 6) [N, N m] the wearer applies to the exoskeleton at its
        joint angles ``q_exo`` [rad] and rates ``qd_exo`` [rad/s], sensor frames, SENSOR_NAMES
        order; no sensor effects (nor do they advance). ``exo_kin``: the caller's
        ``exo_model.evaluate(q_exo[None])``, to save an evaluation."""
        q = _joint_vector(q_exo, "q_exo")
        qd = _joint_vector(qd_exo, "qd_exo")
        if exo_kin is None:
            exo_kin = self.exo_model.evaluate(q[None])
        p_e, R_e, twist_e = cuff_states(self.exo_model, exo_kin, qd)
        p_h, R_h, twist_h = self._human_cuffs()
        ReT = R_e.transpose(0, 2, 1)
        dv = twist_h - twist_e
        out = np.empty((_N, 6))
        f = self._k * (p_h - p_e) + self._d * dv[:, :3]
        out[:, :3] = (ReT @ f[:, :, None])[..., 0]
        rel = ReT @ R_h  # R_e^T R_h
        err = np.array([so3.log(rel[0]), so3.log(rel[1]), so3.log(rel[2])])
        dw = ReT @ dv[:, 3:, None]
        out[:, 3:] = (self._Kr @ err[:, :, None] + self._Dr @ dw)[..., 0]
        halves = out.reshape(_N, 2, 3)  # a view: [force, torque] per sensor
        size = np.sqrt((halves * halves).sum(axis=2))
        if (size > self._max_fm).any():
            halves *= np.minimum(1.0, self._max_fm / np.maximum(size, 1e-300))[:, :, None]
        return out

    def wrenches(self, q_exo, qd_exo, exo_kin: KinematicsBatch | None = None) -> np.ndarray:
        """The measured wrenches (3, 6): true_wrenches with the sensor effects, one sample
        (it advances the lag and draws the noise). The true ones: ``last_true_wrenches``."""
        w = self.true_wrenches(q_exo, qd_exo, exo_kin)
        self._last_true = w
        if self._lag_gain < 1.0:
            if self._lag is None:
                self._lag = w.copy()
            else:
                self._lag += self._lag_gain * (w - self._lag)
            m = self._lag.copy()
        else:
            m = w.copy()
        if self.effects.bias is not None:
            m += self.effects.bias
        if self._noisy:
            m += self._noise * self._rng.standard_normal((_N, 6))
        return m

    # ------------------------------------------------------------------ accessors
    @property
    def time(self) -> float:
        """The time the human arm is at [s]."""
        return self._t

    @property
    def human_q(self) -> np.ndarray:
        """The human arm's joint angles [rad] (a copy)."""
        return self._q.copy()

    @property
    def human_qd(self) -> np.ndarray:
        """The joint rates [rad/s] it moved with over the last step (zeros at the start)."""
        return self._qd.copy()

    @property
    def human_hand_position(self) -> np.ndarray:
        """The human hand point H [m], base frame."""
        return self.human_model.evaluate(self._q[None]).handle_position[0].copy()

    @property
    def human_sensors(self) -> SensorKinematics:
        """The human cuffs' poses and Jacobians now (the same placements as the exo's)."""
        return sensor_kinematics(self.human_model, q=self._q)

    def intended_hand_position(self, t: float | None = None) -> np.ndarray:
        """Where the intention puts the hand at ``t`` [s] (default: the human's time)."""
        return self.plan.hand_position(self._t if t is None else _real(t, "t"))

    @property
    def last_true_wrenches(self) -> np.ndarray | None:
        """The true wrenches of the last wrenches() call (None before the first)."""
        return None if self._last_true is None else self._last_true.copy()

    @property
    def last_step(self) -> TpikResult | None:
        """The human solver's last result (None before the first advance)."""
        return self._last_step
