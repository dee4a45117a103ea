"""ROS 2 node ``teleop`` (command computer, Fig. 8): hand controllers in, task commands out.

A thin rclpy adapter over :class:`mgaxos_trajectory.teleop.logic.TeleopLogic`; every decision
(validation, speed limits, integration, anti-windup, timeouts) is made there and tested
without ROS (tests/test_teleop.py). Interfaces (relative names, all remappable):

=================================================  ============================================
``mgaxos/handle_twist`` (sub)                      geometry_msgs/TwistStamped: handle linear
                                                   [m/s] and angular [rad/s] velocity in
                                                   ``header.frame_id`` = ``mgaxos_base`` or
                                                   ``mgaxos_handle`` (MoveIt Servo's convention)
``mgaxos/handle_twist_unstamped`` (sub)            geometry_msgs/Twist, in the frame of the
                                                   ``unstamped_frame_id`` parameter (keyboard,
                                                   spacemouse)
``mgaxos/sew_rate``, ``mgaxos/scapula_rate`` (sub) std_msgs/Float64 [rad/s]
``joy`` (sub)                                      sensor_msgs/Joy, read through the ``joy.*``
                                                   mapping (config/joy_xbox.yaml)
``joint_states`` (sub)                             sensor_msgs/JointState (the measured pose)
``mgaxos/tpik_status`` (sub)                       mgaxos_msgs/TpikStatus (reconstructing,
                                                   joint limits: anti-windup)
``mgaxos/task_command`` (pub)                      mgaxos_msgs/TaskCommand at ``rate_hz``,
                                                   frame ``mgaxos_base``, stamped now
=================================================  ============================================

Nothing is published before the first joint state. A refused input (NaN/inf, absurd value,
wrong frame, Joy arrays too short for the mapping) gives a throttled warning naming the topic
and the field, and drops that input; every outgoing command is checked with the TPIK node's
own validation first. On shutdown one last command freezes the targets at the measured pose.
Parameters: :func:`mgaxos_trajectory.teleop.settings.teleop_param_specs` (config/teleop.yaml,
config/joy_xbox.yaml); a runtime change is validated as a whole set and applied atomically.
"""

from __future__ import annotations

import time
from dataclasses import replace

from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState, Joy
from std_msgs.msg import Float64

from mgaxos_kinematics.control import CommandRejected, joint_state_to_configuration
from mgaxos_kinematics.ros.node_tools import (
    LogThrottle,
    ParameterError,
    declare_specs,
    integers_as_doubles,
    merge_parameters,
    parameter_changes,
    run_node,
)
from mgaxos_msgs.msg import TaskCommand, TpikStatus
from mgaxos_trajectory.teleop.logic import TeleopLogic, checked_command
from mgaxos_trajectory.teleop.settings import build_teleop_settings, teleop_param_specs


class TeleopNode(Node):
    """The teleoperation node (see the module docstring)."""

    def __init__(self, node_name: str = "teleop", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._specs = teleop_param_specs()
        self._spec_names = {s.name for s in self._specs}
        try:
            self._settings = build_teleop_settings(declare_specs(self, self._specs))
        except ParameterError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise
        for warning in self._settings.warnings:
            self.get_logger().warning(warning)
        self._logic = TeleopLogic(self._settings.model, self._settings.config)
        self._throttle = LogThrottle(2.0)
        self._last_state: str | None = None
        self._pub = self.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        self.create_subscription(TwistStamped, "mgaxos/handle_twist", self._on_twist, 10)
        self.create_subscription(Twist, "mgaxos/handle_twist_unstamped",
                                 self._on_twist_unstamped, 10)
        self.create_subscription(Float64, "mgaxos/sew_rate", self._on_sew_rate, 10)
        self.create_subscription(Float64, "mgaxos/scapula_rate", self._on_scapula_rate, 10)
        self.create_subscription(Joy, "joy", self._on_joy, 10)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, 10)
        self.create_subscription(TpikStatus, "mgaxos/tpik_status", self._on_status, 10)
        self._timer = self.create_timer(self._settings.config.period, self._on_timer)
        self.add_pre_set_parameters_callback(integers_as_doubles(self._specs))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        c = self._settings.config
        self.get_logger().info(
            f"teleop at {c.rate_hz:g} Hz: speed limits {c.max_linear_speed:g} m/s, "
            f"{c.max_angular_speed:g} rad/s; input timeout {c.input_timeout:g} s; anti-windup "
            f"{'on' if c.anti_windup else 'OFF'}; scapula {c.scapula_mode}; gamepad "
            f"{'mapped' if c.joy.enabled else 'not mapped'}")

    # -- helpers ----------------------------------------------------------------------
    def _warn(self, key: str, text: str) -> None:
        suppressed = self._throttle.check(key, time.monotonic())
        if suppressed is not None:
            extra = f" ({suppressed} similar suppressed)" if suppressed else ""
            self.get_logger().warning(text + extra)

    def _feed(self, topic: str, handler, msg) -> None:
        """Hand ``msg`` to the logic; a refusal is logged (throttled per topic and field)."""
        try:
            handler(msg, time.monotonic())
        except CommandRejected as exc:
            self._warn(f"{topic}:{exc.field}",
                       f"refused {topic}: {exc}; this input is dropped "
                       f"({self._logic.rejected_inputs} refused so far)")

    def _publish(self, targets) -> None:
        msg = TaskCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        try:
            checked_command(targets, msg, self._logic.model.limits)
        except CommandRejected as exc:  # the logic guarantees this never happens
            self._warn("task_command", f"not published, the TPIK node would refuse it: {exc}")
            return
        self._pub.publish(msg)

    def publish_frozen(self) -> None:
        """Publish the targets frozen at the measured pose (zero rates): the arm stops there."""
        targets = self._logic.frozen_targets()
        if targets is not None:
            self._publish(targets)

    # -- callbacks ---------------------------------------------------------------------
    def _on_twist(self, msg: TwistStamped) -> None:
        self._feed("mgaxos/handle_twist", self._logic.on_twist, msg)

    def _on_twist_unstamped(self, msg: Twist) -> None:
        self._feed("mgaxos/handle_twist_unstamped",
                   lambda m, now: self._logic.on_twist(m, now, stamped=False), msg)

    def _on_sew_rate(self, msg: Float64) -> None:
        self._feed("mgaxos/sew_rate", self._logic.on_sew_rate, msg)

    def _on_scapula_rate(self, msg: Float64) -> None:
        self._feed("mgaxos/scapula_rate", self._logic.on_scapula_rate, msg)

    def _on_joy(self, msg: Joy) -> None:
        self._feed("joy", self._logic.on_joy, msg)

    def _on_status(self, msg: TpikStatus) -> None:
        self._feed("mgaxos/tpik_status", self._logic.on_status, msg)

    def _on_joint_state(self, msg: JointState) -> None:
        try:
            q = joint_state_to_configuration(msg.name, msg.position)
        except ValueError as exc:
            self._warn("joint_states", f"ignored joint state: {exc}")
            return
        self._logic.on_joint_state(q, time.monotonic())

    def _on_timer(self) -> None:
        try:
            out = self._logic.tick(time.monotonic())
        except Exception as exc:  # a timer callback must never kill the node
            self._warn("tick", f"teleop tick failed, nothing published: "
                               f"{type(exc).__name__}: {exc}")
            return
        if out.state != self._last_state:
            self.get_logger().info(f"teleop {out.state}")
            self._last_state = out.state
        if out.targets is not None:
            self._publish(out.targets)

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = parameter_changes(params, self._spec_names)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            merged = merge_parameters(self._specs, self._settings.values, changes)
            settings = build_teleop_settings(merged)
        except ParameterError as exc:
            self.get_logger().warning(f"parameter change rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if not any(k.startswith("link_lengths.") or k == "allow_out_of_range"
                   for k in changes):
            # same lengths: keep the model (and the targets anchored on it)
            settings = replace(settings, model=self._settings.model)
        old_rate = self._settings.config.rate_hz
        self._settings = settings
        self._logic.apply(settings)
        if settings.config.rate_hz != old_rate:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(settings.config.period, self._on_timer)
        for warning in settings.warnings:
            self.get_logger().warning(warning)
        self.get_logger().info(f"parameters applied: {changes}")
        return SetParametersResult(successful=True)


def main(args=None) -> None:
    """Entry point of ``ros2 run mgaxos_trajectory teleop_node``."""
    run_node(TeleopNode, on_exit=lambda n: n.publish_frozen(), args=args)


if __name__ == "__main__":
    main()

__all__ = ["TeleopNode", "main"]
