"""ROS 2 node ``servo_sim``: the simulated exoskeleton velocity servo (Fig. 8).

A thin rclpy adapter over :class:`mgaxos_servo_sim.servo.ServoSimulator`: it takes joint
velocity commands [rad/s], integrates them on the wall clock and publishes the joint states.
Real hardware under ros2_control (a JointGroupVelocityController plus joint_state_broadcaster)
replaces it without any change to the other nodes.

Interfaces (relative names, remappable):

=============================================  ================================================
``mgaxos/velocity_controller/commands`` (sub)  std_msgs/msg/Float64MultiArray: 8 joint
                                               velocities [rad/s] in JOINT_NAMES order; a
                                               malformed one (wrong size, NaN) is rejected by
                                               the simulator and the previous one stays in
                                               force until the watchdog expires it
``joint_states`` (pub)                         sensor_msgs/JointState at ``publish_rate_hz``:
                                               names JOINT_NAMES, position [rad], velocity
                                               [rad/s] (measured: with the configured noise)
``~/reset`` (srv, std_srvs/Trigger)            back to ``initial_position_deg``, at rest
=============================================  ================================================

Servo-side watchdog: a command older than ``command_timeout`` [s] is replaced by zero velocity
(ServoConfig.command_timeout), whatever the TPIK node does.

Parameters (defaults from ServoConfig, dh.HOME_POSE and limits.JointLimits, never restated;
deployment choices in config/servo_sim.yaml):

* ``publish_rate_hz`` [Hz]: joint state rate; the simulator is advanced to the wall clock at
  each tick and before each command. Changeable at run time.
* ``rate_hz`` [Hz]: internal integration substep rate of the simulator.
* ``time_constant`` [s], ``noise_std`` [rad], ``velocity_noise_std`` [rad/s], ``seed``
  (-1 = fresh entropy), ``command_timeout`` [s], ``max_acceleration`` [rad/s^2] (0 = none).
* ``initial_position_deg`` [DEGREES], 8 values in JOINT_NAMES order (used at start and on
  ``~/reset``).

Changing any parameter but ``publish_rate_hz`` at run time rebuilds the simulator at the
current true position, at rest and without a command (the next command restarts it; a new
``initial_position_deg`` is used by the next ``~/reset``); an invalid set is rejected as a whole
with the simulator's reason.
"""

from __future__ import annotations

import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from mgaxos_kinematics.dh import HOME_POSE, JOINT_NAMES
from mgaxos_kinematics.limits import JointLimits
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
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator

#: Longest wall-clock gap the simulator is advanced over in one go [s]: after a longer stall
#: of this process (debugger, suspend) the simulated arm does not jump.
MAX_ADVANCE = 0.5


def servo_param_specs() -> list[ParamSpec]:
    """Parameters of the servo node; defaults from ServoConfig and dh.HOME_POSE."""
    cfg = ServoConfig()
    return [
        ParamSpec("publish_rate_hz", 100.0, "joint state publish rate [Hz]", 1.0, 1000.0),
        ParamSpec("rate_hz", float(cfg.rate_hz), "internal integration rate [Hz]", 1.0, 1e5),
        ParamSpec("time_constant", float(cfg.time_constant),
                  "velocity tracking time constant [s] (0 = ideal servo)", 0.0, 10.0),
        ParamSpec("noise_std", float(cfg.noise_std),
                  "Gaussian noise on the reported positions [rad]", 0.0, 0.1),
        ParamSpec("velocity_noise_std", float(cfg.velocity_noise_std),
                  "Gaussian noise on the reported velocities [rad/s]", 0.0, 1.0),
        ParamSpec("seed", -1 if cfg.seed is None else int(cfg.seed),
                  "noise seed (-1 = fresh entropy)", -1, 2**31 - 1),
        ParamSpec("command_timeout", float(cfg.command_timeout),
                  "servo-side watchdog: zero velocity when the last command is older [s]",
                  0.001, 10.0),
        ParamSpec("max_acceleration", 0.0 if cfg.max_acceleration is None
                  else float(np.max(cfg.max_acceleration)),
                  "joint acceleration limit [rad/s^2] (0 = unlimited)", 0.0, 1000.0),
        ParamSpec("initial_position_deg", [float(x) for x in np.degrees(HOME_POSE)],
                  "initial joint positions [deg], 8 values in joint order "
                  f"({', '.join(JOINT_NAMES)})"),
    ]


def build_simulator(values: dict) -> ServoSimulator:
    """A new simulator for a whole parameter set; ParameterError with the reason if invalid."""
    acc = values["max_acceleration"]
    seed = values["seed"]
    try:
        config = ServoConfig(
            rate_hz=values["rate_hz"],
            time_constant=values["time_constant"],
            noise_std=values["noise_std"],
            velocity_noise_std=values["velocity_noise_std"],
            seed=None if seed < 0 else int(seed),
            command_timeout=values["command_timeout"],
            max_acceleration=None if acc == 0.0 else acc,
        )
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    q0 = values["initial_position_deg"]
    if len(q0) != len(JOINT_NAMES):
        raise ParameterError(
            f"initial_position_deg: expected {len(JOINT_NAMES)} values, got {len(q0)}"
        )
    try:
        return ServoSimulator(JointLimits(), config, np.radians(q0))
    except ValueError as exc:
        raise ParameterError(f"initial_position_deg: {exc}") from None


class ServoSimNode(Node):
    """Simulated velocity servo node (see the module docstring)."""

    def __init__(self, node_name: str = "servo_sim", **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._specs = servo_param_specs()
        self._spec_names = {s.name for s in self._specs}
        self._values = merge_parameters(self._specs, {}, declare_specs(self, self._specs))
        try:
            self._sim = build_simulator(self._values)
        except ParameterError as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise
        self._throttle = LogThrottle(1.0)
        self._last_wall = time.monotonic()
        self._pub = self.create_publisher(JointState, "joint_states", 10)
        self.create_subscription(
            Float64MultiArray, "mgaxos/velocity_controller/commands", self._on_command, 10
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._timer = self.create_timer(1.0 / self._values["publish_rate_hz"], self._on_timer)
        self.add_pre_set_parameters_callback(integers_as_doubles(self._specs))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"servo simulator: joint states at {self._values['publish_rate_hz']:g} Hz, "
            f"integration at {self._sim.config.rate_hz:g} Hz, watchdog "
            f"{self._sim.config.command_timeout:g} s, start "
            f"{[round(x, 2) for x in self._values['initial_position_deg']]} deg"
        )

    @property
    def simulator(self) -> ServoSimulator:
        return self._sim

    def _advance(self) -> None:
        """Advance the simulator to the wall clock (at most MAX_ADVANCE at a time)."""
        now = time.monotonic()
        dt = min(max(now - self._last_wall, 0.0), MAX_ADVANCE)
        self._last_wall = now
        if dt > 0.0:
            self._sim.advance(dt)

    def _on_command(self, msg: Float64MultiArray) -> None:
        self._advance()  # the command takes effect from now
        if not self._sim.command(list(msg.data)):
            suppressed = self._throttle.check("command", time.monotonic())
            if suppressed is not None:
                self.get_logger().warning(
                    f"rejected velocity command: {self._sim.last_rejection}"
                    + (f" ({suppressed} similar suppressed)" if suppressed else "")
                )

    def _on_timer(self) -> None:
        self._advance()
        self.publish_state()

    def publish_state(self) -> None:
        state = self._sim.state()
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        msg.position = [float(x) for x in state.position]
        msg.velocity = [float(x) for x in state.velocity]
        self._pub.publish(msg)

    def _on_reset(self, request, response):
        self._sim.reset()
        self._last_wall = time.monotonic()
        self.publish_state()
        response.success = True
        response.message = (
            f"reset to {[round(x, 3) for x in self._values['initial_position_deg']]} deg, at rest"
        )
        return response

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = parameter_changes(params, self._spec_names)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            merged = merge_parameters(self._specs, self._values, changes)
            rebuild = any(k != "publish_rate_hz" for k in changes)
            new_sim = build_simulator(merged)  # validates the set even if not used
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._advance()
        if rebuild:
            new_sim.reset(self._sim.state().true_position)  # continue from where the arm is
            self._sim = new_sim
        if merged["publish_rate_hz"] != self._values["publish_rate_hz"]:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / merged["publish_rate_hz"], self._on_timer)
        self._values = merged
        self.get_logger().info(f"parameters applied: {changes}")
        return SetParametersResult(successful=True)


def main(args=None) -> None:
    """Entry point of ``ros2 run mgaxos_servo_sim servo_sim_node``."""
    run_node(ServoSimNode, args=args)

if __name__ == "__main__":
    main()

__all__ = ["MAX_ADVANCE", "ServoSimNode", "build_simulator", "main", "servo_param_specs"]
