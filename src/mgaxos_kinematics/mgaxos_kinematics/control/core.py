"""The TPIK node without ROS: :class:`TpikCore` and the status it publishes.

``tpik_node`` is a thin rclpy adapter over :class:`TpikCore`, unit-tested in
tests/test_control.py:

* the freshness gate (no command yet / command older than ``command_timeout`` / joint states
  older than ``joint_state_timeout`` -> hold, i.e. zero velocity), the stop latch, the solver
  call and the last safety check of every velocity vector
  (:func:`~mgaxos_kinematics.control.commands.safe_velocities`);
* time across two computers: *staleness* is judged by receive time on this node's monotonic
  clock (``command_timeout``), *ordering* and *skew* by the command stamps (see
  :mod:`~mgaxos_kinematics.control.commands`). A stamped command whose stamp is off this
  node's clock by half of ``stamp_skew_tolerance`` or more is tracked with a status message
  that starts with ``clock skew:``. Never a silent freeze: while commands are being refused,
  the hold's status message says why (docs/two_machines.md);
* :func:`status_fields`: the ``mgaxos_msgs/msg/TpikStatus`` fields of one cycle.

Units: SI (m, rad, s); vectors in the base frame 0 (``mgaxos_base``). Times passed to
:class:`TpikCore` are from a monotonic clock [s].
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dh import N_JOINTS, READY_POSE
from ..tasks import TASK_NAMES, TaskTargets
from ..tpik import TpikResult, TpikSolver
from .commands import (
    STATUS_TASK_NAMES,
    ClockSkew,
    CommandRejected,
    ValidatedCommand,
    command_to_targets,
    joint_state_to_configuration,
    safe_velocities,
    skew_text,
)
from .settings import TpikSettings

__all__ = [
    "SKEW_WARNING_FRACTION",
    "STATE_ERROR",
    "STATE_HOLD_NO_COMMAND",
    "STATE_HOLD_STALE_COMMAND",
    "STATE_HOLD_STALE_JOINT_STATES",
    "STATE_NAMES",
    "STATE_STOPPED",
    "STATE_TRACKING",
    "TickOutput",
    "TpikCore",
    "status_fields",
]

# Node states, mirroring the constants of mgaxos_msgs/msg/TpikStatus.msg (a ROS test checks
# that they agree).
STATE_HOLD_NO_COMMAND = 0
STATE_HOLD_STALE_COMMAND = 1
STATE_HOLD_STALE_JOINT_STATES = 2
STATE_TRACKING = 3
STATE_STOPPED = 4
STATE_ERROR = 5
STATE_NAMES = {
    STATE_HOLD_NO_COMMAND: "HOLD_NO_COMMAND",
    STATE_HOLD_STALE_COMMAND: "HOLD_STALE_COMMAND",
    STATE_HOLD_STALE_JOINT_STATES: "HOLD_STALE_JOINT_STATES",
    STATE_TRACKING: "TRACKING",
    STATE_STOPPED: "STOPPED",
    STATE_ERROR: "ERROR",
}

#: Fraction of ``stamp_skew_tolerance`` from which a tracked command's skew is named in the
#: status message (a warning: the clocks are drifting apart).
SKEW_WARNING_FRACTION = 0.5

# ============================================================================ the core
@dataclass
class TickOutput:
    """What one control cycle publishes.

    Attributes:
        velocities: (8,) joint velocity command [rad/s], joint order; zeros when holding.
        state: one of the STATE_* constants; message: its detail.
        result: the solver's result when it ran (None when holding).
    """

    velocities: np.ndarray
    state: int
    message: str
    result: TpikResult | None = None

    @property
    def holding(self) -> bool:
        return not np.any(self.velocities)


@dataclass
class _JointSample:
    q: np.ndarray
    time: float


class TpikCore:
    """The TPIK node without ROS: latest command, latest joint state, stop latch, solver.

    Args:
        settings: initial settings (see :func:`build_tpik_settings`).

    All ``now`` arguments are times [s] on one monotonic clock (the node uses
    ``time.monotonic()``). The freshness gate of :meth:`tick`, in order:
    stopped -> STATE_STOPPED; no or stale joint state -> STATE_HOLD_STALE_JOINT_STATES;
    no valid command (since start or since the last resume) -> STATE_HOLD_NO_COMMAND; last
    valid command older than ``command_timeout`` -> STATE_HOLD_STALE_COMMAND; else the solver
    runs -> STATE_TRACKING (or STATE_ERROR with zero velocity if it refused its inputs).

    A hold for want of a valid command names the commands being refused meanwhile (their
    count since the last valid one, and the last reason): a refusal for clock skew puts
    ``clock skew: ...`` first in the status message. A tracked command whose stamp is off this
    node's clock by more than ``SKEW_WARNING_FRACTION`` of ``stamp_skew_tolerance`` is tracked
    with a ``clock skew: ...`` status message.
    """

    def __init__(self, settings: TpikSettings) -> None:
        self.settings = settings
        self.command: ValidatedCommand | None = None
        self.command_time = -math.inf
        self.joint_state: _JointSample | None = None
        self.stopped = False
        self.rejected_commands = 0
        self.accepted_commands = 0
        self.last_rejection: str | None = None
        #: refusals since the last valid command, and the last one (receive time, exception)
        self.rejected_since_valid = 0
        self._refusal: tuple[float, CommandRejected] | None = None
        #: stamp minus this node's clock of the command in force [s] (None: not known)
        self.command_skew: float | None = None

    # -- inputs ---------------------------------------------------------------------------
    def on_command(self, msg, now: float, stamp_now: float | None = None) -> ValidatedCommand:
        """Validate and keep a task command; a bad one leaves the previous one in force.

        ``stamp_now``: this node's clock in the time base of the command stamps [s] (ROS
        time), for the clock skew check (None: not checked).

        Raises:
            CommandRejected: naming the field (the rejection counter is incremented);
                :class:`ClockSkew` for a stamp beyond ``stamp_skew_tolerance``.
        """
        previous = self.command.stamp if self.command is not None else None
        try:
            cmd = command_to_targets(msg, self.settings.limits, previous_stamp=previous,
                                     stamp_now=stamp_now,
                                     stamp_skew_tolerance=self.settings.stamp_skew_tolerance)
        except CommandRejected as exc:
            self.rejected_commands += 1
            self.rejected_since_valid += 1
            self.last_rejection = str(exc)
            self._refusal = (now, exc)
            raise
        skew = None if stamp_now is None or cmd.stamp == 0.0 else cmd.stamp - stamp_now
        if self.command is not None and cmd.stamp == 0.0:
            # unstamped: keep the ordering reference of the last stamped command
            cmd = ValidatedCommand(cmd.targets, self.command.stamp, cmd.active)
        self.command = cmd
        self.command_time = now
        self.command_skew = skew
        self.accepted_commands += 1
        self.rejected_since_valid = 0
        return cmd

    def on_joint_state(self, names, positions, now: float) -> np.ndarray:
        """Keep a joint state; a bad one is dropped (ValueError) and the old one ages out."""
        q = joint_state_to_configuration(names, positions)
        self.joint_state = _JointSample(q, now)
        return q

    def stop(self) -> None:
        """Latch the stop: zero velocity on every joint until :meth:`resume`."""
        self.stopped = True

    def resume(self) -> None:
        """Release the stop. The command in force before it is dropped: the arm moves again
        only on a task command received after the resume."""
        self.stopped = False
        self.command = None if self.command is None else ValidatedCommand(
            TaskTargets(), self.command.stamp, dict.fromkeys(TASK_NAMES, False)
        )
        self.command_time = -math.inf

    def apply(self, settings: TpikSettings) -> None:
        """Switch to new settings (one assignment: the next tick uses all of them)."""
        self.settings = settings

    def warm_up(self) -> float:
        """Solve once, all four tasks active, at READY_POSE; returns the time it took [s].

        The first solve of a process compiles the numba kernels (seconds) or loads them from
        their cache: done here, before the control timer starts, the first control cycle with
        a real command is as fast as every other one instead of stalling the loop (and aging
        every input past its timeout). A solver of its own is used, so the settings' solver
        keeps no memory of this step.
        """
        s = self.settings
        t0 = time.perf_counter()
        fk = s.model.forward(READY_POSE)
        sew = s.model.sew(READY_POSE)
        targets = TaskTargets(
            scapula=float(READY_POSE[0]),
            handle_position=fk.handle_position,
            handle_rotation=fk.handle_rotation,
            sew_angle=sew.angle if sew.defined else None,
        )
        TpikSolver(s.model, s.config).step(READY_POSE, targets)
        return time.perf_counter() - t0

    # -- the control cycle ----------------------------------------------------------------
    def gate(self, now: float) -> tuple[int, str] | None:
        """The hold state and reason if the solver must not run now, else None."""
        s = self.settings
        if self.stopped:
            return STATE_STOPPED, "stopped by the stop service (call ~/resume to release)"
        if self.joint_state is None:
            return STATE_HOLD_STALE_JOINT_STATES, "no joint state received yet"
        age = now - self.joint_state.time
        if age > s.joint_state_timeout:
            return (STATE_HOLD_STALE_JOINT_STATES,
                    f"joint states are {age:.3f} s old (timeout {s.joint_state_timeout} s)")
        if self.command is None or self.command_time == -math.inf:
            return STATE_HOLD_NO_COMMAND, self._refused("no valid task command received yet")
        age = now - self.command_time
        if age > s.command_timeout:
            return (STATE_HOLD_STALE_COMMAND, self._refused(
                f"last task command is {age:.3f} s old (timeout {s.command_timeout} s)"))
        return None

    def _refused(self, hold: str) -> str:
        """A hold's status message with the commands refused since the last valid one."""
        if not self.rejected_since_valid or self._refusal is None:
            return hold
        n = self.rejected_since_valid
        exc = self._refusal[1]
        what = f"{n} task command{'s' if n > 1 else ''} refused since the last valid one"
        if isinstance(exc, ClockSkew):
            return f"{exc.reason}: {what}; {hold}"
        return f"{hold}; {what}, the last: {exc}"

    def _skew_warning(self) -> str:
        """``clock skew: ...`` if the command in force is off by half the tolerance, or ''."""
        tol = self.settings.stamp_skew_tolerance
        skew = self.command_skew
        if skew is None or abs(skew) < SKEW_WARNING_FRACTION * tol:
            return ""
        return skew_text(skew, tol) + ": tracking; synchronise the clocks (chrony / NTP)"

    def tick(self, now: float) -> TickOutput:
        """One control cycle at time ``now``: never raises, never returns an unsafe vector."""
        zeros = np.zeros(N_JOINTS)
        try:
            s = self.settings
            hold = self.gate(now)
            if hold is not None:
                s.solver.note_command(zeros)  # its model of the servo: zero was sent
                return TickOutput(zeros, *hold)
            result = s.solver.step(self.joint_state.q, self.command.targets)
            if not result.ok:
                return TickOutput(zeros, STATE_ERROR, f"solver refused: {result.error}", result)
            v, problem = safe_velocities(result.joint_velocities, s.limits.max_velocity)
            if problem is not None:
                s.solver.note_command(zeros)
                return TickOutput(zeros, STATE_ERROR, f"{problem}; holding", result)
            parts = ["hold command (no task active)"] if self.command.is_hold else []
            skew = self._skew_warning()
            return TickOutput(v, STATE_TRACKING, "; ".join([*parts, skew] if skew else parts),
                              result)
        except Exception as exc:  # a control cycle must never crash the node
            return TickOutput(zeros, STATE_ERROR, f"internal error: {type(exc).__name__}: {exc}")


def status_fields(out: TickOutput, core: TpikCore) -> dict[str, Any]:
    """TpikStatus field values (except the header) for one cycle's output.

    Per-task arrays follow the priority order in force; manipulability, bounds and errors are
    NaN for a task that the solver did not evaluate this cycle.
    """
    cfg = core.settings.config
    prio = list(cfg.priority)
    idx = [TASK_NAMES.index(t) for t in prio]
    res = out.result
    nan = float("nan")
    active = core.command.active if core.command is not None else {}

    def per_task(arr, default):
        if res is None or arr is None:
            return [default] * len(idx)
        return [float(arr[i]) if not isinstance(default, bool) else bool(arr[i]) for i in idx]

    scale = 1.0 if res is None else float(res.velocity_scale)
    return {
        "state": int(out.state),
        "message": out.message,
        "task_names": [STATUS_TASK_NAMES[t] for t in prio],
        "manipulability": per_task(None if res is None else res.manipulability, nan),
        "manipulability_bound": [float(cfg.manipulability_bounds[i]) for i in idx],
        "transition_bound": [float(cfg.transition_bounds[i]) for i in idx],
        "reconstructing": per_task(None if res is None else res.reconstructing, False),
        "task_active": [bool(active.get(t, False)) and out.state == STATE_TRACKING
                        for t in prio],
        "task_error": per_task(None if res is None else res.task_error_norms, nan),
        "velocity_saturated": bool(res is not None and res.velocity_saturated),
        "joint_limit_active": bool(res is not None and bool(np.any(res.joint_limited))),
        "velocity_scale": scale if math.isfinite(scale) else 0.0,
        "solve_time": 0.0 if res is None else float(res.solve_time),
        "rejected_commands": int(core.rejected_commands),
    }
