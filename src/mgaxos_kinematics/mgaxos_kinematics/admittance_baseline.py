"""The baseline the wearer mode is measured against: a generic handle admittance controller.

What a generic admittance controller does (ros2_controllers' ``admittance_controller``: a
force/torque sensor at the end effector, a 6-D mass-damper-spring, the end-effector motion
turned into joint motion by the kinematics plugin's damped pseudo-inverse): one handle sensor,
one 6-D admittance with the same virtual mass, damping and speed caps as this project's
position and rotation tasks, and one damped least-squares inverse of the 6 x 8 handle
Jacobian [J_position; J_rotation], closed loop on its own target with the same gain:

    v = (M v + dt w_handle) / (M + dt D),        x_d += v dt,
    qdot = J^T (J J^T + lambda^2 I)^-1 (v + K (x_d - x)),

with the variable damping of :mod:`.dls` (lambda grows as the smallest singular value of J
falls below its threshold). The cuffs are not sensed, the redundancy (elbow swivel, scapula)
goes where the minimum-norm solution sends it, and no manipulability bound is guarded.
Safety as for every controller here: joints stop at their stops (less the margin), the joint
velocity is scaled uniformly to its limits, bad input gives zero velocity with the reason.
Units: SI; base frame 0; wrenches in the sensor frames (:mod:`.sensors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import so3
from .admittance import DEFAULT_ADMITTANCE, TaskAdmittance
from .dls import DlsDamping
from .model import ExoskeletonModel, as_configuration
from .sensors import sensor_kinematics, validate_wrenches

__all__ = ["BaselineResult", "HandleAdmittanceBaseline"]

_HANDLE = 2  # index of the handle sensor in SENSOR_NAMES


@dataclass
class BaselineResult:
    """One period of the baseline: joint velocities [rad/s] (zeros when refused)."""

    joint_velocities: np.ndarray
    port_power: np.ndarray
    ok: bool = True
    error: str | None = None


class HandleAdmittanceBaseline:
    """A 6-D handle admittance through one damped pseudo-inverse (module docstring).

    Args:
        model: the arm's kinematic model.
        dt: control period [s]; gain: closed-loop gain on the target [1/s].
        position, rotation: the handle's virtual dynamics (default: the wearer mode's).
        damping: variable damping of the pseudo-inverse.
    """

    def __init__(self, model: ExoskeletonModel, dt: float = 0.01, gain: float = 10.0,
                 position: TaskAdmittance | None = None,
                 rotation: TaskAdmittance | None = None,
                 damping: DlsDamping | None = None) -> None:
        self.model, self.dt, self.gain = model, float(dt), float(gain)
        self.position = position if position is not None else DEFAULT_ADMITTANCE["position"]
        self.rotation = rotation if rotation is not None else DEFAULT_ADMITTANCE["rotation"]
        self.damping = damping if damping is not None else DlsDamping()
        self.reset()

    def reset(self) -> None:
        self._v = np.zeros(6)
        self._target: tuple[np.ndarray, np.ndarray] | None = None

    def step(self, q, qd, wrenches) -> BaselineResult:
        """Joint velocities for one period from the joint state and the sensor wrenches (only
        the handle's is used)."""
        try:
            q = as_configuration(q)
            qd = as_configuration(qd, "joint velocities")
            w = validate_wrenches(wrenches)
        except (ValueError, TypeError) as exc:
            self.reset()
            return BaselineResult(np.zeros(8), np.zeros(3), False, str(exc))
        dt = self.dt
        kin = self.model.evaluate(q[None])
        sk = sensor_kinematics(self.model, kin)
        power = sk.port_power(w, qd)
        p, R = kin.handle_position[0], kin.handle_rotation[0]
        if self._target is None:
            self._target = (p.copy(), R.copy())
        wb = sk.base_wrenches(w)[_HANDLE]
        M = np.repeat([self.position.mass, self.rotation.mass], 3)
        D = np.repeat([self.position.damping, self.rotation.damping], 3)
        v = (M * self._v + dt * wb) / (M + dt * D)
        for rows, cap in ((slice(0, 3), self.position.max_speed),
                          (slice(3, 6), self.rotation.max_speed)):
            n = float(np.linalg.norm(v[rows]))
            if n > cap:
                v[rows] *= cap / n
        self._v = v
        pd, Rd = self._target
        err = np.concatenate((pd - p, so3.rotation_error(Rd, R)))
        J = kin.jacobian[0][1:7]  # handle position and rotation rows
        sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
        lam2 = 0.0
        eps, lmax = self.damping.threshold, self.damping.max_damping
        if sigma_min < eps:
            lam2 = lmax * lmax * (1.0 - (sigma_min / eps) ** 2)
        xdot = v + self.gain * err
        qdot = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), xdot)
        qdot = self._limited(q, qdot)
        # the next target, kept within the leads of the wearer mode (its one anti-windup)
        pd = pd + v[:3] * dt
        Rd = so3.exp(v[3:] * dt) @ Rd
        d = pd - p
        n = float(np.linalg.norm(d))
        if n > self.position.max_lead:
            pd = p + d * (self.position.max_lead / n)
        e = so3.rotation_error(Rd, R)
        n = float(np.linalg.norm(e))
        if n > self.rotation.max_lead:
            Rd = so3.exp(e * (self.rotation.max_lead / n)) @ R
        self._target = (pd, Rd)
        if not all(map(math.isfinite, qdot.tolist())):
            self.reset()
            return BaselineResult(np.zeros(8), power, False, "non-finite joint velocity")
        return BaselineResult(qdot, power)

    def _limited(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        lim = self.model.limits
        dt = self.dt
        qdot = np.clip(qdot, (lim.safe_lower - q).clip(max=0.0) / dt,
                       (lim.safe_upper - q).clip(min=0.0) / dt)
        peak = float((np.abs(qdot) / lim.max_velocity).max())
        return qdot / peak if peak > 1.0 else qdot

