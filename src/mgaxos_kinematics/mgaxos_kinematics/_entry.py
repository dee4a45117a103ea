"""Console-script launchers of the ROS 2 nodes (``tpik_node`` here; ``servo_sim_node`` and
``trajectory_generator_node`` in their packages' ``_entry`` modules).

The node modules import rclpy at their top, so in an environment without ROS 2 (a plain venv)
running one ended in a ``ModuleNotFoundError`` traceback. A launcher checks first and says
what is missing in one line, exit status 2; otherwise it imports the node module and runs its
``main()``, unchanged.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

__all__ = ["ROS_NOT_SOURCED", "main", "run_ros_node"]

ROS_NOT_SOURCED = "ROS 2 Jazzy is not sourced: source /opt/ros/jazzy/setup.bash"


def run_ros_node(module: str, script: str):
    """Run ``module.main()``, or print why the node cannot start and return 2."""
    if importlib.util.find_spec("rclpy") is None:
        print(f"{script}: {ROS_NOT_SOURCED}", file=sys.stderr)
        return 2
    try:
        node = importlib.import_module(module)
    except ImportError as exc:  # e.g. mgaxos_msgs not built, or rclpy of another Python
        print(
            f"{script}: cannot start: {exc} (build the workspace with colcon build and "
            "source install/setup.bash after /opt/ros/jazzy/setup.bash)",
            file=sys.stderr,
        )
        return 2
    return node.main()


def main():
    """``tpik_node``."""
    return run_ros_node("mgaxos_kinematics.ros.tpik_node", "tpik_node")
