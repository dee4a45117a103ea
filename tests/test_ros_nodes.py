"""A light in-process test of the three ROS 2 nodes (skipped where rclpy or the built
mgaxos_msgs are not importable, e.g. in the plain `scripts/test.sh` run).

Under ROS 2 Jazzy, after `colcon build` and `source install/setup.bash`:

    python3 -m pytest tests/test_ros_nodes.py

DDS is kept on the loopback interface (the same settings as scripts/env.sh) in a domain of
its own. The launch_testing integration tests live in src/*/test/ and run under colcon test.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
os.environ.update({
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
    "CYCLONEDDS_URI": "file://" + str(ROOT / "config" / "cyclonedds-localhost.xml"),
    "ROS_DOMAIN_ID": os.environ.get("MGAXOS_TEST_DOMAIN_ID", "74"),
})
os.environ.pop("ROS_LOCALHOST_ONLY", None)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip(
    "mgaxos_msgs.msg", reason="mgaxos_msgs not built/sourced (colcon build; source install/…)"
)
pytest.importorskip("sensor_msgs.msg", reason="sensor_msgs not importable")
pytest.importorskip("std_srvs.srv", reason="std_srvs not importable")

from conftest import COMFORT_DEG, paper_model  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mgaxos_kinematics import control  # noqa: E402
from mgaxos_kinematics.dh import JOINT_NAMES  # noqa: E402
from mgaxos_kinematics.ros.tpik_node import TpikNode  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402
from mgaxos_servo_sim.ros.servo_node import ServoSimNode, servo_param_specs  # noqa: E402
from mgaxos_trajectory.ros.trajectory_node import (  # noqa: E402
    TrajectoryGeneratorNode,
    trajectory_param_specs,
)


def _yaml(name):
    return yaml.safe_load((ROOT / "config" / name).read_text())["/**"]["ros__parameters"]


def test_constants_match_the_messages():
    assert TaskCommand.BASE_FRAME_ID == control.BASE_FRAME_ID
    for name in ("HOLD_NO_COMMAND", "HOLD_STALE_COMMAND", "HOLD_STALE_JOINT_STATES",
                 "TRACKING", "STOPPED", "ERROR"):
        assert getattr(TpikStatus, f"STATE_{name}") == getattr(control, f"STATE_{name}")


def test_yaml_keys_are_declared_parameters():
    assert set(_yaml("tpik.yaml")) <= {s.name for s in control.tpik_param_specs()}
    assert set(_yaml("servo_sim.yaml")) <= {s.name for s in servo_param_specs()}
    flat = {k for k in _yaml("trajectory_generator.yaml")}
    assert flat <= {s.name for s in trajectory_param_specs()}


@pytest.fixture
def ros():
    """A private rclpy context with the three nodes and a test node on one executor."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    tpik_overrides = [Parameter(k, value=v) for k, v in _yaml("tpik.yaml").items()]
    servo_overrides = [Parameter(k, value=v) for k, v in _yaml("servo_sim.yaml").items()]
    nodes = {
        "tpik": TpikNode(context=ctx, parameter_overrides=tpik_overrides),
        "servo": ServoSimNode(context=ctx, parameter_overrides=servo_overrides),
        "gen": TrajectoryGeneratorNode(
            context=ctx, parameter_overrides=[Parameter("allow_out_of_range", value=True)]),
    }
    test = rclpy.create_node("test_ros_nodes", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    for n in (*nodes.values(), test):
        ex.add_node(n)
    got = {"js": None, "vel": [], "status": None}
    test.create_subscription(JointState, "joint_states", lambda m: got.__setitem__("js", m), 10)
    test.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                             lambda m: got["vel"].append(list(m.data)), 10)
    test.create_subscription(TpikStatus, "mgaxos/tpik_status",
                             lambda m: got.__setitem__("status", m), 10)
    pub = test.create_publisher(TaskCommand, "mgaxos/task_command", 10)

    def spin(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until is None

    yield SimpleRos(nodes, test, pub, got, spin)
    ex.shutdown()
    for n in (*nodes.values(), test):
        n.destroy_node()
    rclpy.shutdown(context=ctx)


class SimpleRos:
    def __init__(self, nodes, test, pub, got, spin):
        self.nodes, self.test, self.pub, self.got, self.spin = nodes, test, pub, got, spin


def _command(test_node, p, **kw):
    msg = TaskCommand()
    msg.header.stamp = test_node.get_clock().now().to_msg()
    msg.header.frame_id = "mgaxos_base"
    msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, p)
    msg.handle_position_active = True
    for k, v in kw.items():
        setattr(msg, k, v)
    return msg


def test_command_moves_the_arm_then_timeout_nan_stop_and_params(ros):
    model = paper_model()
    q0 = np.radians(COMFORT_DEG)
    p0 = model.forward(q0).handle_position
    target = p0 + np.array([0.0, -0.04, 0.03])
    assert ros.spin(3.0, lambda: ros.got["js"] is not None and ros.got["status"] is not None
                    and ros.got["status"].state == TpikStatus.STATE_HOLD_NO_COMMAND)

    # stream the command for 0.6 s: the handle moves toward the target
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        ros.pub.publish(_command(ros.test, target))
        ros.spin(0.02)
    q = np.array(ros.got["js"].position)
    err0 = np.linalg.norm(target - p0)
    err = np.linalg.norm(target - model.forward(q).handle_position)
    assert err < 0.3 * err0, (err, err0)
    st = ros.got["status"]
    assert st.state == TpikStatus.STATE_TRACKING and st.manipulability[1] > 0.0

    # a NaN command is rejected; the previous valid one stays in force
    rejected = ros.nodes["tpik"].core.rejected_commands
    ros.pub.publish(_command(ros.test, [math.nan, 0.0, 0.0]))
    ros.spin(0.05)
    assert ros.nodes["tpik"].core.rejected_commands == rejected + 1
    np.testing.assert_allclose(ros.nodes["tpik"].core.command.targets.handle_position, target)

    # no new command: the command timeout brings every velocity to zero
    assert ros.spin(1.0, lambda: ros.got["status"].state == TpikStatus.STATE_HOLD_STALE_COMMAND)
    ros.spin(0.05)
    assert ros.got["vel"][-1] == [0.0] * 8

    # stop service: zero velocity even with fresh commands, until resume
    client = ros.test.create_client(Trigger, "tpik/stop")
    assert client.wait_for_service(timeout_sec=2.0)
    fut = client.call_async(Trigger.Request())
    assert ros.spin(2.0, fut.done) and fut.result().success
    for _ in range(10):
        ros.pub.publish(_command(ros.test, p0))
        ros.spin(0.02)
    assert ros.got["status"].state == TpikStatus.STATE_STOPPED
    assert ros.got["vel"][-1] == [0.0] * 8

    # parameters: a bad set is rejected whole, a good one applied
    tpik = ros.nodes["tpik"]
    before = tpik.core.settings
    res = tpik.set_parameters_atomically([
        Parameter("manipulability_bound.rotation", value=0.3),
        Parameter("sew_fade_low", value=0.9), Parameter("sew_fade_high", value=0.5),
    ])
    assert not res.successful and "sew_fade" in res.reason
    assert tpik.core.settings is before
    assert tpik.get_parameter("manipulability_bound.rotation").value == 0.02
    res = tpik.set_parameters([Parameter("manipulability_bound.rotation", value=0.3)])[0]
    assert res.successful
    assert tpik.core.settings.config.manipulability_bounds[2] == 0.3
    res = tpik.set_parameters([Parameter("rate_hz", value=5000.0)])[0]
    assert not res.successful  # descriptor range
    res = tpik.set_parameters([Parameter("gain", value=5)])[0]  # an integer for a double
    assert res.successful and tpik.core.settings.config.gain == 5.0
    assert JOINT_NAMES == tuple(ros.got["js"].name)
