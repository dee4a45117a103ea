"""The DDS launch arguments shared by command.launch.py and control.launch.py.

``dds_interface:=<name> dds_peers:=<addr>[,<addr>...]`` put the launched nodes on a real
two-machine command/control split: a Cyclone DDS profile generated for that interface and
those peers (every host of the split, this one included;
:func:`mgaxos_kinematics.dds.network_dds_profile`) is written to the launch's log directory
and used by every node the launch file starts; multicast stays off. Without them (the
default) ``dds_localhost:=true`` keeps today's loopback profile
(config/cyclonedds-localhost.xml), and ``dds_localhost:=false`` leaves the environment as it
is. See docs/two_machines.md.
"""

from __future__ import annotations

from pathlib import Path

from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable, UnsetEnvironmentVariable
from launch.substitutions import LaunchConfiguration

from mgaxos_kinematics.dds import launch_dds_environment

__all__ = ["dds_actions", "dds_arguments"]


def dds_arguments() -> list[DeclareLaunchArgument]:
    """The ``dds_interface`` and ``dds_peers`` launch arguments (default: loopback)."""
    return [
        DeclareLaunchArgument(
            "dds_interface", default_value="",
            description="two-machine split: the network interface facing the other host "
                        "('' = loopback, see dds_localhost)"),
        DeclareLaunchArgument(
            "dds_peers", default_value="",
            description="two-machine split: every host's address, comma-separated, this "
                        "one's included (with dds_interface)"),
    ]


def dds_actions(context, config_dir) -> list:
    """Environment actions for the nodes of a launch file, from its DDS arguments.

    Raises:
        ValueError: ``dds_interface`` without ``dds_peers`` (or the reverse), or bad values.
    """
    from launch.logging import launch_config

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context).strip()

    set_env, unset = launch_dds_environment(
        Path(config_dir),
        localhost=arg("dds_localhost").lower() in ("true", "1", "yes"),
        interface=arg("dds_interface"),
        peers=arg("dds_peers"),
        out_dir=launch_config.log_dir,
    )
    return ([SetEnvironmentVariable(k, v) for k, v in set_env.items()]
            + [UnsetEnvironmentVariable(k) for k in unset])
