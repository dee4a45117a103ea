"""Command computer side of Fig. 8: the trajectory generator, or the teleoperation node.

    ros2 launch mgaxos_trajectory command.launch.py [input:=scenario|teleop]
        [scenario:=none|A|B|<path.yaml>] [autostart:=true] [trajectory_params:=<yaml>]
        [teleop_params:=<yaml>] [joy_params:=<yaml>] [dds_localhost:=true]
        [dds_interface:=<name> dds_peers:=<addr>[,<addr>...]] [log_level:=info]

``input:=scenario`` (default) starts the trajectory generator: ``scenario:=A|B`` plays
config/scenario_<name>.yaml (moving first to its start targets), ``scenario:=none`` follows
goals (goal.* parameters or the ~/goal topic). ``input:=teleop`` starts the teleoperation node
instead (hand controllers: /mgaxos/handle_twist, /joy, ...; docs/teleop.md) with
config/teleop.yaml and the gamepad mapping config/joy_xbox.yaml; a ``scenario`` then only
gives it the scenario's link lengths (the arm starts where control.launch.py puts it). Run it
with control.launch.py on the control computer, in the same ROS domain: on a real network with
``dds_interface:=<the interface facing it> dds_peers:=<both computers' addresses>``
(docs/two_machines.md; default: DDS on loopback).
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from mgaxos_trajectory.ros.launch_dds import dds_arguments

CONFIG = Path(get_package_share_directory("mgaxos_trajectory")) / "config"
INPUTS = ("scenario", "teleop")


def _teleop_overrides(scenario: str) -> dict:
    """The scenario's link lengths for the teleop node's model (none without a scenario)."""
    if scenario.lower() in ("", "none"):
        return {}
    from mgaxos_trajectory.scenario import load_scenario

    sc = load_scenario(scenario, CONFIG)
    params = {f"link_lengths.{k}": float(v) for k, v in sc.lengths.as_dict().items()}
    params["allow_out_of_range"] = bool(sc.allow_out_of_range)
    return params


def _setup(context):
    from mgaxos_trajectory.ros.launch_dds import dds_actions

    actions = dds_actions(context, CONFIG)
    source = LaunchConfiguration("input").perform(context).strip().lower()
    if source not in INPUTS:
        raise RuntimeError(f"input:={source!r}: must be one of {list(INPUTS)}")
    scenario = LaunchConfiguration("scenario").perform(context).strip() or "none"
    ros_args = ["--ros-args", "--log-level", LaunchConfiguration("log_level").perform(context)]
    if source == "teleop":
        params = [LaunchConfiguration("teleop_params").perform(context)]
        joy = LaunchConfiguration("joy_params").perform(context).strip()
        if joy:
            params.append(joy)
        params.append(_teleop_overrides(scenario))
        actions.append(Node(
            package="mgaxos_trajectory", executable="teleop_node", name="teleop",
            output="screen", parameters=params, arguments=ros_args,
        ))
        return actions
    autostart = LaunchConfiguration("autostart").perform(context).strip().lower() in ("true", "1")
    actions.append(Node(
        package="mgaxos_trajectory", executable="trajectory_generator_node",
        name="trajectory_generator", output="screen",
        parameters=[
            LaunchConfiguration("trajectory_params").perform(context),
            {"scenario": scenario, "autostart": autostart},
        ],
        arguments=ros_args,
    ))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("input", default_value="scenario",
                              description="scenario (trajectory generator) or teleop (hand "
                                          "controllers)"),
        DeclareLaunchArgument("scenario", default_value="none",
                              description="A, B, a scenario YAML path, or none (goal mode)"),
        DeclareLaunchArgument("autostart", default_value="true",
                              description="start playing without waiting for ~/start"),
        DeclareLaunchArgument("trajectory_params",
                              default_value=str(CONFIG / "trajectory_generator.yaml"),
                              description="parameter file of the trajectory generator"),
        DeclareLaunchArgument("teleop_params", default_value=str(CONFIG / "teleop.yaml"),
                              description="parameter file of the teleop node"),
        DeclareLaunchArgument("joy_params", default_value=str(CONFIG / "joy_xbox.yaml"),
                              description="gamepad mapping of the teleop node ('' = none)"),
        DeclareLaunchArgument("dds_localhost", default_value="true",
                              description="keep DDS on the loopback interface"),
        *dds_arguments(),
        DeclareLaunchArgument("log_level", default_value="info", description="ROS log level"),
        OpaqueFunction(function=_setup),
    ])
