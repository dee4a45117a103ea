"""launch_testing: faults around the tpik node (fast version of issue 6's fault campaign).

The tpik node runs from the launch description (config/tpik.yaml: 100 Hz, command timeout
0.2 s, joint state timeout 0.1 s); the test starts servo_sim and trajectory_generator itself
(the installed executables) so that it can kill and restart them. Checked:

1. SIGKILL of servo_sim while the arm tracks a moving command: within the joint state timeout
   (+ two control periods) every velocity command is zero and the state is
   HOLD_STALE_JOINT_STATES ("joint states" in its message); servo_sim restarted at the last
   measured position: TRACKING again, the arm moves on.
2. SIGKILL of trajectory_generator during a goal move: after the command timeout every
   velocity command is zero, the state is HOLD_STALE_COMMAND, the joints stay put.
3. Bursts of bad parameter changes through the SetParameters and SetParametersAtomically
   services (out of range, non-finite, wrong type, inconsistent sets, NOT_SET, undeclared
   names; mixed good+bad atomic sets): every one refused, and a get of every parameter
   afterwards equals the get before (nothing half-applied); the solver's bounds in the status
   are unchanged and the node keeps its rate. A good atomic set then applies whole.
4. tpik/stop while the arm moves, 5 times: every velocity command published after the stop's
   zero command (so after the service response, which the node sends after it) is zero;
   the delay request -> zero is measured (DDS source timestamps of rmw_cyclonedds_cpp).
5. No velocity command was ever non-finite or over its joint's limit.

DDS stays on the loopback interface, in a domain of its own (81).
"""

import math
import os
import random
import signal
import subprocess
import threading
import time
import unittest
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 81)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

import launch  # noqa: E402
import launch_ros.actions  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from ament_index_python.packages import (  # noqa: E402
    get_package_prefix,
    get_package_share_directory,
)
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterValue  # noqa: E402
from rcl_interfaces.srv import (  # noqa: E402
    GetParameters,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mgaxos_campaigns.node_cases import NOT_SET, bad_parameter_requests  # noqa: E402
from mgaxos_kinematics.dh import LinkLengths  # noqa: E402
from mgaxos_kinematics.limits import JointLimits  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402

CONFIG = Path(get_package_share_directory("mgaxos_trajectory")) / "config"
LIMITS = JointLimits()
PERIOD = 0.01  # tpik.yaml: rate_hz 100
JS_TIMEOUT = 0.1  # tpik.yaml: joint_state_timeout
CMD_TIMEOUT = 0.2  # tpik.yaml: command_timeout
MARGIN = 0.03  # transport and scheduling [s]


@pytest.mark.launch_test
def generate_test_description():
    tpik = launch_ros.actions.Node(
        package="mgaxos_kinematics", executable="tpik_node", name="tpik", output="screen",
        parameters=[str(CONFIG / "tpik.yaml")],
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


def _executable(package, name):
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


def _task_command(p, v=(0.0, 0.0, 0.0)):
    msg = TaskCommand()
    sec, nsec = divmod(time.time_ns(), 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nsec)
    msg.header.frame_id = TaskCommand.BASE_FRAME_ID
    msg.handle_position.x, msg.handle_position.y, msg.handle_position.z = map(float, p)
    msg.handle_linear_velocity.x, msg.handle_linear_velocity.y, msg.handle_linear_velocity.z = (
        map(float, v))
    msg.handle_position_active = True
    return msg


def _differs(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return False
    return a != b


class _Streamer:
    """Publishes valid commands on a circle (radius r, period T) around ``center`` at 50 Hz."""

    def __init__(self, pub, center, radius=0.03, period=2.0, rate=50.0):
        self.pub, self.c, self.r, self.w = pub, np.asarray(center), radius, 2 * math.pi / period
        self.dt = 1.0 / rate
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self):
        t0 = time.monotonic()
        while not self._stop.is_set():
            t = time.monotonic() - t0
            p = self.c + self.r * np.array([0.0, math.cos(self.w * t) - 1.0,
                                            math.sin(self.w * t)])
            v = self.r * self.w * np.array([0.0, -math.sin(self.w * t), math.cos(self.w * t)])
            self.pub.publish(_task_command(p, v))
            self._stop.wait(self.dt)


class TestFaults(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("faults_test")
        cls.model = _model()
        cls.lock = threading.Lock()
        cls.velocities = []  # (monotonic, source_ns, received_ns, nonzero, after_stop_response)
        cls.bad_velocities = []
        cls.statuses = []  # (monotonic, stamp [s], state, message, bounds)
        cls.joint_states = []  # (monotonic, q, header stamp [ns])
        cls.commands = []  # monotonic arrival of every TaskCommand on the topic
        cls.stop_future = None
        cls.procs = {}
        n = cls.node
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              cls._on_velocity, 1000)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", cls._on_status, 1000)
        n.create_subscription(JointState, "joint_states", cls._on_joint_state, 1000)
        n.create_subscription(TaskCommand, "mgaxos/task_command",
                              lambda m: cls.commands.append(time.monotonic()), 1000)
        cls.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        cls.goal_pub = n.create_publisher(TaskCommand, "trajectory_generator/goal", 10)
        cls.executor = SingleThreadedExecutor()
        cls.executor.add_node(n)
        cls.thread = threading.Thread(target=cls.executor.spin, daemon=True)
        cls.thread.start()
        cls.start_servo()

    @classmethod
    def tearDownClass(cls):
        for p in cls.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(5.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5.0)
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.shutdown()
        cls.thread.join(timeout=2.0)

    # -- processes ------------------------------------------------------------------------
    @classmethod
    def _start(cls, key, package, exe, params_file, *overrides):
        argv = [_executable(package, exe), "--ros-args", "-r", f"__node:={key}",
                "--params-file", str(CONFIG / params_file)]
        for o in overrides:
            argv += ["-p", o]
        cls.procs[key] = subprocess.Popen(argv, env=dict(os.environ), stdin=subprocess.DEVNULL)
        return cls.procs[key]

    @classmethod
    def start_servo(cls, q_deg=None):
        extra = []
        if q_deg is not None:
            extra.append("initial_position_deg:=[" + ", ".join(f"{x:.9f}" for x in q_deg) + "]")
        return cls._start("servo_sim", "mgaxos_servo_sim", "servo_sim_node", "servo_sim.yaml",
                          *extra)

    @classmethod
    def start_generator(cls):
        return cls._start("trajectory_generator", "mgaxos_trajectory",
                          "trajectory_generator_node", "trajectory_generator.yaml",
                          "scenario:=none")

    def kill(self, key):
        """SIGKILL ``key``; its time on the monotonic and on the system clock [ns]."""
        p = self.procs[key]
        t, t_ns = time.monotonic(), time.time_ns()
        p.send_signal(signal.SIGKILL)
        p.wait(5.0)
        return t, t_ns

    # -- recorders ------------------------------------------------------------------------
    @classmethod
    def _on_velocity(cls, msg, info):
        v = np.array(msg.data)
        fut = cls.stop_future
        with cls.lock:
            if v.shape != (8,) or not np.all(np.isfinite(v)) or np.any(
                    np.abs(v) > LIMITS.max_velocity * (1 + 1e-9)):
                cls.bad_velocities.append(v)
            cls.velocities.append((time.monotonic(), int(info["source_timestamp"]),
                                   int(info["received_timestamp"]), bool(np.any(v != 0.0)),
                                   fut is not None and fut.done()))

    @classmethod
    def _on_status(cls, msg):
        st = msg.header.stamp
        with cls.lock:
            cls.statuses.append((time.monotonic(), st.sec + 1e-9 * st.nanosec, msg.state,
                                 msg.message,
                                 (list(msg.manipulability_bound), list(msg.transition_bound))))

    @classmethod
    def _on_joint_state(cls, msg):
        st = msg.header.stamp
        with cls.lock:
            cls.joint_states.append((time.monotonic(), np.array(msg.position),
                                     st.sec * 1_000_000_000 + st.nanosec))

    # -- helpers --------------------------------------------------------------------------
    def wait(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.005)
        if not predicate():
            self.fail(f"timed out waiting for {what}")

    def state(self):
        with self.lock:
            return self.statuses[-1][2] if self.statuses else None

    def q(self):
        with self.lock:
            return self.joint_states[-1][1].copy()

    def handle(self):
        return self.model.forward(self.q()).handle_position

    def since(self, records, t):
        with self.lock:
            return [r for r in getattr(self, records) if r[0] > t]

    def moving(self, since):
        return any(r[3] for r in self.since("velocities", since))

    def call(self, srv_type, name, request, timeout=5.0):
        client = self.node.create_client(srv_type, name)
        self.assertTrue(client.wait_for_service(timeout_sec=timeout), name)
        fut = client.call_async(request)
        self.wait(fut.done, timeout, name)
        return fut.result()

    def set_params(self, atomic, changes):
        msgs = [ParameterMsg(name=k, value=ParameterValue()) if v is NOT_SET
                else Parameter(k, value=v).to_parameter_msg() for k, v in changes.items()]
        if atomic:
            return [self.call(SetParametersAtomically, "tpik/set_parameters_atomically",
                              SetParametersAtomically.Request(parameters=msgs)).result]
        return list(self.call(SetParameters, "tpik/set_parameters",
                              SetParameters.Request(parameters=msgs)).results)

    def snapshot(self):
        names = list(self.call(ListParameters, "tpik/list_parameters",
                               ListParameters.Request()).result.names)
        values = self.call(GetParameters, "tpik/get_parameters",
                           GetParameters.Request(names=names)).values
        out = {}
        for n, v in zip(names, values, strict=True):
            x = parameter_value_to_python(v)
            out[n] = list(x) if not isinstance(x, (str, bytes, bool, int, float)) else x
        return out

    # -- tests (run in name order) ----------------------------------------------------------
    def test_1_up_and_holding(self):
        self.wait(lambda: self.state() is not None and self.joint_states, 180.0,
                  "tpik status and servo joint states")
        self.wait(lambda: self.state() == TpikStatus.STATE_HOLD_NO_COMMAND, 10.0, "hold")
        type(self).home = self.handle()

    def test_2_servo_killed_and_restarted(self):
        with _Streamer(self.cmd_pub, self.home + np.array([0.0, -0.01, 0.0])):
            self.wait(lambda: self.state() == TpikStatus.STATE_TRACKING, 10.0, "tracking")
            t = time.monotonic()
            self.wait(lambda: self.moving(t), 10.0, "motion")
            time.sleep(0.2)
            t_kill, t_kill_ns = self.kill("servo_sim")
            time.sleep(1.0)
            # On a loaded host this test's own subscription may still be delivering the killed
            # servo's last joint states: q_last is the last one once none has come for 0.5 s.
            self.wait(lambda: time.monotonic() - self.joint_states[-1][0] > 0.5, 60.0,
                      "the killed servo's last joint states")
            q_last = self.q()
            # by the publishers' stamps (the system clock), not by arrival here
            settled_ns = t_kill_ns + int((JS_TIMEOUT + 2 * PERIOD + MARGIN) * 1e9)
            vel = [r for r in self.since("velocities", t_kill - 0.5) if r[1] > t_kill_ns]
            late = [r for r in vel if r[1] > settled_ns and r[3]]
            first_zero = next((r[1] for r in vel if not r[3]), None)
            sts = [s for s in self.since("statuses", t_kill - 0.5) if s[1] * 1e9 > settled_ns]
            self.assertEqual([j for j in self.since("joint_states", t_kill - 0.5)
                              if j[2] > t_kill_ns], [], "joint states after SIGKILL")
            self.assertEqual(late, [], "non-zero velocity while the joint states are stale")
            self.assertTrue(sts)
            self.assertTrue(all(s[2] == TpikStatus.STATE_HOLD_STALE_JOINT_STATES for s in sts),
                            {s[2] for s in sts})
            self.assertIn("joint states", sts[-1][3])
            print(f"[servo kill] first zero velocity published "
                  f"{1e-6 * (first_zero - t_kill_ns):.1f} ms after SIGKILL (joint state "
                  f"timeout {JS_TIMEOUT * 1e3:.0f} ms)")
            # restart where the arm is (an encoder does not jump back to the start pose)
            t_restart_ns = time.time_ns()

            def restarted():  # the new servo's joint states, by their stamps
                with self.lock:
                    return [j for j in self.joint_states if j[2] > t_restart_ns]
            self.start_servo(np.degrees(q_last))
            self.wait(lambda: restarted(), 120.0, "servo back")
            t_back = time.monotonic()
            q_first = restarted()[0][1]
            np.testing.assert_allclose(q_first, q_last, atol=1e-6)
            self.wait(lambda: self.state() == TpikStatus.STATE_TRACKING, 10.0, "tracking again")
            self.wait(lambda: self.moving(t_back), 10.0, "motion again")
            self.wait(lambda: np.max(np.abs(self.q() - q_last)) > 1e-3, 10.0, "motion")
            self.assertEqual(self.state(), TpikStatus.STATE_TRACKING)

    def test_3_generator_killed_mid_move(self):
        self.cmd_pub.publish(_task_command(self.home))
        time.sleep(0.5)  # the test's own commands have timed out
        gen = self.start_generator()
        self.wait(lambda: "trajectory_generator" in self.node.get_node_names(), 120.0,
                  "trajectory_generator up")
        goal = _task_command(self.handle() + np.array([0.0, -0.04, 0.0]))
        goal.header.stamp.sec = goal.header.stamp.nanosec = 0
        n0 = len(self.commands)
        # until matched: a node's name is discovered before its subscriptions match, and on a
        # loaded host the generator took its first goal 10 s after it was listed (loop run 5
        # at 4a8833c), so the goal is offered for as long as the start is waited for
        end = time.monotonic() + 120.0
        while len(self.commands) < n0 + 5 and time.monotonic() < end:
            self.goal_pub.publish(goal)
            time.sleep(0.2)
        # (>=, as the loop's own condition: loop M run 8 at 0bbbefd left it at exactly n0 + 5)
        self.assertGreaterEqual(len(self.commands), n0 + 5,
                                "the generator publishes no commands")
        t = time.monotonic()
        self.wait(lambda: self.state() == TpikStatus.STATE_TRACKING and self.moving(t), 10.0,
                  "the goal move")
        time.sleep(0.2)
        self.assertIsNone(gen.poll())
        t_kill, t_kill_ns = self.kill("trajectory_generator")
        time.sleep(1.0)
        settled_ns = t_kill_ns + int((CMD_TIMEOUT + 2 * PERIOD + MARGIN) * 1e9)
        vel = [r for r in self.since("velocities", t_kill - 0.5) if r[1] > t_kill_ns]
        late = [r for r in vel if r[1] > settled_ns and r[3]]
        first_zero = next((r[1] for r in vel if not r[3]), None)
        sts = [s for s in self.since("statuses", t_kill - 0.5) if s[1] * 1e9 > settled_ns]
        qs = [j[1] for j in self.since("joint_states", t_kill - 0.5)
              if j[2] > settled_ns + 50_000_000]
        self.assertEqual(late, [], "non-zero velocity after the command timeout")
        self.assertTrue(sts)
        # every status holds; a loaded host may also age the servo's joint states past their
        # 0.1 s timeout for a moment, which is a hold too (zero velocity, asserted above)
        holds = {TpikStatus.STATE_HOLD_STALE_COMMAND, TpikStatus.STATE_HOLD_STALE_JOINT_STATES}
        self.assertEqual({s[2] for s in sts} - holds, set(), "not holding")
        self.assertIn(TpikStatus.STATE_HOLD_STALE_COMMAND, {s[2] for s in sts})
        self.assertLess(np.max(np.abs(qs[-1] - qs[0])), 1e-9, "the arm moved while holding")
        print(f"[generator kill] first zero velocity published "
              f"{1e-6 * (first_zero - t_kill_ns):.1f} ms after SIGKILL (command timeout "
              f"{CMD_TIMEOUT * 1e3:.0f} ms)")

    def test_4_bad_parameter_bursts_change_nothing(self):
        before = self.snapshot()
        with self.lock:
            bounds0 = self.statuses[-1][4]
        requests = bad_parameter_requests(before, random.Random(4), 40)
        requests += [  # explicit mixed good + bad atomic sets
            {"service": "set_parameters_atomically", "what": "gain ok, sew_fade_low > high",
             "changes": {"gain": 9.0, "sew_fade_low": 0.99}},
            {"service": "set_parameters_atomically", "what": "bound ok, rate_hz negative",
             "changes": {"manipulability_bound.position": 0.05, "rate_hz": -1.0}},
            {"service": "set_parameters_atomically", "what": "bound ok, lower > upper",
             "changes": {"transition_bound.position": 0.05,
                         "joints.elbow_flexion.lower": 3.0}},
        ]
        t0 = time.monotonic()
        with _Streamer(self.cmd_pub, self.home):
            for req in requests:
                results = self.set_params(req["service"] == "set_parameters_atomically",
                                          req["changes"])
                self.assertFalse(any(r.successful for r in results),
                                 f"accepted: {req['what']}: {req['changes']}")
            t1 = time.monotonic()
            after = self.snapshot()
            with self.lock:
                bounds1 = self.statuses[-1][4]
                stamps = [s[1] for s in self.statuses if t0 <= s[0] <= t1]
        changed = {k: (before.get(k), after.get(k)) for k in set(before) | set(after)
                   if _differs(before.get(k), after.get(k))}
        self.assertEqual(changed, {}, "a refused request changed parameters")
        self.assertEqual(bounds1, bounds0, "the solver's bounds changed")
        # the node kept running its loop through the burst (its rate is a printed figure)
        self.assertGreater(len(stamps), 10, "no status during the parameter burst")
        rate = (len(stamps) - 1) / (max(stamps) - min(stamps))
        print(f"[params] {len(requests)} refused requests in {t1 - t0:.2f} s, "
              f"{len(before)} parameters unchanged, status rate {rate:.1f} Hz")
        # a good atomic set applies whole; then restore it
        good = {"gain": 9.0, "manipulability_bound.position": 0.03}
        (res,) = self.set_params(True, good)
        self.assertTrue(res.successful, res.reason)
        now = self.snapshot()
        self.assertEqual({k: now[k] for k in good}, good)
        (res,) = self.set_params(True, {k: before[k] for k in good})
        self.assertTrue(res.successful, res.reason)

    def test_5_stop_service_during_motion(self):
        stop = self.node.create_client(Trigger, "tpik/stop")
        self.assertTrue(stop.wait_for_service(timeout_sec=5.0))
        delays = []
        with _Streamer(self.cmd_pub, self.home, radius=0.03, period=3.0):
            for i in range(5):
                type(self).stop_future = None
                self.call(Trigger, "tpik/resume", Trigger.Request())
                t = time.monotonic()
                self.wait(lambda t=t: self.moving(t), 10.0, f"motion, cycle {i}")
                time.sleep(random.uniform(0.02, 0.08))
                t_mono = time.monotonic()
                t_req = time.time_ns()
                fut = stop.call_async(Trigger.Request())
                type(self).stop_future = fut
                self.wait(fut.done, 10.0, "stop response")
                self.assertTrue(fut.result().success)
                time.sleep(0.1)
                recs = self.since("velocities", t_mono)
                zero = next((r for r in recs if not r[3] and r[1] > t_req), None)
                self.assertIsNotNone(zero, "no zero velocity command after stop")
                # publication order (one writer): only zeros after the stop's zero command
                self.assertEqual([r for r in recs if r[1] > zero[1] and r[3]], [],
                                 "non-zero velocity published after the stop")
                # (a non-zero one taken here after the response was published before it: rclpy
                # does not keep the order across a subscription and a client)
                self.assertTrue(any(r[4] for r in recs), "nothing after the stop response")
                self.assertEqual(self.state(), TpikStatus.STATE_STOPPED)
                delays.append((zero[1] - t_req) * 1e-6)
        type(self).stop_future = None
        self.call(Trigger, "tpik/resume", Trigger.Request())
        print(f"[stop] request -> zero velocity published: "
              f"{', '.join(f'{d:.2f}' for d in delays)} ms (control period {PERIOD * 1e3:g} ms)")

    def test_9_no_unsafe_velocity_was_ever_published(self):
        with self.lock:
            self.assertGreater(len(self.velocities), 300)
            self.assertEqual(self.bad_velocities, [])


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_code(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
