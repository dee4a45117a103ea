"""The TPIK node's decisions, without rclpy: what a joint is told to do, and why.

``ros/tpik_node.py`` is a thin rclpy adapter over this subpackage; everything here is plain
Python, unit-tested without ROS (tests/test_control.py):

* :mod:`.commands`: validation of the node's inputs (task commands, joint states; the other
  command senders check their commands with it too) and the last check of every velocity
  vector before it is published;
* :mod:`.settings`: the node's parameters (defaults from ``dh.py``, ``limits.py`` and
  ``TpikConfig``) and the settings built from a whole, validated parameter set;
* :mod:`.core`: :class:`TpikCore` (freshness gate, stop latch, solver call) and the status
  fields of each cycle.

The names below are re-exported here so that a user need not know which module holds which.
"""

from .commands import (
    BASE_FRAME_ID,
    MAX_ANGULAR_RATE,
    MAX_LINEAR_RATE,
    MAX_STAMP_LEAD,
    MAX_TARGET_DISTANCE,
    STATUS_TASK_NAMES,
    ClockSkew,
    CommandRejected,
    ValidatedCommand,
    command_to_targets,
    joint_state_to_configuration,
    safe_velocities,
)
from .core import (
    STATE_ERROR,
    STATE_HOLD_NO_COMMAND,
    STATE_HOLD_STALE_COMMAND,
    STATE_HOLD_STALE_JOINT_STATES,
    STATE_NAMES,
    STATE_STOPPED,
    STATE_TRACKING,
    TickOutput,
    TpikCore,
    status_fields,
)
from .settings import MAX_JOINT_SPEED_CAP, TpikSettings, build_tpik_settings, tpik_param_specs

__all__ = [
    "BASE_FRAME_ID",
    "MAX_ANGULAR_RATE",
    "MAX_JOINT_SPEED_CAP",
    "MAX_LINEAR_RATE",
    "MAX_STAMP_LEAD",
    "MAX_TARGET_DISTANCE",
    "STATE_ERROR",
    "STATE_HOLD_NO_COMMAND",
    "STATE_HOLD_STALE_COMMAND",
    "STATE_HOLD_STALE_JOINT_STATES",
    "STATE_NAMES",
    "STATE_STOPPED",
    "STATE_TRACKING",
    "STATUS_TASK_NAMES",
    "ClockSkew",
    "CommandRejected",
    "TickOutput",
    "TpikCore",
    "TpikSettings",
    "ValidatedCommand",
    "build_tpik_settings",
    "command_to_targets",
    "joint_state_to_configuration",
    "safe_velocities",
    "status_fields",
    "tpik_param_specs",
]
