"""Control computer side of Fig. 8: the TPIK node and the simulated velocity servo.

    ros2 launch mgaxos_trajectory control.launch.py [scenario:=none|A|B] [use_servo_sim:=true]
        [tpik_params:=<yaml>] [servo_params:=<yaml>] [robot_state_publisher:=false]
        [dds_localhost:=true] [dds_interface:=<name> dds_peers:=<addr>[,<addr>...]]
        [log_level:=info]

* ``tpik`` (mgaxos_kinematics/tpik_node) with config/tpik.yaml;
* ``servo_sim`` (mgaxos_servo_sim/servo_sim_node) with config/servo_sim.yaml, unless
  ``use_servo_sim:=false`` (real hardware under ros2_control subscribes
  /mgaxos/velocity_controller/commands and publishes /joint_states instead);
* ``robot_state_publisher`` with the URDF generated from the D-H table for the TPIK node's
  link lengths, when ``robot_state_publisher:=true`` (RViz then shows the arm).

``scenario:=A|B`` gives the TPIK node the scenario's lengths and solver settings and starts the
simulated servo at the scenario's start configuration (inverse kinematics of its start
targets), so the run is the paper's. ``dds_localhost:=true`` (default) keeps DDS on the loopback
interface for the started nodes (as scripts/env.sh does). On a real two-machine split pass
``dds_interface:=<the interface facing the command computer> dds_peers:=<both computers'
addresses>``: the nodes then use a Cyclone profile generated for them, that interface only,
multicast off (docs/two_machines.md); ``dds_localhost:=false`` leaves DDS as configured outside.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from mgaxos_trajectory.ros.launch_dds import dds_arguments

CONFIG = Path(get_package_share_directory("mgaxos_trajectory")) / "config"


def _true(context, name: str) -> bool:
    return LaunchConfiguration(name).perform(context).strip().lower() in ("true", "1", "yes")


def _setup(context):
    import warnings

    from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengths
    from mgaxos_kinematics.urdf import build_urdf
    from mgaxos_trajectory.goal_logic import (
        read_parameter_file,
        scenario_servo_parameters,
        scenario_tpik_parameters,
    )
    from mgaxos_trajectory.ros.launch_dds import dds_actions
    from mgaxos_trajectory.scenario import load_scenario

    actions = dds_actions(context, CONFIG)
    tpik_params = LaunchConfiguration("tpik_params").perform(context)
    servo_params = LaunchConfiguration("servo_params").perform(context)
    log_level = LaunchConfiguration("log_level").perform(context)
    scenario = LaunchConfiguration("scenario").perform(context).strip()
    tpik_overrides, servo_overrides = {}, {}
    if scenario.lower() not in ("", "none"):
        sc = load_scenario(scenario, CONFIG)
        model = sc.build_model()
        start = sc.resolve_start(model)
        tpik_overrides = scenario_tpik_parameters(sc)
        servo_overrides = scenario_servo_parameters(sc, start.q)
        actions.append(LogInfo(msg=f"control side configured for scenario {sc.name}"))

    ros_args = ["--ros-args", "--log-level", log_level]
    actions.append(Node(
        package="mgaxos_kinematics", executable="tpik_node", name="tpik", output="screen",
        parameters=[tpik_params, tpik_overrides], arguments=ros_args,
    ))
    if _true(context, "use_servo_sim"):
        actions.append(Node(
            package="mgaxos_servo_sim", executable="servo_sim_node", name="servo_sim",
            output="screen", parameters=[servo_params, servo_overrides], arguments=ros_args,
        ))
    if _true(context, "robot_state_publisher"):
        values = {**read_parameter_file(tpik_params, "tpik"), **tpik_overrides}
        defaults = LinkLengths()
        lengths = LinkLengths(**{
            n: float(values.get(f"link_lengths.{n}", getattr(defaults, n)))
            for n in LENGTH_RANGES
        })
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            urdf = build_urdf(lengths, allow_out_of_range=bool(values.get("allow_out_of_range")))
        actions.append(Node(
            package="robot_state_publisher", executable="robot_state_publisher",
            name="robot_state_publisher", output="screen",
            parameters=[{"robot_description": urdf}], arguments=ros_args,
        ))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value="none",
                              description="A, B or none: configure TPIK and servo for a scenario"),
        DeclareLaunchArgument("tpik_params", default_value=str(CONFIG / "tpik.yaml"),
                              description="parameter file of the TPIK node"),
        DeclareLaunchArgument("servo_params", default_value=str(CONFIG / "servo_sim.yaml"),
                              description="parameter file of the servo simulator"),
        DeclareLaunchArgument("use_servo_sim", default_value="true",
                              description="start the simulated servo (false: real hardware)"),
        DeclareLaunchArgument("robot_state_publisher", default_value="false",
                              description="start robot_state_publisher with the generated URDF"),
        DeclareLaunchArgument("dds_localhost", default_value="true",
                              description="keep DDS on the loopback interface"),
        *dds_arguments(),
        DeclareLaunchArgument("log_level", default_value="info", description="ROS log level"),
        OpaqueFunction(function=_setup),
    ])
