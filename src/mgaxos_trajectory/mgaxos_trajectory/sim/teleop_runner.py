"""In-process teleoperation runner: teleop logic -> TaskCommand -> TPIK -> servo, no ROS.

The counterpart of :func:`mgaxos_trajectory.sim.runner.run_scenario` for the hand-controller
input (:mod:`mgaxos_trajectory.teleop`): the same solver and simulated servo, closed on the
servo's measured state, with the teleop logic in place of the trajectory generator and a
script of inputs in place of the operator. Units: s, m, rad; base frame 0.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mgaxos_kinematics.dh import N_JOINTS
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_servo_sim.servo import ServoSimulator

from ..scenario import Scenario
from ..teleop.logic import TeleopLogic, blank_command, checked_command, status_from_result
from ..teleop.settings import TeleopConfig

__all__ = ["TeleopRunLog", "run_teleop"]

_NT = len(TASK_NAMES)


@dataclass
class TeleopRunLog:
    """Arrays of one teleoperation run, one row per control step (n steps).

    t (n,) [s]; q_meas (n, 8) measured joint positions at t [rad]; p (n, 3) handle position
    of q_meas [m]; p_cmd, v_cmd (n, 3) the published handle target and feed-forward velocity
    [m, m/s] (NaN when nothing was published); state (n,) the teleop state; held (n, 4),
    lead (n, 4) the teleop's anti-windup flags and |target - measured| [m or rad]; recon (n, 4)
    the solver's reconstruction flags; m (n, 4) manipulabilities; joint_limited (n,) a joint
    locked at a stop; qd_cmd (n, 8) [rad/s]. Per-task columns in TASK_NAMES order.
    """

    t: np.ndarray
    q_meas: np.ndarray
    p: np.ndarray
    p_cmd: np.ndarray
    v_cmd: np.ndarray
    state: list[str]
    held: np.ndarray
    lead: np.ndarray
    recon: np.ndarray
    m: np.ndarray
    joint_limited: np.ndarray
    qd_cmd: np.ndarray
    logic: TeleopLogic
    wall_time_s: float = 0.0


def run_teleop(scenario: Scenario, config: TeleopConfig,
               drive: Callable[[int, float, TeleopLogic], None], steps: int, *,
               model: ExoskeletonModel | None = None,
               start_q: np.ndarray | None = None) -> TeleopRunLog:
    """Teleoperation in closed loop: teleop logic -> TaskCommand -> TPIK -> servo, no ROS.

    The arm starts at ``start_q`` [rad] (default: the scenario's start configuration, by IK)
    with the scenario's model, solver and servo; the scenario's trajectory is not used. At
    step k (t_k = k dt) the teleop logic receives the servo's measured joint state and the
    solver's flags of step k-1 (as the node receives TpikStatus), then ``drive(k, t_k,
    logic)`` feeds it this step's inputs (``on_twist`` ...), then it ticks; its targets go
    through a TaskCommand-like message and the TPIK node's own
    validation (:func:`~mgaxos_trajectory.teleop.logic.checked_command`) into the solver,
    whose joint velocities the servo executes for dt. Nothing published: no servo command
    (the servo's watchdog stops the arm).
    """
    model = scenario.build_model() if model is None else model
    start_q = scenario.resolve_start(model).q if start_q is None else np.asarray(start_q)
    solver = TpikSolver(model, scenario.solver)
    servo = ServoSimulator(model.limits, scenario.servo, start_q)
    logic = TeleopLogic(model, config)
    dt = scenario.solver.dt
    n = int(steps)
    nan3 = np.full((n, 3), np.nan)
    log = TeleopRunLog(
        t=np.arange(n) * dt, q_meas=np.zeros((n, N_JOINTS)), p=np.zeros((n, 3)),
        p_cmd=nan3.copy(), v_cmd=nan3.copy(), state=[""] * n,
        held=np.zeros((n, _NT), dtype=bool), lead=np.full((n, _NT), np.nan),
        recon=np.zeros((n, _NT), dtype=bool), m=np.full((n, _NT), np.nan),
        joint_limited=np.zeros(n, dtype=bool), qd_cmd=np.zeros((n, N_JOINTS)), logic=logic,
    )
    state = servo.state()
    res = None
    t_start = time.perf_counter()
    for k in range(n):
        tk = float(log.t[k])
        qm = state.position
        logic.on_joint_state(qm, tk)
        if res is not None:
            logic.on_solver_status(*status_from_result(res), tk)
        drive(k, tk, logic)
        out = logic.tick(tk)
        log.q_meas[k] = qm
        log.state[k] = out.state
        for i, task in enumerate(TASK_NAMES):
            log.held[k, i] = out.held.get(task, False)
            log.lead[k, i] = out.lead.get(task, np.nan)
        if out.targets is not None:
            cmd = checked_command(out.targets, blank_command(), model.limits)
            res = solver.step(qm, cmd.targets)
            servo.command(res.joint_velocities, tk)
            log.p_cmd[k] = cmd.targets.handle_position
            log.v_cmd[k] = cmd.targets.handle_linear_velocity
            log.qd_cmd[k] = res.joint_velocities
            log.recon[k] = res.reconstructing
            log.m[k] = res.manipulability
            log.joint_limited[k] = bool(np.any(res.joint_limited))
        state = servo.advance(dt)
    log.wall_time_s = time.perf_counter() - t_start
    log.p = model.evaluate(log.q_meas).handle_position.copy()
    return log
