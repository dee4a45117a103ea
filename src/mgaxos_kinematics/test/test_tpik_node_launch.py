"""launch_testing integration test of the tpik node (run by `colcon test`).

The test process plays the servo: it integrates the node's velocity commands and publishes
/joint_states, so the loop is closed without the servo package. Checked: hold without a
command, a command moves the arm toward it, a NaN command is rejected while the previous one
stays in force, the command timeout and stale joint states bring every velocity to zero, the
stop service zeroes velocities until resume, `ros2 param set`-style changes are applied or
rejected whole, and no published velocity is ever non-finite or over its limit.

DDS stays on the loopback interface, in a domain of its own (71).
"""

import math
import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 71)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

import launch  # noqa: E402
import launch_ros.actions  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mgaxos_kinematics.dh import JOINT_NAMES, LinkLengths  # noqa: E402
from mgaxos_kinematics.limits import JointLimits  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402

Q0 = np.radians([-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0])
LIMITS = JointLimits()


@pytest.mark.launch_test
def generate_test_description():
    tpik = launch_ros.actions.Node(
        package="mgaxos_kinematics", executable="tpik_node", name="tpik", output="screen",
        parameters=[{"allow_out_of_range": True, "command_timeout": 0.2,
                     "joint_state_timeout": 0.1, "rate_hz": 100.0}],
    )
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        tpik,
        launch_testing.actions.ReadyToTest(),
    ])


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


class TestTpikNode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("tpik_node_test")
        cls.model = _model()
        cls.q = Q0.copy()
        cls.v = np.zeros(8)
        cls.servo_on = True
        cls.status = None
        cls.velocities = []
        cls.bad_velocities = []
        cls.lock = threading.Lock()
        n = cls.node
        cls.js_pub = n.create_publisher(JointState, "joint_states", 10)
        cls.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              cls._on_velocity, 10)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", cls._on_status, 10)
        n.create_timer(0.01, cls._servo_tick)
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

    # -- the fake servo and the recorders -------------------------------------------------
    @classmethod
    def _on_velocity(cls, msg):
        v = np.array(msg.data)
        with cls.lock:
            if v.shape != (8,) or not np.all(np.isfinite(v)) or np.any(
                    np.abs(v) > LIMITS.max_velocity * (1 + 1e-9)):
                cls.bad_velocities.append(v)
            cls.v = v if v.shape == (8,) else np.zeros(8)
            cls.velocities.append(v)

    @classmethod
    def _on_status(cls, msg):
        cls.status = msg

    @classmethod
    def _servo_tick(cls):
        if not cls.servo_on:
            return
        with cls.lock:
            cls.q = np.clip(cls.q + 0.01 * cls.v, LIMITS.lower, LIMITS.upper)
            q = cls.q.copy()
        msg = JointState()
        msg.header.stamp = cls.node.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        msg.position = [float(x) for x in q]
        cls.js_pub.publish(msg)

    # -- helpers ---------------------------------------------------------------------------
    def command(self, p, nan=False):
        msg = TaskCommand()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = "mgaxos_base"
        x, y, z = (float(c) for c in p)
        msg.handle_position.x, msg.handle_position.y = (math.nan if nan else x), y
        msg.handle_position.z = z
        msg.handle_position_active = True
        return msg

    def stream(self, p, seconds, nan=False, rate=50.0):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cmd_pub.publish(self.command(p, nan))
            time.sleep(1.0 / rate)

    def stream_until_tracking(self, p, timeout=10.0):
        """Stream ``p`` until the node reports TRACKING (at once, unless the host is loaded)."""
        end = time.monotonic() + timeout
        self.stream(p, 0.2)
        while self.status.state != TpikStatus.STATE_TRACKING and time.monotonic() < end:
            self.stream(p, 0.05)
        self.assertEqual(self.status.state, TpikStatus.STATE_TRACKING)

    def wait_state(self, state, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.status is not None and self.status.state == state:
                return self.status
            time.sleep(0.005)
        self.fail(f"state {state} not reached; last status: {self.status}")

    def call(self, srv_type, name, request, timeout=5.0):
        client = self.node.create_client(srv_type, name)
        self.assertTrue(client.wait_for_service(timeout_sec=timeout), name)
        fut = client.call_async(request)
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        self.assertTrue(fut.done(), f"{name} did not answer")
        return fut.result()

    def handle(self):
        with self.lock:
            return self.model.forward(self.q.copy()).handle_position

    def target(self, dy=-0.04, dz=0.03):
        return self.model.forward(Q0).handle_position + np.array([0.0, dy, dz])

    # -- tests (run in name order) ------------------------------------------------------------
    def test_1_holds_without_a_command(self):
        # a cold start (clean clone, loaded host) compiles the numba kernels first: minutes
        st = self.wait_state(TpikStatus.STATE_HOLD_NO_COMMAND, timeout=180.0)
        self.assertEqual(list(st.task_names),
                         ["scapula", "handle_position", "handle_rotation", "sew"])
        time.sleep(0.05)
        with self.lock:
            self.assertTrue(self.velocities)
            self.assertEqual(list(self.velocities[-1]), [0.0] * 8)

    def test_2_command_moves_toward_it(self):
        target = self.target()
        err0 = np.linalg.norm(target - self.handle())
        end = time.monotonic() + 10.0  # about 1 s; more only on a heavily loaded machine
        self.stream(target, 1.0)
        while np.linalg.norm(target - self.handle()) >= 0.2 * err0 and time.monotonic() < end:
            self.stream(target, 0.2)
        err = np.linalg.norm(target - self.handle())
        self.assertLess(err, 0.2 * err0, f"error {err:.4f} m from {err0:.4f} m")
        st = self.status
        self.assertEqual(st.state, TpikStatus.STATE_TRACKING)
        self.assertGreater(st.manipulability[1], 0.0)
        self.assertTrue(st.task_active[1])

    def test_3_nan_rejected_previous_stays(self):
        target = self.target(dy=-0.02, dz=0.05)
        self.stream(target, 0.3)
        rejected = self.status.rejected_commands
        t_last_valid = time.monotonic()
        self.stream(target, 0.1, nan=True)
        # the previous valid command is still in force (tracking, not holding) ...
        self.assertEqual(self.status.state, TpikStatus.STATE_TRACKING)
        end = time.monotonic() + 5.0  # the count arrives with the next statuses
        while self.status.rejected_commands < rejected + 4 and time.monotonic() < end:
            time.sleep(0.01)
        self.assertGreaterEqual(self.status.rejected_commands, rejected + 4)
        # ... and the rejected ones do not refresh its timeout
        self.stream(target, 0.3, nan=True)
        self.wait_state(TpikStatus.STATE_HOLD_STALE_COMMAND)
        self.assertGreater(time.monotonic() - t_last_valid, 0.2)

    def test_4_command_timeout_zeroes_velocities(self):
        self.stream(self.target(), 0.3)
        self.wait_state(TpikStatus.STATE_HOLD_STALE_COMMAND)
        time.sleep(0.05)
        with self.lock:
            self.assertEqual(list(self.velocities[-1]), [0.0] * 8)

    def test_5_stale_joint_states_zero_velocities(self):
        try:
            type(self).servo_on = False
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                self.cmd_pub.publish(self.command(self.target(dy=0.02)))
                time.sleep(0.02)
            st = self.wait_state(TpikStatus.STATE_HOLD_STALE_JOINT_STATES)
            self.assertIn("joint states", st.message)
            with self.lock:
                self.assertEqual(list(self.velocities[-1]), [0.0] * 8)
        finally:
            type(self).servo_on = True

    def test_6_stop_service(self):
        target = self.target(dy=-0.06)
        self.stream_until_tracking(target)
        res = self.call(Trigger, "tpik/stop", Trigger.Request())
        self.assertTrue(res.success)
        self.stream(target, 0.05)
        with self.lock:
            self.assertEqual(list(self.velocities[-1]), [0.0] * 8)
        self.assertEqual(self.status.state, TpikStatus.STATE_STOPPED)
        self.stream(target, 0.2)  # commands do not release the stop
        self.assertEqual(self.status.state, TpikStatus.STATE_STOPPED)
        self.assertTrue(self.call(Trigger, "tpik/resume", Trigger.Request()).success)
        self.stream_until_tracking(target)

    def _set(self, *params):
        req = SetParameters.Request()
        req.parameters = [Parameter(n, value=v).to_parameter_msg() for n, v in params]
        return self.call(SetParameters, "tpik/set_parameters", req).results

    def _get(self, name):
        req = GetParameters.Request(names=[name])
        value = self.call(GetParameters, "tpik/get_parameters", req).values[0]
        return value.double_value

    def test_7_parameter_changes_apply_or_are_rejected(self):
        (ok,) = self._set(("manipulability_bound.position", 0.03))
        self.assertTrue(ok.successful, ok.reason)
        self.assertAlmostEqual(self._get("manipulability_bound.position"), 0.03)
        (bad,) = self._set(("sew_fade_low", 0.9))  # above sew_fade_high: invalid set
        self.assertFalse(bad.successful)
        self.assertIn("sew_fade", bad.reason)
        self.assertAlmostEqual(self._get("sew_fade_low"), 0.03)
        (bad,) = self._set(("rate_hz", 5000.0))  # out of the descriptor's range
        self.assertFalse(bad.successful)
        (ok,) = self._set(("gain", 8))  # an integer for a double, as `ros2 param set` sends
        self.assertTrue(ok.successful, ok.reason)
        self.assertEqual(self._get("gain"), 8.0)
        (bad,) = self._set(("joints.elbow_flexion.upper", -1.0))  # upper below lower
        self.assertFalse(bad.successful)
        self.assertIn("elbow_flexion", bad.reason)
        self.stream_until_tracking(self.target())  # still running normally

    def test_8_no_unsafe_velocity_was_ever_published(self):
        with self.lock:
            self.assertGreater(len(self.velocities), 100)
            self.assertEqual(self.bad_velocities, [])


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_code(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
