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
from dataclasses import dataclass

import numpy as np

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

    def base_wrenches(self, wrenches: np.ndarray) -> np.ndarray:
        """(3, 6) wrenches of ``wrenches`` (sensor frames) in the base frame, same points."""
        w = np.asarray(wrenches, dtype=float)
        out = np.empty((N_SENSORS, 6))
        out[:, :3] = np.einsum("sij,sj->si", self.rotations, w[:, :3])
        out[:, 3:] = np.einsum("sij,sj->si", self.rotations, w[:, 3:])
        return out

    def twists(self, joint_velocities) -> np.ndarray:
        """(3, 6) sensor twists [m/s; rad/s], base frame, for joint rates [rad/s]."""
        return self.jacobians @ np.asarray(joint_velocities, dtype=float)

    def port_power(self, wrenches: np.ndarray, joint_velocities) -> np.ndarray:
        """(3,) power [W] the wearer puts into the arm at each sensor port, w_i . v_i
        (positive: the arm absorbs it, it moves along the push)."""
        return np.einsum("si,si->s", self.base_wrenches(wrenches),
                         self.twists(joint_velocities))


def sensor_kinematics(model: ExoskeletonModel, kin: KinematicsBatch | None = None, q=None,
                      index: int = 0) -> SensorKinematics:
    """Sensor poses and Jacobians from a kinematics batch (or a configuration ``q`` [rad])."""
    if kin is None:
        kin = model.evaluate(as_configuration(q)[None])
    F = kin.frames[index]
    R = F[_FRAMES, :3, :3]  # (3, 3, 3)
    c = F[_FRAMES, :3, 3] + np.einsum("sij,sj->si", R, model.sensor_origins)
    Z = F[1:, :3, 2]  # (8, 3) joint axes z_1..z_8
    O = F[1:, :3, 3]  # (8, 3) their origins
    D = c[:, None, :] - O[None]  # (3, 8, 3)
    J = np.empty((N_SENSORS, 6, N_JOINTS))
    J[:, :3] = np.cross(Z[None], D).transpose(0, 2, 1)
    J[:, 3:] = np.broadcast_to(Z.T, (N_SENSORS, 3, N_JOINTS))
    J *= _MASK[:, None, :]
    return SensorKinematics(c, R, J)


def joint_torques(sk: SensorKinematics, wrenches: np.ndarray) -> np.ndarray:
    """tau = sum_i J_ci^T w_i (8,) [N m] of validated sensor-frame ``wrenches`` (3, 6)."""
    wb = sk.base_wrenches(wrenches)
    return np.einsum("sij,si->j", sk.jacobians, wb)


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
    for s, name in enumerate(SENSOR_NAMES):
        f, m = math.hypot(*values[6 * s:6 * s + 3]), math.hypot(*values[6 * s + 3:6 * s + 6])
        if f > max_force:
            raise WrenchError(f"{name}.force |f| = {f:.1f} N exceeds {max_force:g} N: "
                              "an absurd reading")
        if m > max_torque:
            raise WrenchError(f"{name}.torque |m| = {m:.1f} N m exceeds {max_torque:g} N m: "
                              "an absurd reading")
    return w
