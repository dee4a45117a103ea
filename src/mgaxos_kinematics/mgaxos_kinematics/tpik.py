"""Task-priority inverse kinematics with task reconstruction (Sections V-VII of the paper).

One call of :meth:`TpikSolver.step` is one control period:

1. closed-loop task changes dx_i = xdot_d,i dt + K e_i(x_d, x(q)) dt (Section VII), with the
   rotation error log(R_d R^T) and the SEW error wrapped to (-pi, pi];
2. the recursion of eq. (9), dq_i = dq_{i-1} + pinv(J^_i)(dx_i - J_i dq_{i-1}),
   J^_i = J_i N_{i-1}, N_i = N_{i-1} - pinv(J^_i) J^_i, with an absolute singular-value
   cut-off (singular values below ``singular_value_cutoff`` are not inverted);
3. task reconstruction (eqs. 11-13): when m_i enters its transition region
   [m_bar_i, m_bar_i + width_i], the component of task i's change along the surface normal
   n_m = normalize(dm_i/dq . pinv(J^_i)) that would decrease m_i is removed, progressively
   (weight 0 at the top of the region, 1 at the bound); motion that increases m_i is never
   blocked. Two completions the paper leaves implicit ("the manipulability constraint becomes
   the highest priority task when it is active"): the decrease counted is that of the total
   dq so far, so task i spends its own freedom holding m_i against the motion of the tasks
   above it; and no task, higher or lower, may take another task's index below
   FLOOR_FRACTION (0.99) of its bound (to first order), while above that floor every task
   follows its own command;
4. safety: joints that would pass a hard stop (less the margin) are locked at the stop and the
   remaining tasks are re-solved without them; the joint velocity vector is scaled uniformly
   to respect the velocity limits (direction kept); anything non-finite gives zero velocity.

The SEW task (phi is undefined for a straight arm or w parallel to v, and its Jacobian grows
like 1/|p|) is faded out smoothly as the arm straightens, and comes back when it bends.

Units: radians, metres, seconds; all vectors in the base frame 0.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import _compiled, so3
from .manipulability import (
    Factorization,
    factor_with_indices,
    factorize,
    projected_indices,
    task_manipulabilities,
)
from .model import TASK_ROWS, ExoskeletonModel, KinematicsBatch, as_configuration
from .reconstruction import StackedTasks, backtrack
from .reconstruction import guard as _guard
from .servo_model import ServoLag, validate_servo_lag
from .tasks import TASK_DIMS, TASK_NAMES, InvalidTargets, TaskTargets

__all__ = ["DifferentialIkSolver", "InvalidTargets", "StackedTasks", "TaskTargets",
           "TpikConfig", "TpikResult", "TpikSolver", "reconstruction_weight"]

_N = 8
_ALL_ROWS = list(range(8))
_TASK_INDEX = {name: i for i, name in enumerate(TASK_NAMES)}
_ALL_TASKS = list(range(len(TASK_NAMES)))


@functools.lru_cache(maxsize=64)
def _stacking(names: tuple[str, ...]) -> tuple[list[slice], list[int], bool]:
    """Rows of each active task in the stack, the stacked rows of the 8x8 Jacobian, and
    whether they are all of them in order (then the Jacobian is used as it is)."""
    blocks, rows, start = [], [], 0
    for name in names:
        n = TASK_DIMS[name]
        blocks.append(slice(start, start + n))
        rows.extend(range(TASK_ROWS[name].start, TASK_ROWS[name].stop))
        start += n
    return blocks, rows, rows == _ALL_ROWS


def reconstruction_weight(m: float, bound: float, width: float) -> float:
    """Smooth weight of eq. (13)'s projection: 0 above bound + width, 1 at or below bound."""
    if m <= bound:
        return 1.0
    if width <= 0.0:
        return 0.0
    return 1.0 - _fade(m, bound, bound + width)


#: No task's motion may take another task's index below this fraction of its bound (to first
#: order): the hard floor that makes every active manipulability constraint the highest
#: priority, as the paper describes, while leaving tasks free above it.
FLOOR_FRACTION = 0.99

#: Weight from which a task fading in (the SEW task as phi becomes defined) has its bound
#: enforced, while the weight is not falling (below it the index is that of an ill-defined
#: parametrization, and guarding it would hold the tasks above back for nothing).
FADE_IN_ENFORCED = 0.5


#: Fraction of an index's distance to its floor that one step may use up (a discrete-time
#: barrier): the floors are first-order predictions, so the step onto a floor must land
#: short of it for the second-order error not to carry the index past it.
FLOOR_APPROACH = 0.9


def _floor_slack(distance: float) -> float:
    """What one step may take off an index ``distance`` above its floor (all of a deficit)."""
    return FLOOR_APPROACH * distance if distance > 0.0 else distance


def _fade(x: float, low: float, high: float) -> float:
    """Smoothstep from 0 at ``low`` to 1 at ``high``."""
    if x <= low:
        return 0.0
    if x >= high:
        return 1.0
    s = (x - low) / (high - low)
    return s * s * (3.0 - 2.0 * s)


def _per_task(values, name: str) -> tuple[float, ...]:
    if isinstance(values, dict):
        unknown = set(values) - set(TASK_NAMES)
        if unknown:
            raise ValueError(f"{name}: unknown tasks {sorted(unknown)}")
        values = [values.get(t, 0.0) for t in TASK_NAMES]
    out = tuple(float(v) for v in values)
    if len(out) != len(TASK_NAMES) or not all(math.isfinite(v) and v >= 0.0 for v in out):
        raise ValueError(f"{name} must be {len(TASK_NAMES)} finite values >= 0, got {values}")
    return out


@dataclass(frozen=True)
class TpikConfig:
    """Solver settings. The defaults are the paper's (Section VII).

    Attributes:
        dt: control period [s] (paper: 100 Hz).
        gain: task error feedback gain K [1/s] (paper: 10).
        priority: task names, highest priority first. Tasks left out are disabled; the paper
            allows swapping "position" and "rotation".
        manipulability_bounds: m_bar_i per task (TASK_NAMES order, or a dict by name).
        transition_bounds: width of the transition region above each bound.
        reconstruction: enable task reconstruction.
        manipulability_source: "projected" (m_i of J^_i = J_i N_{i-1}, the default) or
            "task" (m_i of J_i alone).
        singular_value_cutoff: absolute cut-off for the pseudo-inverses [units of J].
        sew_fade: (low, high) of the SEW conditioning min(|p|/|e|, |l|): task 4 is off below
            low, fully on above high, smoothly in between.
        bound_recovery_gain: rate [1/s] at which an index that discretization left below its
            bound is driven back to it (the same role as ``gain`` for the task errors).
        anticipation: look-ahead [s] for servo lag and delays that are NOT modelled below:
            an index falling at the rate of the last commanded motion is guarded as if it
            had fallen for this long already.
        servo_time_constant: time constant tau [s] of the joint velocity servo the commands
            go to, in [0, 1] (0: it follows at once), from its datasheet or identified
            (servo_model.py). The guard then protects the index the arm would come to rest
            at, m_i + dm_i/dq . (the motion the servo still carries), instead of m_i.
        servo_max_acceleration: the servo's acceleration limit [rad/s^2]: None (unlimited),
            one value or 8 (joint order), each finite and > 0.
        joint_limits: enforce joint position limits (the model's JointLimits).
        velocity_limits: scale joint velocities to the model's limits.
    """

    dt: float = 0.01
    gain: float = 10.0
    priority: tuple[str, ...] = TASK_NAMES
    manipulability_bounds: tuple[float, ...] = (0.02, 0.02, 0.02, 0.02)
    transition_bounds: tuple[float, ...] = (0.02, 0.02, 0.02, 0.02)
    reconstruction: bool = True
    manipulability_source: str = "projected"
    singular_value_cutoff: float = 1e-6
    sew_fade: tuple[float, float] = (0.03, 0.06)
    bound_recovery_gain: float = 30.0
    anticipation: float = 0.03
    servo_time_constant: float = 0.0
    servo_max_acceleration: float | tuple[float, ...] | None = None
    joint_limits: bool = True
    velocity_limits: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"dt must be finite and > 0 s, got {self.dt}")
        if not (math.isfinite(self.gain) and self.gain >= 0.0):
            raise ValueError(f"gain must be finite and >= 0, got {self.gain}")
        if not (math.isfinite(self.bound_recovery_gain) and self.bound_recovery_gain >= 0.0):
            raise ValueError("bound_recovery_gain must be finite and >= 0")
        if not (math.isfinite(self.anticipation) and 0.0 <= self.anticipation <= 1.0):
            raise ValueError("anticipation must be in [0, 1] s")
        tau, acc = validate_servo_lag(self.servo_time_constant, self.servo_max_acceleration)
        object.__setattr__(self, "servo_time_constant", tau)
        object.__setattr__(self, "servo_max_acceleration", acc)
        prio = tuple(self.priority)
        if len(set(prio)) != len(prio) or not set(prio) <= set(TASK_NAMES):
            raise ValueError(f"priority must be distinct names from {TASK_NAMES}, got {prio}")
        object.__setattr__(self, "priority", prio)
        object.__setattr__(
            self, "manipulability_bounds",
            _per_task(self.manipulability_bounds, "manipulability_bounds"),
        )
        object.__setattr__(
            self, "transition_bounds", _per_task(self.transition_bounds, "transition_bounds")
        )
        if self.manipulability_source not in ("projected", "task"):
            raise ValueError("manipulability_source must be 'projected' or 'task'")
        if not (math.isfinite(self.singular_value_cutoff) and self.singular_value_cutoff > 0):
            raise ValueError("singular_value_cutoff must be finite and > 0")
        lo, hi = (float(v) for v in self.sew_fade)
        if not (0.0 <= lo < hi <= 1.0):
            raise ValueError(f"sew_fade must satisfy 0 <= low < high <= 1, got {self.sew_fade}")
        object.__setattr__(self, "sew_fade", (lo, hi))


@dataclass
class TpikResult:
    """Outcome of one solver step. Per-task arrays are in TASK_NAMES order (Table II).

    Attributes:
        joint_velocities: (8,) commanded joint rates [rad/s]; zeros when ``ok`` is False.
        manipulability: (4,) m_i (NaN for an inactive task).
        manipulability_gradient: (4, 8) dm_i/dq (zeros where not computed).
        reconstructing: (4,) task i's change was reconstructed to protect its own bound.
        task_errors: per task, the error vector x_d - x(q) (rotation: log(R_d R^T)).
        task_error_norms: (4,) norms of those errors [rad or m], NaN if inactive.
        task_weights: (4,) activation of each task (0 inactive, SEW fade in (0, 1)).
        velocity_scale: uniform factor applied to respect velocity limits (1 = none).
        joint_limited: (8,) joints locked at a hard stop (less the margin) this step.
        ok: False if the inputs were rejected; then ``error`` says why.
        solve_time: wall time of the step [s].
    """

    joint_velocities: np.ndarray
    manipulability: np.ndarray
    manipulability_gradient: np.ndarray
    reconstructing: np.ndarray
    task_errors: dict[str, np.ndarray]
    task_error_norms: np.ndarray
    task_weights: np.ndarray
    velocity_scale: float = 1.0
    joint_limited: np.ndarray = field(default_factory=lambda: np.zeros(_N, dtype=bool))
    ok: bool = True
    error: str | None = None
    sew_defined: bool = True
    solve_time: float = 0.0

    @property
    def velocity_saturated(self) -> bool:
        return self.velocity_scale < 1.0

    @classmethod
    def refusal(cls, error: str) -> TpikResult:
        """Zero joint velocity with the reason (bad input never reaches a joint)."""
        nan4 = np.full(len(TASK_NAMES), np.nan)
        return cls(
            joint_velocities=np.zeros(_N),
            manipulability=nan4.copy(),
            manipulability_gradient=np.zeros((len(TASK_NAMES), _N)),
            reconstructing=np.zeros(len(TASK_NAMES), dtype=bool),
            task_errors={},
            task_error_norms=nan4.copy(),
            task_weights=np.zeros(len(TASK_NAMES)),
            ok=False,
            error=error,
        )


@dataclass
class _Task:
    """One active task inside a step."""

    name: str
    index: int  # position in TASK_NAMES
    rows: slice  # rows in the full 8x8 Jacobian
    dx: np.ndarray  # commanded change this period
    weight: float
    bound: float
    width: float


class DifferentialIkSolver:
    """Shared frame of the TPIK solver and the DLS baseline: inputs, errors, limits, output."""

    def __init__(self, model: ExoskeletonModel, config: TpikConfig | None = None) -> None:
        self.model = model
        self.config = config if config is not None else TpikConfig()
        self._last_qd: np.ndarray | None = None  # last commanded joint velocity [rad/s]
        self._set_servo()

    def _set_servo(self) -> None:
        cfg = self.config
        self._servo = ServoLag(cfg.servo_time_constant, cfg.servo_max_acceleration)
        # The servo's predicted velocity at the next step [rad/s] (at rest at the start).
        self._servo_v = np.zeros(_N)
        self._carried: np.ndarray | None = None  # what the servo carries, this step [rad]
        self._rest: tuple | None = None  # (task indices, rest indices) of this step
        self._memory: tuple | None = None  # (task indices, predicted next rest indices)
        self._weights: np.ndarray | None = None  # the task weights of the last step

    def reconfigure(self, **changes) -> None:
        """Replace settings atomically: either all ``changes`` apply or none (ValueError)."""
        servo = (self.config.servo_time_constant, self.config.servo_max_acceleration)
        self.config = replace(self.config, **changes)
        self._memory = None
        if (self.config.servo_time_constant, self.config.servo_max_acceleration) != servo:
            v = self._servo_v
            self._set_servo()
            self._servo_v = v

    @property
    def predicted_servo_velocity(self) -> np.ndarray:
        """The servo's joint velocities [rad/s] at the next step as this solver predicts them
        from the commands sent (zeros for an ideal servo, TpikConfig.servo_time_constant 0
        and no acceleration limit)."""
        return self._servo_v.copy()

    def note_command(self, joint_velocities, dt: float | None = None) -> None:
        """Tell the solver that ``joint_velocities`` [rad/s] went to the servo for ``dt`` [s]
        (default config.dt) instead of its last result (a hold that sent zero, a stop): its
        model of the servo's lag and its anticipation then start from what was sent."""
        qd = np.asarray(joint_velocities, dtype=float)
        if qd.shape != (_N,) or not np.isfinite(qd).all():
            raise ValueError(f"joint_velocities must be {_N} finite numbers [rad/s]")
        dt = self.config.dt if dt is None else float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and > 0 s, got {dt}")
        self._last_qd = qd.copy() if qd.any() else None
        self._memory = None
        if self._servo.lags:
            self._servo_v = self._servo.next_velocity(self._servo_v, qd, dt)

    # -- the step ------------------------------------------------------------------------
    def step(self, q, targets: TaskTargets, dt: float | None = None,
             kin: KinematicsBatch | None = None) -> TpikResult:
        """Joint velocities that move the tasks toward ``targets`` over one period (``kin``:
        model.evaluate(q[None]) of this very q, when the caller has it already).

        Never raises for bad input: a rejected input gives zero velocities, ``ok=False`` and
        the reason in ``error``.
        """
        t0 = time.perf_counter()
        cfg = self.config
        try:
            q = as_configuration(q)
            targets = targets.validated()
            dt = cfg.dt if dt is None else float(dt)
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"dt must be finite and > 0 s, got {dt}")
        except (ValueError, TypeError, AttributeError) as exc:
            res = TpikResult.refusal(str(exc))
            self._last_qd = self._memory = self._weights = None
            self._servo_sent(res.joint_velocities, cfg.dt)
            res.solve_time = time.perf_counter() - t0
            return res

        kin = self.model.evaluate(q[None]) if kin is None else kin
        servo = self._servo
        self._carried = servo.carried(self._servo_v) if servo.lags else None
        res = self._solve(q, kin, targets, dt)
        self._last_qd = res.joint_velocities if res.ok else None
        if not all(map(math.isfinite, res.joint_velocities.tolist())):
            res = TpikResult.refusal("non-finite joint velocity computed; holding")
        if not res.ok:
            self._last_qd = self._memory = self._weights = None
        self._servo_sent(res.joint_velocities, dt)
        res.solve_time = time.perf_counter() - t0
        return res

    def _servo_sent(self, qd: np.ndarray, dt: float) -> None:
        """Advance the model of the servo by one period with the command ``qd`` [rad/s]."""
        if self._servo.lags:
            self._servo_v = self._servo.next_velocity(self._servo_v, qd, dt)

    def _tasks(self, q, kin: KinematicsBatch, targets: TaskTargets, dt: float):
        """Active tasks in priority order with their closed-loop changes, and the errors."""
        cfg = self.config
        K = cfg.gain
        errors: dict[str, np.ndarray] = {}
        tasks: list[_Task] = []
        weights = [0.0] * len(TASK_NAMES)
        phi = float(kin.sew_angle[0])
        sew_defined = math.isfinite(phi)
        for name in cfg.priority:
            weight = 1.0
            if name == "scapula" and targets.scapula is not None:
                e = targets.scapula - float(q[0])
                err = np.array([e])
                dx = np.array([(targets.scapula_rate + K * e) * dt])
            elif name == "position" and targets.handle_position is not None:
                err = targets.handle_position - kin.handle_position[0]
                dx = (targets.handle_linear_velocity + K * err) * dt
            elif name == "rotation" and targets.handle_rotation is not None:
                err = so3.rotation_error(targets.handle_rotation, kin.handle_rotation[0])
                dx = (targets.handle_angular_velocity + K * err) * dt
            elif name == "sew" and targets.sew_angle is not None:
                if not sew_defined:
                    continue
                e = so3.wrap_angle(targets.sew_angle - phi)
                err = np.array([e])
                cond = min(float(kin.arm_bend[0]), float(kin.reference_clearance[0]))
                weight = _fade(cond, *cfg.sew_fade)
                if weight <= 0.0:
                    errors[name] = err
                    continue
                dx = np.array([(targets.sew_rate + K * e) * dt])
            else:
                continue
            i = _TASK_INDEX[name]
            errors[name] = err
            weights[i] = weight
            tasks.append(_Task(name, i, TASK_ROWS[name], dx, weight,
                               cfg.manipulability_bounds[i], cfg.transition_bounds[i]))
        return tasks, errors, np.array(weights), sew_defined

    def _solve(self, q, kin, targets, dt) -> TpikResult:
        J = kin.jacobian[0]
        tasks, errors, weights, sew_defined = self._tasks(q, kin, targets, dt)
        scale = 1.0
        if not tasks:
            self._memory = None
            m = np.full(len(TASK_NAMES), np.nan)
            grad = np.zeros((len(TASK_NAMES), _N))
            recon = np.zeros(len(TASK_NAMES), dtype=bool)
            locked = np.zeros(_N, dtype=bool)
            dq = np.zeros(_N)
        else:
            problem = self._problem(J, kin, tasks, dt)
            dq, rec, locked, scale = self._limited(q, problem, dt)
            alpha = self._verified(q, problem, dq, dt)
            if alpha < 1.0:
                dq, scale = dq * alpha, scale * alpha
            self._remember(problem, dq)
            order = [task.index for task in tasks]
            if order == _ALL_TASKS:  # every task, in TASK_NAMES order: the arrays as they come
                m, grad, recon = problem.manipulability, problem.gradients, rec
            else:
                m = np.full(len(TASK_NAMES), np.nan)
                grad = np.zeros((len(TASK_NAMES), _N))
                recon = np.zeros(len(TASK_NAMES), dtype=bool)
                m[order] = problem.manipulability
                grad[order] = problem.gradients
                recon[order] = rec
        self._weights = weights
        qd = dq / dt
        norms = [math.nan] * len(TASK_NAMES)
        for name, err in errors.items():
            norms[_TASK_INDEX[name]] = math.sqrt(float(err @ err))
        norms = np.array(norms)
        return TpikResult(
            joint_velocities=qd,
            manipulability=m,
            manipulability_gradient=grad,
            reconstructing=recon,
            task_errors=errors,
            task_error_norms=norms,
            task_weights=weights,
            velocity_scale=scale,
            joint_limited=locked,
            sew_defined=sew_defined,
        )

    def _limited(self, q, problem: StackedTasks, dt: float):
        """The joint change within the joint and velocity limits: (dq, reconstructing,
        locked joints, the factor the velocity limits scaled it by)."""
        cfg = self.config
        dq, rec = self._resolve(problem, problem.jacobian, problem.factorization)
        locked = np.zeros(_N, dtype=bool)
        if cfg.joint_limits:
            dq, locked = self._respect_joint_limits(q, problem, dq)
        if not cfg.velocity_limits:
            return dq, rec, locked, 1.0
        step_max = self.model.limits.max_velocity * dt
        peak = float((np.abs(dq) / step_max).max())
        if peak <= 1.0:
            return dq, rec, locked, 1.0
        return dq / peak, rec, locked, 1.0 / peak

    def _problem(self, J, kin, tasks, dt: float) -> StackedTasks:
        """Stack the active rows, and compute every m_i, dm_i/dq and reconstruction weight."""
        cfg = self.config
        blocks, rows, every_row = _stacking(tuple([t.name for t in tasks]))
        Ja = J if every_row else J[rows]
        bounded = cfg.reconstruction and any(t.bound > 0.0 for t in tasks)
        # The bound of a task that is fading out (the SEW task as phi becomes undefined) is not
        # enforced: its index loses meaning with the parametrization, and it is on its way out.
        # A task fading in is enforced from half its weight on: enforced only once fully on,
        # its index could already be on its way through the bound, carried by a lagging servo
        # (campaign trajectory 3025, seed 0: 0.79 of it at rest when the weight reached 1).
        before = self._weights
        enforced = [bounded and t.bound > 0.0 and (t.weight >= 1.0 or (
            before is not None and t.weight >= max(FADE_IN_ENFORCED, before[t.index])))
            for t in tasks]
        dJ = None
        if bounded:
            dJ = self.model.jacobian_derivative(kin)
            dJ = dJ if every_row else np.ascontiguousarray(dJ[:, rows])
        if cfg.manipulability_source == "projected":
            fac, m, grads = factor_with_indices(Ja, dJ, blocks, cfg.singular_value_cutoff,
                                                self.model.compiled)
        else:
            fac = factorize(Ja, blocks, cfg.singular_value_cutoff, self.model.compiled)
            m, grads = task_manipulabilities(Ja, dJ, blocks)
        # The rest index: with a lagging servo, the index the arm comes to rest at if commanded
        # zero now, rest = m + dm/dq . carried. It changes by exactly dm/dq . dq per step
        # (servo_model.py), so guarding it instead of m (m_rest: the lower of the two) keeps
        # the index above its floor when the servo coasts on (every joint locked, say).
        rest = m_rest = m
        if self._carried is not None:
            rest = m + grads @ self._carried
            m_rest = np.minimum(rest, m)
        # Drift: by how much the rest index fell below its first-order prediction over the
        # last step (curvature along the motion, the servo off its command): the same drift
        # is expected again this step, and guarded against. Only with a modelled lagging
        # servo: on a real host the measured joint states jitter around the prediction, and
        # min(0, jitter) is a bias that held m2 at 1.03 of its bound in the browser test.
        drift = self._drift(tasks, rest) if bounded and self._servo.lags else None
        m_next = m_rest if drift is None else m_rest + drift
        # Anticipation of unmodelled lag: an index falling at the rate of the last commanded
        # motion is guarded as if it were already where it will be after `anticipation` s.
        m_eff = m_next
        if cfg.anticipation > 0.0 and self._last_qd is not None:
            m_eff = m_next + np.minimum(grads @ self._last_qd, 0.0) * cfg.anticipation
        lam = [
            reconstruction_weight(float(m_eff[k]), t.bound, t.width) if enforced[k] else 0.0
            for k, t in enumerate(tasks)
        ]
        slack = [
            _floor_slack(float(m_eff[k]) - FLOOR_FRACTION * t.bound) if enforced[k] else None
            for k, t in enumerate(tasks)
        ]
        # Closed loop on the bound, like the task errors: an index that discretization left
        # below its bound is driven back at the rate bound_recovery_gain.
        kdt = cfg.bound_recovery_gain * dt
        recovery = [
            kdt * max(0.0, t.bound - float(m_rest[k])) - (0.0 if drift is None else drift[k])
            if lam[k] > 0.0 else 0.0
            for k, t in enumerate(tasks)
        ]
        self._rest = (tuple(t.index for t in tasks), rest) if bounded else None
        return StackedTasks(tasks, Ja, blocks, fac, m, grads, lam, slack, recovery,
                            cfg.singular_value_cutoff)

    def _verified(self, q, problem: StackedTasks, dq: np.ndarray, dt: float) -> float:
        """The fraction of dq to command (reconstruction.backtrack): 1 unless a true index
        whose guard is at work (lam > 0) falls below FLOOR_FRACTION of its bound where the step
        leads: the next configuration and (lagging servo) where the arm then comes to rest."""
        floors = [(k, FLOOR_FRACTION * problem.tasks[k].bound)
                  for k, lam in enumerate(problem.lam) if lam > 0.0]
        if not floors:
            return 1.0
        servo = self._servo

        def margin(alpha: float) -> float:
            if servo.lags:
                v_next, moved = servo.response(self._servo_v, alpha * dq / dt, dt)
                points = (q + moved, q + moved + servo.carried(v_next))
            else:
                points = (q + alpha * dq,)
            worst = math.inf  # plain floats: this runs on most steps at a bound
            for p in points:
                m = self._indices_at(p, problem).tolist()
                for k, floor in floors:
                    d = m[k] - floor
                    if d != d:  # an index that cannot be evaluated there: no information
                        return math.nan
                    worst = min(worst, d)
            return worst

        return backtrack(margin)

    def _indices_at(self, q: np.ndarray, problem: StackedTasks) -> np.ndarray:
        """The indices m_i of the tasks of ``problem`` at the configuration ``q`` [rad]."""
        blocks, rows, every_row = _stacking(tuple([t.name for t in problem.tasks]))
        J = self.model.augmented_jacobian(q)
        Ja = J if every_row else J[rows]
        if self.config.manipulability_source == "projected":
            return projected_indices(Ja, blocks, problem.cutoff, self.model.compiled)
        return task_manipulabilities(Ja, None, blocks)[0]

    def _drift(self, tasks, rest: np.ndarray) -> np.ndarray | None:
        """min(0, rest index now - (rest index a step ago + its predicted change)) per task,
        when the same tasks ran the step before (see _remember); None otherwise."""
        memory = self._memory
        if memory is None or memory[0] != tuple(t.index for t in tasks):
            return None
        return np.minimum(rest - memory[1], 0.0)

    def _remember(self, problem: StackedTasks, dq: np.ndarray) -> None:
        """Keep this step's rest indices plus the change its joint change dq predicts."""
        rest = self._rest
        self._memory = None if rest is None else (rest[0], rest[1] + problem.gradients @ dq)

    # -- joint limits --------------------------------------------------------------------
    def _respect_joint_limits(self, q, problem: StackedTasks, dq):
        """Lock joints that would pass a hard stop (less the margin) and re-solve the rest.

        A locked joint stops where it is (it may come to rest up to one step of travel short
        of the margin): moving it up to the stop would be motion no reconstruction guard sees.
        With a lagging servo, the motion it still carries toward a stop counts as travel.
        """
        lim = self.model.limits
        if (self._carried is None and self.model.compiled
                and not _compiled.passes_a_stop(q, dq, lim.safe_lower, lim.safe_upper)):
            return dq, np.zeros(_N, dtype=bool)  # the check below, in one call
        up, down = lim.safe_upper - q, lim.safe_lower - q
        if self._carried is not None:
            up = up - np.maximum(self._carried, 0.0)
            down = down - np.minimum(self._carried, 0.0)
        room_up = np.maximum(up, 0.0)  # how far each joint may still move
        room_down = np.minimum(down, 0.0)
        locked = np.zeros(_N, dtype=bool)
        if not ((dq > room_up) | (dq < room_down)).any():
            return dq, locked
        Ja = problem.jacobian
        for _ in range(_N):
            over = ~locked & ((dq > room_up) | (dq < room_down))
            if not over.any():
                break
            locked |= over
            Jl = Ja.copy()
            Jl[:, locked] = 0.0
            fac = factorize(Jl, problem.blocks, problem.cutoff, self.model.compiled)
            dq, _ = self._resolve(problem, Jl, fac)
            dq[locked] = 0.0
        # Last line of defence whatever the re-solve did.
        return np.clip(dq, room_down, room_up), locked

    def _resolve(self, problem: StackedTasks, J, fac: Factorization):
        """Joint change for the stacked tasks, the rows of J (columns of locked joints zero)."""
        raise NotImplementedError


class TpikSolver(DifferentialIkSolver):
    """The recursive task-priority solver of eq. (9) with task reconstruction.

    Two equivalent evaluations of eq. (9): when every projected Jacobian has full row rank
    above the cut-off, the recursion is evaluated from the Cholesky factor L of the stacked
    Gram matrix (J^T = Q L^T, J^_i = L_ii Q_i^T, pinv(J^_i) = Q_i L_ii^-1, N_i = N_{i-1} -
    Q_i Q_i^T), which is several times cheaper; otherwise, literally with SVD pseudo-inverses
    and the absolute cut-off. tests/test_tpik.py checks that both give the same dq.
    """

    def _resolve(self, problem: StackedTasks, J, fac: Factorization):
        if not fac.full_rank:
            return self._resolve_recursive(problem, J)
        if self.model.compiled:
            return self._resolve_compiled(problem, fac)
        return self._resolve_factored(problem, fac)

    @staticmethod
    def _resolve_compiled(problem: StackedTasks, fac: Factorization):
        """_resolve_factored in one compiled kernel (the numpy method is its reference)."""
        dq = np.empty(fac.Q.shape[0])
        rec = np.empty(len(problem.tasks), dtype=np.bool_)
        values, grads = problem.kernel_inputs()
        _compiled.resolve_factored(fac.L, fac.Linv, fac.Q, values, grads, dq, rec)
        return dq, rec

    def _resolve_factored(self, problem: StackedTasks, fac: Factorization):
        """Eq. (9) from the factorization: y_i = L_ii^-1 (dx_i - sum_{s<i} L_is y_s)."""
        L, Linv, Q = fac.L, fac.Linv, fac.Q
        guarded = any(problem.lam) or any(x is not None for x in problem.slack)
        GQ = problem.gradients @ Q if guarded else None  # dm_i/dq . Q, all tasks at once
        z = np.zeros(L.shape[0])  # weighted task-space solution, dq = Q z (Q^T Q = I)
        rec = np.zeros(len(problem.tasks), dtype=bool)
        for k, (task, b) in enumerate(zip(problem.tasks, problem.blocks, strict=True)):
            dx = task.dx
            r = dx - L[b, : b.start] @ z[: b.start]
            Lkk_inv = Linv[b, b]
            if GQ is not None:
                cons = problem.constraints(
                    k, GQ[:, b] @ Lkk_inv, GQ[:, : b.start] @ z[: b.start]
                )
                r, rec[k] = _guard(r, task.weight, cons, k)
            z[b] = task.weight * (Lkk_inv @ r)
        return Q @ z, rec

    def _resolve_recursive(self, problem: StackedTasks, J):
        """Eq. (9) literally, with SVD pseudo-inverses and the absolute cut-off."""
        cutoff = problem.cutoff
        grads = problem.gradients
        dq = np.zeros(_N)
        N = np.eye(_N)
        rec = np.zeros(len(problem.tasks), dtype=bool)
        for k, (task, b) in enumerate(zip(problem.tasks, problem.blocks, strict=True)):
            dx = task.dx
            Ji = J[b]
            Jh = Ji @ N
            U, S, Vt = np.linalg.svd(Jh, full_matrices=False)
            keep = S > cutoff
            if not keep.any():
                continue
            basis = Vt[keep]
            pinv = basis.T @ (U[:, keep] / S[keep]).T
            r = dx - Ji @ dq
            cons = problem.constraints(k, grads @ pinv, grads @ dq)
            r, rec[k] = _guard(r, task.weight, cons, k)
            dq = dq + task.weight * (pinv @ r)
            N = N - basis.T @ basis
        return dq, rec
