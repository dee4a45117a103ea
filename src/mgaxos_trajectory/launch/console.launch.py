"""The operator console in the browser, with the system it drives (docs/console.md).

    ros2 launch mgaxos_trajectory console.launch.py [port:=8080] [bind:=127.0.0.1]
        [token:=<secret>] [control:=true] [scenario:=A|B|none] [scapula_mode:=rate|rhythm]
        [url_file:=<path>] [dds_localhost:=true] [log_level:=info]

Starts, on this machine:

* with ``control:=true`` (default) the control computer's side, control.launch.py: ``tpik``
  and ``servo_sim`` configured for ``scenario`` (default A: the arm starts at scenario A's
  start pose with its lengths and bounds); ``control:=false`` leaves it to another machine
  in the same ROS domain (then also ``dds_localhost:=false``, README);
* ``teleop`` (the hand-controller node, config/teleop.yaml, the gamepad mapping, the
  scenario's lengths; ``scapula_mode:=rate`` so that the page's xi jog drives the scapula);
* ``trajectory_generator`` in goal mode (``scenario:=none`` for it; the scenario's lengths):
  the page's goal form and scenario player;
* ``console``: the web page on ``http://<bind>:<port>/`` (the URL is printed).

teleop's and the generator's task commands are remapped to ``/mgaxos/console/*_command``: the
console forwards one of them to ``/mgaxos/task_command`` (console.logic.ConsoleLogic: the
mux), so the two never fight over the arm. ``bind`` other than a loopback address opens the
page to a network; every control action then needs the token (``token:=`` or a random one,
printed at start-up).
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    IncludeLaunchDescription,
    OpaqueFunction,
    SetEnvironmentVariable,
)
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

SHARE = Path(get_package_share_directory("mgaxos_trajectory"))
CONFIG = SHARE / "config"
LAUNCH = SHARE / "launch"
TELEOP_COMMAND = "/mgaxos/console/teleop_command"
GENERATOR_COMMAND = "/mgaxos/console/generator_command"


def _arg(context, name: str) -> str:
    return LaunchConfiguration(name).perform(context).strip()


def _true(context, name: str) -> bool:
    return _arg(context, name).lower() in ("true", "1", "yes")


def _lengths(scenario: str) -> dict:
    """Model parameters (link lengths) of every node: the scenario's, else config/tpik.yaml's."""
    from mgaxos_kinematics.dh import LENGTH_RANGES
    from mgaxos_trajectory.goal_logic import read_parameter_file

    if scenario.lower() not in ("", "none"):
        from mgaxos_trajectory.scenario import load_scenario

        sc = load_scenario(scenario, CONFIG)
        params = {f"link_lengths.{k}": float(v) for k, v in sc.lengths.as_dict().items()}
        params["allow_out_of_range"] = bool(sc.allow_out_of_range)
        return params
    tpik = read_parameter_file(CONFIG / "tpik.yaml", "tpik")
    params = {k: float(tpik[k]) for k in (f"link_lengths.{n}" for n in LENGTH_RANGES) if k in tpik}
    params["allow_out_of_range"] = bool(tpik.get("allow_out_of_range", False))
    return params


def _setup(context):
    from mgaxos_trajectory.goal_logic import loopback_dds_environment

    actions = []
    if _true(context, "dds_localhost"):
        for key, value in loopback_dds_environment(CONFIG).items():
            actions.append(SetEnvironmentVariable(key, value))
    scenario = _arg(context, "scenario") or "none"
    log_level = _arg(context, "log_level")
    ros_args = ["--ros-args", "--log-level", log_level]
    lengths = _lengths(scenario)
    if _true(context, "control"):
        actions.append(IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH / "control.launch.py")),
            launch_arguments={"scenario": scenario,
                              "dds_localhost": _arg(context, "dds_localhost"),
                              "log_level": log_level}.items(),
        ))
    actions.append(Node(
        package="mgaxos_trajectory", executable="teleop_node", name="teleop", output="screen",
        parameters=[str(CONFIG / "teleop.yaml"), str(CONFIG / "joy_xbox.yaml"), lengths,
                    {"scapula_mode": _arg(context, "scapula_mode")}],
        remappings=[("mgaxos/task_command", TELEOP_COMMAND)], arguments=ros_args,
    ))
    actions.append(Node(
        package="mgaxos_trajectory", executable="trajectory_generator_node",
        name="trajectory_generator", output="screen",
        parameters=[str(CONFIG / "trajectory_generator.yaml"),
                    {"scenario": "none", "autostart": True, **lengths}],
        remappings=[("mgaxos/task_command", GENERATOR_COMMAND)], arguments=ros_args,
    ))
    port = _arg(context, "port")
    try:
        port_value = int(port)
    except ValueError:
        raise RuntimeError(f"port:={port!r}: must be an integer (0: any free port)") from None
    actions.append(Node(
        package="mgaxos_trajectory", executable="console_node", name="console", output="screen",
        parameters=[{"bind": _arg(context, "bind"), "port": port_value,
                     "token": _arg(context, "token"), "url_file": _arg(context, "url_file"),
                     **lengths}],
        remappings=[("mgaxos/console/teleop_command", TELEOP_COMMAND),
                    ("mgaxos/console/generator_command", GENERATOR_COMMAND)],
        arguments=ros_args,
    ))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("port", default_value="8080",
                              description="TCP port of the page (0: any free port)"),
        DeclareLaunchArgument("bind", default_value="127.0.0.1",
                              description="address to serve on; not loopback: control needs "
                                          "the token"),
        DeclareLaunchArgument("token", default_value="",
                              description="token for control actions ('' = random when bound "
                                          "to a network, none on loopback)"),
        DeclareLaunchArgument("control", default_value="true",
                              description="also start tpik + servo_sim (false: another "
                                          "machine runs them)"),
        DeclareLaunchArgument("scenario", default_value="A",
                              description="A, B or none: lengths, bounds and start pose"),
        DeclareLaunchArgument("scapula_mode", default_value="rate",
                              description="teleop scapula: rate (xi jog) or rhythm"),
        DeclareLaunchArgument("url_file", default_value="",
                              description="write the page's URL to this file"),
        DeclareLaunchArgument("dds_localhost", default_value="true",
                              description="keep DDS on the loopback interface"),
        DeclareLaunchArgument("log_level", default_value="info", description="ROS log level"),
        OpaqueFunction(function=_setup),
    ])
