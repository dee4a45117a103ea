"""The whole MGAXOS system of Fig. 8 on one machine: command input, TPIK, servo.

    ros2 launch mgaxos_trajectory mgaxos.launch.py [input:=scenario|teleop]
        [scenario:=none|A|B] [autostart:=true] [use_servo_sim:=true]
        [robot_state_publisher:=false] [rviz:=false] [dds_localhost:=true] [log_level:=info]

Includes command.launch.py (``input:=scenario``, the default: trajectory_generator;
``input:=teleop``: the teleoperation node, hand controllers, docs/teleop.md) and
control.launch.py (tpik, servo_sim and, optionally, robot_state_publisher), with the parameter
files in config/. With ``input:=teleop scenario:=A`` the arm starts at scenario A's start pose
with its solver settings, driven by the hand controllers. ``rviz:=true`` also
starts RViz (rviz2 must be installed; add a RobotModel display on /robot_description with
fixed frame mgaxos_base).
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

LAUNCH = Path(get_package_share_directory("mgaxos_trajectory")) / "launch"

_ARGS = {
    "input": ("scenario", "scenario (trajectory generator) or teleop (hand controllers)"),
    "scenario": ("none", "A, B or none (goal mode / commands from elsewhere)"),
    "autostart": ("true", "play the scenario without waiting for ~/start"),
    "use_servo_sim": ("true", "start the simulated servo (false: real hardware)"),
    "robot_state_publisher": ("false", "start robot_state_publisher with the generated URDF"),
    "rviz": ("false", "start RViz (needs rviz2)"),
    "dds_localhost": ("true", "keep DDS on the loopback interface"),
    "log_level": ("info", "ROS log level"),
}


def generate_launch_description() -> LaunchDescription:
    args = [DeclareLaunchArgument(k, default_value=v, description=d)
            for k, (v, d) in _ARGS.items()]

    def forward(*names):
        return {n: LaunchConfiguration(n) for n in names}.items()

    return LaunchDescription([
        *args,
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH / "control.launch.py")),
            launch_arguments=forward("scenario", "use_servo_sim", "robot_state_publisher",
                                     "dds_localhost", "log_level"),
        ),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH / "command.launch.py")),
            launch_arguments=forward("input", "scenario", "autostart", "dds_localhost",
                                     "log_level"),
        ),
        Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
             condition=IfCondition(LaunchConfiguration("rviz"))),
    ])
