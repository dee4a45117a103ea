"""launch_testing integration test of the teleoperation node on real nodes.

mgaxos.launch.py input:=teleop scenario:=A: teleop, tpik and servo_sim, the arm at scenario
A's start pose with its solver settings. Checked (behaviour only, never this machine's speed:
generous timeouts, no rate thresholds):

1. nodes up; with no input the teleop node publishes targets frozen at the measured pose
   (frame mgaxos_base, rates zero) and the arm stays put;
2. anti-windup: a -y twist pushes the handle into scenario A's workspace boundary (the TPIK
   status reports handle_position reconstructing) and keeps pushing for 6 s; the published
   target never leads the measured handle by more than max_lead (without anti-windup it would
   run 60 cm ahead); reversed, the handle comes back at once (1 cm within 3 s; a wound-up
   target would hold it at the boundary for 6 s);
3. input timeout: input_timeout after the last twist the targets are frozen (constant, zero
   rates) at the measured pose and the arm stops;
4. motion in the commanded direction for a TwistStamped in mgaxos_base and in mgaxos_handle,
   an unstamped Twist, the SEW rate topic and a gamepad (Joy with the dead-man held; nothing
   with it released);
5. bad input on every topic (NaN/inf, absurd magnitude, wrong frame ids, Joy arrays too
   short, bad buttons) moves nothing and is refused with a warning on /rosout naming the
   field;
6. no published task command was ever non-finite or refused by the TPIK node, no velocity
   command ever non-finite or over its limit.

DDS stays on the loopback interface, in a domain of its own (77).
"""

import math
import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 77)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

import launch  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from geometry_msgs.msg import Twist, TwistStamped  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState, Joy  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402

from mgaxos_kinematics.control import CommandRejected, command_to_targets  # noqa: E402
from mgaxos_kinematics.dh import LinkLengths  # noqa: E402
from mgaxos_kinematics.limits import JointLimits  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402
from mgaxos_trajectory.teleop.settings import TeleopConfig  # noqa: E402

LAUNCH = Path(get_package_share_directory("mgaxos_trajectory")) / "launch" / "mgaxos.launch.py"
LIMITS = JointLimits()
CFG = TeleopConfig()  # config/teleop.yaml restates these defaults
MAX_LEAD = CFG.max_lead[1]  # handle position [m]
RATE = 50.0  # input stream rate [Hz], as `ros2 topic pub -r 50`
DEADMAN = 4  # config/joy_xbox.yaml: LB


@pytest.mark.launch_test
def generate_test_description():
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        launch.actions.IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH)),
            launch_arguments={"input": "teleop", "scenario": "A"}.items(),
        ),
        launch_testing.actions.ReadyToTest(),
    ])


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


def _twist(v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), frame="mgaxos_base", stamped=True):
    t = Twist()
    t.linear.x, t.linear.y, t.linear.z = (float(c) for c in v)
    t.angular.x, t.angular.y, t.angular.z = (float(c) for c in w)
    if not stamped:
        return t
    msg = TwistStamped()
    msg.header.frame_id = frame
    msg.twist = t
    return msg


def _joy(axes, buttons):
    msg = Joy()
    msg.header.frame_id = "joy"
    msg.axes = [float(a) for a in axes]
    msg.buttons = [int(b) for b in buttons]
    return msg


def _pressed(n=11):
    return [1 if i == DEADMAN else 0 for i in range(n)]


class TestTeleop(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("teleop_test")
        cls.model = _model()
        cls.lock = threading.Lock()
        cls.commands = []  # (monotonic, TaskCommand)
        cls.bad_commands = []
        cls.bad_velocities = []
        cls.states = []  # (monotonic, q)
        cls.status = None
        cls.logs = []
        n = cls.node
        n.create_subscription(TaskCommand, "mgaxos/task_command", cls._on_command, 1000)
        n.create_subscription(JointState, "joint_states", cls._on_state, 1000)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status",
                              lambda m: setattr(cls, "status", m), 10)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              cls._on_velocity, 1000)
        n.create_subscription(Log, "/rosout", cls._on_log, 1000)
        cls.pub = {
            "twist": n.create_publisher(TwistStamped, "mgaxos/handle_twist", 10),
            "unstamped": n.create_publisher(Twist, "mgaxos/handle_twist_unstamped", 10),
            "sew": n.create_publisher(Float64, "mgaxos/sew_rate", 10),
            "scapula": n.create_publisher(Float64, "mgaxos/scapula_rate", 10),
            "joy": n.create_publisher(Joy, "joy", 10),
        }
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

    # -- recorders ------------------------------------------------------------------------
    @classmethod
    def _on_command(cls, msg):
        try:
            command_to_targets(msg, LIMITS)  # what the TPIK node checks
        except CommandRejected as exc:
            cls.bad_commands.append(str(exc))
        with cls.lock:
            cls.commands.append((time.monotonic(), msg))

    @classmethod
    def _on_state(cls, msg):
        with cls.lock:
            cls.states.append((time.monotonic(), np.array(msg.position)))

    @classmethod
    def _on_velocity(cls, msg):
        v = np.array(msg.data)
        if v.shape != (8,) or not np.all(np.isfinite(v)) or np.any(
                np.abs(v) > LIMITS.max_velocity * (1 + 1e-9)):
            cls.bad_velocities.append(v)

    @classmethod
    def _on_log(cls, msg):
        if msg.name == "teleop":
            with cls.lock:
                cls.logs.append(msg.msg)

    # -- helpers --------------------------------------------------------------------------
    def wait(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.01)
        self.fail(f"timed out waiting for {what}; status: {self.status}")

    def q(self):
        with self.lock:
            return self.states[-1][1].copy()

    def handle(self):
        return self.model.forward(self.q()).handle_position

    def last_command(self):
        with self.lock:
            return self.commands[-1][1]

    def commands_since(self, t):
        with self.lock:
            return [m for (tm, m) in self.commands if tm > t]

    def stream(self, key, factory, seconds, until=None):
        """Publish factory() on ``key`` at RATE for ``seconds`` (or until ``until()``)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pub[key].publish(factory())
            if until is not None and until():
                return True
            time.sleep(1.0 / RATE)
        return False

    @staticmethod
    def target(cmd):
        p = cmd.handle_position
        return np.array([p.x, p.y, p.z])

    @staticmethod
    def rates(cmd):
        v, w = cmd.handle_linear_velocity, cmd.handle_angular_velocity
        return np.array([v.x, v.y, v.z, w.x, w.y, w.z, cmd.sew_rate, cmd.scapula_rate])

    def describe(self):
        st = self.status
        return (f"q {np.degrees(self.q()).round(1).tolist()} deg, handle {self.handle()}, "
                f"status state {st.state} {st.message!r}, tasks {list(st.task_names)}, "
                f"m {np.round(st.manipulability, 4).tolist()}, reconstructing "
                f"{list(st.reconstructing)}, errors {np.round(st.task_error, 4).tolist()}, "
                f"joint limit {st.joint_limit_active}, scale {st.velocity_scale:.3f}")

    def wait_still(self, timeout=15.0):
        """Wait until the arm has stopped (no joint moves 1e-4 rad in 0.2 s)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            q0 = self.q()
            time.sleep(0.2)
            if np.abs(self.q() - q0).max() < 1e-4:
                return
        self.fail(f"the arm did not stop; {self.describe()}")

    def assert_frozen(self, window=0.5):
        """Once the arm has stopped: over ``window`` (and at least 3 commands) every command
        has zero rates and one constant target, on the measured handle position."""
        self.wait_still()
        t0 = time.monotonic()
        self.wait(lambda: time.monotonic() > t0 + window and len(self.commands_since(t0)) >= 3,
                  15.0, "task commands")
        cmds = self.commands_since(t0)
        for c in cmds:
            self.assertFalse(np.any(self.rates(c)), "non-zero rate while frozen")
            np.testing.assert_allclose(self.target(c), self.target(cmds[0]), atol=1e-6)
        np.testing.assert_allclose(self.target(cmds[-1]), self.handle(), atol=2e-4)
        return self.target(cmds[-1])

    def settle(self):
        """Wait for the input timeout to freeze the targets and for the arm to stop."""
        self.wait(lambda: not np.any(self.rates(self.last_command())), 15.0, "a frozen command")
        self.assert_frozen(0.3)

    def _moves(self, key, factory, direction, distance=0.02):
        """Stream ``factory()`` on ``key`` until the handle has moved ``distance`` [m] along
        the unit vector ``direction`` (at most 10 s), and mostly along it."""
        p0 = self.handle()
        self.stream(key, factory, 10.0,
                    until=lambda: float((self.handle() - p0) @ direction) > distance)
        d = self.handle() - p0
        what = f"{key}: moved {d} from {p0}; {self.describe()}"
        self.assertGreater(float(d @ direction), distance, what)
        self.assertGreater(float(d @ direction) / np.linalg.norm(d), 0.9, what)
        self.settle()

    # -- tests (run in name order) ----------------------------------------------------------
    def test_1_up_and_frozen_at_the_measured_pose(self):
        self.wait(lambda: self.states and self.commands and self.status is not None, 180.0,
                  "joint states, task commands and status")
        names = set()
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not {"teleop", "tpik", "servo_sim"} <= names:
            names = set(self.node.get_node_names())
            time.sleep(0.1)
        self.assertTrue({"teleop", "tpik", "servo_sim"} <= names, names)
        self.assertNotIn("trajectory_generator", names)
        cmd = self.last_command()
        self.assertEqual(cmd.header.frame_id, "mgaxos_base")
        self.assertTrue(cmd.handle_position_active and cmd.handle_rotation_active)
        target = self.assert_frozen(1.0)
        np.testing.assert_allclose(target, [-0.2, -0.4, 0.0], atol=1e-4)  # scenario A start
        self.wait(lambda: self.status.state == TpikStatus.STATE_TRACKING, 5.0, "tracking")

    def test_2_anti_windup_at_the_workspace_boundary(self):
        names = list(self.status.task_names)
        pos = names.index("handle_position")

        def at_boundary():
            return bool(self.status.reconstructing[pos])

        forward = _twist((0.0, -CFG.max_linear_speed, 0.0))
        self.assertTrue(self.stream("twist", lambda: forward, 30.0, until=at_boundary),
                        "the handle never reached the workspace boundary")
        self.stream("twist", lambda: forward, 1.0)  # through the transition region
        y_contact = self.handle()[1]
        leads = []
        end = time.monotonic() + 6.0
        while time.monotonic() < end:  # keep pushing into it for 6 s
            self.pub["twist"].publish(forward)
            time.sleep(1.0 / RATE)
            leads.append(abs(self.target(self.last_command())[1] - self.handle()[1]))
        y_push = self.handle()[1]
        print(f"[anti-windup] handle advanced {abs(y_push - y_contact) * 1e3:.1f} mm in 6 s "
              f"of pushing into the boundary; largest target lead {max(leads) * 1e3:.1f} mm "
              f"(max_lead {MAX_LEAD * 1e3:.0f} mm; without anti-windup the target would run "
              f"{CFG.max_linear_speed * 6e3:.0f} mm ahead)")
        self.assertTrue(at_boundary())
        self.assertLess(abs(y_push - y_contact), 0.005, "the boundary did not stop the handle")
        self.assertLess(max(leads), MAX_LEAD + 0.005)
        back = _twist((0.0, CFG.max_linear_speed, 0.0))
        t_rev = time.monotonic()
        ok = self.stream("twist", lambda: back, 3.0,
                         until=lambda: self.handle()[1] > y_push + 0.01)
        print(f"[anti-windup] handle 1 cm back {time.monotonic() - t_rev:.2f} s after the "
              f"reversal")
        self.assertTrue(ok, "the handle did not come back within 3 s of the reversal")
        self.stream("twist", lambda: back, 2.0)  # well away from the boundary again
        self.settle()

    def test_3_input_timeout_freezes_the_targets(self):
        up = _twist((0.0, 0.0, 0.05))
        self.stream("twist", lambda: up, 1.0)
        self.assertGreater(np.linalg.norm(self.rates(self.last_command())[:3]), 0.04)
        # no more input: after input_timeout the rates are zero and the targets frozen where
        # the arm is, and it stops (the timing itself is checked in tests/test_teleop.py)
        self.wait(lambda: not np.any(self.rates(self.last_command())), 15.0,
                  "a frozen command after the input timeout")
        self.assert_frozen(1.0)
        with self.lock:
            self.assertFalse(any("refused" in s for s in self.logs), self.logs)

    def test_4_motion_in_the_commanded_direction(self):
        self._moves("twist", lambda: _twist((0.0, 0.0, 0.05)), np.array([0.0, 0.0, 1.0]))
        R = self.model.forward(self.q()).handle_rotation
        self._moves("twist", lambda: _twist((0.05, 0.0, 0.0), frame="mgaxos_handle"),
                    R[:, 0])  # along the handle's x axis
        self._moves("unstamped", lambda: _twist((0.0, 0.0, -0.05), stamped=False),
                    np.array([0.0, 0.0, -1.0]))
        # gamepad: left stick up = forward (-y0) while LB is held
        self._moves("joy", lambda: _joy([0.0, 0.5, 1, 0, 0, 1, 0, 0], _pressed()),
                    np.array([0.0, -1.0, 0.0]), distance=0.01)
        p0 = self.handle()
        self.stream("joy", lambda: _joy([0.0, 1.0, 1, 0, 0, 1, 0, 0], [0] * 11), 1.0)
        self.assert_frozen(0.3)  # dead-man released: nothing moves
        np.testing.assert_allclose(self.handle(), p0, atol=2e-4)
        # the SEW rate turns phi (the lowest-priority task)
        phi0 = self.model.sew_angle(self.q())

        def dphi():
            return math.remainder(self.model.sew_angle(self.q()) - phi0, 2 * math.pi)

        self.stream("sew", lambda: Float64(data=-0.2), 10.0, until=lambda: dphi() < -0.05)
        self.assertLess(dphi(), -0.05, self.describe())
        self.settle()

    def test_5_bad_input_moves_nothing_and_is_named(self):
        self.settle()
        q0 = self.q()
        t0 = time.monotonic()
        nan, inf = math.nan, math.inf
        cases = [
            ("twist", _twist((nan, 0.0, 0.0)), "twist.linear.x"),
            ("twist", _twist((0.0, 0.0, 0.0), (0.0, inf, 0.0)), "twist.angular.y"),
            ("twist", _twist((0.0, 0.0, 5.0)), "twist.linear"),
            ("twist", _twist((0.0, 0.0, 0.05), frame="world"), "header.frame_id"),
            ("unstamped", _twist((0.0, nan, 0.0), stamped=False), "linear.y"),
            ("sew", Float64(data=nan), "data"),
            ("scapula", Float64(data=inf), "data"),
            ("joy", _joy([0.0] * 6, _pressed()), "axes"),
            ("joy", _joy([0.0] * 8, [1, 0]), "buttons"),
            ("joy", _joy([0.0, nan, 0, 0, 0, 0, 0, 0], _pressed()), "axes[1]"),
            ("joy", _joy([0.0, 0.0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 5] + [0] * 6),
             "buttons[4]"),
        ]
        for key, msg, _field in cases:
            for _ in range(10):
                self.pub[key].publish(msg)
                time.sleep(1.0 / RATE)
        frozen = self.assert_frozen(0.5)
        np.testing.assert_allclose(self.q(), q0, atol=1e-4)  # nothing reached the arm
        for c in self.commands_since(t0):
            self.assertFalse(np.any(self.rates(c)))
            np.testing.assert_allclose(self.target(c), frozen, atol=1e-6)

        topics = {"twist": "mgaxos/handle_twist", "unstamped": "mgaxos/handle_twist_unstamped",
                  "sew": "mgaxos/sew_rate", "scapula": "mgaxos/scapula_rate", "joy": "joy"}

        def named(text):
            with self.lock:
                return any(text in s for s in self.logs)

        for key, _, field in cases:
            text = f"refused {topics[key]}: {field}:"
            self.wait(lambda t=text: named(t), 5.0, f"a warning {text!r}")

    def test_6_nothing_unsafe_was_ever_sent(self):
        self.assertEqual(self.bad_commands, [])
        self.assertEqual(self.bad_velocities, [])
        with self.lock:
            cmds = [m for _, m in self.commands]
        self.assertGreater(len(cmds), 100)
        for c in cmds:
            vals = np.concatenate([self.target(c), self.rates(c),
                                   [c.scapula_elevation, c.sew_angle]])
            self.assertTrue(np.all(np.isfinite(vals)))


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
