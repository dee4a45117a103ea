"""ROS 2 node ``tpik`` (control computer, Fig. 8): task commands in, joint velocities out.

A thin rclpy adapter over :class:`mgaxos_kinematics.control.TpikCore`; all decisions
(validation, hold, stop, parameter checks) are made there and unit-tested without ROS.

Interfaces (names relative to the node's namespace, all remappable):

=============================================  ================================================
``mgaxos/task_command`` (sub)                  mgaxos_msgs/msg/TaskCommand, absolute targets in
                                               ``mgaxos_base``; a malformed one is rejected (a
                                               throttled warning names the field) and the last
                                               valid one stays in force
``joint_states`` (sub)                         sensor_msgs/JointState, positions [rad] by name
``mgaxos/velocity_controller/commands`` (pub)  std_msgs/msg/Float64MultiArray, 8 joint
                                               velocities [rad/s] in JOINT_NAMES order (the
                                               ros2_control JointGroupVelocityController input)
``mgaxos/tpik_status`` (pub)                   mgaxos_msgs/msg/TpikStatus, once per cycle
``~/stop`` (srv, std_srvs/Trigger)             zero velocity on every joint until ``~/resume``
``~/resume`` (srv, std_srvs/Trigger)           release the stop; motion resumes on the next
                                               task command received after it
=============================================  ================================================

The control cycle runs at ``rate_hz`` (default 100 Hz) on the latest joint state and the
latest valid command. As its own process (``tpik_node``) the spin loop runs it at its deadlines
(``run_node(..., cycle=...)``: one wait-set rebuild a cycle instead of an rclpy timer's two);
a ``TpikNode()`` composed into another executor schedules it with an rclpy timer. It
publishes zero velocities (and says why in the status) when no command was received, the last
one is older than ``command_timeout``, the joint states are older than
``joint_state_timeout``, the node is stopped, or anything goes wrong. Every vector is checked
(finite, within the velocity limits) right before it is published.

Parameters: see :func:`mgaxos_kinematics.control.settings.tpik_param_specs` (defaults from dh.py,
limits.py and TpikConfig; deployment choices in config/tpik.yaml). ``ros2 param set`` of any of
them is validated as a whole new set and applied atomically, or rejected with a reason.
"""

from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from mgaxos_msgs.msg import TaskCommand, TpikStatus

from ..control import (
    BASE_FRAME_ID,
    STATE_NAMES,
    CommandRejected,
    TpikCore,
    build_tpik_settings,
    safe_velocities,
    status_fields,
    tpik_param_specs,
)
from ..dh import JOINT_NAMES, N_JOINTS
from .node_tools import (
    CallbackLoad,
    LogThrottle,
    ParameterError,
    declare_specs,
    integers_as_doubles,
    merge_parameters,
    parameter_changes,
    run_node,
    take_pending,
)

#: Queue depth of the task command subscription. Every callback empties the queue (see
#: ``_on_command``), so depth costs no latency; it only decides how long this process may be
#: kept off the CPU during a 1 kHz flood before a message is lost: 100 ms.
COMMAND_QUEUE_DEPTH = 100
#: Queue depth of the joint state subscription (only the newest one is used).
JOINT_STATE_QUEUE_DEPTH = 10
#: Most messages one callback takes from its queue before it lets the executor run the
#: control timer (a bound on how long one input can hold the loop: ~2000 x ~50 us = 0.1 s).
MAX_TAKE_PER_CALLBACK = 2000

def velocity_message(velocities) -> Float64MultiArray:
    """Float64MultiArray of 8 joint velocities [rad/s] in JOINT_NAMES order."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="joints", size=N_JOINTS, stride=N_JOINTS)]
    msg.data = [float(v) for v in velocities]
    return msg


class TpikNode(Node):
    """The TPIK velocity solver as a ROS 2 node (see the module docstring)."""

    def __init__(self, node_name: str = "tpik", *, timer: bool = True, **kwargs) -> None:
        """``timer=False``: no rclpy timer; whoever spins the node calls :meth:`control_cycle`
        at its deadlines (``main`` does, through ``run_node``)."""
        super().__init__(node_name, **kwargs)
        self._specs = tpik_param_specs()
        self._spec_names = {s.name for s in self._specs}
        values = declare_specs(self, self._specs)
        try:
            settings = build_tpik_settings(values)
        except ParameterError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise
        for warning in settings.warnings:
            self.get_logger().warning(warning)
        self._core = TpikCore(settings)
        self._throttle = LogThrottle(1.0)
        self._vel_pub = self.create_publisher(
            Float64MultiArray, "mgaxos/velocity_controller/commands", 10
        )
        self._status_pub = self.create_publisher(TpikStatus, "mgaxos/tpik_status", 10)
        self._load = CallbackLoad(time.monotonic)
        self._command_sub = self.create_subscription(
            TaskCommand, "mgaxos/task_command", self._on_command, COMMAND_QUEUE_DEPTH)
        self._joint_state_sub = self.create_subscription(
            JointState, "joint_states", self._on_joint_state, JOINT_STATE_QUEUE_DEPTH)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/resume", self._on_resume)
        # after the subscriptions (inputs queue, discovery proceeds) and before the timer: the
        # first solve compiles the numba kernels or loads them, which must not happen in the
        # first control cycle
        warm = self._core.warm_up()
        kernels = "compiled kernels" if settings.model.compiled else "numpy"
        self.get_logger().info(f"solver ready in {warm:.2f} s ({kernels})")
        self._timer = (self.create_timer(1.0 / settings.rate_hz, self._on_timer) if timer
                       else None)
        self._last_state: int | None = None
        self.add_pre_set_parameters_callback(integers_as_doubles(self._specs))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"TPIK at {settings.rate_hz:g} Hz, priority {list(settings.config.priority)}, "
            f"command timeout {settings.command_timeout:g} s, joint state timeout "
            f"{settings.joint_state_timeout:g} s"
        )

    # -- helpers ----------------------------------------------------------------------
    @property
    def core(self) -> TpikCore:
        return self._core

    def _warn_throttled(self, key: str, text: str) -> None:
        suppressed = self._throttle.check(key, time.monotonic())
        if suppressed is not None:
            extra = f" ({suppressed} similar suppressed)" if suppressed else ""
            self.get_logger().warning(text + extra)

    def _publish(self, out) -> None:
        v, problem = safe_velocities(out.velocities, self._core.settings.limits.max_velocity)
        if problem is not None:  # TpikCore already guarantees this; a second line of defence
            out.velocities, out.message = v, f"{problem}; holding"
        self._vel_pub.publish(velocity_message(v))
        status = TpikStatus()
        status.header.stamp = self.get_clock().now().to_msg()
        status.header.frame_id = BASE_FRAME_ID
        for key, value in status_fields(out, self._core).items():
            setattr(status, key, value)
        self._status_pub.publish(status)
        if out.state != self._last_state:
            self.get_logger().info(
                f"state {STATE_NAMES.get(out.state, out.state)}"
                + (f": {out.message}" if out.message else "")
            )
            self._last_state = out.state

    def publish_zero(self) -> None:
        """Publish one zero velocity command (used on stop and on shutdown)."""
        self._vel_pub.publish(velocity_message([0.0] * N_JOINTS))

    # -- callbacks ---------------------------------------------------------------------
    def _on_command(self, msg: TaskCommand) -> None:
        self._take_commands([msg])

    def _take_commands(self, taken: list) -> None:
        # Every queued command is handled here, oldest first, not one per executor wait: under
        # a flood of malformed commands the one valid command among them must not be lost to
        # a full queue, and the timer and joint states must keep their turn.
        t0 = time.monotonic()
        batch = [*taken, *take_pending(self._command_sub, MAX_TAKE_PER_CALLBACK)]
        if not batch:
            return
        stamp_now = self.get_clock().now().nanoseconds * 1e-9
        for m in batch:
            self._handle_command(m, time.monotonic(), stamp_now)
        self._load.add("task_command", len(batch), time.monotonic() - t0)

    def _handle_command(self, msg: TaskCommand, now: float, stamp_now: float) -> None:
        try:
            self._core.on_command(msg, now, stamp_now)
        except CommandRejected as exc:
            self._warn_throttled(
                f"command:{exc.field}",
                f"rejected task command: {exc}; the previous valid command stays in force "
                f"({self._core.rejected_commands} rejected so far)",
            )

    def _on_joint_state(self, msg: JointState) -> None:
        self._take_joint_states([msg])

    def _take_joint_states(self, taken: list) -> None:
        t0 = time.monotonic()
        batch = [*taken, *take_pending(self._joint_state_sub, MAX_TAKE_PER_CALLBACK)]
        if not batch:
            return
        for m in reversed(batch):  # the newest valid one counts; older ones are superseded
            try:
                self._core.on_joint_state(m.name, m.position, time.monotonic())
                break
            except ValueError as exc:
                self._warn_throttled("joint_state", f"ignored joint state: {exc}")
        self._load.add("joint_states", len(batch), time.monotonic() - t0)

    def _on_timer(self) -> None:
        self.control_cycle()

    def control_cycle(self) -> float:
        """One control cycle: inputs, solve, publish; returns the control period [s] in force."""
        # A cycle due runs before ready subscriptions (the executor runs a ready timer first,
        # and so does run_node's loop). After this process was kept off the CPU, the cycle
        # must decide on the inputs that queued meanwhile, not hold on the older ones as
        # stale: take them first (a take of an empty queue costs microseconds).
        self._take_commands([])
        self._take_joint_states([])
        t0 = time.monotonic()
        self._publish(self._core.tick(t0))
        self._load.add("control_cycle", 1, time.monotonic() - t0)
        return 1.0 / self._core.settings.rate_hz

    def log_callback_load(self) -> None:
        """Log where this node's time went, per input (on exit)."""
        self.get_logger().info(self._load.summary())

    def _on_stop(self, request, response):
        self._core.stop()
        self.publish_zero()
        self._publish(self._core.tick(time.monotonic()))
        response.success = True
        response.message = "stopped: zero velocity on every joint until ~/resume"
        self.get_logger().warning("stop requested: holding every joint at zero velocity")
        return response

    def _on_resume(self, request, response):
        was = self._core.stopped
        self._core.resume()
        response.success = True
        response.message = (
            "resumed: motion restarts with the next task command" if was else "was not stopped"
        )
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes = parameter_changes(params, self._spec_names)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            merged = merge_parameters(self._specs, self._core.settings.values, changes)
            settings = build_tpik_settings(merged)
        except ParameterError as exc:
            self.get_logger().warning(f"parameter change rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        old_rate = self._core.settings.rate_hz
        self._core.apply(settings)
        if settings.rate_hz != old_rate and self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / settings.rate_hz, self._on_timer)
        for warning in settings.warnings:
            self.get_logger().warning(warning)
        self.get_logger().info(f"parameters applied: {changes}")
        return SetParametersResult(successful=True)


def main(args=None) -> None:
    """Entry point of ``ros2 run mgaxos_kinematics tpik_node``."""
    run_node(lambda: TpikNode(timer=False), on_exit=_on_exit, args=args,
             cycle=TpikNode.control_cycle)


def _on_exit(node: TpikNode) -> None:
    node.publish_zero()  # first: the servo must not keep the last non-zero command
    node.log_callback_load()

if __name__ == "__main__":
    main()

__all__ = ["JOINT_NAMES", "TpikNode", "main", "velocity_message"]
