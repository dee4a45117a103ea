"""Pure-Python logic of the trajectory generator node (no rclpy).

* :func:`plan_goal`: a smooth (minimum-jerk) move from the measured configuration to a single
  goal, built from the library primitives (LinearMove, Slerp, ScalarRamp and the holds).
* :class:`GeneratorLogic`: the generator's state machine (idle, approach, running, paused,
  done) and what it publishes in each state.
* :func:`task_errors`: task error norms at a configuration (the approach check).
* :func:`targets_to_command`: TaskTargets into a TaskCommand-like message (duck-typed).
* :class:`ControlLink`: the command computer's watch on the control computer (TPIK status
  messages arriving or not): lost after ``timeout`` of silence, back on the next one.
* :func:`scenario_tpik_parameters` / :func:`scenario_servo_parameters`: a scenario file's
  solver and servo settings as TPIK / servo node parameters (used by the launch files so the
  control side runs what the scenario says).

Units: SI (m, rad, s); vectors and rotations in the base frame 0 (``mgaxos_base``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.dds import loopback_dds_environment
from mgaxos_kinematics.dh import JOINT_NAMES
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets

from . import primitives as prim

__all__ = [
    "ControlLink",
    "GeneratorLogic",
    "GeneratorOutput",
    "default_config_dirs",
    "loopback_dds_environment",
    "plan_goal",
    "read_parameter_file",
    "scenario_servo_parameters",
    "scenario_tpik_parameters",
    "targets_to_command",
    "task_errors",
]

#: Peak speed of the minimum-jerk profile over its average speed.
_MIN_JERK_PEAK = 1.875

IDLE = "idle"
APPROACH = "approach"
RUNNING = "running"
PAUSED = "paused"
DONE = "done"


# ============================================================================ goals
def plan_goal(
    model: ExoskeletonModel,
    q,
    goal: TaskTargets,
    *,
    max_linear_speed: float = 0.05,
    max_angular_speed: float = 0.5,
    min_duration: float = 1.0,
    start_time: float = 0.0,
) -> tuple[prim.Trajectory, float]:
    """A minimum-jerk move of every task of ``goal`` from its value at ``q`` [rad].

    All tasks move together over one duration T, the smallest that keeps each task's peak
    speed within ``max_linear_speed`` [m/s] (handle position) or ``max_angular_speed`` [rad/s]
    (handle rotation, scapula, SEW), and at least ``min_duration`` [s]. Tasks the goal does
    not set are not commanded. The SEW angle moves the short way round; if it is undefined at
    ``q`` (straight arm) its goal is held from the start.

    Returns:
        (trajectory, T): the trajectory (starting at ``start_time``) and its duration [s].

    Raises:
        InvalidTargets: if the goal is malformed; ValueError for bad speeds or q.
    """
    goal = goal.validated()
    for name, value in (("max_linear_speed", max_linear_speed),
                        ("max_angular_speed", max_angular_speed), ("min_duration", min_duration)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    fk = model.forward(q)
    q = np.asarray(q, dtype=float)
    T = float(min_duration)
    moves: dict[str, Any] = {}
    if goal.handle_position is not None:
        d = goal.handle_position - fk.handle_position
        T = max(T, _MIN_JERK_PEAK * float(np.linalg.norm(d)) / max_linear_speed)
        moves["position"] = d
    if goal.handle_rotation is not None:
        w = so3.log(goal.handle_rotation @ fk.handle_rotation.T)
        T = max(T, _MIN_JERK_PEAK * float(np.linalg.norm(w)) / max_angular_speed)
        moves["rotation"] = w
    if goal.scapula is not None:
        d = goal.scapula - float(q[0])
        T = max(T, _MIN_JERK_PEAK * abs(d) / max_angular_speed)
        moves["scapula"] = d
    sew_now = model.sew(q)
    if goal.sew_angle is not None and sew_now.defined:
        d = so3.wrap_angle(goal.sew_angle - sew_now.angle)
        T = max(T, _MIN_JERK_PEAK * abs(d) / max_angular_speed)
        moves["sew"] = d

    def ramp(start: float, delta: float, end: float):
        if abs(delta) < 1e-12:
            return prim.ScalarHold(end)
        return prim.ScalarRamp(start, start + delta, duration=T, start_time=start_time,
                               smooth=True)

    built: dict[str, Any] = {}
    if "position" in moves:
        d = moves["position"]
        built["position"] = (
            prim.PositionHold(goal.handle_position) if np.linalg.norm(d) < 1e-9
            else prim.LinearMove(fk.handle_position, d, duration=T, start_time=start_time,
                                 smooth=True)
        )
    if "rotation" in moves:
        built["rotation"] = (
            prim.RotationHold(goal.handle_rotation) if np.linalg.norm(moves["rotation"]) < 1e-9
            else prim.Slerp(fk.handle_rotation, goal.handle_rotation, T, start_time=start_time,
                            smooth=True)
        )
    if "scapula" in moves:
        built["scapula"] = ramp(float(q[0]), moves["scapula"], goal.scapula)
    if goal.sew_angle is not None:
        built["sew"] = (ramp(sew_now.angle, moves["sew"], goal.sew_angle) if "sew" in moves
                        else prim.ScalarHold(goal.sew_angle))
    return prim.Trajectory(**built), T


def task_errors(model: ExoskeletonModel, q, targets: TaskTargets) -> dict[str, float]:
    """Error norm of each commanded task at ``q``: m for position, rad for the others.

    An undefined SEW angle counts as an infinite error.
    """
    kin = model.evaluate(np.asarray(q, dtype=float)[None])
    out: dict[str, float] = {}
    if targets.scapula is not None:
        out["scapula"] = abs(float(targets.scapula) - float(q[0]))
    if targets.handle_position is not None:
        out["position"] = float(np.linalg.norm(targets.handle_position - kin.handle_position[0]))
    if targets.handle_rotation is not None:
        out["rotation"] = float(np.linalg.norm(
            so3.rotation_error(targets.handle_rotation, kin.handle_rotation[0])))
    if targets.sew_angle is not None:
        phi = float(kin.sew_angle[0])
        out["sew"] = (abs(so3.wrap_angle(targets.sew_angle - phi)) if math.isfinite(phi)
                      else math.inf)
    return out


def _without_rates(t: TaskTargets) -> TaskTargets:
    return TaskTargets(scapula=t.scapula, handle_position=t.handle_position,
                       handle_rotation=t.handle_rotation, sew_angle=t.sew_angle)


# ============================================================================ state machine
@dataclass
class GeneratorOutput:
    """What the generator publishes this cycle.

    Attributes:
        kind: "none" (publish nothing: the TPIK node's command timeout holds the arm),
            "hold" (a TaskCommand with no task active: zero velocity now) or "targets".
        targets: the task targets when kind == "targets".
        state: the generator state after this cycle; time: trajectory time [s].
    """

    kind: str
    targets: TaskTargets | None
    state: str
    time: float


class GeneratorLogic:
    """States and transitions of the trajectory generator (times in seconds).

    ``idle`` publishes nothing; ``approach`` holds the start targets until the arm is within
    tolerance of them (or ``approach_timeout`` passes), then ``running`` plays the trajectory
    from t = 0; after ``duration`` it is ``done`` and holds the final targets (rates 0);
    ``paused`` (stop service) publishes HOLD commands (zero velocity) and keeps the time.

    Args:
        approach_done: callable (q, targets) -> bool, the approach tolerance check.
        approach_timeout: longest approach [s] before the trajectory starts anyway.
    """

    def __init__(self, approach_done=None, approach_timeout: float = 20.0) -> None:
        self.approach_done = approach_done
        self.approach_timeout = float(approach_timeout)
        self.trajectory: prim.Trajectory | None = None
        self.duration: float | None = None
        self.approach_targets: TaskTargets | None = None
        self.state = IDLE
        self.time = 0.0
        self._approach_time = 0.0
        self._resume_to = RUNNING
        self.approach_timed_out = False

    def load(self, trajectory: prim.Trajectory, duration: float | None,
             approach_targets: TaskTargets | None = None) -> None:
        """Install a trajectory (back to idle, t = 0)."""
        self.trajectory = trajectory
        self.duration = duration
        self.approach_targets = approach_targets
        self.state = IDLE
        self.time = 0.0
        self._approach_time = 0.0
        self.approach_timed_out = False

    def clear(self) -> None:
        """Forget the trajectory (idle)."""
        self.trajectory, self.duration, self.approach_targets = None, None, None
        self.state, self.time = IDLE, 0.0

    def start(self) -> tuple[bool, str]:
        """Start (from idle) or resume (from paused)."""
        if self.trajectory is None:
            return False, "nothing to play: no scenario and no goal"
        if self.state == IDLE:
            self.state = APPROACH if self.approach_targets is not None else RUNNING
            self._approach_time = 0.0
            return True, f"started ({self.state})"
        if self.state == PAUSED:
            self.state = self._resume_to
            return True, f"resumed ({self.state}) at t = {self.time:.2f} s"
        if self.state == DONE:
            return False, "trajectory finished: call reset, then start"
        return True, f"already {self.state}"

    def stop(self) -> tuple[bool, str]:
        """Pause: HOLD commands (zero velocity) until start."""
        if self.state != PAUSED:
            self._resume_to = self.state if self.state in (APPROACH, RUNNING, DONE) else (
                APPROACH if self.approach_targets is not None else RUNNING)
            self.state = PAUSED
        return True, f"stopped at t = {self.time:.2f} s: holding (zero velocity)"

    def reset(self) -> tuple[bool, str]:
        """Back to idle at t = 0 (the trajectory is kept)."""
        self.state, self.time, self._approach_time = IDLE, 0.0, 0.0
        self.approach_timed_out = False
        return True, "reset to t = 0 (idle: call start)"

    def step(self, dt: float, q=None, qd=None) -> GeneratorOutput:
        """Advance by ``dt`` [s] and return what to publish; ``q``, ``qd``: measured state."""
        if self.state == IDLE or self.trajectory is None:
            return GeneratorOutput("none", None, self.state, self.time)
        if self.state == PAUSED:
            return GeneratorOutput("hold", None, self.state, self.time)
        if self.state == APPROACH:
            self._approach_time += dt
            done = q is not None and self.approach_done is not None and bool(
                self.approach_done(q, self.approach_targets))
            if not done and self._approach_time < self.approach_timeout:
                return GeneratorOutput("targets", self.approach_targets, self.state, self.time)
            self.approach_timed_out = not done
            self.state, self.time = RUNNING, 0.0
            dt = 0.0
        if self.state == RUNNING:
            self.time += dt
            if self.duration is not None and self.time >= self.duration:
                self.time = self.duration
                self.state = DONE
        targets = self.trajectory.sample(self.time, q, qd)
        if self.state == DONE:
            targets = _without_rates(targets)
        return GeneratorOutput("targets", targets, self.state, self.time)


# ============================================================================ messages
class ControlLink:
    """Is the control computer there? Judged on the command computer from TPIK statuses.

    The TPIK node publishes one status per control cycle. ``status(now)`` for each one
    received, ``check(now)`` periodically; both return a line to log when the link changes,
    else None. States: ``unknown`` (no status yet: nothing is reported, the control side may
    not be started), ``up``, ``lost`` (no status for more than ``timeout`` [s] after one was
    seen: the control computer or the network between them is gone). Times on one monotonic
    clock [s]. The TPIK holds the arm on its own command timeout in any case; this is what the
    command side knows about it.
    """

    def __init__(self, timeout: float) -> None:
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f"timeout must be finite and > 0 s, got {timeout}")
        self.timeout = float(timeout)
        self.state = "unknown"
        self.last: float | None = None
        self.lost_at: float | None = None
        self.losses = 0

    def status(self, now: float) -> str | None:
        """A TPIK status arrived at ``now``."""
        before, last = self.state, self.last
        self.last, self.state = now, "up"
        if before == "unknown":
            return "control computer up: TPIK status received"
        if before == "lost":
            return (f"control computer back: TPIK status again after {now - last:.2f} s "
                    f"without (lost for {now - self.lost_at:.2f} s)")
        return None

    def check(self, now: float) -> str | None:
        """Report the loss once, when the silence first exceeds ``timeout``."""
        if self.state != "up" or now - self.last <= self.timeout:
            return None
        self.state, self.lost_at = "lost", now
        self.losses += 1
        return (f"control computer lost: no TPIK status for {now - self.last:.2f} s (timeout "
                f"{self.timeout:g} s); its TPIK holds the arm on its own command timeout")


def targets_to_command(targets: TaskTargets | None, msg) -> Any:
    """Fill a TaskCommand-like ``msg`` (header left to the caller) from ``targets``.

    None (or targets with no task) gives a HOLD command: every ``*_active`` flag false.
    """
    t = targets if targets is not None else TaskTargets()
    msg.scapula_active = t.scapula is not None
    msg.handle_position_active = t.handle_position is not None
    msg.handle_rotation_active = t.handle_rotation is not None
    msg.sew_active = t.sew_angle is not None
    if t.scapula is not None:
        msg.scapula_elevation = float(t.scapula)
        msg.scapula_rate = float(t.scapula_rate)
    if t.handle_position is not None:
        p, v = t.handle_position, t.handle_linear_velocity
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, p)
        (msg.handle_linear_velocity.x, msg.handle_linear_velocity.y,
         msg.handle_linear_velocity.z) = map(float, v)
    if t.handle_rotation is not None:
        x, y, z, w = (float(c) for c in so3.matrix_to_quaternion(t.handle_rotation))
        o = msg.handle_orientation
        o.x, o.y, o.z, o.w = x, y, z, w
        a = t.handle_angular_velocity
        (msg.handle_angular_velocity.x, msg.handle_angular_velocity.y,
         msg.handle_angular_velocity.z) = map(float, a)
    if t.sew_angle is not None:
        msg.sew_angle = float(t.sew_angle)
        msg.sew_rate = float(t.sew_rate)
    return msg


# ============================================================================ scenarios
def default_config_dirs() -> list[Path]:
    """Where scenario files are looked for: the installed share/…/config, then the repo's."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("mgaxos_trajectory")) / "config")
    except Exception:  # not under ROS 2, or not installed
        pass
    dirs.append(Path(__file__).resolve().parents[3] / "config")
    return [d for d in dirs if d.is_dir()]


def scenario_tpik_parameters(scenario) -> dict[str, Any]:
    """A scenario's lengths and solver settings as TPIK node parameters."""
    s = scenario.solver
    params: dict[str, Any] = {
        "rate_hz": 1.0 / s.dt,
        "gain": float(s.gain),
        "priority": list(s.priority),
        "reconstruction": bool(s.reconstruction),
        "manipulability_source": s.manipulability_source,
        "singular_value_cutoff": float(s.singular_value_cutoff),
        "sew_fade_low": float(s.sew_fade[0]),
        "sew_fade_high": float(s.sew_fade[1]),
        "allow_out_of_range": bool(scenario.allow_out_of_range),
    }
    for i, task in enumerate(TASK_NAMES):
        params[f"manipulability_bound.{task}"] = float(s.manipulability_bounds[i])
        params[f"transition_bound.{task}"] = float(s.transition_bounds[i])
    for name, value in scenario.lengths.as_dict().items():
        params[f"link_lengths.{name}"] = float(value)
    return params


def scenario_servo_parameters(scenario, start_q=None) -> dict[str, Any]:
    """A scenario's servo settings (and start configuration [rad] -> degrees) as servo node
    parameters."""
    v = scenario.servo
    acc = v.max_acceleration
    params: dict[str, Any] = {
        "rate_hz": float(v.rate_hz),
        "time_constant": float(v.time_constant),
        "noise_std": float(v.noise_std),
        "velocity_noise_std": float(v.velocity_noise_std),
        "seed": -1 if v.seed is None else int(v.seed),
        "command_timeout": float(v.command_timeout),
        "max_acceleration": 0.0 if acc is None else float(np.max(acc)),
    }
    if start_q is not None:
        q = np.asarray(start_q, dtype=float)
        if q.shape != (len(JOINT_NAMES),):
            raise ValueError(f"start_q must have {len(JOINT_NAMES)} entries")
        params["initial_position_deg"] = [float(x) for x in np.degrees(q)]
    return params


# ============================================================================ launch helpers
def _flatten(prefix: str, value, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def read_parameter_file(path, node_name: str) -> dict[str, Any]:
    """The parameters a ROS 2 parameter YAML gives ``node_name`` (keys ``/**`` or the node's
    name), nested groups flattened to dotted names."""
    import yaml

    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f) or {}
    out: dict[str, Any] = {}
    for key in ("/**", node_name, "/" + node_name):
        block = data.get(key)
        if isinstance(block, dict):
            _flatten("", block.get("ros__parameters", {}) or {}, out)
    return out
