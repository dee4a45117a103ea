"""Admittance through the four tasks: the wearer's force on each task, and the task's motion.

**Task forces.** The three sensor wrenches give the generalized joint force tau (8,) [N m]
(:mod:`.sensors`). The four tasks' coordinates x = (xi, p_h, R_h, phi) are, where the stacked
Jacobian J (8 x 8, rows in priority order) has full rank, coordinates of the arm's
configuration; the generalized force on them is the force f that does the same virtual work
as tau for every motion:

    f . xdot = tau . qdot   for all qdot (xdot = J qdot)   =>   tau = J^T f.          (A1)

In particular, for a motion that changes task i alone (the others held), f_i . xdot_i =
tau . qdot. It is computed from the projected Jacobians J^_i = J_i N_{i-1} of the hierarchy,
as the dual of the TPIK recursion (eq. 9), bottom-up instead of top-down:

    f_n = pinv(J^_n)^T tau,     f_i = pinv(J^_i)^T (tau - sum_{j > i} J_j^T f_j),      (A2)

since pinv(J^_i)^T J_j^T = 0 for j < i (pinv(J^_i) lies in the null space of the rows above)
and = I for j = i: each task takes what is left of the wearer's effort once the tasks below
it have taken theirs. With the factorization J^T = Q L^T of the solver (manipulability.py;
J^_i = L_ii Q_i^T, pinv(J^_i) = Q_i L_ii^-1) (A2) is the back-substitution f = L^-T Q^T tau.
With fewer than 8 active rows, (A2) gives the least-squares f (tau = J^T f + tau_0, tau_0
orthogonal to every row: effort no task can feel, which the solver's motion never meets).
What follows (tests/test_admittance.py):

* a wrench (F, M) at the handle gives exactly f_position = F and f_rotation = M, and nothing
  to the scapula or the SEW angle: the swivel is moved only by forces that swing the elbow
  about the shoulder-wrist axis (the cuffs), the scapula by shoulder elevation effort (what
  the cuffs do when the shoulder rises with the handle held); the handle tasks also receive
  what the cuffs do along them (the whole arm's force);
* the wearer's power is sum_i f_i . xdot_i exactly: if each task's virtual dynamics below is
  passive and the arm follows its targets, the wearer meets a passive arm. (The top-down
  dual pinv(J^_i)^T tau, which a task-priority reading suggests first, splits tau as well, but
  its power sum_i f_i . (xdot_i - J_i qdot_(i-1)) does not close on the admittance's, and a
  handle torque then pushes the handle's position.)

**Admittance.** Each task's force drives a virtual mass-damper-spring in its coordinates,

    M_i dv_i/dt + c D_i v_i + K_i (x_d,i - x_rest,i) = f_i,

integrated implicitly in the damping (v+ = (M v + dt (f - K e)) / (M + dt c D): stable for any
dt), with c >= 1 the passivity controller's factor (:class:`PassivityObserver`); v_i is the
task's target rate and its integral x_d,i the target the TPIK tracks. Units: the position task
in N, m/s, kg, N s/m, N/m; the rotation task in N m, rad/s, kg m^2, N m s/rad, N m/rad (base
frame, angular velocity); the scapula and SEW tasks likewise in N m and rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from .manipulability import factorize
from .tasks import TASK_NAMES

__all__ = [
    "AdmittanceConfig",
    "PassivityObserver",
    "TaskAdmittance",
    "task_forces",
]


@dataclass(frozen=True)
class TaskAdmittance:
    """Virtual dynamics of one task (units per task: see the module docstring).

    Attributes:
        mass: virtual mass or inertia, > 0.
        damping: virtual damping, >= 0.
        stiffness: spring to the rest target, >= 0 (0: none, the arm stays where it is left).
        max_speed: cap of |v| [m/s or rad/s], > 0 (wearer-mode speed limit of the task).
        max_lead: the target may lead the measured task value by at most this [m or rad].
    """

    mass: float
    damping: float
    stiffness: float = 0.0
    max_speed: float = 1.0
    max_lead: float = 0.02

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            try:
                v = float(v)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{f.name} must be a number, got {v!r}") from exc
            low_ok = v > 0.0 if f.name in ("mass", "max_speed", "max_lead") else v >= 0.0
            if not (math.isfinite(v) and low_ok):
                rel = "> 0" if f.name in ("mass", "max_speed", "max_lead") else ">= 0"
                raise ValueError(f"{f.name} must be finite and {rel}, got {v}")
            object.__setattr__(self, f.name, v)


def _default(name: str) -> TaskAdmittance:
    return DEFAULT_ADMITTANCE[name]


#: Defaults (assumptions, to be tuned per wearer): a handle that 20 N moves at 0.5 m/s with a
#: 0.1 s time constant; a wrist as free in rotation; an elbow swivel and a scapula that respond
#: to a few N m. Speed caps below the solver's joint velocity limit (1 rad/s).
DEFAULT_ADMITTANCE: dict[str, TaskAdmittance] = {
    "scapula": TaskAdmittance(mass=0.05, damping=2.0, max_speed=0.5, max_lead=0.05),
    "position": TaskAdmittance(mass=2.0, damping=40.0, max_speed=0.5, max_lead=0.02),
    "rotation": TaskAdmittance(mass=0.01, damping=0.3, max_speed=1.5, max_lead=0.1),
    "sew": TaskAdmittance(mass=0.05, damping=1.5, max_speed=1.0, max_lead=0.1),
}

SCAPULA_MODES = ("admittance", "rhythm", "hold")


@dataclass(frozen=True)
class AdmittanceConfig:
    """Wearer-mode settings of the four tasks.

    Attributes:
        tasks: TaskAdmittance per task name (TASK_NAMES).
        scapula_mode: "admittance" (the scapula follows the wearer's shoulder elevation
            effort, f_1 = tau_1), "rhythm" (it follows the scapulohumeral rhythm of the
            upper-arm elevation: the controller needs a rule) or "hold" (held at its rest).
        anti_windup: re-anchor a task held back by a manipulability bound, a joint limit, the
            velocity limit or a fixture (never off on a person; for comparison runs).
        passivity: run the passivity controller (never off on a person).
        passivity_max_factor: largest damping factor the passivity controller may apply.
        passivity_rise: time constant [s] of the factor's growth while a port is short of
            energy (it multiplies by e every ``passivity_rise``).
        passivity_recovery: time constant [s] of the factor's return to its floor once no
            port is short.
        passivity_memory: time constant [s] of the floor's return to 1.
        energy_window: the observer's energy leaks with this time constant [s]: a window
            over the recent past (sensor noise integrates to a random walk that a plain sum
            lets grow without bound, across any margin, while the arm moves).
        passivity_margin: a port counts as short of energy below this [J], in [-1, capacity):
            a small negative margin is the tolerance of sensor noise (the observed energy of
            a noisy reading random-walks around its true value; at E = 0, at the start or at
            rest, every negative sample would otherwise count as a loss).
        energy_capacity: the observer forgets energy banked beyond this per port [J], so that
            a long passive past cannot pay for a later active phase; above the kinetic energy
            the virtual masses store at their speed caps (0.3 J by default), which they give
            back, passively, when the wearer brakes them.
    """

    tasks: dict[str, TaskAdmittance] = field(
        default_factory=lambda: dict(DEFAULT_ADMITTANCE))
    scapula_mode: str = "admittance"
    anti_windup: bool = True
    passivity: bool = True
    passivity_max_factor: float = 50.0
    passivity_rise: float = 0.015
    passivity_recovery: float = 5.0
    passivity_memory: float = 60.0
    passivity_margin: float = -0.01
    energy_capacity: float = 0.5
    energy_window: float = 1.0

    def __post_init__(self) -> None:
        tasks = dict(self.tasks)
        unknown = set(tasks) - set(TASK_NAMES)
        if unknown:
            raise ValueError(f"tasks: unknown tasks {sorted(unknown)}")
        for name in TASK_NAMES:
            t = tasks.get(name, DEFAULT_ADMITTANCE[name])
            if isinstance(t, dict):
                try:
                    t = TaskAdmittance(**t)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"tasks.{name}: {exc}") from None
            if not isinstance(t, TaskAdmittance):
                raise ValueError(f"tasks.{name} must be a TaskAdmittance, got {t!r}")
            tasks[name] = t
        object.__setattr__(self, "tasks", tasks)
        if self.scapula_mode not in SCAPULA_MODES:
            raise ValueError(f"scapula_mode must be one of {SCAPULA_MODES}, "
                             f"got {self.scapula_mode!r}")
        for name, low, strict in (("passivity_max_factor", 1.0, False),
                                  ("passivity_rise", 0.0, True),
                                  ("passivity_recovery", 0.0, True),
                                  ("passivity_memory", 0.0, True),
                                  ("passivity_margin", 0.0, False),
                                  ("energy_capacity", 0.0, True),
                                  ("energy_window", 0.0, True)):
            try:
                v = float(getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number, got {getattr(self, name)!r}") \
                    from None
            if name == "passivity_margin":
                low, strict = -1.0, False  # a negative margin: an energy tolerance
            if not (math.isfinite(v) and (v > low if strict else v >= low)):
                raise ValueError(f"{name} must be finite and {'>' if strict else '>='} "
                                 f"{low:g}, got {v}")
            object.__setattr__(self, name, v)
        if self.passivity_margin >= self.energy_capacity:
            raise ValueError("passivity_margin must be below energy_capacity")


def task_forces(J: np.ndarray, blocks: list[slice], tau: np.ndarray, cutoff: float,
                compiled: bool) -> np.ndarray:
    """The generalized force f on the stacked task coordinates (eqs. A1-A2).

    Args:
        J: (r, 8) stacked task Jacobian, rows of the active tasks in priority order.
        blocks: each task's rows in J.
        tau: (8,) generalized joint force [N m].
        cutoff: singular values of J^_i at or below it are not inverted (the solver's).

    Returns:
        (r,) the task forces, stacked like the rows of J [N for the handle position, N m for
        the angular tasks].
    """
    fac = factorize(J, blocks, cutoff, compiled)
    if fac.full_rank:
        return fac.Linv.T @ (fac.Q.T @ tau)  # f = L^-T Q^T tau
    # (A2) literally, with SVD pseudo-inverses and the cut-off, as the solver's recursion
    N = np.eye(J.shape[1])
    pinvs = []
    for b in blocks:
        U, S, Vt = np.linalg.svd(J[b] @ N, full_matrices=False)
        keep = S > cutoff
        pinvs.append((U[:, keep], S[keep], Vt[keep]))
        N = N - Vt[keep].T @ Vt[keep]
    f = np.zeros(J.shape[0])
    rest = np.array(tau, dtype=float)
    for b, (U, S, Vt) in zip(reversed(blocks), reversed(pinvs), strict=True):
        f[b] = U @ ((Vt @ rest) / S)  # pinv(J^_i)^T rest
        rest = rest - J[b].T @ f[b]
    return f


#: A port below the margin counts as losing again only at a new low this much below the last
#: one [J]: larger than the step of a noisy reading's energy at rest (2 N of noise at 5 mm/s,
#: 0.1 mJ a period), far smaller than an oscillation's loss per period.
NEW_LOW = 2e-3

#: When a port stops losing energy, the damping factor's floor becomes this fraction of the
#: factor that stopped it: the coupling that made the arm active is still there, and relaxing
#: all the way back to 1 would let the oscillation grow again (a burst every few seconds).
FLOOR_KEPT = 0.7


class PassivityObserver:
    """Energy at each sensor port, and the damping factor that keeps the arm passive.

    The observer (Hannaford & Ryu 2002) integrates the power the wearer puts in at each port,
    E_i += P_i dt with P_i = w_i . v_i (base frame: the wrench and the sensor's measured
    twist), and over all three, E = sum_i E_i: the arm is a passive 3-port when E never falls
    below a bound, and E < 0 means it has given the wearer energy it never received (the
    admittance, its servo lag and a stiff coupling together are active: with a 10 kN/m
    coupling, a 20 ms servo lag and 100 Hz the default handle damping is several times too
    low for stability). The sum decides, not each port: a rigid arm carries energy from one
    cuff to another like a lever, and a strap pre-loaded by a fitting error and relaxing does
    just that (measured: -0.03 J at the upper arm while the arm gained tens of joules at the
    other two; taken for activity, it raised the damping 50-fold and froze the arm under the
    wearer). The controller raises the admittance damping by a factor c while the arm is
    short of energy (E below ``margin`` and at a new low, NEW_LOW below the last), growing it
    by e every ``rise`` seconds up to ``max_factor``; once it is not, c relaxes with the time
    constant ``recovery`` to a floor, FLOOR_KEPT of the factor that stopped the loss, which
    itself returns to 1 with the time constant ``memory`` (the coupling that made the arm
    active is still there: relaxing to 1 at once brought the oscillation back in bursts). A
    factor that grows until the loss stops, rather than one computed to dissipate the deficit
    at once (Hannaford & Ryu's), finds the damping the coupling needs instead of the largest
    one: dissipating a deficit within one period at the small velocities of an oscillation's
    onset asks for a damping no wearer could move.

    ``energy`` is the observer's: a window over the last ``window`` seconds (it leaks, so the
    random walk of a noisy reading's energy stays bounded) capped at ``capacity`` (a long
    passive past cannot pay for a later active phase); ``total_energy`` the plain integral
    since the start, the figure a test of passivity reads.
    """

    def __init__(self, n_ports: int, capacity: float, max_factor: float, rise: float,
                 recovery: float, margin: float, memory: float = 60.0,
                 window: float = 1.0) -> None:
        self.capacity, self.max_factor = capacity, max_factor
        self.rise, self.recovery, self.margin, self.memory = rise, recovery, margin, memory
        self.window = window
        self._dt = math.nan
        self._n = n_ports
        self.reset()

    def reset(self) -> None:
        # plain floats: three ports, every control period
        self._energy = [0.0] * self._n
        self._total = [0.0] * self._n
        self._arm = 0.0
        self._low = self.margin
        self.factor = self.floor = 1.0
        self._was_short = False

    @property
    def energy(self) -> np.ndarray:
        """(n_ports,) the observer's energy [J] (capped at ``capacity``)."""
        return np.array(self._energy)

    @property
    def arm_energy(self) -> float:
        """The windowed, capped energy [J] of all ports together: the controller's input."""
        return self._arm

    @property
    def total_energy(self) -> np.ndarray:
        """(n_ports,) the energy put in at each port since the start or the reset [J]."""
        return np.array(self._total)

    def update(self, power, dt: float, enabled: bool) -> float:
        """Add one period's port ``power`` [W] (dt [s]); return the damping factor for the
        next period (1 when ``enabled`` is False: the observer still observes)."""
        cap, margin = self.capacity, self.margin
        if dt != self._dt:  # the period's decay factors, computed once per period length
            self._dt = dt
            self._decay = (math.exp(-dt / self.window), math.exp(dt / self.rise),
                           math.exp(-dt / self.memory), math.exp(-dt / self.recovery))
        leak, grow, forget, relax = self._decay
        total = 0.0
        for i, p in enumerate(power.tolist() if hasattr(power, "tolist") else power):
            e = self._energy[i] * leak + p * dt
            self._energy[i] = e if e < cap else cap
            self._total[i] += p * dt
            total += p
        # the arm as one n-port: its energy decides (see the class docstring)
        e = self._arm * leak + total * dt
        self._arm = e if e < cap else cap
        # short of energy: below the margin and at a new low, by more than the noise step
        # (an arm that exchanges nothing but sensor noise random-walks around its low)
        short = False
        if e >= margin:
            self._low = margin
        elif e < self._low - (NEW_LOW if self._low < margin else 0.0):
            self._low = e
            short = True
        if not enabled:
            self.factor, self.floor = 1.0, 1.0
        elif short:
            self.factor = min(self.factor * grow, self.max_factor)
            self._was_short = True
        else:
            if self._was_short:  # the loss stopped: remember most of what it took
                self.floor = max(self.floor, FLOOR_KEPT * self.factor)
                self._was_short = False
            self.floor = 1.0 + (self.floor - 1.0) * forget
            self.factor = self.floor + (self.factor - self.floor) * relax
        return self.factor
