"""Embedded runner: trajectory generator -> TPIK solver -> servo simulator, in-process, no ROS.

One control step k (period dt, the paper's 100 Hz) at time t_k = k dt:

1. read the servo's measured joint state (q_m, qd_m) (closed loop on the measurement);
2. sample the trajectory: ``TaskTargets`` = trajectory.sample(t_k, q_m, qd_m);
3. solve: qd_cmd = TpikSolver.step(q_m, targets).joint_velocities [rad/s];
4. send qd_cmd to the servo stamped t_k and let it integrate for dt at its own rate.

Everything is logged into preallocated numpy arrays (one row per step, the state at t_k and
the command computed from it); the wall time of this loop alone is ``RunLog.wall_time_s``.
Task-space quantities of the physical arm (handle position and rotation, SEW angle, upper-arm
elevation, the points of the stick figure) are computed after the loop, in one batched
forward-kinematics call on the logged true joint positions. Units: s, m, rad; base frame 0.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from mgaxos_kinematics.dh import N_JOINTS
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_servo_sim.servo import ServoSimulator

from ..primitives import Trajectory
from ..scenario import Scenario, StartState

__all__ = [
    "BOUND_TOLERANCE",
    "MANIPULABILITY_UNITS",
    "SUMMARY_FIELDS",
    "RunLog",
    "first_contact_index",
    "run_scenario",
    "summarize",
]

#: m_i counts as having "reached" its bound m_bar_i when m_i <= BOUND_TOLERANCE * m_bar_i.
#: 2 %: the solver blends reconstruction in smoothly over the transition region, so m_i
#: approaches its bound asymptotically (m_i - m_bar_i shrinks roughly like 1/t); a tighter
#: tolerance such as 0.1 % measures the tail of that approach, not the contact. summary.json
#: also lists the times for 0.1 %, 1 % and 5 % (``bound_reached_time_by_tolerance``).
BOUND_TOLERANCE = 1.02
#: Extra tolerances reported in the summary.
REPORTED_TOLERANCES = (1.001, 1.01, 1.02, 1.05)
#: Units of m_i in TASK_NAMES order: the position Jacobian is in m per rad, so m2 =
#: sqrt(det(J J^T)) of its 3 rows is in m^3; the scapula, rotation and SEW rows are in rad per
#: rad, so m1, m3 and m4 are dimensionless.
MANIPULABILITY_UNITS = ("-", "m^3", "-", "-")

_NT = len(TASK_NAMES)


@dataclass
class RunLog:
    """Arrays of one run, one row per control step (n steps). Per-task columns are in
    TASK_NAMES order (scapula, position, rotation, sew).

    Commands (what the trajectory generator sent, at t):
        xi_cmd, xi_rate [rad, rad/s]; p_cmd, v_cmd (n, 3) [m, m/s]; R_cmd (n, 3, 3),
        w_cmd (n, 3) [rad/s]; phi_cmd, phi_rate [rad, rad/s]; ``active`` (4,) tasks commanded.
    Servo (state at t, before the step's command takes effect):
        q (n, 8) true joint positions [rad]; q_meas, qd_meas measured [rad, rad/s].
    Solver outputs:
        qd_cmd (n, 8) [rad/s]; m (n, 4) manipulability (NaN if inactive); recon (n, 4) bool;
        weights (n, 4); err_norm (n, 4) task error norms at q_meas [m or rad];
        vscale (n,) velocity scale; joint_limited (n, 8) bool; ok (n,) bool; solve_time (n,) [s].
    Derived after the loop from q (true positions):
        p (n, 3) handle position [m]; R (n, 3, 3) handle rotation; phi (n,) SEW angle [rad]
        (NaN where undefined); elevation (n,) upper-arm elevation [rad]; points (n, 6, 3)
        base B, shoulder S, elbow E, wrist W, wrist-offset end o_8, handle H [m].
    """

    scenario: Scenario
    model: ExoskeletonModel
    start: StartState
    t: np.ndarray
    q: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    qd_cmd: np.ndarray
    xi_cmd: np.ndarray
    xi_rate: np.ndarray
    p_cmd: np.ndarray
    v_cmd: np.ndarray
    R_cmd: np.ndarray
    w_cmd: np.ndarray
    phi_cmd: np.ndarray
    phi_rate: np.ndarray
    m: np.ndarray
    recon: np.ndarray
    weights: np.ndarray
    err_norm: np.ndarray
    vscale: np.ndarray
    joint_limited: np.ndarray
    ok: np.ndarray
    solve_time: np.ndarray
    active: np.ndarray = field(default_factory=lambda: np.zeros(_NT, dtype=bool))
    wall_time_s: float = 0.0
    errors: list[str] = field(default_factory=list)
    # derived
    p: np.ndarray | None = None
    R: np.ndarray | None = None
    phi: np.ndarray | None = None
    elevation: np.ndarray | None = None
    points: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def bounds(self) -> np.ndarray:
        return np.array(self.scenario.solver.manipulability_bounds)

    @property
    def transition_bounds(self) -> np.ndarray:
        return np.array(self.scenario.solver.transition_bounds)

    def rotation_error(self) -> np.ndarray:
        """|log(R_cmd R^T)| per step [rad] (NaN where rotation is not commanded)."""
        if not self.active[2]:
            return np.full(self.n, np.nan)
        E = np.einsum("nij,nkj->nik", self.R_cmd, self.R)
        return _rotation_angles(E)

    def rotation_magnitude(self, commanded: bool = False) -> np.ndarray:
        """|log(R_h)|: magnitude of the handle's angle-axis rotation vector [rad] (Fig. 12)."""
        return _rotation_angles(self.R_cmd if commanded else self.R)

    def sew_error(self) -> np.ndarray:
        """wrap(phi_cmd - phi) per step [rad]."""
        d = self.phi_cmd - self.phi
        return (d + np.pi) % (2.0 * np.pi) - np.pi

    def bound_reached_index(self, tolerance: float = BOUND_TOLERANCE) -> list[int | None]:
        """First step at which m_i <= tolerance * m_bar_i, per task (None if never or the
        task has no bound)."""
        out: list[int | None] = []
        for i, b in enumerate(self.bounds):
            if b <= 0.0 or not self.active[i]:
                out.append(None)
                continue
            hit = np.flatnonzero(self.m[:, i] <= tolerance * b)
            out.append(int(hit[0]) if hit.size else None)
        return out


def _rotation_angles(R: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of each of a stack of rotation matrices (robust near 0 and pi)."""
    tr = np.einsum("nii->n", R)
    vx = R[:, 2, 1] - R[:, 1, 2]
    vy = R[:, 0, 2] - R[:, 2, 0]
    vz = R[:, 1, 0] - R[:, 0, 1]
    s = 0.5 * np.sqrt(vx * vx + vy * vy + vz * vz)
    c = 0.5 * (tr - 1.0)
    return np.arctan2(s, c)


def _derive(log: RunLog) -> None:
    """Batched forward kinematics of the logged true positions."""
    model = log.model
    kin = model.evaluate(log.q)
    F = kin.frames
    log.p = kin.handle_position.copy()
    log.R = kin.handle_rotation.copy()
    log.phi = kin.sew_angle.copy()
    pts = np.zeros((log.n, 6, 3))
    pts[:, 0] = F[:, 1, :3, 3]  # base B (origin of frame 1 = frame 0)
    pts[:, 1] = F[:, 2, :3, 3]  # S
    pts[:, 2] = F[:, 5, :3, 3]  # E
    pts[:, 3] = F[:, 6, :3, 3]  # W
    pts[:, 4] = F[:, 8, :3, 3]  # o_8 (after the wrist offset Lw)
    pts[:, 5] = log.p  # handle
    log.points = pts
    u = pts[:, 2] - pts[:, 1]
    u /= np.linalg.norm(u, axis=1)[:, None]
    log.elevation = np.arccos(np.clip(-u[:, 2], -1.0, 1.0))


def run_scenario(
    scenario: Scenario,
    *,
    model: ExoskeletonModel | None = None,
    start: StartState | None = None,
    steps: int | None = None,
) -> RunLog:
    """Run one scenario in closed loop and return its log.

    Args:
        scenario: a validated scenario.
        model: kinematic model (default ``scenario.build_model()``).
        start: start state (default ``scenario.resolve_start(model)``, by IK).
        steps: number of control steps (default ``scenario.steps``); fewer shortens the run.
    """
    model = scenario.build_model() if model is None else model
    start = scenario.resolve_start(model) if start is None else start
    traj: Trajectory = scenario.build_trajectory(model, start.targets)
    solver = TpikSolver(model, scenario.solver)
    servo = ServoSimulator(model.limits, scenario.servo, start.q)
    dt = scenario.solver.dt
    n = scenario.steps if steps is None else int(steps)

    z = np.zeros
    t_ = np.arange(n) * dt
    q_true, q_meas, qd_meas, qd_cmd = (z((n, N_JOINTS)) for _ in range(4))
    xi_cmd, xi_rate, phi_cmd, phi_rate, vscale, solve_time = (
        np.full(n, np.nan) for _ in range(6)
    )
    p_cmd, v_cmd, w_cmd = (np.full((n, 3), np.nan) for _ in range(3))
    R_cmd = np.full((n, 3, 3), np.nan)
    m_, weights, err = (np.full((n, _NT), np.nan) for _ in range(3))
    recon = z((n, _NT), dtype=bool)
    limited = z((n, N_JOINTS), dtype=bool)
    ok = z(n, dtype=bool)
    errors: list[str] = []

    step = solver.step
    sample = traj.sample
    command = servo.command
    advance = servo.advance
    do_xi, do_p, do_r, do_phi = (
        traj.scapula is not None,
        traj.position is not None,
        traj.rotation is not None,
        traj.sew is not None,
    )
    state = servo.state()
    t_start = time.perf_counter()
    for k in range(n):
        tk = float(t_[k])
        qm = state.position
        vm = state.velocity
        targets = sample(tk, qm, vm)
        res = step(qm, targets)
        qd = res.joint_velocities
        command(qd, tk)
        # log
        q_true[k] = state.true_position
        q_meas[k] = qm
        qd_meas[k] = vm
        qd_cmd[k] = qd
        if do_xi:
            xi_cmd[k] = targets.scapula
            xi_rate[k] = targets.scapula_rate
        if do_p:
            p_cmd[k] = targets.handle_position
            v_cmd[k] = targets.handle_linear_velocity
        if do_r:
            R_cmd[k] = targets.handle_rotation
            w_cmd[k] = targets.handle_angular_velocity
        if do_phi:
            phi_cmd[k] = targets.sew_angle
            phi_rate[k] = targets.sew_rate
        m_[k] = res.manipulability
        recon[k] = res.reconstructing
        weights[k] = res.task_weights
        err[k] = res.task_error_norms
        vscale[k] = res.velocity_scale
        limited[k] = res.joint_limited
        ok[k] = res.ok
        solve_time[k] = res.solve_time
        if not res.ok and len(errors) < 20:
            errors.append(f"t={tk:.2f} s: {res.error}")
        state = advance(dt)
    wall = time.perf_counter() - t_start

    log = RunLog(
        scenario=scenario,
        model=model,
        start=start,
        t=t_,
        q=q_true,
        q_meas=q_meas,
        qd_meas=qd_meas,
        qd_cmd=qd_cmd,
        xi_cmd=xi_cmd,
        xi_rate=xi_rate,
        p_cmd=p_cmd,
        v_cmd=v_cmd,
        R_cmd=R_cmd,
        w_cmd=w_cmd,
        phi_cmd=phi_cmd,
        phi_rate=phi_rate,
        m=m_,
        recon=recon,
        weights=weights,
        err_norm=err,
        vscale=vscale,
        joint_limited=limited,
        ok=ok,
        solve_time=solve_time,
        active=np.array([do_xi, do_p, do_r, do_phi]),
        wall_time_s=wall,
        errors=errors,
    )
    _derive(log)
    return log


def _nanmax(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else None


def _time(log: RunLog, k: int) -> float:
    """t_k [s], rounded to 1 ns (no 32.480000000000004 in the JSON)."""
    return round(float(log.t[k]), 9)


def _transition_times(log: RunLog) -> list[float | None]:
    """First time m_i <= m_bar_i + transition width (the transition region), per task."""
    out: list[float | None] = []
    for i, (b, w) in enumerate(zip(log.bounds, log.transition_bounds, strict=True)):
        if b <= 0.0 or not log.active[i]:
            out.append(None)
            continue
        hit = np.flatnonzero(log.m[:, i] <= b + w)
        out.append(_time(log, int(hit[0])) if hit.size else None)
    return out


def _nanmin(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.min(x)) if x.size else None


#: Every field of ``summary.json``: name -> (unit, meaning). "4 values" are in TASK order
#: (scapula, position, rotation, sew); null stands for "never", "no bound" or "not commanded".
#: The last three are added by ``mgaxos-sim``
#: (:func:`mgaxos_trajectory.sim.simulate.run_and_write`).
SUMMARY_FIELDS: dict[str, tuple[str, str]] = {
    "scenario": ("-", "scenario name"),
    "description": ("-", "scenario description (from the YAML file)"),
    "steps": ("-", "number of control steps"),
    "dt": ("s", "control period (0.01 s: the paper's 100 Hz)"),
    "duration_s": ("s", "simulated time, steps x dt"),
    "wall_time_s": ("s", "wall time of the control loop alone (no set-up, no outputs)"),
    "wall_time_per_step_us": ("us", "wall_time_s / steps"),
    "solver_time_per_step_us": ("us", "mean wall time of one TPIK solver step"),
    "task_names": ("-", "the task order of every 4-value list"),
    "manipulability_bounds": ("m_i units", "m_bar_i, 4 values (0 = no bound; m2 in m^3, "
                              "the others dimensionless)"),
    "transition_bounds": ("m_i units", "width of the transition region above each bound, "
                          "4 values"),
    "manipulability_source": ("-", "'projected' (m_i of J_i N_(i-1)) or 'task' (of J_i)"),
    "bound_tolerance": ("-", "m_i counts as at its bound when m_i <= bound_tolerance m_bar_i"),
    "bound_reached_time": ("s", "first time m_i <= bound_tolerance m_bar_i, 4 values"),
    "bound_reached_time_by_tolerance": ("s", "the same for the tolerances 1.001, 1.01, 1.02, "
                                        "1.05 (keys), 4 values each"),
    "transition_entered_time": ("s", "first time m_i <= m_bar_i + transition width (the "
                                "transition region, where reconstruction begins), 4 values"),
    "min_manipulability_ratio": ("-", "min over the run of m_i / m_bar_i, 4 values (1 = at "
                                 "the bound)"),
    "max_joint_speed": ("rad/s", "largest commanded joint speed |qd_j| (limit 1 rad/s)"),
    "max_joint_speed_ratio": ("-", "largest |qd_j| / velocity limit_j"),
    "max_position_error": ("m", "largest |p_cmd - p| of the handle. Scenario A: about "
                           "0.15 m, as expected: its command runs on at 1 cm/s to y0 = "
                           "-0.85 m, past the reachable boundary, where the handle stops "
                           "(y0 ~ -0.70 m)"),
    "max_position_error_xyz": ("m", "largest |p_cmd - p| per component x0, y0, z0 (B: the "
                               "y value is the paper's y deviation)"),
    "max_rotation_error": ("rad", "largest handle rotation error |log(R_cmd R^T)|"),
    "max_sew_error": ("rad", "largest |wrap(phi_cmd - phi)|"),
    "max_sew_deviation": ("rad", "largest |wrap(phi - initial_sew_angle)|"),
    "initial_sew_angle": ("rad", "phi at the start (the start target, else the start pose)"),
    "start_q_deg": ("deg", "start configuration (from the start targets by IK), 8 joints"),
    "start_handle_position": ("m", "handle position at the start, base frame 0"),
    "final_handle_position": ("m", "handle position at the last step, base frame 0"),
    "joint_limited_steps": ("-", "steps with at least one joint locked at a hard stop"),
    "velocity_scaled_steps": ("-", "steps whose joint velocities were scaled to the limits"),
    "rejected_steps": ("-", "steps whose inputs the solver refused (zero velocity)"),
    "all_finite": ("-", "true if every commanded velocity, joint and handle position is "
                   "finite"),
    "solver_errors": ("-", "the solver's first 20 refusal messages"),
    "variants": ("-", "per alternative reading (scenarios with variants): name, description "
                 "and its bound_reached_time, transition_entered_time, "
                 "min_manipulability_ratio, max_* errors and start_q_deg as above"),
    "paper_comparison": ("-", "scenarios with a paper section: rows (paper, chosen reading, "
                         "compared variants) of the table in docs/scenario-b.md: t3_s, t2_s, "
                         "task3_transition_s [s], max_rotation_error [rad], max_y_deviation "
                         "[m], min_m2_ratio, min_m3_ratio"),
    "output_time_s": ("s", "wall time spent writing the CSV, figures and bag"),
}


def summarize(log: RunLog) -> dict:
    """The ``summary.json`` fields of one run; each is documented in :data:`SUMMARY_FIELDS`
    (unit, meaning). ``variants``, ``paper_comparison`` and ``output_time_s`` are added by
    ``mgaxos-sim``."""
    sc = log.scenario
    bounds = log.bounds
    idx = log.bound_reached_index()
    ratio: list[float | None] = []
    for i, b in enumerate(bounds):
        if b <= 0.0 or not log.active[i]:
            ratio.append(None)
        else:
            ratio.append(_nanmin(log.m[:, i] / b))
    pos_err = np.linalg.norm(log.p_cmd - log.p, axis=1) if log.active[1] else [np.nan]
    rot_err = log.rotation_error()
    sew_err = np.abs(log.sew_error()) if log.active[3] else [np.nan]
    phi0 = log.start.targets.sew_angle
    if phi0 is None:
        phi0 = float(log.phi[0])
    dev = np.abs((log.phi - phi0 + np.pi) % (2.0 * np.pi) - np.pi)
    vmax = log.model.limits.max_velocity
    finite = bool(
        np.all(np.isfinite(log.qd_cmd))
        and np.all(np.isfinite(log.q))
        and np.all(np.isfinite(log.p))
    )
    return {
        "scenario": sc.name,
        "description": sc.description,
        "steps": log.n,
        "dt": sc.solver.dt,
        "duration_s": log.n * sc.solver.dt,
        "wall_time_s": log.wall_time_s,
        "wall_time_per_step_us": 1e6 * log.wall_time_s / max(log.n, 1),
        "solver_time_per_step_us": 1e6 * float(np.nanmean(log.solve_time)),
        "task_names": list(TASK_NAMES),
        "manipulability_bounds": [float(b) for b in bounds],
        "transition_bounds": [float(b) for b in log.transition_bounds],
        "manipulability_source": sc.solver.manipulability_source,
        "bound_tolerance": BOUND_TOLERANCE,
        "bound_reached_time": [None if i is None else _time(log, i) for i in idx],
        "bound_reached_time_by_tolerance": {
            f"{tol:g}": [None if i is None else _time(log, i)
                         for i in log.bound_reached_index(tol)]
            for tol in REPORTED_TOLERANCES
        },
        "transition_entered_time": _transition_times(log),
        "min_manipulability_ratio": ratio,
        "max_joint_speed": float(np.max(np.abs(log.qd_cmd))),
        "max_joint_speed_ratio": float(np.max(np.abs(log.qd_cmd) / vmax)),
        "max_position_error": _nanmax(pos_err),
        "max_position_error_xyz": (
            [_nanmax(np.abs(log.p_cmd[:, j] - log.p[:, j])) for j in range(3)]
            if log.active[1] else [None, None, None]
        ),
        "max_rotation_error": _nanmax(rot_err),
        "max_sew_error": _nanmax(sew_err),
        "max_sew_deviation": _nanmax(dev),
        "initial_sew_angle": float(phi0),
        "start_q_deg": np.degrees(log.start.q).round(6).tolist(),
        "start_handle_position": log.p[0].tolist(),
        "final_handle_position": log.p[-1].tolist(),
        "joint_limited_steps": int(np.count_nonzero(log.joint_limited.any(axis=1))),
        "velocity_scaled_steps": int(np.count_nonzero(log.vscale < 1.0)),
        "rejected_steps": int(np.count_nonzero(~log.ok)),
        "all_finite": finite,
        "solver_errors": list(log.errors),
    }


def first_contact_index(log: RunLog) -> int:
    """Step of the first boundary contact: the earliest bound_reached index, else the step of
    the smallest m_i / m_bar_i."""
    idx = [i for i in log.bound_reached_index() if i is not None]
    if idx:
        return min(idx)
    ratios = []
    for i, b in enumerate(log.bounds):
        if b > 0.0 and log.active[i]:
            ratios.append(log.m[:, i] / b)
    if not ratios:
        return log.n // 2
    r = np.nanmin(np.vstack(ratios), axis=0)
    return int(np.nanargmin(r))
