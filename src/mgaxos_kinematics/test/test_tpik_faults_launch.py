"""launch_testing: the tpik node under a 1 kHz stream of malformed and hostile task commands.

The fast version of issue 6's hostile-input campaign (the long one is
``python3 -m mgaxos_campaigns.ros.node_campaign``). The test process plays the servo (it
integrates the velocity commands and publishes /joint_states at 100 Hz) and publishes, at
~1 kHz for 3 s, malformed commands (NaN and inf fields, active or not, non-unit, zero and NaN
quaternions, targets and rates far out of bounds, joint-1 targets past the stops, wrong frame
ids, bad nanoseconds, stamps older than an accepted one aiming elsewhere), interleaved with a
valid command every 20 ms. Checked: the node stays up (its status rate is printed, not
asserted: it is this machine's figure), stays TRACKING the valid command on every status
(the arm stays on its target, never drifts to the stale commands' decoy), counts the
rejections (``rejected_commands``) and logs them throttled (at most one line per rejected
field per second), and no message on
/mgaxos/velocity_controller/commands is ever non-finite or over its joint's limit.
A second test sends out-of-order stamps one by one: a negative stamp, then one older than the
last valid command (see NEGATIVE_STAMP_BUG). The last one sends SIGTERM to the node while the
arm moves: its last velocity command must be zero (see SIGTERM_ZERO_BUG).

DDS stays on the loopback interface, in a domain of its own (80).
"""

import math
import os
import random
import signal
import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 80)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

import launch  # noqa: E402
import launch_ros.actions  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import launch_testing.util  # noqa: E402
import numpy as np  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from mgaxos_kinematics.control import CommandRejected, command_to_targets  # noqa: E402
from mgaxos_kinematics.dh import JOINT_NAMES, READY_POSE, LinkLengths  # noqa: E402
from mgaxos_kinematics.limits import JointLimits  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402

#: control.command_to_targets skips the ordering check for stamps <= 0, so a command
#: stamped before 1970 (sec < 0; TaskCommand allows it) is accepted and becomes the new
#: ordering reference: any stale command is accepted after it (reported with issue 6, with
#: a fix). True: test_3 asserts that this is still so (a strict expected failure); set it to
#: False together with the fix, and test_3 asserts that both commands are rejected.
NEGATIVE_STAMP_BUG = False

#: node_tools.run_node lets rclpy's signal handler shut the context down before on_exit runs,
#: so the tpik node's zero velocity command on SIGINT/SIGTERM never goes out and the servo
#: keeps the last non-zero one (until its watchdog, if it has one). True: test_8 asserts that
#: this is still so (a strict expected failure); set it to False together with the fix.
SIGTERM_ZERO_BUG = False

LIMITS = JointLimits()
RATE_HZ = 100.0
STREAM_S = 3.0
THROTTLE_S = 1.0  # tpik_node's LogThrottle period


@pytest.mark.launch_test
def generate_test_description():
    tpik = launch_ros.actions.Node(
        package="mgaxos_kinematics", executable="tpik_node", name="tpik", output="screen",
        # stamp_skew_tolerance: the stream's stamps follow its planned 1 ms timeline; on a
        # loaded host the publishing loop can fall seconds behind it, and the node would then
        # rightly refuse the valid commands as skewed (tested in test_two_hosts): not here
        parameters=[{"allow_out_of_range": True, "command_timeout": 0.2,
                     "joint_state_timeout": 0.1, "rate_hz": RATE_HZ,
                     "stamp_skew_tolerance": 60.0}],
    )
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        tpik,
        launch_testing.util.KeepAliveProc(),  # test_8 ends tpik before the tests end
        launch_testing.actions.ReadyToTest(),
    ]), {"tpik": tpik}


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


def _set_stamp(msg, t_ns):
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nsec)


def valid_command(t_ns, p):
    msg = TaskCommand()
    _set_stamp(msg, t_ns)
    msg.header.frame_id = TaskCommand.BASE_FRAME_ID
    msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = (float(c) for c in p)
    msg.handle_position_active = True
    return msg


def _unit(rng, n):
    v = np.array([rng.gauss(0.0, 1.0) for _ in range(n)])
    return v / np.linalg.norm(v)


def hostile_command(kind, rng, t_ns, reference_ns, target, decoy):
    """A malformed command of ``kind``: the valid command toward ``target``, broken."""
    msg = valid_command(t_ns, target)
    axis = rng.choice("xyz")
    if kind == "nan_position":
        setattr(msg.handle_position, axis, math.nan)
    elif kind == "inf_rate":
        setattr(msg.handle_linear_velocity, axis, rng.choice([math.inf, -math.inf]))
    elif kind == "nan_inactive_field":
        setattr(msg, rng.choice(["sew_angle", "scapula_elevation", "sew_rate"]), math.nan)
    elif kind in ("non_unit_quaternion", "zero_quaternion"):
        q = np.zeros(4) if kind == "zero_quaternion" else _unit(rng, 4) * rng.choice(
            [0.5, 0.99, 1.01, 2.0, 1e6])
        o = msg.handle_orientation
        o.x, o.y, o.z, o.w = (float(c) for c in q)
        msg.handle_rotation_active = True
    elif kind == "huge_target":
        p = _unit(rng, 3) * rng.choice([2.5, 1e3, 1e9, 1e300])
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, p)
    elif kind == "huge_rate":
        msg.handle_linear_velocity.z = rng.choice([5.0, 1e6, -1e300])
    elif kind == "scapula_past_stop":
        msg.scapula_active = True
        msg.scapula_elevation = float(LIMITS.upper[0]) + rng.choice([1e-6, 0.5, 1e10])
    elif kind == "wrong_frame_id":
        msg.header.frame_id = rng.choice(["", "world", "base_link", "MGAXOS_BASE",
                                          "mgaxos_base ", "/mgaxos_base", "mgaxos"])
    elif kind == "bad_nanosec":
        msg.header.stamp.nanosec = rng.choice([1_000_000_000, 2**32 - 1])
    elif kind == "stale_stamp":  # older than a command the node already accepted
        _set_stamp(msg, reference_ns - rng.choice([1000, 10**6, 10**9, 10**11]))
        msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, decoy)
    else:
        raise ValueError(kind)
    return msg


KINDS = ("nan_position", "inf_rate", "nan_inactive_field", "non_unit_quaternion",
         "zero_quaternion", "huge_target", "huge_rate", "scapula_past_stop", "wrong_frame_id",
         "bad_nanosec", "stale_stamp")


class TestTpikHostileCommands(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("tpik_faults_test")
        cls.model = _model()
        cls.q = READY_POSE.copy()
        cls.v = np.zeros(8)
        cls.lock = threading.Lock()
        cls.statuses = []  # (monotonic, stamp [s], state, message, rejected_commands)
        cls.velocities = []
        cls.bad_velocities = []
        cls.joint_log = []  # (monotonic, q)
        cls.rosout = []  # (monotonic, text) of tpik's warnings
        n = cls.node
        cls.js_pub = n.create_publisher(JointState, "joint_states", 10)
        cls.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 100)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              cls._on_velocity, 1000)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", cls._on_status, 1000)
        n.create_subscription(Log, "/rosout", cls._on_rosout, 1000)
        cls.executor = SingleThreadedExecutor()
        cls.executor.add_node(n)
        cls.thread = threading.Thread(target=cls.executor.spin, daemon=True)
        cls.thread.start()
        # The fake servo has a thread of its own: on the executor's timer its joint states
        # would wait behind this process's own recorders during the flood, and the tpik node
        # would rightly hold on stale joint states that this test, not the node, made stale.
        cls.servo_running = threading.Event()
        cls.servo_running.set()
        cls.servo_thread = threading.Thread(target=cls._servo_loop, daemon=True)
        cls.servo_thread.start()

    @classmethod
    def tearDownClass(cls):
        cls.servo_running.clear()
        cls.servo_thread.join(timeout=2.0)
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.shutdown()
        cls.thread.join(timeout=2.0)

    # -- the fake servo and the recorders ---------------------------------------------------
    @classmethod
    def _on_velocity(cls, msg):
        v = np.array(msg.data)
        with cls.lock:
            if v.shape != (8,) or not np.all(np.isfinite(v)) or np.any(
                    np.abs(v) > LIMITS.max_velocity * (1 + 1e-9)):
                cls.bad_velocities.append(v)
            cls.v = v if v.shape == (8,) and np.all(np.isfinite(v)) else np.zeros(8)
            cls.velocities.append(v)

    @classmethod
    def _on_status(cls, msg):
        st = msg.header.stamp
        with cls.lock:
            cls.statuses.append((time.monotonic(), st.sec + 1e-9 * st.nanosec, msg.state,
                                 msg.message, msg.rejected_commands))

    @classmethod
    def _on_rosout(cls, msg):
        if msg.name == "tpik" and msg.level >= Log.WARN:
            with cls.lock:
                cls.rosout.append((time.monotonic(), msg.msg))

    @classmethod
    def _servo_loop(cls):
        period, next_t = 0.01, time.monotonic()
        while cls.servo_running.is_set():
            cls._servo_tick(period)
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)  # no burst after a pause

    @classmethod
    def _servo_tick(cls, dt):
        with cls.lock:
            cls.q = np.clip(cls.q + dt * cls.v, LIMITS.lower, LIMITS.upper)
            q = cls.q.copy()
            cls.joint_log.append((time.monotonic(), q))
        msg = JointState()
        msg.header.stamp = cls.node.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        msg.position = [float(x) for x in q]
        cls.js_pub.publish(msg)

    # -- helpers ----------------------------------------------------------------------------
    def now_ns(self):
        return time.time_ns()

    def stream(self, p, seconds, rate=50.0):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.cmd_pub.publish(valid_command(self.now_ns(), p))
            time.sleep(1.0 / rate)

    def last_status(self, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if self.statuses:
                    return self.statuses[-1]
            time.sleep(0.01)
        self.fail("no TpikStatus received")

    def handle(self):
        with self.lock:
            return self.model.forward(self.q.copy()).handle_position

    def target(self, d):
        return self.model.forward(READY_POSE).handle_position + np.asarray(d, dtype=float)

    # -- tests (run in name order) -----------------------------------------------------------
    def test_1_tracks_a_valid_command(self):
        self.last_status(timeout=180.0)  # a cold start compiles numba kernels
        target = self.target([0.0, -0.03, 0.02])
        err0 = np.linalg.norm(target - self.handle())
        self.stream(target, 1.5)
        self.assertEqual(self.last_status()[2], TpikStatus.STATE_TRACKING)
        self.assertLess(np.linalg.norm(target - self.handle()), 0.05 * err0)

    def test_2_hostile_stream_at_1khz(self):
        target = self.target([0.0, -0.03, 0.02])
        decoy = self.target([0.05, 0.04, -0.05])
        self.stream(target, 0.5)
        reference_ns = self.now_ns()
        self.stream(target, 0.1)  # accepted, newer than reference_ns
        # build the stream first (stamps on its planned timeline), checked with the node's own
        # validation: every hostile command must be rejected, every valid one accepted. A host
        # too loaded to build it before its start builds it again with twice the lead, so
        # that the stream starts on time and not with a burst of overdue messages
        lead_ns = 500_000_000
        while True:
            rng = random.Random(6)
            start_ns = self.now_ns() + lead_ns
            plan, keys = [], set()
            for i in range(1, int(STREAM_S * 1000) + 1):
                t_ns = start_ns + i * 1_000_000
                if i % 20 == 0:
                    plan.append((i * 1e-3, None, valid_command(t_ns, target)))
                    continue
                kind = rng.choice(KINDS)
                msg = hostile_command(kind, rng, t_ns, reference_ns, target, decoy)
                with self.assertRaises(CommandRejected, msg=kind) as ctx:
                    command_to_targets(msg, LIMITS, previous_stamp=reference_ns * 1e-9)
                keys.add(ctx.exception.field)
                plan.append((i * 1e-3, kind, msg))
            if self.now_ns() < start_ns - 100_000_000:
                break
            lead_ns *= 2
            self.stream(target, 0.1)  # the command in force, fresh again
        n_hostile = sum(1 for _, kind, _ in plan if kind is not None)
        while self.now_ns() < start_ns - 20_000_000:  # keep the valid command fresh meanwhile
            self.cmd_pub.publish(valid_command(self.now_ns(), target))
            time.sleep(0.02)
        rejected0 = self.last_status()[4]
        t0 = time.monotonic() + (start_ns - self.now_ns()) * 1e-9
        valid_sent = [t0]
        for offset, kind, msg in plan:
            delay = t0 + offset - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.cmd_pub.publish(msg)
            if kind is None:
                valid_sent.append(time.monotonic())
        t1 = time.monotonic()
        achieved = len(plan) / (t1 - t0)
        self.stream(target, 0.2)
        time.sleep(1.5)  # the throttle's last lines
        with self.lock:
            sts = [s for s in self.statuses if t0 <= s[0] <= t1]
            joints = [q for m, q in self.joint_log if t0 <= m <= t1]
            js_times = [m for m, _ in self.joint_log if t0 - 0.2 <= m <= t1]
            logs = [m for m, text in self.rosout
                    if t0 <= m <= t1 + 1.5 and "rejected task command" in text]
            rejected1 = self.statuses[-1][4]
            alive = time.monotonic() - self.statuses[-1][0] < 1.0
        counted = rejected1 - rejected0
        stamps = sorted(s[1] for s in sts)
        rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        errs = [np.linalg.norm(self.model.forward(q).handle_position - target) for q in joints]
        bound = len(keys) * (math.ceil((t1 - t0 + 1.5) / THROTTLE_S) + 1)
        print(f"[hostile] {n_hostile} hostile + {len(plan) - n_hostile} valid at "
              f"{achieved:.0f} msg/s; rejected_commands +{counted}; status rate {rate:.1f} Hz; "
              f"{len(logs)} rejection log lines for {len(keys)} fields (bound {bound}); handle "
              f"error max {max(errs) * 1e3:.3f} mm")
        # the publish rate and the node's rate are this machine's figures, printed above, not
        # asserted (the node campaign reports them); what must hold is the behaviour below
        self.assertTrue(alive, "tpik stopped publishing its status")
        self.assertGreater(len(sts), 10, "no status during the stream")
        # the valid command stays in force on every status: no no-command or error hold, and
        # a stale hold only where this test itself stopped feeding the node. A stale-command
        # hold is tolerated only where this test's publisher (starved on a loaded host) left
        # more than 0.15 s between two valid commands: the node takes its queued inputs at
        # the start of every cycle, so a stretch off the CPU of its own cannot cause one
        send_gap = float(np.max(np.diff(valid_sent)))
        stale_cmd = [s for s in sts if s[2] == TpikStatus.STATE_HOLD_STALE_COMMAND]
        print(f"[hostile] longest gap between valid commands sent {send_gap * 1e3:.0f} ms; "
              f"{len(stale_cmd)} stale-command holds")
        if stale_cmd:
            self.assertGreater(send_gap, 0.15, "the node let the valid command go stale")
        self.assertEqual([s[2] for s in sts if s[2] not in (
            TpikStatus.STATE_TRACKING, TpikStatus.STATE_HOLD_STALE_JOINT_STATES,
            TpikStatus.STATE_HOLD_STALE_COMMAND)], [],
            "the last valid command was not kept in force")
        # A stale-joint-state hold likewise only where the fake servo thread left a gap longer
        # than the node's 0.1 s timeout
        stale_js = [s for s in sts if s[2] == TpikStatus.STATE_HOLD_STALE_JOINT_STATES]
        gap = max((js_times[i + 1] - js_times[i] for i in range(len(js_times) - 1)),
                  default=math.inf)
        print(f"[hostile] fake servo's longest publish gap {gap * 1e3:.0f} ms; "
              f"{len(stale_js)} stale-joint-state holds")
        if stale_js:
            self.assertGreater(gap, 0.09, "the node let fresh joint states go stale")
        # every hostile command received is counted, no valid one (some may be lost from the
        # node's command queue, 100 deep, when this machine keeps it off the CPU)
        self.assertLessEqual(counted, n_hostile)
        self.assertGreater(counted, 0.5 * n_hostile)
        self.assertLess(max(errs), 0.002, "the arm left the valid target")
        self.assertGreaterEqual(len(logs), 1)
        self.assertLessEqual(len(logs), bound, "rejection warnings are not throttled")

    def test_3_out_of_order_stamps(self):
        target = self.target([0.0, -0.02, 0.0])
        decoy = self.target([0.0, 0.03, 0.03])
        self.stream(target, 0.8)
        rejected0 = self.last_status()[4]
        t_valid = self.now_ns()
        self.cmd_pub.publish(valid_command(t_valid, target))
        time.sleep(0.02)
        self.cmd_pub.publish(valid_command(-5_000_000_000, decoy))  # stamped 1969
        time.sleep(0.02)
        self.cmd_pub.publish(valid_command(t_valid - 1_000_000_000, decoy))  # 1 s older
        time.sleep(0.1)
        counted = self.last_status()[4] - rejected0
        off = np.linalg.norm(self.handle() - target)
        self.stream(target, 1.0)  # back on the valid target
        if NEGATIVE_STAMP_BUG:
            self.assertEqual(counted, 0, "the negative-stamp bug is fixed: set "
                             "NEGATIVE_STAMP_BUG = False in this file")
            self.assertGreater(off, 0.005)
        else:
            self.assertEqual(counted, 2, "an out-of-order command was accepted")
            self.assertLess(off, 0.002)

    def test_8_sigterm_while_moving_ends_with_zero_velocity(self, tpik):
        """The last velocity command before the node exits on SIGTERM is zero (run last)."""
        center = self.target([0.0, -0.02, 0.0])
        w = 2.0 * math.pi / 2.0
        end = time.monotonic() + 0.6
        while time.monotonic() < end:  # a moving target: the velocity is never zero
            t = time.monotonic()
            msg = valid_command(self.now_ns(), center + 0.03 * np.array(
                [0.0, math.cos(w * t), math.sin(w * t)]))
            msg.handle_linear_velocity.y = -0.03 * w * math.sin(w * t)
            msg.handle_linear_velocity.z = 0.03 * w * math.cos(w * t)
            self.cmd_pub.publish(msg)
            time.sleep(0.02)
        with self.lock:
            self.assertTrue(np.any(self.velocities[-1] != 0.0), "not moving")
        os.kill(tpik.process_details["pid"], signal.SIGTERM)
        time.sleep(1.0)
        with self.lock:
            last = self.velocities[-1]
            n_before = len(self.velocities)
        time.sleep(0.2)
        with self.lock:
            self.assertEqual(len(self.velocities), n_before, "tpik still publishes")
        if SIGTERM_ZERO_BUG:
            self.assertTrue(np.any(last != 0.0), "the shutdown zero-velocity bug is fixed: set "
                            "SIGTERM_ZERO_BUG = False in this file")
        else:
            self.assertEqual(list(last), [0.0] * 8, "the last velocity command is not zero")

    def test_9_no_unsafe_velocity_was_ever_published(self):
        with self.lock:
            n_vel, n_st = len(self.velocities), len(self.statuses)
            bad = list(self.bad_velocities)
        self.assertGreater(n_vel, 500)
        self.assertGreaterEqual(n_vel, 0.95 * n_st, "velocity commands were missed")
        self.assertEqual(bad, [])


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_code(self, proc_info, tpik):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15],
                                               process=tpik)
