"""Where the wearer touches the arm: the three force/torque sensors and their Jacobians.

The MGA carries six-axis force/torque sensors on the upper arm, the forearm and the handle
(paper, Section VIII). Their placements are data of :mod:`mgaxos_kinematics.dh`
(``SENSOR_NAMES``, ``SENSOR_FRAMES``, ``DEFAULT_SENSORS``); the model turns them into sensor
origins in the link frames (``ExoskeletonModel.sensor_origins``). Each sensor is a link of the
generated URDF, ``SENSOR_LINKS[name]`` (the frame_id of its readings).

Conventions. A *wrench* is (force [N], torque [N m]) as six numbers ``[fx, fy, fz, mx, my,
mz]``, **in the sensor's own frame** (the axes of its link's D-H frame), about the sensor's
origin: what the wearer applies to the exoskeleton there. The sensor Jacobian J_c (6 x 8) of a
sensor on link k at the base-frame point c maps joint rates to the twist of the sensor
(linear velocity of c, angular velocity of link k), base frame 0:

    J_c[:3, j] = z_j x (c - o_j),   J_c[3:, j] = z_j     for j <= k,   0 otherwise,

so the generalized joint torque of the three wrenches is (virtual work, tau . qdot = sum_i
w_i . v_i)

    tau = sum_i J_ci^T [R_i f_i; R_i m_i],      R_i = R_0k(i)  (sensor axes -> base).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from . import _wearer_kernels
from .dh import (
    MAX_SENSOR_FORCE,
    MAX_SENSOR_TORQUE,
    N_JOINTS,
    SENSOR_FRAMES,
    SENSOR_LINKS,
    SENSOR_NAMES,
)
from .model import ExoskeletonModel, KinematicsBatch, as_configuration

__all__ = [
    "N_SENSORS",
    "SENSOR_LINKS",
    "SensorKinematics",
    "SensorStage",
    "WrenchError",
    "joint_torques",
    "sensor_kinematics",
    "validate_wrenches",
]

N_SENSORS = len(SENSOR_NAMES)
_FRAMES = np.array([SENSOR_FRAMES[n] for n in SENSOR_NAMES])
#: _MASK[i, j]: joint j (0-based) moves sensor i's link.
_MASK = np.array([[j < k for j in range(N_JOINTS)] for k in _FRAMES], dtype=float)
_AXES = ("fx", "fy", "fz", "mx", "my", "mz")
_LAYOUT = f"{', '.join(SENSOR_NAMES)} x {', '.join(_AXES)}"


class WrenchError(ValueError):
    """A wrench reading is refused; the message names the sensor and the field."""


@dataclass(frozen=True)
class SensorKinematics:
    """The three sensors at one configuration, base frame 0 (SENSOR_NAMES order).

    Attributes:
        positions: (3, 3) sensor origins [m].
        rotations: (3, 3, 3) sensor axes (R_0k of each sensor's link).
        jacobians: (3, 6, 8) twist Jacobians [linear m/rad; angular rad/rad].
    """

    positions: np.ndarray
    rotations: np.ndarray
    jacobians: np.ndarray
    #: Set by sensor_kinematics / SensorStage of a compiled model, never by a caller: then
    #: joint_torques and port_power run the kernels (on arrays of the shapes above only).
    _compiled: bool = field(default=False, init=False, repr=False, compare=False)

    def base_wrenches(self, wrenches: np.ndarray) -> np.ndarray:
        """(3, 6) wrenches of ``wrenches`` (sensor frames) in the base frame, same points."""
        w = _wrench_input(wrenches)
        out = np.empty((N_SENSORS, 6))
        out[:, :3] = np.einsum("sij,sj->si", self.rotations, w[:, :3])
        out[:, 3:] = np.einsum("sij,sj->si", self.rotations, w[:, 3:])
        return out

    def twists(self, joint_velocities) -> np.ndarray:
        """(3, 6) sensor twists [m/s; rad/s], base frame, for joint rates [rad/s]."""
        return self.jacobians @ _velocity_input(joint_velocities)

    def port_power(self, wrenches: np.ndarray, joint_velocities) -> np.ndarray:
        """(3,) power [W] the wearer puts into the arm at each sensor port, w_i . v_i
        (positive: the arm absorbs it, it moves along the push)."""
        if self._compiled:
            power = np.empty(N_SENSORS)
            _wearer_kernels.sensor_port_power(self.rotations, self.jacobians,
                                              _wrench_input(wrenches),
                                              _velocity_input(joint_velocities), power)
            return power
        return np.einsum("si,si->s", self.base_wrenches(wrenches),
                         self.twists(joint_velocities))


def _sensor_kinematics_numpy(F: np.ndarray, origins: np.ndarray) -> SensorKinematics:
    """The reference of the kernel _wearer_kernels.sensor_frames (and the path without numba)."""
    R = F[_FRAMES, :3, :3]  # (3, 3, 3)
    c = F[_FRAMES, :3, 3] + np.einsum("sij,sj->si", R, origins)
    Z = F[1:, :3, 2]  # (8, 3) joint axes z_1..z_8
    O = F[1:, :3, 3]  # (8, 3) their origins
    D = c[:, None, :] - O[None]  # (3, 8, 3)
    J = np.empty((N_SENSORS, 6, N_JOINTS))
    J[:, :3] = np.cross(Z[None], D).transpose(0, 2, 1)
    J[:, 3:] = np.broadcast_to(Z.T, (N_SENSORS, 3, N_JOINTS))
    J *= _MASK[:, None, :]
    return SensorKinematics(c, R, J)


def _frames_of(model: ExoskeletonModel, kin: KinematicsBatch | None, q, index: int):
    """The frames (9, 4, 4) of configuration ``index`` of ``kin`` (or of ``q``), with the
    shapes the kernels index unchecked."""
    if kin is None:
        kin = model.evaluate(as_configuration(q)[None])
    F = kin.frames[index]
    if F.shape != (N_JOINTS + 1, 4, 4) or model.sensor_origins.shape != (N_SENSORS, 3):
        raise ValueError(f"frames (9, 4, 4) and sensor origins (3, 3) expected, got "
                         f"{F.shape} and {model.sensor_origins.shape}")
    return F


def sensor_kinematics(model: ExoskeletonModel, kin: KinematicsBatch | None = None, q=None,
                      index: int = 0) -> SensorKinematics:
    """Sensor poses and Jacobians from a kinematics batch (or a configuration ``q`` [rad]).

    Fresh arrays each call; a control loop reuses a SensorStage's instead.
    """
    F = _frames_of(model, kin, q, index)
    if not model.compiled:
        return _sensor_kinematics_numpy(F, model.sensor_origins)
    sk = SensorKinematics(np.empty((N_SENSORS, 3)), np.empty((N_SENSORS, 3, 3)),
                          np.empty((N_SENSORS, 6, N_JOINTS)))
    object.__setattr__(sk, "_compiled", True)
    _wearer_kernels.sensor_frames(F, _FRAMES, model.sensor_origins, sk.positions, sk.rotations,
                            sk.jacobians)
    return sk


def joint_torques(sk: SensorKinematics, wrenches: np.ndarray) -> np.ndarray:
    """tau = sum_i J_ci^T w_i (8,) [N m] of validated sensor-frame ``wrenches`` (3, 6)."""
    if sk._compiled:
        tau = np.empty(N_JOINTS)
        _wearer_kernels.sensor_torques(sk.rotations, sk.jacobians, _wrench_input(wrenches), tau)
        return tau
    wb = sk.base_wrenches(wrenches)
    return np.einsum("sij,si->j", sk.jacobians, wb)


def _wrench_input(wrenches) -> np.ndarray:
    """``wrenches`` as the (3, 6) float array a kernel may index unchecked."""
    w = np.asarray(wrenches, dtype=float)
    if w.shape != (N_SENSORS, 6):
        raise WrenchError(f"wrenches must have shape ({N_SENSORS}, 6) ({_LAYOUT}), "
                          f"got {w.shape}")
    return w


def _velocity_input(joint_velocities) -> np.ndarray:
    qd = np.asarray(joint_velocities, dtype=float)
    if qd.shape != (N_JOINTS,):
        raise ValueError(f"joint_velocities must have shape ({N_JOINTS},), got {qd.shape}")
    return qd


class SensorStage:
    """The sensors' part of a control step, into buffers allocated once (no arrays made per
    step): poses and Jacobians, and the joint torque and port powers of a reading.

    ``kinematics`` is a SensorKinematics over the stage's own buffers, ``torques`` (8,) [N m]
    and ``power`` (3,) [W] are arrays filled in place: each update overwrites them (copy what
    must outlive a step). On a compiled model one kernel call does the whole update; otherwise
    the numpy reference (sensor_kinematics, joint_torques, port_power) fills the buffers.

    Args:
        model: the kinematic model (its sensor placements and code path).
    """

    def __init__(self, model: ExoskeletonModel) -> None:
        self.model = model
        self.kinematics = SensorKinematics(np.zeros((N_SENSORS, 3)),
                                           np.zeros((N_SENSORS, 3, 3)),
                                           np.zeros((N_SENSORS, 6, N_JOINTS)))
        object.__setattr__(self.kinematics, "_compiled", bool(model.compiled))
        self.torques = np.zeros(N_JOINTS)
        self.power = np.zeros(N_SENSORS)
        self._no_velocities = np.zeros(N_JOINTS)

    def update(self, kin: KinematicsBatch, wrenches=None, joint_velocities=None,
               index: int = 0) -> SensorKinematics:
        """Fill the buffers at configuration ``index`` of ``kin`` (the step's own kinematics).

        Args:
            kin: the kinematics batch the control step evaluated (model.evaluate).
            wrenches: validated sensor-frame readings (3, 6) (validate_wrenches), or None
                for the poses and Jacobians alone (torques and power are then left as they
                were).
            joint_velocities: (8,) [rad/s] for the port powers, or None (power left as it
                was).

        Returns:
            ``self.kinematics``.
        """
        F = _frames_of(self.model, kin, None, index)
        sk = self.kinematics
        if not sk._compiled:
            ref = _sensor_kinematics_numpy(F, self.model.sensor_origins)
            sk.positions[...], sk.rotations[...] = ref.positions, ref.rotations
            sk.jacobians[...] = ref.jacobians
            if wrenches is not None:
                self.torques[...] = joint_torques(sk, wrenches)
                if joint_velocities is not None:
                    self.power[...] = sk.port_power(wrenches, joint_velocities)
        elif wrenches is None:
            _wearer_kernels.sensor_frames(F, _FRAMES, self.model.sensor_origins, sk.positions,
                                    sk.rotations, sk.jacobians)
        else:
            with_power = joint_velocities is not None
            qd = _velocity_input(joint_velocities) if with_power else self._no_velocities
            _wearer_kernels.sensor_stage(F, _FRAMES, self.model.sensor_origins,
                                   _wrench_input(wrenches), qd, with_power, sk.positions,
                                   sk.rotations, sk.jacobians, self.torques, self.power)
        return sk


def _wrench_array(wrenches) -> np.ndarray:
    """A fresh (3, 6) float array of real numbers, or WrenchError naming what is wrong.

    A numeric array (the usual reading) is converted at once. Anything else is read value by
    value, so that a string ("1.5"), a boolean, None or a complex number is refused naming
    its field rather than converted (numpy would turn "1.5" into 1.5 and None into NaN).
    """
    if isinstance(wrenches, np.ndarray) and wrenches.dtype.kind in "fiu":
        if wrenches.shape != (N_SENSORS, 6):
            raise WrenchError(f"wrenches must have shape ({N_SENSORS}, 6) ({_LAYOUT}), "
                              f"got {wrenches.shape}")
        return np.array(wrenches, dtype=float)
    if isinstance(wrenches, np.ndarray) and wrenches.dtype.kind != "O":
        raise WrenchError(f"wrenches must be real numbers ({_LAYOUT}), got an array of "
                          f"{wrenches.dtype}")
    if isinstance(wrenches, (str, bytes)) or not isinstance(wrenches, Iterable):
        raise WrenchError(f"wrenches must be {N_SENSORS} x 6 numbers ({_LAYOUT}), "
                          f"got {wrenches!r}")
    rows = list(wrenches)
    if len(rows) != N_SENSORS:
        raise WrenchError(f"wrenches must have shape ({N_SENSORS}, 6) ({_LAYOUT}), "
                          f"got {len(rows)} rows")
    out = np.empty((N_SENSORS, 6))
    for s, row in enumerate(rows):
        name = SENSOR_NAMES[s]
        if isinstance(row, (str, bytes)) or not isinstance(row, Iterable):
            raise WrenchError(f"{name}: a wrench must be 6 values ({', '.join(_AXES)}), "
                              f"got {row!r}")
        values = list(row)
        if len(values) != 6:
            raise WrenchError(f"{name}: a wrench must be 6 values ({', '.join(_AXES)}), "
                              f"got {len(values)}")
        for a, v in enumerate(values):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                raise WrenchError(f"{name}.{_AXES[a]} is not a number: {v!r}")
            try:
                out[s, a] = v
            except OverflowError as exc:  # an int beyond any float
                raise WrenchError(f"{name}.{_AXES[a]} is not finite: beyond any float") from exc
    return out


def validate_wrenches(wrenches, max_force: float = MAX_SENSOR_FORCE,
                      max_torque: float = MAX_SENSOR_TORQUE) -> np.ndarray:
    """Check three sensor readings: (3, 6) finite numbers within the sensors' range.

    Args:
        wrenches: per sensor (SENSOR_NAMES order) [fx, fy, fz, mx, my, mz] [N, N m], or a
            mapping sensor name -> those six numbers.

    Returns:
        A fresh float array (3, 6).

    Raises:
        WrenchError: naming the sensor and the field (``forearm.fz is not finite``), for a
            wrong size, a non-number (a string, a boolean, None, a complex number: refused,
            never converted), a non-finite value, or a force (torque) whose magnitude
            exceeds ``max_force`` [N] (``max_torque`` [N m]): an absurd reading, not a person.
            A mapping with an unknown or a missing sensor name is refused naming it.
    """
    if isinstance(wrenches, Mapping):
        unknown = set(wrenches) - set(SENSOR_NAMES)
        if unknown:
            raise WrenchError(f"unknown sensors {sorted(unknown, key=repr)} (known: "
                              f"{', '.join(SENSOR_NAMES)})")
        missing = [n for n in SENSOR_NAMES if n not in wrenches]
        if missing:
            raise WrenchError(f"no wrench for sensors {missing}")
        wrenches = [wrenches[n] for n in SENSOR_NAMES]
    w = _wrench_array(wrenches)
    values = w.ravel().tolist()
    if not all(map(math.isfinite, values)):
        s, a = divmod(int(np.flatnonzero(~np.isfinite(w.ravel()))[0]), 6)
        raise WrenchError(f"{SENSOR_NAMES[s]}.{_AXES[a]} is not finite: {values[6 * s + a]}")
    # squared magnitudes in plain floats: a third of math.hypot's cost on slices, once per
    # control step (a square that overflows is inf, still refused)
    f2, m2 = max_force * abs(max_force), max_torque * abs(max_torque)
    for s in range(N_SENSORS):
        fx, fy, fz, mx, my, mz = values[6 * s:6 * s + 6]
        if fx * fx + fy * fy + fz * fz > f2:
            f = math.hypot(fx, fy, fz)
            raise WrenchError(f"{SENSOR_NAMES[s]}.force |f| = {f:.1f} N exceeds "
                              f"{max_force:g} N: an absurd reading")
        if mx * mx + my * my + mz * mz > m2:
            m = math.hypot(mx, my, mz)
            raise WrenchError(f"{SENSOR_NAMES[s]}.torque |m| = {m:.1f} N m exceeds "
                              f"{max_torque:g} N m: an absurd reading")
    return w
