"""launch_testing integration test: mgaxos.launch.py scenario:=A plays the paper's Scenario A.

Checked: the launch file configures the control side for the scenario (the servo starts at the
start configuration found by inverse kinematics, the TPIK node gets the scenario's bounds), the
generator starts by itself and the handle moves forward (-y0) at 1 cm/s with the other tasks
held, and the status reports the four manipulabilities. DDS stays on loopback, in domain 75.
"""

import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 75)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

import launch  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from mgaxos_kinematics.dh import JOINT_NAMES, LinkLengths  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TpikStatus  # noqa: E402

LAUNCH = Path(get_package_share_directory("mgaxos_trajectory")) / "launch" / "mgaxos.launch.py"


@pytest.mark.launch_test
def generate_test_description():
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        launch.actions.IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH)),
            launch_arguments={"scenario": "A"}.items(),
        ),
        launch_testing.actions.ReadyToTest(),
    ])


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


class TestScenarioA(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("scenario_a_test")
        cls.model = _model()
        cls.states = []
        cls.status = None
        cls.velocities = []
        n = cls.node
        n.create_subscription(JointState, "joint_states", cls.states.append, 100)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status",
                              lambda m: setattr(cls, "status", m), 10)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              lambda m: cls.velocities.append(list(m.data)), 100)
        cls.executor = SingleThreadedExecutor()
        cls.executor.add_node(n)
        cls.thread = threading.Thread(target=cls.executor.spin, daemon=True)
        cls.thread.start()

    @classmethod
    def tearDownClass(cls):
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.shutdown()
        cls.thread.join(timeout=2.0)

    def test_scenario_a_runs(self):
        end = time.monotonic() + 180.0  # a cold start compiles numba kernels
        while time.monotonic() < end and (
                not self.states or self.status is None
                or self.status.state != TpikStatus.STATE_TRACKING):
            time.sleep(0.02)
        self.assertIsNotNone(self.status, "no TPIK status")
        self.assertEqual(self.status.state, TpikStatus.STATE_TRACKING, self.status)
        self.assertEqual(tuple(self.states[-1].name), JOINT_NAMES)
        # the servo started at the scenario's start configuration
        p_first = self.model.forward(np.array(self.states[0].position)).handle_position
        np.testing.assert_allclose(p_first, [-0.2, -0.4, 0.0], atol=2e-3)
        t0, p0 = time.monotonic(), self.model.forward(
            np.array(self.states[-1].position)).handle_position
        time.sleep(3.0)
        dt = time.monotonic() - t0
        p1 = self.model.forward(np.array(self.states[-1].position)).handle_position
        dy = p1[1] - p0[1]
        self.assertAlmostEqual(dy / dt, -0.01, delta=0.003)  # 1 cm/s forward
        self.assertLess(abs(p1[0] - p0[0]), 2e-3)
        self.assertLess(abs(p1[2] - p0[2]), 2e-3)
        st = self.status
        self.assertEqual(list(st.manipulability_bound), [0.02] * 4)
        self.assertTrue(all(m > 0.02 for m in st.manipulability), list(st.manipulability))
        self.assertTrue(all(st.task_active))
        v = np.array(self.velocities)
        self.assertTrue(np.all(np.isfinite(v)) and float(np.max(np.abs(v))) <= 1.0 + 1e-9)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
