"""The operator console in a real browser, against a real launch (issue 10).

console.launch.py (scenario A: tpik, servo_sim, teleop, trajectory_generator, console) with a
token, port 0 (any free port, written to a file); Debian's Chromium, headless, driven over the
DevTools protocol (mgaxos_trajectory.console.browser). Checked, as behaviour (generous timeouts, no
speed thresholds; the figures are printed, not asserted):

1. the page loads with no console errors and draws the arm where the model's forward
   kinematics puts it (every D-H frame origin, the handle, the link ends); a screenshot is
   saved as an artefact and shows the arm (link-coloured pixels in the view);
2. the manipulability bars show what /mgaxos/tpik_status says (value, bound, order);
3. holding a jog button moves /joint_states in the commanded direction (-y, +z, +phi) and
   releasing it stops the arm; click -> first non-zero velocity latency measured;
4. Stop zeroes the published velocities (none non-zero after the first zero), a jog is
   refused while stopped, Resume restores tracking;
5. scenario A's boundary: jogging forward, m2 comes to sit on its bound (reconstructing), the
   page's bar says so; jogging back, the handle leaves the boundary at once;
6. a goal from the form is reached by the trajectory generator; jogging afterwards moves the
   arm from where it is (teleop re-anchored by the console's mux), not back;
7. without the token a control request is refused and nothing moves; a page that goes
   silent mid-jog, or drops its connection, has its jog stopped.

DDS stays on the loopback interface, in a domain of its own (95); HTTP on 127.0.0.1 only.
Artefacts (screenshots, figures.json) go to $MGAXOS_CONSOLE_ARTIFACTS or a temporary
directory (printed).
"""

import json
import math
import os
import statistics
import tempfile
import threading
import time
import unittest
import urllib.parse
import warnings
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 95)

rclpy = pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("launch_testing", reason="launch_testing not installed")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")
aiohttp = pytest.importorskip("aiohttp", reason="aiohttp not installed (apt python3-aiohttp)")

from mgaxos_trajectory.console.browser import HeadlessChromium, find_chromium  # noqa: E402

if find_chromium() is None:
    pytest.skip("Chromium not installed (apt-get install chromium)", allow_module_level=True)

import asyncio  # noqa: E402

import launch  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import numpy as np  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from mgaxos_kinematics.dh import LinkLengths  # noqa: E402
from mgaxos_kinematics.model import ExoskeletonModel  # noqa: E402
from mgaxos_msgs.msg import TaskCommand, TpikStatus  # noqa: E402
from mgaxos_trajectory.console.server import find_three_dir, find_web_dir  # noqa: E402

SHARE = Path(get_package_share_directory("mgaxos_trajectory"))
LAUNCH = SHARE / "launch" / "console.launch.py"
WORK = Path(tempfile.mkdtemp(prefix="mgaxos-console-test-"))
ARTIFACTS = Path(os.environ.get("MGAXOS_CONSOLE_ARTIFACTS", str(WORK / "artifacts")))
URL_FILE = WORK / "url"
TOKEN = "console-test-" + os.urandom(6).hex()
PRESSES = int(os.environ.get("MGAXOS_CONSOLE_PRESSES", "12"))
MOVING = 1e-3  # rad/s: a joint velocity command above this is "non-zero"
AT_REST = 1e-4  # rad/s
FIGURES: dict = {}

if find_three_dir(find_web_dir()) is None:
    pytest.skip("three.js not installed: run `npm ci` in src/mgaxos_trajectory/web and rebuild",
                allow_module_level=True)


@pytest.mark.launch_test
def generate_test_description():
    return launch.LaunchDescription([
        *(launch.actions.SetEnvironmentVariable(k, v) for k, v in DDS_ENV.items()),
        launch.actions.IncludeLaunchDescription(
            PythonLaunchDescriptionSource(str(LAUNCH)),
            launch_arguments={"port": "0", "bind": "127.0.0.1", "token": TOKEN,
                              "scenario": "A", "url_file": str(URL_FILE)}.items(),
        ),
        launch_testing.actions.ReadyToTest(),
    ])


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(scapula=0.20, upper_arm=0.30, forearm=0.35,
                                            hand=0.05), allow_out_of_range=True)


class TestConsole(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("console_browser_test")
        cls.model = _model()
        cls.lock = threading.Lock()
        cls.velocities = []  # (monotonic, max |v|)
        cls.states = []  # (monotonic, q)
        cls.statuses = []  # (monotonic, TpikStatus)
        cls.jogs = []  # monotonic times of task commands with a non-zero feed-forward rate
        n = cls.node
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              cls._on_velocity, 1000)
        n.create_subscription(JointState, "joint_states", cls._on_state, 100)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", cls._on_status, 100)
        n.create_subscription(TaskCommand, "mgaxos/task_command", cls._on_command, 100)
        cls.executor = SingleThreadedExecutor()
        cls.executor.add_node(n)
        cls.thread = threading.Thread(target=cls.executor.spin, daemon=True)
        cls.thread.start()
        end = time.monotonic() + 90.0
        while not (URL_FILE.is_file() and URL_FILE.read_text().strip()):
            if time.monotonic() > end:
                raise RuntimeError("the console never wrote its URL")
            time.sleep(0.1)
        cls.url = URL_FILE.read_text().strip()  # with the token in its fragment
        assert cls.url.startswith("http://127.0.0.1:") and cls.url.endswith(
            "/#token=" + TOKEN), cls.url
        cls.port = urllib.parse.urlsplit(cls.url).port
        cls.browser = HeadlessChromium(width=1440, height=900, timeout=30.0)
        cls.browser.start()
        cls.browser.navigate(cls.url)
        cls.browser.wait_for("window.mgaxosConsole && window.mgaxosConsole.ready", 60.0,
                             "the page to show the arm and the status")
        ARTIFACTS.mkdir(parents=True, exist_ok=True)

    @classmethod
    def tearDownClass(cls):
        try:
            cls.browser.close()
        finally:
            cls.executor.shutdown()
            cls.node.destroy_node()
            rclpy.shutdown()
            cls.thread.join(timeout=2.0)
        (ARTIFACTS / "figures.json").write_text(json.dumps(FIGURES, indent=2))
        print(f"\nconsole figures: {json.dumps(FIGURES)}\nartefacts: {ARTIFACTS}", flush=True)

    # -- recorders --------------------------------------------------------------------
    @classmethod
    def _on_velocity(cls, msg):
        v = np.abs(np.array(msg.data, dtype=float))
        with cls.lock:
            cls.velocities.append((time.monotonic(), float(v.max()) if v.size else 0.0))

    @classmethod
    def _on_state(cls, msg):
        with cls.lock:
            cls.states.append((time.monotonic(), np.array(msg.position, dtype=float)))
            del cls.states[:-2000]

    @classmethod
    def _on_command(cls, msg):
        rates = [msg.scapula_rate, msg.sew_rate]
        for v in (msg.handle_linear_velocity, msg.handle_angular_velocity):
            rates += [v.x, v.y, v.z]
        if any(r != 0.0 for r in rates):  # teleop jogging (a frozen teleop sends none)
            with cls.lock:
                cls.jogs.append(time.monotonic())
                del cls.jogs[:-2000]

    @classmethod
    def _on_status(cls, msg):
        with cls.lock:
            cls.statuses.append((time.monotonic(), msg))
            del cls.statuses[:-2000]

    # -- helpers ----------------------------------------------------------------------
    def wait(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.01)
        try:
            replies = self.replies()[-5:]
        except Exception as exc:  # the page itself may be the problem
            replies = repr(exc)
        self.fail(f"timed out waiting for {what}; last status: {self.status()}; page replies: "
                  f"{replies}")

    def q(self):
        with self.lock:
            return self.states[-1][1].copy()

    def handle(self):
        return self.model.forward(self.q()).handle_position

    def status(self):
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def last_velocity(self):
        with self.lock:
            return self.velocities[-1][1] if self.velocities else math.inf

    def velocities_since(self, t):
        with self.lock:
            return [(tt, v) for tt, v in self.velocities if tt >= t]

    def m(self, task):
        st = self.status()
        return st.manipulability[list(st.task_names).index(task)]

    def wait_at_rest(self):
        # teleop freezes its targets input_timeout after the release; the arm then settles.
        # Ten small commands count only while the node tracks: a momentary hold on a loaded
        # host (stale joint states) publishes zeros while the arm has still to settle.
        def rest():
            with self.lock:
                last = self.velocities[-10:]
                if len(last) < 10 or not all(v < AT_REST for _, v in last):
                    return False
                window = [st.state for t, st in self.statuses if t >= last[0][0]]
            return bool(window) and all(x == TpikStatus.STATE_TRACKING for x in window)
        self.wait(rest, 30.0, "the arm at rest")

    def hold(self, selector, seconds):
        b = self.browser
        b.press(selector)
        time.sleep(seconds)
        b.release(selector)

    def press_until_moving(self, selector, attempts=3):
        """Press a jog button until the arm moves (10 s per attempt, then release and again).

        On a loaded host a press can be lost before it becomes a jog (loop run 5 at 28b19e1:
        no jog reached teleop in 40 s). The safe direction (nothing moves; the operator
        presses again) is what the test does; every lost press is counted in FIGURES.
        Moving means a jog reached teleop (a task command with a feed-forward rate) and a
        velocity command moved a joint after it: a correction after a momentary hold moves
        joints too (loop P run 13 at b65aecb took one for the press, and teleop stayed
        frozen through the 40 s that followed)."""
        b = self.browser
        for _ in range(attempts):
            t0 = time.monotonic()
            b.press(selector)
            end = t0 + 10.0
            while time.monotonic() < end:
                with self.lock:
                    jog = next((t for t in self.jogs if t >= t0), None)
                if jog is not None and any(v > MOVING for _, v in self.velocities_since(jog)):
                    return
                time.sleep(0.02)
            held = b.evaluate(f"document.querySelector({json.dumps(selector)})"
                              ".classList.contains('held')")
            FIGURES.setdefault("lost_jog_presses", []).append(
                {"selector": selector, "page_held": held,
                 "connected": b.evaluate("window.mgaxosConsole.connected")})
            b.release(selector)
        self.fail(f"no motion after {attempts} presses of {selector}: "
                  f"{FIGURES['lost_jog_presses'][-attempts:]}")

    def press_latency(self, x, y, attempts=3):
        """Seconds from a mouse press at (x, y) to the first non-zero velocity command; a
        press that moves nothing in 10 s is released, counted as lost and pressed again (see
        press_until_moving: loop run 2 at a09c197 lost one on a loaded host)."""
        b = self.browser
        for _ in range(attempts):
            b.mouse("moved", x, y)
            t0 = time.monotonic()
            b.mouse("pressed", x, y)
            end = t0 + 10.0
            while time.monotonic() < end:
                moving = [tt for tt, v in self.velocities_since(t0) if v > MOVING]
                if moving:
                    time.sleep(0.1)
                    b.mouse("released", x, y)
                    return moving[0] - t0
                time.sleep(0.02)
            FIGURES.setdefault("lost_jog_presses", []).append(
                {"selector": "click latency", "connected":
                 b.evaluate("window.mgaxosConsole.connected")})
            b.mouse("released", x, y)
        self.fail(f"no motion after {attempts} presses: {FIGURES['lost_jog_presses'][-3:]}")

    def hold_until(self, selector, predicate, what, minimum=1.0, timeout=30.0):
        """Hold the button at least ``minimum`` s and until ``predicate()`` (a loaded host
        renders the page slowly: its jog repeats, and so the motion, come late)."""
        b = self.browser
        self.hold_started = time.monotonic()
        self.press_until_moving(selector)
        time.sleep(minimum)
        try:
            self.wait(predicate, timeout, what)
        finally:
            b.release(selector)

    def note_come_back(self, p0, axis, sign):
        """Record how far the arm came back after a jog's release [mm]: the largest excursion
        seen (at the state rate) minus where it rests. About v x transport delay: the
        feed-forward runs the arm ahead of a target that arrives one delay late (0.5-1.8 mm
        beside a hog, 2.4 mm and 3.8 mm on loaded runs). The tests' trigger and rest
        thresholds keep a margin above it, so that this host's figure is not a verdict."""
        with self.lock:
            qs = [q for t, q in self.states if t >= self.hold_started]
        if not qs:
            return
        ys = sign * (self.model.evaluate(np.array(qs)).handle_position[:, axis] - p0[axis])
        FIGURES.setdefault("release_come_back_mm", []).append(
            round(1000 * float(ys.max() - ys[-1]), 2))

    def set_speed(self, percent):
        self.browser.evaluate(
            f"(() => {{ const s = document.getElementById('jog-speed'); s.value = {percent}; "
            f"s.dispatchEvent(new Event('input')); }})()")

    def replies(self):
        return self.browser.evaluate("window.mgaxosConsole.replies")

    def click_until_replied(self, selector, reply, attempts=3, require_ok=True):
        """Click ``selector`` until the console answers with ``reply`` (10 s per attempt).

        On a loaded host a click can be lost before it becomes a request (the page busy
        redrawing, its socket reconnecting); the console's reply shows it arrived. Sending the
        same goal twice is harmless: the generator plans it again from where the arm is."""
        def answered():  # a new reply (the page keeps the last 50, each with its request id)
            return any((r["ok"] or not require_ok) and reply in r["message"]
                       and r.get("id") not in seen for r in self.replies())
        for _ in range(attempts):
            seen = {r.get("id") for r in self.replies()}
            self.browser.click(selector)
            end = time.monotonic() + 10.0
            while time.monotonic() < end and not answered():
                time.sleep(0.05)
            if answered():
                return
        self.fail(f"no reply '{reply}' to {attempts} clicks on {selector}; page replies: "
                  f"{self.replies()[-5:]}")

    def jog_button(self, axis, sign, index=None):
        sel = f"button.jog[data-axis='{axis}'][data-sign='{sign}']"
        return sel + (f"[data-index='{index}']" if index is not None else "")

    def setUp(self):
        # each case starts released and running, whatever the one before it left
        if self.status() is not None and self.status().state == TpikStatus.STATE_STOPPED:
            self.click_until_replied("#resume", "/tpik/resume")
            self.wait(lambda: self.status().state != TpikStatus.STATE_STOPPED, 30.0, "resume")

    # -- tests ------------------------------------------------------------------------
    def test_1_page_loads_and_draws_the_arm_at_the_model_fk(self):
        b = self.browser
        time.sleep(1.0)  # a few state messages and frames
        drawn = b.evaluate("window.mgaxosConsole.drawn()")
        self.assertIsNotNone(drawn)
        q = np.array(drawn["q"])
        fk = self.model.forward(q)
        origins = fk.frames[:, :3, 3]
        np.testing.assert_allclose(np.array(drawn["joints"]), origins, atol=1e-6)
        np.testing.assert_allclose(drawn["handle"], fk.handle_position, atol=1e-6)
        for i, ends in enumerate(drawn["links"]):  # each link from o_i to o_(i+1)
            if ends is None:
                self.assertLess(np.linalg.norm(origins[i + 1] - origins[i]), 1e-6)
                continue
            np.testing.assert_allclose(np.array(ends), [origins[i], origins[i + 1]], atol=1e-6)
        # the drawn configuration is the measured one (the arm is at rest at A's start)
        np.testing.assert_allclose(q, self.q(), atol=1e-4)
        shot = b.screenshot(ARTIFACTS / "console_start.png")
        self.assertGreater(shot.stat().st_size, 10000)
        try:
            from PIL import Image
        except ImportError:
            Image = None
        if Image is not None:  # the arm is visible: link-grey pixels inside the 3D view
            img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
            view = img[60:, :900]
            link = (np.abs(view - np.array([0xc9, 0xd4, 0xe3])).max(axis=2) < 60) & (
                view.mean(axis=2) > 120)
            self.assertGreater(int(link.sum()), 2000, "no arm drawn in the 3D view")
        f0 = b.evaluate("window.mgaxosConsole.frames")
        t0 = time.monotonic()
        time.sleep(3.0)
        f1 = b.evaluate("window.mgaxosConsole.frames")
        fps = (f1 - f0) / (time.monotonic() - t0)
        self.assertGreater(f1, f0, "the 3D view is not being rendered")
        FIGURES["frame_rate_hz"] = round(fps, 1)
        FIGURES["gl_renderer"] = b.evaluate("window.mgaxosConsole.glRenderer")
        self.assertEqual(b.page_errors(), [])

    def solved_view(self, what, also=lambda st: True, also_bars=lambda bars: True):
        """(bars the page rendered, TPIK status) once both show a solved cycle. A status of a
        hold has no manipulabilities (NaN, drawn as none) and no reconstruction flags: on a
        loaded host the TPIK node may hold for a moment (stale joint states), so the page and
        the node are compared on a cycle both show solved (waits up to 30 s). ``also`` and
        ``also_bars``: what the status and the page must both show as well (the page draws
        the status it last received, which may be a cycle older than the node's)."""
        seen = []

        def solved():
            st = self.status()
            bars = self.browser.evaluate("window.mgaxosConsole.bars")
            ok = (st.state == TpikStatus.STATE_TRACKING
                  and all(math.isfinite(m) for m in st.manipulability)
                  and all(x["value"] is not None for x in bars) and also(st)
                  and also_bars(bars))
            seen.append((bars, st) if ok else None)
            return ok
        self.wait(solved, 30.0, what)
        return seen[-1]

    def test_2_bars_follow_tpik_status(self):
        b = self.browser
        time.sleep(0.5)
        bars, st = self.solved_view("a solved status on the node and the page")
        self.assertEqual([x["task"] for x in bars], list(st.task_names))
        for x, m, bound, tr in zip(bars, st.manipulability, st.manipulability_bound,
                                   st.transition_bound, strict=True):
            self.assertAlmostEqual(x["value"], m, delta=1e-3 * max(abs(m), 1e-3))
            self.assertAlmostEqual(x["bound"], bound, places=12)
            self.assertAlmostEqual(x["transition"], tr, places=12)
            # the fill is drawn on the bar's log scale, 1e-3 .. 10
            self.assertAlmostEqual(x["widthPct"], 25 * (math.log10(m) + 3), delta=0.5)
            self.assertAlmostEqual(x["boundPct"], 25 * (math.log10(bound) + 3), delta=1e-6)
        # the text is read after the bars: a hold the page drew in between shows no value
        # ('–', quick2 at 0456c30), so read it again until the page shows a solved cycle
        for _ in range(50):
            dom = b.evaluate("[...document.querySelectorAll('.bar-row')].map(r => "
                             "[r.dataset.task, r.querySelector('.bar-value').textContent])")
            if all(text != "\u2013" for _, text in dom):
                break
            time.sleep(0.1)
        for (task, text), m in zip(dom, st.manipulability, strict=True):
            # shown to 3 significant digits
            self.assertAlmostEqual(float(text), m, delta=6e-3 * abs(m) + 1e-9, msg=task)

    def test_3_jog_moves_the_arm_in_the_commanded_direction(self):
        self.set_speed(50)
        latencies = []
        fwd = self.jog_button("linear", -1, 1)
        x, y = self.browser.center(fwd)
        for _ in range(PRESSES):  # click -> first non-zero velocity command
            self.wait_at_rest()
            latencies.append(self.press_latency(x, y))
        lat = sorted(latencies)
        FIGURES["click_to_velocity_ms"] = {
            "n": len(lat), "median": round(1000 * statistics.median(lat), 1),
            "p99": round(1000 * lat[min(len(lat) - 1, math.ceil(0.99 * len(lat)) - 1)], 1),
            "max": round(1000 * lat[-1], 1)}
        for selector, axis, sign in ((fwd, 1, -1), (self.jog_button("linear", 1, 2), 2, 1)):
            self.wait_at_rest()
            p0 = self.handle()
            self.hold_until(selector, lambda a=axis, s=sign, p=p0: s * (self.handle() - p)[a]
                            > 0.016, f"motion along axis {axis}", minimum=1.2)
            self.wait_at_rest()
            d = self.handle() - p0
            self.note_come_back(p0, axis, sign)
            self.assertGreater(sign * d[axis], 0.01, f"handle moved {d} for {selector}")
            others = np.delete(d, axis)
            self.assertLess(np.linalg.norm(others), 0.2 * abs(d[axis]), f"moved {d}")
        phi0 = self.model.sew(self.q()).angle
        self.hold_until(self.jog_button("sew", 1),
                        lambda: self.model.sew(self.q()).angle - phi0 > 0.02, "phi to grow")
        self.wait_at_rest()
        self.assertGreater(self.model.sew(self.q()).angle - phi0, 0.01)  # rad, +phi
        self.assertEqual(self.browser.page_errors(), [])

    def test_4_stop_zeroes_velocities_and_resume_restores_tracking(self):
        b = self.browser
        # down (-z): back towards the start height after test 3's +z. Not +y: after test 3's
        # +phi, theta_6 sits 0.1 deg from its stop, and +y locks it 7 mm on (loop G run 5 at
        # 0763a39: no 12 mm in 30 s). With a joint locked, teleop re-anchors every period at a
        # joint state one transport delay old, so the arm's speed depends on this host's load.
        down = self.jog_button("linear", -1, 2)
        self.wait_at_rest()
        self.press_until_moving(down)
        x, y = b.center("#stop")
        b.mouse("moved", x, y)
        t_click = time.monotonic()
        b.mouse("pressed", x, y)
        b.mouse("released", x, y)

        def stopped_at():
            with self.lock:
                return next((t for t, st in self.statuses
                             if t >= t_click and st.state == TpikStatus.STATE_STOPPED), None)
        self.wait(lambda: stopped_at() is not None, 30.0, "the STOPPED status")
        t_stopped = stopped_at()
        time.sleep(1.0)  # the jog button is still held: the page keeps sending

        def zeros_after_stop():
            after = self.velocities_since(t_stopped)
            return after, [i for i, (_, v) in enumerate(after) if v == 0.0]

        # at least 20 commands from the first zero on, however slowly a loaded host delivers
        # them (100 Hz: 0.2 s on a quiet one): the jog is still held all the while
        self.wait(lambda: (lambda a, z: bool(z) and len(a) - z[0] > 20)(*zeros_after_stop()),
                  60.0, "20 velocity commands after the STOPPED status")
        # The node publishes zero velocity, then the STOPPED status. Another topic may be
        # delivered out of order by one message at most; from the first zero on, every
        # velocity is zero while stopped.
        after, zeros = zeros_after_stop()
        self.assertTrue(zeros, "no zero velocity after the STOPPED status")
        # (how many non-zero ones were still queued here is this host's figure: the node's
        # own stop latency is asserted by DDS source timestamps in test_faults_launch)
        FIGURES["nonzero_received_after_stopped_status"] = zeros[0]
        self.assertGreater(len(after) - zeros[0], 20)
        self.assertEqual(max(v for _, v in after[zeros[0]:]), 0.0, "non-zero after Stop")
        FIGURES["stop_click_to_zero_ms"] = round(1000 * (after[zeros[0]][0] - t_click), 1)
        b.release(down)
        self.wait(lambda: "STOPPED" in b.evaluate("document.getElementById('tpik-state')"
                                                  ".textContent"), 30.0, "the page to show it")
        q0 = self.q()
        self.hold(down, 0.5)  # refused while stopped
        self.wait(lambda: any("stopped" in r["message"] and not r["ok"]
                              for r in self.replies()), 30.0, "the jog refused")
        np.testing.assert_allclose(self.q(), q0, atol=1e-9)
        self.click_until_replied("#resume", "/tpik/resume")
        self.wait(lambda: self.status().state == TpikStatus.STATE_TRACKING, 30.0, "TRACKING")
        p0 = self.handle()
        self.hold_until(down, lambda: p0[2] - self.handle()[2] > 0.012, "motion after Resume",
                        minimum=0.8)
        self.wait_at_rest()
        self.note_come_back(p0, 2, -1)
        self.assertGreater(p0[2] - self.handle()[2], 0.005, "no motion after Resume")

    def test_5_scenario_a_boundary_and_back(self):
        b = self.browser
        self.set_speed(100)
        fwd = self.jog_button("linear", -1, 1)
        i2 = list(self.status().task_names).index("handle_position")
        bound = self.status().manipulability_bound[i2]

        def at_bound():
            st = self.status()
            return st.reconstructing[i2] and st.manipulability[i2] <= 1.02 * bound
        self.press_until_moving(fwd)
        try:
            self.wait(at_bound, 40.0, "m2 at its bound")
            t_bound = time.monotonic()
            time.sleep(1.0)  # keep pushing into the boundary
            # After a momentary hold on a loaded host (stale joint states) teleop re-anchors
            # and one cycle may command no push: the page is compared with a cycle that
            # reconstructs. The safety property is over every solved cycle of the push.
            # (loop K run 3 at 94c5957: the node's last status reconstructed, the cycle the
            # page had drawn did not; a page that never shows it times out here)
            bars, st = self.solved_view("a reconstructing status while pushing",
                                        also=lambda s: s.reconstructing[i2],
                                        also_bars=lambda bars: bars[i2]["reconstructing"])
            with self.lock:
                pushed = [s.manipulability[i2] for t, s in self.statuses if t >= t_bound
                          and s.state == TpikStatus.STATE_TRACKING]
            # (0.9: stale joint states on a loaded host make the servo look lagging, which
            # issue 12's campaign shows can dip 4 % below; pushed through, m2 would go to 0)
            self.assertGreater(min(pushed), 0.9 * bound, "m2 pushed through its bound")
            self.assertTrue(st.reconstructing[i2])
            self.assertGreater(st.manipulability[i2], 0.97 * bound)
            self.assertLess(st.manipulability[i2], 1.05 * bound)
            bar = bars[i2]  # what one frame rendered
            self.assertTrue(bar["reconstructing"])
            self.assertLess(bar["value"], 1.05 * bound)
            # red exactly when at the bound (m <= 1.02 m_bar), amber in the transition band
            self.assertEqual("at" in bar["fillClass"].split(), bar["value"] <= 1.02 * bound)
            if bar["value"] > 1.02 * bound:
                self.assertIn("band", bar["fillClass"].split())
            self.assertAlmostEqual(float(bar["fillWidth"].rstrip("%")),
                                   25 * (math.log10(bar["value"]) + 3), delta=0.01)
            b.screenshot(ARTIFACTS / "console_boundary.png")
        finally:
            b.release(fwd)
        self.wait_at_rest()
        p0 = self.handle()
        self.hold_until(self.jog_button("linear", 1, 1),
                        lambda: self.handle()[1] - p0[1] > 0.026, "the handle to come back")
        self.wait_at_rest()
        self.note_come_back(p0, 1, 1)
        self.assertGreater(self.handle()[1] - p0[1], 0.02, "the handle did not come back")
        # off the bound again (a status of a hold has no manipulabilities: wait for one
        # that was solved)
        self.wait(lambda: self.m("handle_position") > 1.05 * bound, 30.0, "m2 above its bound")

    def test_6_goal_then_jog_from_where_the_arm_is(self):
        b = self.browser
        self.wait_at_rest()
        goal = self.handle() + np.array([0.0, 0.03, -0.02])
        for k, v in zip("xyz", goal, strict=True):
            b.evaluate(f"document.getElementById('goal-{k}').value = {float(v):.4f}")
        self.click_until_replied("#goal-send", "goal sent to the trajectory generator")
        self.wait(lambda: np.linalg.norm(self.handle() - goal) < 0.002, 30.0, "the goal")
        self.assertEqual(b.evaluate("window.mgaxosConsole.lastState.source"), "generator")
        self.wait_at_rest()
        p0 = self.handle()
        self.hold_until(self.jog_button("linear", 1, 0),  # +x
                        lambda: (self.handle() - p0)[0] > 0.012, "motion along +x", minimum=1.5)
        self.wait_at_rest()
        self.note_come_back(p0, 0, 1)
        d = self.handle() - p0
        self.assertGreater(d[0], 0.005, f"moved {d}")
        self.assertLess(np.linalg.norm(d[1:]), 0.3 * d[0], f"moved {d}: not from the goal")
        self.assertEqual(b.evaluate("window.mgaxosConsole.lastState.source"), "teleop")
        self.click_until_replied("#scenario-reset", "/trajectory_generator/reset",
                                 require_ok=False)

    def test_7_token_and_lost_pages(self):
        port = self.port

        def moving_since(t0):
            return any(v > MOVING for _, v in self.velocities_since(t0))

        async def session(token, close_mid_jog, t0=None):
            """0.3 s of jog (with ``t0``: and on until the arm moves, 30 s at most), then
            silence (a frozen page) or a closed connection."""
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
                    hello = json.loads((await ws.receive()).data)
                    assert hello["type"] == "hello" and hello["token_required"], hello
                    jog = {"type": "jog", "linear": [0, 1, 0], "speed": 1.0}
                    if token:
                        jog["token"] = token
                    replies = []
                    i, end = 0, time.monotonic() + 30.0
                    # a loaded host may take every queued jog and the close in one go, so
                    # that teleop sees only the zero jog: the page jogs until the arm moves
                    while i < 15 or (t0 is not None and not moving_since(t0)
                                     and time.monotonic() < end):
                        await ws.send_str(json.dumps({**jog, "id": i}))
                        await asyncio.sleep(0.02)
                        i += 1
                    if close_mid_jog:
                        await ws.close()
                        return replies
                    end = time.monotonic() + 1.5
                    while time.monotonic() < end:
                        try:
                            msg = await ws.receive(timeout=0.1)
                        except asyncio.TimeoutError:
                            continue
                        data = json.loads(msg.data)
                        if data.get("type") == "reply":
                            replies.append(data)
                    return replies

        self.wait_at_rest()
        q0 = self.q()
        replies = asyncio.run(session(None, False))
        self.assertTrue(replies and all(not r["ok"] and "token" in r["message"]
                                        for r in replies), replies)
        self.wait_at_rest()
        np.testing.assert_allclose(self.q(), q0, atol=1e-4)  # settling only; a jog: ~0.05 rad
        for close in (False, True):  # a silent page; a closed connection
            t0 = time.monotonic()
            asyncio.run(session(TOKEN, close, t0))
            self.assertTrue(moving_since(t0), "the jog never moved the arm")
            self.wait_at_rest()  # the console stopped the jog (teleop alone would too, later)
        self.assertEqual(self.browser.page_errors(), [])


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
