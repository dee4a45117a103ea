"""Console-script launchers of ``trajectory_generator_node`` and ``teleop_node`` (see
:mod:`mgaxos_kinematics._entry`): a one-line message and exit status 2 where ROS 2 is not
sourced, else the node's ``main()``."""

from __future__ import annotations

from mgaxos_kinematics._entry import run_ros_node

__all__ = ["main", "teleop_main"]


def main():
    """``trajectory_generator_node``."""
    return run_ros_node("mgaxos_trajectory.ros.trajectory_node", "trajectory_generator_node")


def teleop_main():
    """``teleop_node``."""
    return run_ros_node("mgaxos_trajectory.ros.teleop_node", "teleop_node")
