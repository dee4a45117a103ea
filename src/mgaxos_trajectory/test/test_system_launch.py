"""launch_testing integration test of the whole system: mgaxos.launch.py (scenario:=none).

Checked: the launch file brings up trajectory_generator, tpik and servo_sim; with the generator
idle the TPIK node holds; a task command published by the test (as `ros2 topic pub` would)
moves /joint_states toward it and the status shows manipulabilities; the command timeout then
holds the arm; a NaN command is rejected; a goal on /trajectory_generator/goal is reached
by a smooth move; the generator's stop service publishes HOLD commands; the TPIK stop service
zeroes every velocity. DDS stays on loopback, in domain 73.
"""

import math
import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 73)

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
from std_srvs.srv import Trigger  # noqa: E402

from mgaxos_kinematics import so3  # noqa: E402
from mgaxos_kinematics.dh import JOINT_NAMES, LinkLengths  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402

LAUNCH = Path(get_package_share_directory("mgaxos_trajectory")) / "launch" / "mgaxos.launch.py"


@pytest.mark.launch_test
def generate_test_description():
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        launch.actions.IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH)),
            launch_arguments={"scenario": "none"}.items(),
        ),
        launch_testing.actions.ReadyToTest(),
    ])


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


class TestSystem(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("system_test")
        cls.model = _model()
        cls.js = None
        cls.status = None
        cls.commands = []
        cls.velocities = []
        n = cls.node
        n.create_subscription(JointState, "joint_states", lambda m: setattr(cls, "js", m), 10)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status",
                              lambda m: setattr(cls, "status", m), 10)
        n.create_subscription(TaskCommand, "mgaxos/task_command", cls.commands.append, 100)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              lambda m: cls.velocities.append(list(m.data)), 100)
        cls.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        cls.goal_pub = n.create_publisher(TaskCommand, "trajectory_generator/goal", 10)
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

    def wait(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.01)
        self.fail(f"timed out waiting for {what}; status: {self.status}")

    def q(self):
        return np.array(self.js.position)

    def handle(self):
        return self.model.forward(self.q()).handle_position

    def command(self, p, nan=False, publisher=None):
        msg = TaskCommand()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = TaskCommand.BASE_FRAME_ID
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, p)
        if nan:
            msg.handle_position.z = math.nan
        msg.handle_position_active = True
        (publisher or self.cmd_pub).publish(msg)

    def call(self, name):
        client = self.node.create_client(Trigger, name)
        self.assertTrue(client.wait_for_service(timeout_sec=10.0), name)
        fut = client.call_async(Trigger.Request())
        self.wait(fut.done, 5.0, name)
        return fut.result()

    def test_1_nodes_up_and_holding(self):
        self.wait(lambda: self.js is not None and self.status is not None, 180.0,
                  "joint states and status")
        self.assertEqual(tuple(self.js.name), JOINT_NAMES)
        names = set()
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not {"tpik", "servo_sim",
                                              "trajectory_generator"} <= names:
            names = set(self.node.get_node_names())
            time.sleep(0.1)
        self.assertTrue({"tpik", "servo_sim", "trajectory_generator"} <= names, names)
        self.wait(lambda: self.status.state == TpikStatus.STATE_HOLD_NO_COMMAND, 5.0, "hold")
        self.assertEqual(self.commands, [])  # the idle generator publishes nothing

    def test_2_task_command_moves_joint_states(self):
        p0 = self.handle()
        target = p0 + np.array([0.03, -0.03, 0.03])
        err0 = np.linalg.norm(target - p0)
        t0 = time.monotonic()
        # 1.5 s of commands; up to 10 s only if a loaded host slows the loop down
        while time.monotonic() < t0 + 1.5 or (
                np.linalg.norm(target - self.handle()) >= 0.1 * err0
                and time.monotonic() < t0 + 10.0):
            self.command(target)
            time.sleep(0.02)
        err = np.linalg.norm(target - self.handle())
        self.assertLess(err, 0.1 * err0, f"{err:.4f} m left of {err0:.4f} m")
        st = self.status
        self.assertEqual(st.state, TpikStatus.STATE_TRACKING)
        self.assertTrue(all(m > 0 or math.isnan(m) for m in st.manipulability))
        self.assertGreater(st.manipulability[list(st.task_names).index("handle_position")], 0)
        # NaN command rejected, then the timeout holds the arm
        rejected = st.rejected_commands
        self.command(target, nan=True)
        self.wait(lambda: self.status.rejected_commands == rejected + 1, 5.0, "rejection")
        self.wait(lambda: self.status.state == TpikStatus.STATE_HOLD_STALE_COMMAND, 5.0,
                  "command timeout")
        time.sleep(0.05)
        self.assertEqual(self.velocities[-1], [0.0] * 8)
        q_a = self.q()
        time.sleep(0.3)
        np.testing.assert_allclose(self.q(), q_a, atol=1e-9)  # the arm stays put

    def test_3_goal_is_reached_smoothly(self):
        fk = self.model.forward(self.q())
        goal_p = fk.handle_position + np.array([0.0, -0.04, 0.0])
        msg = TaskCommand()
        msg.header.frame_id = TaskCommand.BASE_FRAME_ID
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, goal_p)
        x, y, z, w = so3.matrix_to_quaternion(fk.handle_rotation)
        o = msg.handle_orientation
        o.x, o.y, o.z, o.w = float(x), float(y), float(z), float(w)
        msg.handle_position_active = msg.handle_rotation_active = True
        n0 = len(self.commands)
        # published once: only after the generator's goal subscription is matched
        self.wait(lambda: self.goal_pub.get_subscription_count() > 0, 60.0, "goal subscriber")
        self.goal_pub.publish(msg)
        self.wait(lambda: np.linalg.norm(goal_p - self.handle()) < 0.003, 30.0, "goal reached")
        self.assertGreater(len(self.commands), n0 + 50)  # streamed by the generator
        speeds = [math.hypot(c.handle_linear_velocity.x, c.handle_linear_velocity.y,
                             c.handle_linear_velocity.z) for c in self.commands[n0:]]
        self.assertLessEqual(max(speeds), 0.05 + 1e-9)

    def test_4_generator_stop_publishes_hold(self):
        self.assertTrue(self.call("trajectory_generator/stop").success)
        self.wait(lambda: self.commands and not self.commands[-1].handle_position_active,
                  5.0, "hold command")
        # the HOLD command is tracked: zero velocity, no stale-command hold
        self.wait(lambda: self.status.state == TpikStatus.STATE_TRACKING
                  and self.velocities[-1] == [0.0] * 8, 5.0, "tracking the hold command")
        self.assertTrue(self.call("trajectory_generator/reset").success)
        self.wait(lambda: self.status.state == TpikStatus.STATE_HOLD_STALE_COMMAND, 5.0,
                  "hold after reset")

    def test_5_tpik_stop_service(self):
        target = self.handle() + np.array([0.0, 0.0, 0.05])
        for _ in range(10):
            self.command(target)
            time.sleep(0.02)
        self.assertTrue(self.call("tpik/stop").success)
        for _ in range(10):
            self.command(target)
            time.sleep(0.02)
        self.wait(lambda: self.status.state == TpikStatus.STATE_STOPPED
                  and self.velocities[-1] == [0.0] * 8, 5.0, "stopped at zero velocity")
        self.assertTrue(self.call("tpik/resume").success)

    def test_6_every_velocity_was_safe(self):
        v = np.array(self.velocities)
        self.assertTrue(np.all(np.isfinite(v)))
        self.assertLessEqual(float(np.max(np.abs(v))), 1.0 + 1e-9)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
