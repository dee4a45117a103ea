"""The wearer mode: the arm follows the person inside it, through the four-task hierarchy.

One call of :meth:`WearerController.step` is one control period, on the control computer:

1. the three sensor wrenches (:mod:`.sensors`) give the generalized joint force tau, and the
   power at each sensor port for the passivity observer;
2. tau is split among the active tasks, f_i = pinv(J^_i)^T tau (:mod:`.admittance`, eq. A1);
   the handle task adds the guidance fixtures' force (:mod:`.fixtures`);
3. each task's admittance turns its force into a target rate v_i and target x_d,i, capped by
   the task's speed limit (and a slow zone), kept out of every wall;
4. the TPIK solver tracks those targets with all of its machinery (priorities, task
   reconstruction at the manipulability bounds, joint and velocity limits): the wearer can
   never pull the arm into a singular pose or a hard stop;
5. **anti-windup**: a task the solver held back (reconstructing at its bound, a joint locked at
   a stop, the velocity limit, a wall) keeps only what the arm executed: its rate becomes the
   executed rate J_i qdot and its target the measured value plus that motion. The wearer
   feels a wall there, and a push back moves the arm in the next command, since the
   reconstruction never blocks motion that raises a manipulability index;
6. the passivity observer adds the period's port energies and sets the damping factor of the
   next period (:class:`~.admittance.PassivityObserver`).

Bad input (a non-finite, wrongly sized or absurd wrench; bad joint states) is refused: zero
velocity with the reason, the admittance at rest and re-anchored. A zero wrench holds the arm
still. Units: SI; vectors in the base frame 0; wrenches in the sensor frames.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import so3
from .admittance import AdmittanceConfig, PassivityObserver, task_forces
from .fixtures import Fixtures
from .model import TASK_ROWS, ExoskeletonModel, KinematicsBatch, as_configuration
from .sensors import N_SENSORS, joint_torques, sensor_kinematics, validate_wrenches
from .tasks import TASK_NAMES, TaskTargets
from .tpik import TpikResult, TpikSolver, _stacking

__all__ = ["ScapulaRule", "WearerController", "WearerResult"]

#: (q [rad], qd [rad/s]) -> (scapula target [rad], its rate [rad/s]), e.g. the trajectory
#: package's ScapulohumeralRhythm.sample without its time argument.
ScapulaRule = Callable[[np.ndarray, np.ndarray], tuple[float, float]]

_NT = len(TASK_NAMES)
_TASK_INDEX = {name: i for i, name in enumerate(TASK_NAMES)}


@dataclass
class WearerResult:
    """Outcome of one wearer-mode period. Task-space 8-vectors use model.TASK_ROWS.

    Attributes:
        tpik: the solver's result (its joint_velocities are what to command).
        targets: the targets the solver tracked (None when refused).
        joint_torque: (8,) tau of the wrenches [N m].
        task_force: (8,) f_i of each active task [N or N m], NaN for inactive ones.
        task_rate: (8,) the admittance rates after anti-windup [m/s or rad/s].
        held: (4,) tasks that anti-windup re-anchored this period.
        wall_blocked: a wall took motion away from the handle task.
        port_power: (3,) w_i . v_i [W]; port_energy: (3,) its integral since the start [J].
        damping_factor: the passivity controller's factor for the next period (1 = none).
        ok, error: False and the reason when the input was refused.
    """

    tpik: TpikResult
    targets: TaskTargets | None
    joint_torque: np.ndarray
    task_force: np.ndarray
    task_rate: np.ndarray
    held: np.ndarray
    wall_blocked: bool
    port_power: np.ndarray
    port_energy: np.ndarray
    damping_factor: float
    ok: bool = True
    error: str | None = None
    stage_time: float = 0.0  #: wall time of the wearer stage alone (the solver excluded) [s]

    @property
    def joint_velocities(self) -> np.ndarray:
        return self.tpik.joint_velocities


class WearerController:
    """Admittance through the task hierarchy (see the module docstring).

    Args:
        model: the arm's kinematic model (its sensors placements included).
        solver: the TPIK solver to track the targets (default TpikSolver(model)).
        config: admittance settings of the four tasks.
        fixtures: virtual fixtures at the handle.
        scapula_rule: the scapula's target from the arm's pose, for scapula_mode "rhythm".
        wrench_limits: (max force [N], max torque [N m]) of a valid reading.
    """

    def __init__(self, model: ExoskeletonModel, solver: TpikSolver | None = None,
                 config: AdmittanceConfig | None = None, fixtures: Fixtures | None = None,
                 scapula_rule: ScapulaRule | None = None,
                 wrench_limits: tuple[float, float] | None = None) -> None:
        self.model = model
        self.solver = solver if solver is not None else TpikSolver(model)
        self.config = config if config is not None else AdmittanceConfig()
        if self.config.scapula_mode == "rhythm" and scapula_rule is None:
            raise ValueError("scapula_mode 'rhythm' needs a scapula_rule")
        self.fixtures = fixtures if fixtures is not None else Fixtures()
        self.scapula_rule = scapula_rule
        self.wrench_limits = wrench_limits
        self._set_rows()
        c = self.config
        self.observer = PassivityObserver(N_SENSORS, c.energy_capacity,
                                          c.passivity_max_factor, c.passivity_rise,
                                          c.passivity_recovery, c.passivity_margin)
        self.reset()

    def _set_rows(self) -> None:
        c = self.config.tasks
        self._M = np.empty(8)
        self._D = np.empty(8)
        self._K = np.empty(8)
        for name, rows in TASK_ROWS.items():
            self._M[rows], self._D[rows], self._K[rows] = (
                c[name].mass, c[name].damping, c[name].stiffness)
        self._springs = bool(self._K.any())

    def reset(self) -> None:
        """Forget the admittance state: at the next step the targets and the rest pose are
        the measured pose, the rates zero (after a refusal, a stop, a new wearer)."""
        self._v = np.zeros(8)
        self._anchored = False
        self._xi = 0.0
        self._p = np.zeros(3)
        self._R = np.eye(3)
        self._phi = math.nan
        self._rest = (0.0, np.zeros(3), np.eye(3), math.nan)

    def reset_energy(self) -> None:
        self.observer.reset()

    # -- the period ----------------------------------------------------------------------
    def step(self, q, qd, wrenches, dt: float | None = None) -> WearerResult:
        """Joint velocities for one period from the measured joint state and the three
        sensor wrenches (SENSOR_NAMES order, sensor frames; see sensors.validate_wrenches).

        Never raises for bad input: a refusal gives zero velocity and the reason.
        """
        t0 = time.perf_counter()
        dt = self.solver.config.dt if dt is None else dt
        try:
            q = as_configuration(q)
            qd = as_configuration(qd, "joint velocities")
            limits = {} if self.wrench_limits is None else dict(
                max_force=self.wrench_limits[0], max_torque=self.wrench_limits[1])
            w = validate_wrenches(wrenches, **limits)
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"dt must be finite and > 0 s, got {dt}")
        except (ValueError, TypeError) as exc:
            return self._refuse(str(exc), t0)
        kin = self.model.evaluate(q[None])
        sk = sensor_kinematics(self.model, kin)
        tau = joint_torques(sk, w)
        power = sk.port_power(w, qd)
        targets, force, blocked, names = self._admit(q, qd, kin, tau, dt)
        stage = time.perf_counter() - t0
        res = self.solver.step(q, targets, dt, kin=kin)
        t1 = time.perf_counter()
        if not res.ok:
            self.reset()
            out = self._result(res, None, tau, force, np.zeros(_NT, dtype=bool), blocked,
                               power, dt, False, res.error)
            out.stage_time = stage + time.perf_counter() - t1
            return out
        held = self._anti_windup(q, kin, res, names, blocked, dt)
        out = self._result(res, targets, tau, force, held, blocked, power, dt, True, None)
        out.stage_time = stage + time.perf_counter() - t1
        return out

    def _refuse(self, reason: str, t0: float) -> WearerResult:
        res = TpikResult.refusal(reason)
        self.solver.note_command(res.joint_velocities)
        self.reset()
        nan8 = np.full(8, np.nan)
        return WearerResult(res, None, np.zeros(8), nan8, np.zeros(8),
                            np.zeros(_NT, dtype=bool), False, np.zeros(N_SENSORS),
                            self.observer.total_energy.copy(), self.observer.factor, False,
                            reason, time.perf_counter() - t0)

    def _result(self, res, targets, tau, force, held, blocked, power, dt, ok, error):
        factor = self.observer.update(power, dt, self.config.passivity)
        return WearerResult(res, targets, tau, force, self._v.copy(), held, blocked, power,
                            self.observer.total_energy.copy(), factor, ok, error)

    # -- the admittance ------------------------------------------------------------------
    def _measured(self, q, kin: KinematicsBatch):
        return float(q[0]), kin.handle_position[0], kin.handle_rotation[0], \
            float(kin.sew_angle[0])

    def _admit(self, q, qd, kin: KinematicsBatch, tau: np.ndarray, dt: float):
        """The admittance's targets for this period: (targets, task forces (8,), wall
        blocked, names of the active tasks in priority order)."""
        cfg = self.config
        xi, p, R, phi = self._measured(q, kin)
        if not self._anchored:
            self._xi, self._p, self._R, self._phi = xi, p.copy(), R.copy(), phi
            self._rest = (xi, p.copy(), R.copy(), phi)
            self._v[:] = 0.0
            self._anchored = True
        sew_on = math.isfinite(phi)
        if sew_on and not math.isfinite(self._phi):
            self._phi = phi  # the SEW angle is defined again: start from where it is
            self._v[7] = 0.0
        elif not sew_on:
            self._phi = math.nan
            self._v[7] = 0.0
        names = tuple(n for n in self.solver.config.priority if n != "sew" or sew_on)
        blocks, rows, every_row = _stacking(names)
        J = kin.jacobian[0]
        f_stack = task_forces(J if every_row else J[rows], blocks, tau,
                              self.solver.config.singular_value_cutoff, self.model.compiled)
        force = np.full(8, np.nan)
        force[rows] = f_stack
        f = np.nan_to_num(force)  # inactive tasks: no force
        if cfg.scapula_mode != "admittance":
            f[0] = 0.0
        if self.fixtures.paths:
            # damped with the handle task's rate (what the arm is commanded to do)
            f[1:4] += self.fixtures.guidance_force(p, self._v[1:4])
        # the admittance, implicit in the damping (stable for any dt)
        c = self.observer.factor
        rhs = self._M * self._v + dt * f
        if self._springs:
            rhs -= dt * self._K * self._spring_error()
        v = rhs / (self._M + dt * c * self._D)
        if not sew_on:
            v[7] = 0.0
        self._cap(v, p)
        if cfg.scapula_mode == "rhythm":
            self._xi, v[0] = self.scapula_rule(q, qd)
        elif cfg.scapula_mode == "hold":
            self._xi, v[0] = self._rest[0], 0.0
        lim = self.model.limits
        self._xi = min(max(self._xi, float(lim.safe_lower[0])), float(lim.safe_upper[0]))
        blocked = False
        if self.fixtures.walls:
            # a first-order servo still travels qd tau after a zero command (servo_model.py)
            tau_s = self.solver.config.servo_time_constant
            coast = J[1:4] @ qd * tau_s if tau_s > 0.0 else None
            self._p, v[1:4], blocked = self.fixtures.constrain(p, self._p, v[1:4], coast)
        self._clamp_leads(xi, p, R, phi)
        self._v = v
        # this period's targets are where the virtual dynamics is now, with its new rate: a
        # target already advanced by v dt would lead by a period, and the solver's error term
        # would drive the task (1 + K dt) times too fast (as teleop/logic.py explains)
        targets = TaskTargets(
            scapula=self._xi, handle_position=self._p.copy(), handle_rotation=self._R.copy(),
            sew_angle=self._phi if sew_on else None, scapula_rate=float(v[0]),
            handle_linear_velocity=v[1:4].copy(), handle_angular_velocity=v[4:7].copy(),
            sew_rate=float(v[7]) if sew_on else 0.0)
        # ... and the next period's, unless anti-windup re-anchors them
        self._p = self._p + v[1:4] * dt
        self._R = so3.exp(v[4:7] * dt) @ self._R
        if sew_on:
            self._phi = so3.wrap_angle(self._phi + v[7] * dt)
        if cfg.scapula_mode == "admittance":
            self._xi += float(v[0]) * dt
        return targets, force, blocked, names

    def _spring_error(self) -> np.ndarray:
        xi0, p0, R0, phi0 = self._rest
        e = np.zeros(8)
        e[0] = self._xi - xi0
        e[1:4] = self._p - p0
        e[4:7] = so3.rotation_error(self._R, R0)
        if math.isfinite(self._phi) and math.isfinite(phi0):
            e[7] = so3.wrap_angle(self._phi - phi0)
        return e

    def _cap(self, v: np.ndarray, p: np.ndarray) -> None:
        """Each task's rate within its speed cap (the handle's also within a slow zone)."""
        tasks = self.config.tasks
        for name, rows in TASK_ROWS.items():
            cap = tasks[name].max_speed
            if name == "position" and self.fixtures.zones:
                cap = min(cap, self.fixtures.speed_cap(p))
            n = math.sqrt(float(v[rows] @ v[rows]))
            if n > cap:
                v[rows] *= cap / n

    def _clamp_leads(self, xi, p, R, phi) -> None:
        """No target leads its measured value by more than the task's max_lead."""
        tasks = self.config.tasks
        d = self._xi - xi
        lead = tasks["scapula"].max_lead
        if abs(d) > lead:
            self._xi = xi + math.copysign(lead, d)
        d3 = self._p - p
        n = math.sqrt(float(d3 @ d3))
        lead = tasks["position"].max_lead
        if n > lead:
            self._p = p + d3 * (lead / n)
        e = so3.rotation_error(self._R, R)
        n = math.sqrt(float(e @ e))
        lead = tasks["rotation"].max_lead
        if n > lead:
            self._R = so3.exp(e * (lead / n)) @ R
        if math.isfinite(self._phi) and math.isfinite(phi):
            d = so3.wrap_angle(self._phi - phi)
            lead = tasks["sew"].max_lead
            if abs(d) > lead:
                self._phi = so3.wrap_angle(phi + math.copysign(lead, d))

    def _anti_windup(self, q, kin: KinematicsBatch, res: TpikResult, names, blocked: bool,
                     dt: float) -> np.ndarray:
        """Re-anchor the tasks the solver held back (module docstring, step 5)."""
        held = np.zeros(_NT, dtype=bool)
        if not self.config.anti_windup:
            return held
        every = bool(res.joint_limited.any()) or res.velocity_scale < 1.0
        for name in names:
            i = _TASK_INDEX[name]
            held[i] = every or bool(res.reconstructing[i]) or (name == "position" and blocked)
        if not held.any():
            return held
        achieved = kin.jacobian[0] @ res.joint_velocities  # (8,) executed task rates
        xi, p, R, phi = self._measured(q, kin)
        for name in names:
            i = _TASK_INDEX[name]
            if not held[i]:
                continue
            rows = TASK_ROWS[name]
            self._v[rows] = achieved[rows]
            if name == "scapula":
                if self.config.scapula_mode == "admittance":
                    self._xi = xi + achieved[0] * dt
            elif name == "position":
                self._p = p + achieved[1:4] * dt
            elif name == "rotation":
                self._R = so3.exp(achieved[4:7] * dt) @ R
            elif math.isfinite(phi):
                self._phi = so3.wrap_angle(phi + achieved[7] * dt)
        return held
