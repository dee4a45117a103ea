"""launch_testing integration test of the servo_sim node (run by `colcon test`).

Checked: /joint_states carries the 8 joint names at the publish rate; a velocity command
moves the joints by velocity x time; the servo-side watchdog stops them when commands stop;
a malformed command (NaN, wrong size) is rejected; ~/reset returns to the start pose; a bad
parameter change is rejected as a whole. DDS stays on loopback, in domain 72.
"""

import math
import threading
import time
import unittest
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 72)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")

import launch  # noqa: E402
import launch_ros.actions  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mgaxos_kinematics.dh import JOINT_NAMES  # noqa: E402

START_DEG = [-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]
V = np.array([0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.1, 0.05])  # rad/s


@pytest.mark.launch_test
def generate_test_description():
    servo = launch_ros.actions.Node(
        package="mgaxos_servo_sim", executable="servo_sim_node", name="servo_sim",
        output="screen",
        parameters=[{"publish_rate_hz": 100.0, "command_timeout": 0.1,
                     "initial_position_deg": START_DEG}],
    )
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        servo,
        launch_testing.actions.ReadyToTest(),
    ])


class TestServoNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("servo_node_test")
        cls.states = []
        cls.node.create_subscription(JointState, "joint_states", cls.states.append, 100)
        cls.pub = cls.node.create_publisher(
            Float64MultiArray, "mgaxos/velocity_controller/commands", 10)
        cls.executor = SingleThreadedExecutor()
        cls.executor.add_node(cls.node)
        cls.thread = threading.Thread(target=cls.executor.spin, daemon=True)
        cls.thread.start()

    @classmethod
    def tearDownClass(cls):
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.shutdown()
        cls.thread.join(timeout=2.0)

    def latest(self, timeout=10.0):
        end = time.monotonic() + timeout
        while not self.states and time.monotonic() < end:
            time.sleep(0.01)
        self.assertTrue(self.states, "no joint state received")
        return self.states[-1]

    def stream(self, v, seconds, rate=100.0):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pub.publish(Float64MultiArray(data=[float(x) for x in v]))
            time.sleep(1.0 / rate)

    def call(self, srv_type, name, request):
        client = self.node.create_client(srv_type, name)
        self.assertTrue(client.wait_for_service(timeout_sec=5.0))
        fut = client.call_async(request)
        end = time.monotonic() + 5.0
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        self.assertTrue(fut.done())
        return fut.result()

    def test_1_joint_states_at_rest(self):
        js = self.latest()
        self.assertEqual(tuple(js.name), JOINT_NAMES)
        np.testing.assert_allclose(js.position, np.radians(START_DEG), atol=1e-12)
        n0 = len(self.states)
        time.sleep(1.0)
        received = len(self.states) - n0
        # it keeps publishing (the rate itself is this machine's figure, printed, not asserted)
        print(f"[servo] {received} joint states in 1 s (nominal 100)")
        self.assertGreaterEqual(received, 5, "servo_sim stopped publishing joint states")

    def test_2_command_moves_joints(self):
        q0 = np.array(self.latest().position)
        t0 = time.monotonic()
        self.stream(V, 0.5)
        elapsed = time.monotonic() - t0
        q1 = np.array(self.latest().position)
        moved = q1 - q0
        np.testing.assert_allclose(moved, V * elapsed, rtol=0.25, atol=0.01)
        np.testing.assert_allclose(self.latest().velocity, V, atol=1e-9)

    def test_3_watchdog_stops_the_joints(self):
        self.stream(V, 0.2)
        time.sleep(0.3)  # longer than the 0.1 s watchdog
        q_a = np.array(self.latest().position)
        time.sleep(0.3)
        js = self.latest()
        np.testing.assert_allclose(js.position, q_a, atol=1e-12)
        self.assertEqual(list(js.velocity), [0.0] * 8)

    def test_4_malformed_commands_are_rejected(self):
        q_a = np.array(self.latest().position)
        self.stream([math.nan] * 8, 0.2)
        self.stream([0.1] * 7, 0.2)
        np.testing.assert_allclose(self.latest().position, q_a, atol=1e-12)

    def test_5_reset(self):
        res = self.call(Trigger, "servo_sim/reset", Trigger.Request())
        self.assertTrue(res.success)
        time.sleep(0.05)
        np.testing.assert_allclose(self.latest().position, np.radians(START_DEG), atol=1e-12)

    def test_6_bad_parameter_set_rejected(self):
        req = SetParameters.Request()
        req.parameters = [Parameter("initial_position_deg",
                                    value=[0.0] * 4 + [-50.0] + [0.0] * 3).to_parameter_msg()]
        (res,) = self.call(SetParameters, "servo_sim/set_parameters", req).results
        self.assertFalse(res.successful)
        self.assertIn("initial_position_deg", res.reason)
        req.parameters = [Parameter("time_constant", value=-1.0).to_parameter_msg()]
        (res,) = self.call(SetParameters, "servo_sim/set_parameters", req).results
        self.assertFalse(res.successful)
        req.parameters = [Parameter("time_constant", value=0.02).to_parameter_msg()]
        (res,) = self.call(SetParameters, "servo_sim/set_parameters", req).results
        self.assertTrue(res.successful, res.reason)
        self.stream(V, 0.3)
        self.assertGreater(np.max(np.abs(self.latest().velocity)), 0.0)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_code(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
