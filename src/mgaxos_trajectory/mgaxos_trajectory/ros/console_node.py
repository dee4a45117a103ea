"""ROS 2 node ``console`` (command computer, Fig. 8): the operator console in the browser.

An rclpy node with an aiohttp web server in-process (:mod:`mgaxos_trajectory.console.server`,
its own thread); every decision is made by :class:`mgaxos_trajectory.console.logic.ConsoleLogic`
(no ROS, unit-tested). The page (docs/console.md) shows the arm in 3D, the TPIK status, and
offers jog, goal, Stop / Resume and the scenario player. Interfaces (relative names, remappable):

==========================================  =====================================================
``joint_states`` (sub)                      sensor_msgs/JointState: drawn with the model's FK
``mgaxos/tpik_status`` (sub)                mgaxos_msgs/TpikStatus: bars, state, flags
``mgaxos/velocity_controller/commands``     std_msgs/Float64MultiArray (sub): shown
``mgaxos/console/teleop_command`` (sub)     TaskCommand of the teleop node (remapped to here)
``mgaxos/console/generator_command`` (sub)  TaskCommand of the trajectory generator (remapped)
``mgaxos/task_command`` (pub)               the selected source's commands, forwarded as they
                                            are: the TPIK node validates them as any other
``mgaxos/handle_twist`` (pub)               geometry_msgs/TwistStamped: the jog, to teleop
``mgaxos/sew_rate``, ``mgaxos/scapula_rate`` std_msgs/Float64: the phi and xi jogs, to teleop
``trajectory_generator/goal`` (pub)         TaskCommand: the page's goal form
clients (std_srvs/Trigger)                  ``tpik/stop``, ``tpik/resume``,
                                            ``trajectory_generator/{start,stop,reset}``
==========================================  =====================================================

Page requests arrive on the web thread; they are handed to the executor through a queue and a
guard condition, so every ROS call is made on the executor's thread, without waiting for a
timer. If this node dies the TPIK node gets no commands and holds (its command timeout), and
teleop freezes its targets (its input timeout).
"""

from __future__ import annotations

import math
import queue
import sys
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    CommandRejected,
    command_to_targets,
    joint_state_to_configuration,
)
from mgaxos_kinematics.dh import JOINT_NAMES
from mgaxos_kinematics.ros.node_tools import LogThrottle, ParameterError, declare_specs, run_node
from mgaxos_msgs.msg import TaskCommand, TpikStatus
from mgaxos_trajectory.console.logic import Action, ConsoleLogic
from mgaxos_trajectory.console.protocol import (
    arm_json,
    command_targets_json,
    json_safe,
    status_json,
)
from mgaxos_trajectory.console.server import ConsoleServer, find_three_dir, find_web_dir
from mgaxos_trajectory.console.settings import (
    build_console_settings,
    console_param_specs,
    console_url,
)

SERVICES = {
    "tpik_stop": "tpik/stop",
    "tpik_resume": "tpik/resume",
    "generator_start": "trajectory_generator/start",
    "generator_stop": "trajectory_generator/stop",
    "generator_reset": "trajectory_generator/reset",
}
#: joint states older than this are shown as stale on the page [s]
STALE_AFTER = 0.5


class ConsoleNode(Node):
    """The operator console (see the module docstring)."""

    def __init__(self, node_name: str = "console", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        try:
            self._settings = build_console_settings(declare_specs(self, console_param_specs()))
        except ParameterError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise
        s = self._settings
        for warning in s.warnings:
            self.get_logger().info(f"model: {warning}")
        self._model = s.model
        self._model.evaluate(np.zeros((1, len(JOINT_NAMES))))  # compile / load kernels now
        self._logic = ConsoleLogic(s.config, s.token)
        self._throttle = LogThrottle(2.0)
        self._q: np.ndarray | None = None
        self._q_time = -math.inf
        self._qd: list[float] | None = None
        self._status: dict | None = None
        self._velocity: list[float] | None = None
        self._target: dict | None = None
        self._forwarded = {"teleop": 0, "generator": 0}

        self._twist_pub = self.create_publisher(TwistStamped, "mgaxos/handle_twist", 10)
        self._sew_pub = self.create_publisher(Float64, "mgaxos/sew_rate", 10)
        self._scapula_pub = self.create_publisher(Float64, "mgaxos/scapula_rate", 10)
        self._command_pub = self.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        self._goal_pub = self.create_publisher(TaskCommand, "trajectory_generator/goal", 10)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, 10)
        self.create_subscription(TpikStatus, "mgaxos/tpik_status", self._on_status, 10)
        self.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                                 self._on_velocity, 10)
        self.create_subscription(TaskCommand, "mgaxos/console/teleop_command",
                                 self._on_teleop_command, 10)
        self.create_subscription(TaskCommand, "mgaxos/console/generator_command",
                                 self._on_generator_command, 10)
        self._triggers = {k: self.create_client(Trigger, v) for k, v in SERVICES.items()}

        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._wake = self.create_guard_condition(self._drain)
        self.create_timer(0.02, self._on_tick)
        self.create_timer(1.0 / s.values["state_rate_hz"], self._on_state_timer)

        web_dir = find_web_dir(s.values["web_dir"])
        three_dir = find_three_dir(web_dir, s.values["three_dir"])
        if three_dir is None:
            self.get_logger().error(
                "three.js not found: run `npm ci` in src/mgaxos_trajectory/web, then rebuild "
                "(the page will show no 3D view)")
        self._server = ConsoleServer(web_dir, three_dir, s.bind, s.port, self._on_request,
                                     self._on_disconnect, self._hello)
        try:
            port = self._server.start()
        except OSError as exc:
            self.get_logger().fatal(f"cannot serve on {s.bind}:{s.port}: {exc}")
            raise
        url = console_url(s.bind, port, s.token)
        self.url = url
        if s.values["url_file"]:
            Path(s.values["url_file"]).write_text(url + "\n")
        access = ("control actions need the token" if s.token
                  else "this computer only; no token needed")
        self.get_logger().info(f"operator console on {s.bind}:{port} ({access}); open {url}")
        if s.token:
            self.get_logger().info(f"console token: {s.token}")
        print(f"\nMGAXOS operator console: open {url}\n", file=sys.stderr, flush=True)

    # -- web thread -> executor -------------------------------------------------------
    def _on_request(self, client: int, req) -> None:
        self._requests.put(("request", client, req, time.monotonic()))
        self._wake.trigger()

    def _on_disconnect(self, client: int) -> None:
        self._requests.put(("disconnect", client, None, time.monotonic()))
        self._wake.trigger()

    def _drain(self) -> None:
        while True:
            try:
                kind, client, req, now = self._requests.get_nowait()
            except queue.Empty:
                return
            if kind == "request":
                self._run(self._logic.handle(client, req, now))
            else:
                self._run(self._logic.disconnected(client))

    def _hello(self) -> dict:
        s = self._settings
        c = s.config
        return json_safe({
            "token_required": bool(s.token),
            "joint_names": list(JOINT_NAMES),
            "base_frame": BASE_FRAME_ID,
            "lengths": s.model.lengths.as_dict(),
            "jog": {"linear_speed": c.jog_linear_speed, "angular_speed": c.jog_angular_speed,
                    "sew_rate": c.jog_sew_rate, "scapula_rate": c.jog_scapula_rate,
                    "repeat_period": min(0.025, c.jog_timeout / 4)},
            "three": self._server.three_dir is not None,
        })

    # -- actions ----------------------------------------------------------------------
    def _run(self, actions: list[Action]) -> None:
        for a in actions:
            if a.kind == "jog":
                self._publish_jog(a)
            elif a.kind == "call":
                self._call(a)
            elif a.kind == "goal":
                self._send_goal(a)
            elif a.kind == "reply" and a.client is not None:
                self._reply(a.client, a.id, a.ok, a.message)

    def _reply(self, client: int, rid, ok: bool, message: str) -> None:
        self._server.send(client, {"type": "reply", "id": rid, "ok": bool(ok),
                                   "message": message})

    def _publish_jog(self, a: Action) -> None:
        msg = TwistStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = a.frame
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in a.linear)
        msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (
            float(v) for v in a.angular)
        self._twist_pub.publish(msg)
        self._sew_pub.publish(Float64(data=float(a.sew)))
        self._scapula_pub.publish(Float64(data=float(a.scapula)))

    def _call(self, a: Action) -> None:
        client = self._triggers[a.name]
        if not client.service_is_ready():
            text = f"/{SERVICES[a.name]} is not available"
            if a.name == "tpik_stop":
                text = "STOP FAILED: " + text
                self.get_logger().error(text)
            if a.client is not None:
                self._reply(a.client, a.id, False, text)
            return
        future = client.call_async(Trigger.Request())

        def done(f, a=a):
            try:
                resp = f.result()
                ok, text = bool(resp.success), str(resp.message)
            except Exception as exc:
                ok, text = False, f"{type(exc).__name__}: {exc}"
            if a.client is not None:
                self._reply(a.client, a.id, ok, f"/{SERVICES[a.name]}: {text}")

        future.add_done_callback(done)
        self.get_logger().info(f"console: /{SERVICES[a.name]} called")

    def _send_goal(self, a: Action) -> None:
        """The page's goal as a TaskCommand for the trajectory generator: targets not given
        keep their measured values (orientation, scapula), so the move changes only what the
        operator asked for; checked with the TPIK node's validation before it is sent."""
        if self._q is None:
            self._reply(a.client, a.id, False, "refused: no joint states yet")
            return
        fk = self._model.forward(self._q)
        g = a.goal
        msg = TaskCommand()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = BASE_FRAME_ID
        p = g.get("handle_position", fk.handle_position)
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = (
            float(v) for v in p)
        msg.handle_position_active = True
        quat = g.get("handle_orientation")
        if quat is None:
            quat = so3.matrix_to_quaternion(fk.handle_rotation)
        (msg.handle_orientation.x, msg.handle_orientation.y, msg.handle_orientation.z,
         msg.handle_orientation.w) = (float(v) for v in quat)
        msg.handle_rotation_active = True
        msg.scapula_elevation = float(g.get("scapula", self._q[0]))
        msg.scapula_active = True
        if "sew_angle" in g:
            msg.sew_angle = float(g["sew_angle"])
            msg.sew_active = True
        try:
            command_to_targets(msg, self._model.limits)
        except CommandRejected as exc:
            self._reply(a.client, a.id, False, f"refused: {exc}")
            return
        self._goal_pub.publish(msg)
        self._logic.goal_sent()
        # a goal is an explicit request to move: resume a generator paused by Stop (either
        # order of goal and start ends with the new goal running)
        self._call(Action("call", name="generator_start"))
        self._reply(a.client, a.id, True, "goal sent to the trajectory generator")
        self.get_logger().info(f"console: goal {json_safe({k: v for k, v in g.items()})}")

    # -- ROS inputs -------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            self._q = joint_state_to_configuration(msg.name, msg.position)
        except ValueError as exc:
            if self._throttle.check("joint_state", time.monotonic()) is not None:
                self.get_logger().warning(f"ignored joint state: {exc}")
            return
        self._q_time = time.monotonic()
        try:
            self._qd = list(joint_state_to_configuration(msg.name, msg.velocity))
        except ValueError:
            self._qd = None

    def _on_status(self, msg: TpikStatus) -> None:
        self._status = status_json(msg)
        self._logic.on_tpik_state(msg.state)

    def _on_velocity(self, msg: Float64MultiArray) -> None:
        self._velocity = json_safe(list(msg.data))

    def _teleop_anchored(self, msg: TaskCommand) -> bool:
        if self._q is None or not (msg.handle_position_active and msg.handle_rotation_active):
            return False
        o = msg.handle_orientation
        try:
            R = so3.quaternion_to_matrix([o.x, o.y, o.z, o.w])
        except ValueError:
            return False
        fk = self._model.forward(self._q)
        p = msg.handle_position
        return self._logic.anchored([p.x, p.y, p.z], R, fk.handle_position, fk.handle_rotation)

    def _on_teleop_command(self, msg: TaskCommand) -> None:
        now = time.monotonic()
        anchored = self._teleop_anchored(msg) if self._logic.source == "priming" else True
        if self._logic.on_teleop_command(anchored, now):
            self._forward(msg, "teleop")

    def _on_generator_command(self, msg: TaskCommand) -> None:
        if self._logic.on_generator_command():
            self._forward(msg, "generator")

    def _forward(self, msg: TaskCommand, source: str) -> None:
        self._command_pub.publish(msg)
        self._forwarded[source] += 1
        self._target = command_targets_json(msg)

    # -- timers -----------------------------------------------------------------------
    def _on_tick(self) -> None:
        self._run(self._logic.tick(time.monotonic()))

    def _on_state_timer(self) -> None:
        if self._server.clients == 0:
            return
        now = time.monotonic()
        state = {
            "type": "state",
            "time": time.time(),
            "joint_state_age": None if self._q is None else now - self._q_time,
            "joints_stale": self._q is None or now - self._q_time > STALE_AFTER,
            "arm": None if self._q is None else arm_json(self._model, self._q),
            "joint_velocity": self._qd,
            "velocity_command": self._velocity,
            "status": self._status,
            "target": self._target,
            "source": self._logic.source,
            "jogging": self._logic.jog_owner,
            "stopped": self._logic.tpik_stopped,
        }
        self._server.broadcast(json_safe(state))

    # -- shutdown ---------------------------------------------------------------------
    def shutdown_console(self) -> None:
        """Stop any jog (zero rates) and close the web server."""
        if self._logic.jog_owner is not None:
            self._publish_jog(Action("jog"))
        self._server.stop()

    def destroy_node(self):
        self._server.stop()
        return super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run mgaxos_trajectory console_node``."""
    run_node(ConsoleNode, on_exit=lambda n: n.shutdown_console(), args=args)


if __name__ == "__main__":
    main()

__all__ = ["ConsoleNode", "main"]
