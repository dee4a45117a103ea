# shellcheck shell=bash
# Source this file (do not execute it) to keep ROS 2 / DDS traffic on this host:
#
#   source /opt/ros/jazzy/setup.bash    # when using ROS 2
#   source scripts/env.sh
#
# It exports
#   ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   ROS 2 discovers only processes on this host
#   RMW_IMPLEMENTATION=rmw_cyclonedds_cpp     the profile below is Cyclone DDS specific
#   CYCLONEDDS_URI=file://<repo>/config/cyclonedds-localhost.xml
#                                             loopback interface only, multicast off
#   ROS_DOMAIN_ID (kept if already set, else 0)
#
# For a real two-machine command/control split keep it sourced and give the launch files the
# interface and both machines' addresses (dds_interface:=<name> dds_peers:=<a>,<b>): their
# nodes then use a profile generated for that link, multicast off (docs/two_machines.md).
#
# Works from any cwd, in bash and zsh; safe under `set -euo pipefail`; idempotent.

if [ -n "${BASH_SOURCE:-}" ]; then
    _mgaxos_env_file="${BASH_SOURCE[0]}"
elif [ -n "${ZSH_VERSION:-}" ]; then
    # shellcheck disable=SC2296
    _mgaxos_env_file="${(%):-%x}"
else
    echo "scripts/env.sh: source it from bash or zsh" >&2
    # shellcheck disable=SC2317
    return 1 2>/dev/null || exit 1
fi

# Executed instead of sourced: the exports would be lost with the subshell.
if [ -n "${BASH_VERSION:-}" ] && [ "${BASH_SOURCE[0]}" = "$0" ]; then
    echo "scripts/env.sh must be sourced: source $0" >&2
    exit 1
fi

_mgaxos_root="$(CDPATH='' cd "$(dirname "$_mgaxos_env_file")/.." && pwd -P)"
_mgaxos_dds_xml="$_mgaxos_root/config/cyclonedds-localhost.xml"

if [ ! -f "$_mgaxos_dds_xml" ]; then
    echo "scripts/env.sh: missing $_mgaxos_dds_xml" >&2
    unset _mgaxos_env_file _mgaxos_root _mgaxos_dds_xml
    return 1
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
export CYCLONEDDS_URI="file://$_mgaxos_dds_xml"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
# ROS_LOCALHOST_ONLY is deprecated in Jazzy in favour of ROS_AUTOMATIC_DISCOVERY_RANGE; an old
# value left in the environment would only add a warning or a conflicting setting.
unset ROS_LOCALHOST_ONLY

unset _mgaxos_env_file _mgaxos_root _mgaxos_dds_xml
