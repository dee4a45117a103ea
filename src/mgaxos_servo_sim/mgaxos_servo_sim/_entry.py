"""Console-script launcher of ``servo_sim_node`` (see :mod:`mgaxos_kinematics._entry`): a
one-line message and exit status 2 where ROS 2 is not sourced, else the node's ``main()``."""

from __future__ import annotations

from mgaxos_kinematics._entry import run_ros_node

__all__ = ["main"]


def main():
    """``servo_sim_node``."""
    return run_ros_node("mgaxos_servo_sim.ros.servo_node", "servo_sim_node")
