"""MGAXOS trajectory generator and the paper's simulations (library part: no rclpy).

Trajectories and scenarios (paper Section VII):

* :mod:`.primitives` — time-parameterised task primitives (values and rates) and the composite
  :class:`Trajectory` whose ``sample(t, q, qd)`` gives the TPIK ``TaskTargets``;
* :mod:`.rhythm` — the scapula command from the upper-arm elevation (scapulohumeral rhythm);
* :mod:`.scenario` — scenarios as YAML data (``config/scenario_*.yaml``), validated
  (:mod:`.scenario_schema`: the checks of each section of the file);
* :mod:`.goal_logic` — the trajectory generator node's logic: single goals, its state machine.

Around them:

* :mod:`.teleop` — teleoperation: hand-controller inputs -> task targets, with anti-windup;
* :mod:`.console` — the operator console's decisions and its web server;
* :mod:`.sim` — the whole system in one process (trajectory or teleop -> TPIK -> servo
  simulator at 100 Hz) and the CLI ``mgaxos-sim``;
* :mod:`.output` — what a run writes: CSV, summary.json, the ROS 2 bag, figures, index.html.

Units: s, m, rad; vectors in the base frame 0 (z0 up, forward = -y0, right arm at x < 0).
"""

from .primitives import (
    LinearMove,
    PositionHold,
    RotationHold,
    ScalarHold,
    ScalarRamp,
    Slerp,
    TimeScaling,
    Trajectory,
    TrajectoryError,
)
from .rhythm import ScapulohumeralRhythm, through_poses, upper_arm_elevation
from .scenario import Scenario, ScenarioError, StartState, load_scenario, parse_scenario
from .sim.runner import BOUND_TOLERANCE, RunLog, run_scenario, summarize

__all__ = [
    "BOUND_TOLERANCE",
    "LinearMove",
    "PositionHold",
    "RotationHold",
    "RunLog",
    "ScalarHold",
    "ScalarRamp",
    "ScapulohumeralRhythm",
    "Scenario",
    "ScenarioError",
    "Slerp",
    "StartState",
    "TimeScaling",
    "Trajectory",
    "TrajectoryError",
    "load_scenario",
    "parse_scenario",
    "run_scenario",
    "summarize",
    "through_poses",
    "upper_arm_elevation",
]
