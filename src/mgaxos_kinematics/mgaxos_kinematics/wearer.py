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

from . import _wearer_kernels, so3
from .admittance import AdmittanceConfig, PassivityObserver, task_forces
from .dh import MAX_SENSOR_FORCE, MAX_SENSOR_TORQUE
from .fixtures import Fixtures
from .model import TASK_ROWS, ExoskeletonModel, KinematicsBatch, as_configuration
from .sensors import _FRAMES as _SENSOR_FRAMES
from .sensors import N_SENSORS, SensorStage, validate_wrenches
from .tasks import TASK_NAMES, TaskTargets
from .tpik import TpikResult, TpikSolver, _stacking

__all__ = ["ScapulaRule", "WearerController", "WearerResult"]

#: (q [rad], qd [rad/s]) -> (scapula target [rad], its rate [rad/s]), e.g. the trajectory
#: package's ScapulohumeralRhythm.sample without its time argument.
ScapulaRule = Callable[[np.ndarray, np.ndarray], tuple[float, float]]

_NT = len(TASK_NAMES)
_TASK_INDEX = {name: i for i, name in enumerate(TASK_NAMES)}
_ALL_BLOCKS = list(TASK_ROWS.values())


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
        model: the arm's kinematic model (its sensor placements included).
        solver: the TPIK solver to track the targets (default TpikSolver(model)).
        config: admittance settings of the four tasks.
        fixtures: virtual fixtures at the handle.
        scapula_rule: the scapula's target from the arm's pose, for scapula_mode "rhythm".
        wrench_limits: (max force [N], max torque [N m]) of a valid reading.

    The admittance state is one vector of 14 numbers, [xi, p_h (3), R_h (9, row-major),
    phi] [rad, m], its rest pose another. On a compiled model, with the default priority, no
    fixture and all four tasks active, one kernel does the update (_wearer_kernels.
    admittance_update); otherwise, and as its reference, the numpy method below.
    """

    def __init__(self, model: ExoskeletonModel, solver: TpikSolver | None = None,
                 config: AdmittanceConfig | None = None, fixtures: Fixtures | None = None,
                 scapula_rule: ScapulaRule | None = None,
                 wrench_limits: tuple[float, float] | None = None) -> None:
        self.model = model
        self.solver = solver if solver is not None else TpikSolver(model)
        self.config = c = config if config is not None else AdmittanceConfig()
        if c.scapula_mode == "rhythm" and scapula_rule is None:
            raise ValueError("scapula_mode 'rhythm' needs a scapula_rule")
        self.fixtures = fixtures if fixtures is not None else Fixtures()
        self.scapula_rule = scapula_rule
        self._limits = {} if wrench_limits is None else dict(
            max_force=float(wrench_limits[0]), max_torque=float(wrench_limits[1]))
        self._sensors = SensorStage(model)
        self.observer = PassivityObserver(N_SENSORS, c.energy_capacity,
                                          c.passivity_max_factor, c.passivity_rise,
                                          c.passivity_recovery, c.passivity_margin,
                                          c.passivity_memory, c.energy_window)
        self._M, self._D, self._K = np.empty(8), np.empty(8), np.empty(8)
        for name, rows in TASK_ROWS.items():
            t = c.tasks[name]
            self._M[rows], self._D[rows], self._K[rows] = t.mass, t.damping, t.stiffness
        self._springs = bool(self._K.any())
        self._caps = np.array([c.tasks[n].max_speed for n in TASK_NAMES])
        self._leads = np.array([c.tasks[n].max_lead for n in TASK_NAMES])
        self._mode = {"admittance": 0, "rhythm": 1, "hold": 2}[c.scapula_mode]
        lim = model.limits
        self._xi_range = (float(lim.safe_lower[0]), float(lim.safe_upper[0]))
        # every per-step array is a view of one workspace, which one kernel call fills
        K = _wearer_kernels
        self._ws = np.zeros(K.WORKSPACE_SIZE)
        views = {name: self._ws[o:o + int(np.prod(shape))].reshape(shape)
                 for name, (o, shape) in K.WORKSPACE.items()}
        self._x, self._rest, self._meas = views["x"], views["rest"], views["meas"]
        self._target, self._force, self._v = views["target"], views["force"], views["v"]
        sk = self._sensors.kinematics
        object.__setattr__(sk, "positions", views["positions"])
        object.__setattr__(sk, "rotations", views["rotations"])
        object.__setattr__(sk, "jacobians", views["jacobians"])
        self._sensors.torques, self._sensors.power = views["tau"], views["power"]
        self._ints = np.array([*_SENSOR_FRAMES, *(b.start for b in _ALL_BLOCKS),
                               *(b.stop for b in _ALL_BLOCKS)], dtype=np.int64)
        self._held = np.zeros(_NT, dtype=bool)
        self._fast_for = None
        self._fast_value = False
        P = K
        self._params = np.zeros(P.N_PARAMS)
        self._params[P.P_M:P.P_M + 8] = self._M
        self._params[P.P_D:P.P_D + 8] = self._D
        self._params[P.P_K:P.P_K + 8] = self._K
        self._params[P.P_CAPS:P.P_CAPS + 4] = self._caps
        self._params[P.P_LEADS:P.P_LEADS + 4] = self._leads
        self._params[P.P_XI_LO], self._params[P.P_XI_HI] = self._xi_range
        self._params[P.P_MODE] = self._mode
        self._params[P.P_SPRINGS] = float(self._springs)
        self._max_wrench = (self._limits.get("max_force", MAX_SENSOR_FORCE),
                            self._limits.get("max_torque", MAX_SENSOR_TORQUE))
        self.reset()

    def reset(self) -> None:
        """Forget the admittance state: at the next step the targets and the rest pose are
        the measured pose, the rates zero (after a refusal, a stop, a new wearer)."""
        self._v[:] = 0.0
        self._anchored = False

    def reset_energy(self) -> None:
        self.observer.reset()

    @property
    def _fast(self) -> bool:
        """The compiled stage applies: compiled model, no fixture, the default priority."""
        config = self.solver.config
        if config is not self._fast_for:  # the solver may be reconfigured
            self._fast_for = config
            self._fast_value = bool(self.model.compiled and not self.fixtures
                                    and config.priority == TASK_NAMES)
        return self._fast_value

    def _names(self, sew_on: bool) -> tuple[str, ...]:
        """The active tasks in priority order (the SEW task only where phi is defined)."""
        prio = self.solver.config.priority
        return prio if sew_on else tuple(n for n in prio if n != "sew")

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
            dt = float(dt)
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"dt must be finite and > 0 s, got {dt}")
            # a float (3, 6) array is checked by the compiled stage itself (and named by
            # validate_wrenches if it is refused); anything else is checked here
            w = wrenches
            if not (self._fast and isinstance(w, np.ndarray) and w.dtype == np.float64
                    and w.shape == (N_SENSORS, 6) and w.flags.c_contiguous):
                w = validate_wrenches(wrenches, **self._limits)
            kin = self.model.evaluate(q[None])
            targets, force, blocked, names = self._stage(q, qd, w, kin, dt)
        except (ValueError, TypeError) as exc:
            return self._refuse(str(exc), t0)
        tau, power = self._sensors.torques.copy(), self._sensors.power.copy()
        stage = time.perf_counter() - t0
        res = self.solver.step(q, targets, dt, kin=kin)
        t1 = time.perf_counter()
        if not res.ok:
            self.reset()
            targets, held = None, np.zeros(_NT, dtype=bool)
        else:
            held = self._anti_windup(q, kin, res, names, blocked, dt)
        factor = self.observer.update(power, dt, self.config.passivity)
        return WearerResult(res, targets, tau, force, self._v.copy(), held, blocked, power,
                            self.observer.total_energy.copy(), factor, res.ok, res.error,
                            stage + time.perf_counter() - t1)

    def _refuse(self, reason: str, t0: float) -> WearerResult:
        res = TpikResult.refusal(reason)
        self.solver.note_command(res.joint_velocities)
        self.reset()
        return WearerResult(res, None, np.zeros(8), np.full(8, np.nan), np.zeros(8),
                            np.zeros(_NT, dtype=bool), False, np.zeros(N_SENSORS),
                            self.observer.total_energy.copy(), self.observer.factor, False,
                            reason, time.perf_counter() - t0)

    # -- the admittance ------------------------------------------------------------------
    def _measure(self, q, kin: KinematicsBatch) -> np.ndarray:
        """The measured task values as a state vector (phi NaN where undefined)."""
        m = self._meas
        m[0] = q[0]
        m[1:4] = kin.handle_position[0]
        m[4:13] = kin.handle_rotation[0].reshape(9)
        m[13] = kin.sew_angle[0]
        return m

    def _stage(self, q, qd, w, kin: KinematicsBatch, dt: float):
        """The sensors and the admittance: this period's (targets, task forces (8,), wall
        blocked, names of the active tasks in priority order); the joint torque and port
        powers are left in the sensor stage's buffers."""
        x, phi = self._x, float(kin.sew_angle[0])
        sew_on = math.isfinite(phi)
        if not self._anchored:
            x[:] = self._measure(q, kin)
            self._rest[:] = x
            self._v[:] = 0.0
            self._anchored = True
        if sew_on and not math.isfinite(x[13]):
            x[13], self._v[7] = phi, 0.0  # phi is defined again: start from where it is
        elif not sew_on:
            x[13], self._v[7] = math.nan, 0.0
        names = self._names(sew_on)
        self._numpy_step = True
        xi_given = rate_given = 0.0
        if self._mode == 1:
            xi_given, rate_given = self.scapula_rule(q, qd)
        if sew_on and self._fast and w is not None:
            K, P = _wearer_kernels, self._params
            P[K.P_FACTOR], P[K.P_DT] = self.observer.factor, dt
            P[K.P_XI_GIVEN], P[K.P_RATE_GIVEN] = xi_given, rate_given
            code = K.wearer_step(kin.frames[0], kin.jacobian[0], kin.handle_position[0], phi,
                                 float(q[0]), w, qd, self.model.sensor_origins, self._ints,
                                 self.solver.config.singular_value_cutoff,
                                 *self._max_wrench, P, self._ws)
            self._numpy_step = code != K.STAGE_OK
            if code == K.STAGE_OK:
                return self._targets(True), self._force.copy(), False, names
            if code == K.STAGE_BAD_WRENCH:
                validate_wrenches(w, **self._limits)  # raises, naming the field
        else:
            w = validate_wrenches(w, **self._limits)  # (again, if step did: it is cheap here)
            self._sensors.update(kin, w, qd)
        return self._admit_numpy(q, qd, kin, self._sensors.torques, dt,
                                 self._measure(q, kin), sew_on, names, xi_given, rate_given)

    def _targets(self, sew_on: bool) -> TaskTargets:
        t, v = self._target, self._v
        return TaskTargets(
            scapula=float(t[0]), handle_position=t[1:4].copy(),
            handle_rotation=t[4:13].reshape(3, 3).copy(),
            sew_angle=float(t[13]) if sew_on else None, scapula_rate=float(v[0]),
            handle_linear_velocity=v[1:4].copy(), handle_angular_velocity=v[4:7].copy(),
            sew_rate=float(v[7]) if sew_on else 0.0)

    def _admit_numpy(self, q, qd, kin, tau, dt, meas, sew_on, names, xi_given, rate_given):
        """The admittance update in numpy (the reference of _wearer_kernels.admittance_update)."""
        blocks, rows, every_row = _stacking(names)
        J = kin.jacobian[0]
        force = np.full(8, np.nan)
        force[rows] = task_forces(J if every_row else J[rows], blocks, tau,
                                  self.solver.config.singular_value_cutoff,
                                  self.model.compiled)
        f = np.nan_to_num(force)  # inactive tasks: no force
        if self._mode != 0:
            f[0] = 0.0
        x, p = self._x, meas[1:4]
        if self.fixtures.paths:
            # damped with the handle task's rate (what the arm is commanded to do)
            f[1:4] += self.fixtures.guidance_force(p, self._v[1:4])
        # the admittance, implicit in the damping (stable for any dt)
        rhs = self._M * self._v + dt * f
        if self._springs:
            rhs -= dt * self._K * self._spring_error(sew_on)
        v = rhs / (self._M + dt * self.observer.factor * self._D)
        if not sew_on:
            v[7] = 0.0
        caps = self._caps.copy()
        if self.fixtures.zones:
            caps[1] = min(caps[1], self.fixtures.speed_cap(p))
        for k, rows_k in enumerate(TASK_ROWS.values()):
            n = math.sqrt(float(v[rows_k] @ v[rows_k]))
            if n > caps[k]:
                v[rows_k] *= caps[k] / n
        if self._mode == 1:
            x[0], v[0] = xi_given, rate_given
        elif self._mode == 2:
            x[0], v[0] = self._rest[0], 0.0
        x[0] = min(max(x[0], self._xi_range[0]), self._xi_range[1])
        blocked = False
        if self.fixtures.walls:
            # a first-order servo still travels qd tau after a zero command (servo_model.py)
            tau_s = self.solver.config.servo_time_constant
            coast = J[1:4] @ qd * tau_s if tau_s > 0.0 else None
            x[1:4], v[1:4], blocked = self.fixtures.constrain(p, x[1:4].copy(), v[1:4], coast)
        self._clamp_leads(meas)
        self._v[:] = v
        # this period's targets are where the virtual dynamics is now, with its new rate: a
        # target already advanced by v dt would lead by a period, and the solver's error term
        # would drive the task (1 + K dt) times too fast (as teleop/logic.py explains)
        self._target[:] = x
        # ... and the next period's, unless anti-windup re-anchors them
        x[1:4] += v[1:4] * dt
        x[4:13] = (so3.exp(v[4:7] * dt) @ x[4:13].reshape(3, 3)).reshape(9)
        if sew_on:
            x[13] = so3.wrap_angle(x[13] + v[7] * dt)
        if self._mode == 0:
            x[0] += v[0] * dt
        return self._targets(sew_on), force, blocked, names

    def _spring_error(self, sew_on: bool) -> np.ndarray:
        x, r = self._x, self._rest
        e = np.zeros(8)
        e[0] = x[0] - r[0]
        e[1:4] = x[1:4] - r[1:4]
        e[4:7] = so3.rotation_error(x[4:13].reshape(3, 3), r[4:13].reshape(3, 3))
        if sew_on and math.isfinite(r[13]):
            e[7] = so3.wrap_angle(x[13] - r[13])
        return e

    def _clamp_leads(self, meas: np.ndarray) -> None:
        """No target leads its measured value by more than the task's max_lead."""
        x, lead = self._x, self._leads
        d = x[0] - meas[0]
        if abs(d) > lead[0]:
            x[0] = meas[0] + math.copysign(lead[0], d)
        d3 = x[1:4] - meas[1:4]
        n = math.sqrt(float(d3 @ d3))
        if n > lead[1]:
            x[1:4] = meas[1:4] + d3 * (lead[1] / n)
        R, Rm = x[4:13].reshape(3, 3), meas[4:13].reshape(3, 3)
        e = so3.rotation_error(R, Rm)
        n = math.sqrt(float(e @ e))
        if n > lead[2]:
            x[4:13] = (so3.exp(e * (lead[2] / n)) @ Rm).reshape(9)
        if math.isfinite(x[13]) and math.isfinite(meas[13]):
            d = so3.wrap_angle(x[13] - meas[13])
            if abs(d) > lead[3]:
                x[13] = so3.wrap_angle(meas[13] + math.copysign(lead[3], d))

    def _anti_windup(self, q, kin: KinematicsBatch, res: TpikResult, names, blocked: bool,
                     dt: float) -> np.ndarray:
        """Re-anchor the tasks the solver held back (module docstring, step 5)."""
        if not self.config.anti_windup:
            return np.zeros(_NT, dtype=bool)
        if self._fast and len(names) == _NT and not self._numpy_step:
            # the stage's kernel left this step's measured values in the workspace
            _wearer_kernels.reanchor_held(
                kin.jacobian[0], res.joint_velocities, res.reconstructing, res.joint_limited,
                res.velocity_scale, blocked, _NT, self._meas, self._x, self._v, dt,
                self._mode, self._held)
            return self._held.copy()
        if res.velocity_scale < 1.0 or res.joint_limited.any():
            held = np.ones(_NT, dtype=bool)
        else:
            held = res.reconstructing.copy()
            held[1] |= blocked
        if len(names) < _NT:  # only the active tasks
            held &= np.isin(TASK_NAMES, names)
        if not held.any():
            return held
        meas = self._measure(q, kin)
        achieved = kin.jacobian[0] @ res.joint_velocities  # (8,) executed task rates
        x = self._x
        for name in names:
            i = _TASK_INDEX[name]
            if not held[i]:
                continue
            rows = TASK_ROWS[name]
            self._v[rows] = achieved[rows]
            if name == "scapula":
                if self._mode == 0:
                    x[0] = meas[0] + achieved[0] * dt
            elif name == "position":
                x[1:4] = meas[1:4] + achieved[1:4] * dt
            elif name == "rotation":
                x[4:13] = (so3.exp(achieved[4:7] * dt) @ meas[4:13].reshape(3, 3)).reshape(9)
            elif math.isfinite(meas[13]):
                x[13] = so3.wrap_angle(meas[13] + achieved[7] * dt)
        return held
