"""ROS 2 node ``trajectory_generator`` (command computer, Fig. 8): task commands out.

A thin rclpy adapter over :class:`mgaxos_trajectory.goal_logic.GeneratorLogic`. It either
plays a scenario file (``scenario:=A``, ``B`` or a path to a scenario YAML; see
:mod:`mgaxos_trajectory.scenario`) or, with ``scenario:=none``, follows single goals given by
the ``goal.*`` parameters or published on ``~/goal``, as minimum-jerk moves built from the
library primitives (:func:`mgaxos_trajectory.goal_logic.plan_goal`).

Interfaces (relative names, remappable):

=====================================  ========================================================
``mgaxos/task_command`` (pub)          mgaxos_msgs/msg/TaskCommand at ``rate_hz``, absolute
                                       targets and feed-forward rates in ``mgaxos_base``
``joint_states`` (sub)                 sensor_msgs/JointState: the measured configuration
                                       (start of goal moves, approach check, the scapulohumeral
                                       rhythm feedback of scenario B)
``~/goal`` (sub)                       mgaxos_msgs/msg/TaskCommand used as a goal: its active
                                       tasks' targets (rates ignored); frame ``mgaxos_base``
``mgaxos/tpik_status`` (sub)           mgaxos_msgs/msg/TpikStatus: the control computer's
                                       heartbeat; no status for ``control_timeout`` after one
                                       was seen logs "control computer lost", the next one
                                       "control computer back" (the generator keeps playing)
``~/start``, ``~/stop``, ``~/reset``   std_srvs/Trigger: start or resume; pause (publishes
                                       HOLD commands: zero velocity); back to t = 0, idle
=====================================  ========================================================

States: idle (publishes nothing; the TPIK command timeout holds the arm, and commands from
other sources are not overridden), approach (scenario start targets until the arm is within
tolerance), running, paused, done (final targets held). With ``autostart`` the scenario starts
on the first joint state, and goals start as soon as they are given.

Goal parameters (optional: a parameter that is not set is a task that is not commanded):
``goal.scapula`` [rad], ``goal.handle_position`` [m] (x, y, z), ``goal.handle_orientation``
(quaternion x, y, z, w), ``goal.sew_angle`` [rad]. Setting any of them (YAML or ``ros2 param
set``) plans a new goal from the current configuration.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    CommandRejected,
    command_to_targets,
    joint_state_to_configuration,
)
from mgaxos_kinematics.dh import (
    JOINT_NAMES,
    LENGTH_RANGES,
    READY_POSE,
    LinkLengthError,
    LinkLengths,
)
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.ros.node_tools import (
    LogThrottle,
    ParameterError,
    ParamSpec,
    declare_specs,
    integers_as_doubles,
    merge_parameters,
    parameter_changes,
    run_node,
)
from mgaxos_kinematics.tasks import InvalidTargets, TaskTargets
from mgaxos_msgs.msg import TaskCommand, TpikStatus
from mgaxos_trajectory import goal_logic
from mgaxos_trajectory.goal_logic import (
    ControlLink,
    GeneratorLogic,
    plan_goal,
    targets_to_command,
    task_errors,
)
from mgaxos_trajectory.primitives import TrajectoryError
from mgaxos_trajectory.scenario import ScenarioError, load_scenario

GOAL_PARAMS = ("goal.scapula", "goal.handle_position", "goal.handle_orientation", "goal.sew_angle")


def trajectory_param_specs() -> list[ParamSpec]:
    """Parameters of the trajectory generator (lengths default to dh.LinkLengths)."""
    lengths = LinkLengths()
    specs = [
        ParamSpec("rate_hz", 100.0, "task command publish rate [Hz]", 1.0, 1000.0),
        ParamSpec("scenario", "none",
                  "scenario to play: a name (A, B: config/scenario_<name>.yaml), a path to a "
                  "scenario YAML, or none (follow goals)", read_only=True),
        ParamSpec("variant", "", "variant of the scenario to play ('' = the scenario itself)",
                  read_only=True),
        ParamSpec("config_dir", "",
                  "directory of the scenario files ('' = share/mgaxos_trajectory/config, then "
                  "the repository's config/)", read_only=True),
        ParamSpec("autostart", True,
                  "start the scenario on the first joint state and goals as soon as given"),
        ParamSpec("approach_position_tolerance", 0.005,
                  "approach: handle position error at which the scenario starts [m]", 1e-4, 0.5),
        ParamSpec("approach_angle_tolerance", math.radians(2.0),
                  "approach: scapula, rotation and SEW error at which it starts [rad]",
                  1e-4, 1.0),
        ParamSpec("approach_timeout", 20.0,
                  "approach: start the scenario anyway after this long [s]", 0.0, 600.0),
        ParamSpec("goal.max_linear_speed", 0.05, "peak handle speed of goal moves [m/s]",
                  1e-3, 0.5),
        ParamSpec("goal.max_angular_speed", 0.5,
                  "peak angular speed of goal moves (rotation, scapula, SEW) [rad/s]", 1e-3, 3.0),
        ParamSpec("goal.min_duration", 1.0, "shortest goal move [s]", 0.01, 600.0),
        ParamSpec("goal.scapula", None, "goal scapula elevation [rad] (unset: not commanded)",
                  type_name="double"),
        ParamSpec("goal.handle_position", None,
                  "goal handle position x, y, z [m], base frame (unset: not commanded)",
                  type_name="double_array"),
        ParamSpec("goal.handle_orientation", None,
                  "goal handle orientation quaternion x, y, z, w, base frame "
                  "(unset: not commanded)", type_name="double_array"),
        ParamSpec("goal.sew_angle", None, "goal SEW angle [rad] (unset: not commanded)",
                  type_name="double"),
        ParamSpec("allow_out_of_range", False,
                  "goal mode model: accept link lengths outside their adjustment ranges"),
        ParamSpec("control_timeout", 0.5,
                  "report the control computer lost after this long without a TPIK status [s] "
                  "(50 periods of the 100 Hz TPIK)", 0.01, 60.0, read_only=True),
    ]
    for name in LENGTH_RANGES:
        specs.append(ParamSpec(f"link_lengths.{name}", float(getattr(lengths, name)),
                               f"goal mode model: passive {name} length [m]", 0.01, 1.0))
    return specs


def goal_from_parameters(values: dict) -> TaskTargets | None:
    """The goal set by the goal.* parameters (None if none is set); InvalidTargets if bad."""
    if all(values.get(k) is None for k in GOAL_PARAMS):
        return None
    g = TaskTargets()
    if values.get("goal.scapula") is not None:
        g.scapula = values["goal.scapula"]
    if values.get("goal.handle_position") is not None:
        g.handle_position = np.array(values["goal.handle_position"], dtype=float)
    if values.get("goal.handle_orientation") is not None:
        try:
            g.handle_rotation = so3.quaternion_to_matrix(values["goal.handle_orientation"])
        except ValueError as exc:
            raise InvalidTargets(f"goal.handle_orientation: {exc}") from None
    if values.get("goal.sew_angle") is not None:
        g.sew_angle = values["goal.sew_angle"]
    return g.validated()


def _model(lengths: LinkLengths, allow: bool) -> ExoskeletonModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(lengths, allow_out_of_range=allow)


class TrajectoryGeneratorNode(Node):
    """The trajectory generator node (see the module docstring)."""

    def __init__(self, node_name: str = "trajectory_generator", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._specs = trajectory_param_specs()
        self._spec_names = {s.name for s in self._specs}
        self._values = merge_parameters(self._specs, {}, declare_specs(self, self._specs))
        self._throttle = LogThrottle(2.0)
        self._q: np.ndarray | None = None
        self._qd: np.ndarray | None = None
        self._logic = GeneratorLogic(self._approach_done, self._values["approach_timeout"])
        self._scenario_mode = self._values["scenario"].strip().lower() not in ("", "none")
        self._pending_goal: TaskTargets | None = None
        self._last_state = None
        self._autostarted = False
        if self._scenario_mode:
            self._load_scenario()
        else:
            lengths = LinkLengths(
                **{n: self._values[f"link_lengths.{n}"] for n in LENGTH_RANGES})
            try:
                self._model = _model(lengths, self._values["allow_out_of_range"])
                self._pending_goal = goal_from_parameters(self._values)
            except (LinkLengthError, InvalidTargets) as exc:
                self.get_logger().fatal(f"invalid parameters: {exc}")
                raise
        self._pub = self.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, 10)
        self.create_subscription(TaskCommand, "~/goal", self._on_goal, 10)
        self._control = ControlLink(self._values["control_timeout"])
        self.create_subscription(TpikStatus, "mgaxos/tpik_status", self._on_status, 10)
        self.create_service(Trigger, "~/start", self._srv(self._logic.start))
        self.create_service(Trigger, "~/stop", self._srv(self._logic.stop))
        self.create_service(Trigger, "~/reset", self._srv(self._reset))
        # the first kinematics call compiles the numba kernels (or loads their cache): here,
        # after the subscriptions (inputs queue meanwhile) and not in the first control period
        # of a goal move
        self._model.evaluate(READY_POSE[None])
        self._period = 1.0 / self._values["rate_hz"]
        self._last_tick = time.monotonic()
        self._timer = self.create_timer(self._period, self._on_timer)
        self.add_pre_set_parameters_callback(integers_as_doubles(self._specs))
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # -- set-up -----------------------------------------------------------------------
    def _load_scenario(self) -> None:
        name = self._values["scenario"].strip()
        dirs = ([self._values["config_dir"]] if self._values["config_dir"]
                else [str(d) for d in goal_logic.default_config_dirs()])
        try:
            sc = None
            errors = []
            for d in dirs or [None]:
                try:
                    sc = load_scenario(name, d)
                    break
                except ScenarioError as exc:
                    errors.append(str(exc))
            if sc is None:
                raise ScenarioError("; ".join(errors))
            if self._values["variant"]:
                sc = sc.variant(self._values["variant"])
            self._model = sc.build_model()
            start = sc.resolve_start(self._model)
            traj = sc.build_trajectory(self._model, start.targets)
        except ScenarioError as exc:
            self.get_logger().fatal(f"cannot load scenario {name!r}: {exc}")
            raise
        self._scenario = sc
        self._logic.load(traj, sc.duration, start.targets)
        self.get_logger().info(
            f"scenario {sc.name}: {sc.duration:g} s; start configuration "
            f"{np.round(np.degrees(start.q), 2).tolist()} deg"
        )

    def _approach_done(self, q, targets) -> bool:
        errs = task_errors(self._model, q, targets)
        tol_p = self._values["approach_position_tolerance"]
        tol_a = self._values["approach_angle_tolerance"]
        return all(v <= (tol_p if k == "position" else tol_a) for k, v in errs.items())

    def _srv(self, action):
        def callback(request, response):
            response.success, response.message = action()
            self.get_logger().info(f"{response.message}")
            return response
        return callback

    def _reset(self):
        ok, msg = self._logic.reset()
        if not self._scenario_mode:
            self._logic.clear()
            msg = "reset: goal cleared (idle)"
        return ok, msg

    def _start_goal(self, goal: TaskTargets) -> str:
        """Plan a move from the current configuration; it runs unless the generator is paused.

        A goal the primitives refuse (e.g. 10 m away, or a day long) leaves the generator as
        it was: a callback must never raise (the node would die mid-motion).
        """
        try:
            traj, duration = plan_goal(
                self._model, self._q, goal,
                max_linear_speed=self._values["goal.max_linear_speed"],
                max_angular_speed=self._values["goal.max_angular_speed"],
                min_duration=self._values["goal.min_duration"],
            )
        except (TrajectoryError, ValueError) as exc:
            return f"goal refused: {exc}"
        paused = self._logic.state == goal_logic.PAUSED
        self._logic.load(traj, duration)
        if paused:
            self._logic.stop()
        elif self._values["autostart"]:
            self._logic.start()
        return f"goal planned: {duration:.2f} s" + (" (paused: call ~/start)" if paused else "")

    # -- callbacks -------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            self._q = joint_state_to_configuration(msg.name, msg.position)
            self._qd = (joint_state_to_configuration(msg.name, msg.velocity)
                        if len(msg.velocity) == len(msg.name) else None)
        except ValueError as exc:
            if self._throttle.check("joint_state", time.monotonic()) is not None:
                self.get_logger().warning(f"ignored joint state: {exc}")
            return
        if self._pending_goal is not None:
            goal, self._pending_goal = self._pending_goal, None
            self.get_logger().info(self._start_goal(goal))
        if (self._scenario_mode and self._values["autostart"]
                and self._logic.state == goal_logic.IDLE and not self._autostarted):
            self._autostarted = True
            self.get_logger().info(self._logic.start()[1])

    def _on_goal(self, msg: TaskCommand) -> None:
        if self._scenario_mode:
            self.get_logger().warning("goal ignored: playing a scenario (scenario:=none)")
            return
        try:
            goal = command_to_targets(msg, self._model.limits).targets
        except CommandRejected as exc:
            self.get_logger().warning(f"rejected goal: {exc}")
            return
        if self._q is None:
            self._pending_goal = goal
            self.get_logger().info("goal received: waiting for joint states")
            return
        self.get_logger().info(self._start_goal(goal))

    def _on_status(self, msg: TpikStatus) -> None:
        line = self._control.status(time.monotonic())
        if line is not None:
            self.get_logger().info(line)

    def _on_timer(self) -> None:
        now = time.monotonic()
        lost = self._control.check(now)
        if lost is not None:
            self.get_logger().warning(lost)
        dt = min(max(now - self._last_tick, 0.0), 10 * self._period)
        self._last_tick = now
        out = self._logic.step(dt, self._q, self._qd)
        if out.state != self._last_state:
            self.get_logger().info(f"generator {out.state} at t = {out.time:.2f} s")
            if self._logic.approach_timed_out and out.state == goal_logic.RUNNING:
                self.get_logger().warning("approach timed out: trajectory started anyway")
            self._last_state = out.state
        if out.kind == "none":
            return
        msg = TaskCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = BASE_FRAME_ID
        targets_to_command(out.targets if out.kind == "targets" else None, msg)
        self._pub.publish(msg)

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = parameter_changes(params, self._spec_names)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            merged = merge_parameters(self._specs, self._values, changes)
            goal = goal_from_parameters(merged) if any(k in GOAL_PARAMS for k in changes) else None
            if any(k.startswith("link_lengths.") or k == "allow_out_of_range" for k in changes):
                model = _model(LinkLengths(**{n: merged[f"link_lengths.{n}"]
                                              for n in LENGTH_RANGES}),
                               merged["allow_out_of_range"])
            else:
                model = None
        except (ParameterError, InvalidTargets, LinkLengthError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if goal is not None and self._scenario_mode:
            return SetParametersResult(successful=False,
                                       reason="goal.* ignored while playing a scenario")
        self._values = merged
        if model is not None and not self._scenario_mode:
            self._model = model
        self._logic.approach_timeout = merged["approach_timeout"]
        if merged["rate_hz"] != 1.0 / self._period:
            self._period = 1.0 / merged["rate_hz"]
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(self._period, self._on_timer)
        if goal is not None:
            if self._q is None:
                self._pending_goal = goal
            else:
                self.get_logger().info(self._start_goal(goal))
        return SetParametersResult(successful=True)


def main(args=None) -> None:
    """Entry point of ``ros2 run mgaxos_trajectory trajectory_generator_node``."""
    run_node(TrajectoryGeneratorNode, args=args)

if __name__ == "__main__":
    main()

__all__ = ["JOINT_NAMES", "TrajectoryGeneratorNode", "goal_from_parameters", "main",
           "trajectory_param_specs"]
