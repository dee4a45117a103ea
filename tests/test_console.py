"""The operator console's plain logic and web server, without ROS (issue 10).

mgaxos_trajectory.console: access (loopback, token, Host and Origin checks), page request
validation, rate limits, the jog owner and watchdog, Stop, the command mux (teleop / trajectory
generator, teleop re-anchored before it drives again), the JSON sent to the page (the link
frames are the model's forward kinematics). console.server (needs aiohttp): the page and its
files, refused hosts, origins and paths, the websocket's hello, requests, replies and
disconnects. The browser tests against a real launch are in
src/mgaxos_trajectory/test/test_console_browser_launch.py.
"""

import asyncio
import json
import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from mgaxos_kinematics.dh import READY_POSE, LinkLengths
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.node_params import ParameterError
from mgaxos_trajectory.console import access, protocol
from mgaxos_trajectory.console.logic import ConsoleConfig, ConsoleLogic, RateLimiter
from mgaxos_trajectory.console.protocol import ConsoleRequestError, parse_request
from mgaxos_trajectory.console.settings import build_console_settings, console_url


def _model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(scapula=0.2, upper_arm=0.3, forearm=0.35,
                                            hand=0.05), allow_out_of_range=True)


def jog(**kw):
    return parse_request({"type": "jog", **kw})


# ============================================================================ access
@pytest.mark.parametrize("bind, loop", [
    ("127.0.0.1", True), ("127.0.0.5", True), ("localhost", True), ("::1", True),
    ("[::1]", True), ("0.0.0.0", False), ("192.168.1.20", False), ("::", False),
    ("lab-pc.local", False),
])
def test_loopback_and_token_required(bind, loop):
    assert access.is_loopback(bind) is loop
    assert access.token_required(bind, None) is (not loop)
    assert access.token_required(bind, "a-given-token") is True


def test_token_compare():
    assert access.token_ok(None, None) and access.token_ok("", "anything")
    assert access.token_ok("s3cret-token", "s3cret-token")
    for bad in (None, "", "s3cret-tokeN", "s3cret-token ", 12345, ["s3cret-token"]):
        assert not access.token_ok("s3cret-token", bad)
    a, b = access.new_token(), access.new_token()
    assert a != b and len(a) >= 32


@pytest.mark.parametrize("host, bind, ok", [
    ("127.0.0.1:8080", "127.0.0.1", True), ("localhost:8080", "127.0.0.1", True),
    ("[::1]:8080", "127.0.0.1", True), ("evil.example:8080", "127.0.0.1", False),
    ("evil.example", "127.0.0.1", False), (None, "127.0.0.1", False),
    ("10.1.2.3:8080", "127.0.0.1", False), ("lab-pc:8080", "0.0.0.0", True),
])
def test_host_allowed_refuses_dns_rebinding(host, bind, ok):
    assert access.host_allowed(host, bind) is ok


def test_origin_allowed():
    assert access.origin_allowed(None, "127.0.0.1:8080")  # a script, not a browser
    assert access.origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not access.origin_allowed("http://evil.example", "127.0.0.1:8080")
    assert not access.origin_allowed("http://127.0.0.1:9999", "127.0.0.1:8080")
    assert not access.origin_allowed("http://127.0.0.1:8080", None)


# ============================================================================ requests
def test_parse_jog():
    r = jog(linear=[0, -1, 0.5], angular=[0, 0, 0], sew=0.25, frame="mgaxos_handle", speed=0.5,
            token="t", id=7)
    assert r.kind == "jog" and r.is_control and r.id == 7 and r.token == "t"
    assert r.linear == (0.0, -1.0, 0.5) and r.sew == 0.25 and r.frame == "mgaxos_handle"
    assert jog().linear == (0.0, 0.0, 0.0) and jog().frame == "mgaxos_base"


@pytest.mark.parametrize("obj, field", [
    ([], "message"), ({"type": "launch"}, "type"), ({"type": "jog", "linear": [0, 2, 0]},
                                                     "linear[1]"),
    ({"type": "jog", "linear": [0, float("nan"), 0]}, "linear[1]"),
    ({"type": "jog", "linear": [0, 0]}, "linear"), ({"type": "jog", "linear": "up"}, "linear"),
    ({"type": "jog", "angular": [0, 0, True]}, "angular[2]"),
    ({"type": "jog", "frame": "world"}, "frame"), ({"type": "jog", "speed": 0}, "speed"),
    ({"type": "jog", "speed": 1.5}, "speed"), ({"type": "jog", "sew": -1.01}, "sew"),
    ({"type": "jog", "id": "7"}, "id"), ({"type": "stop", "token": 5}, "token"),
    ({"type": "scenario", "action": "rm -rf"}, "action"), ({"type": "goal"}, "goal"),
    ({"type": "goal", "handle_position": [3, 0, 0]}, "handle_position"),
    ({"type": "goal", "handle_position": [0, float("inf"), 0]}, "handle_position[1]"),
    ({"type": "goal", "handle_orientation": [0, 0, 0, 2]}, "handle_orientation"),
    ({"type": "goal", "sew_angle": 4.0}, "sew_angle"),
])
def test_parse_refuses_and_names_the_field(obj, field):
    with pytest.raises(ConsoleRequestError) as e:
        parse_request(obj)
    assert e.value.field == field


def test_parse_goal_and_scenario():
    g = parse_request({"type": "goal", "handle_position": [-0.2, -0.5, 0.0], "sew_angle": 0.1})
    np.testing.assert_allclose(g.goal["handle_position"], [-0.2, -0.5, 0.0])
    assert g.goal["sew_angle"] == 0.1 and "handle_orientation" not in g.goal
    assert parse_request({"type": "scenario", "action": "reset"}).action == "reset"
    assert not parse_request({"type": "hello"}).is_control


def test_rate_limiter():
    r = RateLimiter(10.0, 3)
    assert [r.allow(0.0) for _ in range(4)] == [True, True, True, False]
    assert not r.allow(0.05) and r.allow(0.11)
    with pytest.raises(ValueError):
        RateLimiter(0.0, 1)


# ============================================================================ the logic
def kinds(actions):
    return [(a.kind, a.name) if a.kind == "call" else a.kind for a in actions]


def test_control_needs_the_token_when_one_is_set():
    logic = ConsoleLogic(token="tok-12345")
    for req in (jog(linear=[0, 1, 0]), parse_request({"type": "stop"}),
                parse_request({"type": "scenario", "action": "start"})):
        out = logic.handle(1, req, 0.0)
        assert kinds(out) == ["reply"] and not out[0].ok and "token" in out[0].message
    out = logic.handle(1, jog(linear=[0, 1, 0], token="tok-12345"), 1.0)
    assert kinds(out) == ["jog"]
    assert kinds(logic.handle(2, parse_request({"type": "stop", "token": "tok-12345"}), 1.0)
                 ) == ["jog", ("call", "tpik_stop"), ("call", "generator_stop")]
    assert logic.handle(1, parse_request({"type": "hello"}), 0.0) == []  # viewing stays open


def test_jog_is_scaled_to_the_jog_speeds():
    c = ConsoleConfig(jog_linear_speed=0.04, jog_angular_speed=0.2, jog_sew_rate=0.3,
                      jog_scapula_rate=0.1)
    a = ConsoleLogic(c).handle(1, jog(linear=[0, -1, 0.5], angular=[1, 0, 0], sew=-1,
                                      scapula=1, speed=0.5), 0.0)[0]
    assert a.kind == "jog" and a.frame == "mgaxos_base"
    np.testing.assert_allclose(a.linear, [0, -0.02, 0.01])
    np.testing.assert_allclose(a.angular, [0.1, 0, 0])
    assert a.sew == pytest.approx(-0.15) and a.scapula == pytest.approx(0.05)


def test_one_jogging_page_at_a_time_and_the_watchdog():
    logic = ConsoleLogic()
    assert kinds(logic.handle(1, jog(linear=[1, 0, 0]), 0.0)) == ["jog"]
    out = logic.handle(2, jog(linear=[-1, 0, 0]), 0.01)
    assert kinds(out) == ["reply"] and "another console" in out[0].message
    assert logic.handle(2, jog(linear=[-1, 0, 0]), 0.02) == []  # answered once per period
    assert logic.tick(0.2) == []  # within jog_timeout (0.25 s)
    out = logic.tick(0.3)  # the page went silent: zero rates, once
    assert kinds(out) == ["jog"] and out[0].linear == (0.0, 0.0, 0.0)
    assert logic.tick(0.4) == [] and logic.jog_owner is None
    assert kinds(logic.handle(2, jog(linear=[-1, 0, 0]), 0.5)) == ["jog"]  # page 2 may now


def test_release_and_disconnect_stop_the_jog():
    logic = ConsoleLogic()
    logic.handle(1, jog(linear=[1, 0, 0]), 0.0)
    assert logic.handle(2, parse_request({"type": "jog_stop"}), 0.01) == []  # not its jog
    out = logic.handle(1, parse_request({"type": "jog_stop"}), 0.02)
    assert kinds(out) == ["jog"] and out[0].linear == (0.0, 0.0, 0.0)
    logic.handle(1, jog(linear=[1, 0, 0]), 0.1)
    assert kinds(logic.disconnected(2)) == []
    out = logic.disconnected(1)
    assert kinds(out) == ["jog"] and out[0].linear == (0.0, 0.0, 0.0)
    assert logic.jog_owner is None


def test_stop_is_never_rate_limited_and_refuses_jogs_until_resumed():
    logic = ConsoleLogic(ConsoleConfig(action_rate=1.0))
    for i in range(20):
        assert ("call", "tpik_stop") in kinds(
            logic.handle(1, parse_request({"type": "stop"}), i * 1e-3))
    logic.on_tpik_state(4)  # STOPPED
    out = logic.handle(1, jog(linear=[1, 0, 0]), 1.0)
    assert kinds(out) == ["reply"] and "stopped" in out[0].message
    out = logic.handle(1, parse_request({"type": "goal", "handle_position": [0, -0.5, 0]}), 1.0)
    assert "stopped" in out[0].message
    assert kinds(logic.handle(1, parse_request({"type": "resume"}), 2.0)) == [
        ("call", "tpik_resume")]
    assert "too many" in logic.handle(1, parse_request({"type": "resume"}), 2.1)[0].message
    logic.on_tpik_state(3)  # TRACKING
    assert kinds(logic.handle(1, jog(linear=[1, 0, 0]), 3.0)) == ["jog"]


def test_the_mux_re_anchors_teleop_after_the_generator():
    logic = ConsoleLogic(ConsoleConfig(teleop_input_timeout=0.3))
    assert logic.forwarding == "teleop"
    assert logic.on_teleop_command(True, 0.0) and not logic.on_generator_command()
    out = logic.handle(1, parse_request({"type": "goal", "handle_position": [0, -0.5, 0]}), 0.0)
    assert kinds(out) == ["goal"] and logic.forwarding == "teleop"  # not sent yet
    logic.goal_sent()
    assert logic.on_generator_command() and not logic.on_teleop_command(True, 0.1)
    # a jog now: the generator is paused, teleop primed with one zero input, nothing jogged
    out = logic.handle(1, jog(linear=[1, 0, 0]), 1.0)
    assert kinds(out) == [("call", "generator_stop"), "jog"]
    assert out[1].linear == (0.0, 0.0, 0.0) and logic.source == "priming"
    assert logic.handle(1, jog(linear=[1, 0, 0]), 1.05) == []  # held: waits
    assert logic.on_generator_command()  # the paused generator's hold still goes through
    assert not logic.on_teleop_command(True, 1.1)  # teleop active on its old targets
    assert not logic.on_teleop_command(False, 1.35)  # settled, but not at the measured pose
    assert logic.on_teleop_command(True, 1.36)  # re-anchored: teleop drives again
    assert not logic.on_generator_command() and logic.source == "teleop"
    assert kinds(logic.handle(1, jog(linear=[1, 0, 0]), 1.37)) == ["jog"]


def test_reset_hands_the_arm_back_to_teleop_and_priming_retries():
    logic = ConsoleLogic(ConsoleConfig(teleop_input_timeout=0.3, prime_timeout=1.5))
    out = logic.handle(1, parse_request({"type": "scenario", "action": "start"}), 0.0)
    assert kinds(out) == [("call", "generator_start")] and logic.source == "generator"
    out = logic.handle(1, parse_request({"type": "scenario", "action": "reset"}), 1.0)
    assert kinds(out) == [("call", "generator_reset"), "jog"] and logic.source == "priming"
    assert logic.tick(2.0) == []
    assert kinds(logic.tick(2.6)) == ["jog"]  # teleop never anchored: primed again
    assert logic.on_teleop_command(True, 3.0)


def test_anchored():
    logic = ConsoleLogic()
    R = np.eye(3)
    assert logic.anchored([0, -0.5, 0], R, [0.001, -0.5, 0], R)
    assert not logic.anchored([0, -0.5, 0], R, [0.003, -0.5, 0], R)
    from mgaxos_kinematics import so3
    assert not logic.anchored([0, -0.5, 0], so3.exp([0.03, 0, 0]), [0, -0.5, 0], R)


def test_config_refuses_bad_values():
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="jog_timeout"):
            ConsoleConfig(jog_timeout=bad)


# ============================================================================ to the page
def test_arm_json_is_the_model_fk_and_json_safe():
    model = _model()
    out = protocol.arm_json(model, READY_POSE)
    json.dumps(out, allow_nan=False)
    fk = model.forward(READY_POSE)
    np.testing.assert_allclose(np.array(out["frames"]).reshape(9, 4, 4), fk.frames)
    np.testing.assert_allclose(out["handle"], fk.handle_position)
    np.testing.assert_allclose(out["wrist"], fk.wrist)
    straight = np.zeros(8)
    straight[2] = -math.pi / 2
    assert protocol.json_safe([math.nan, np.float64(math.inf), np.int64(3), np.bool_(True)]) == [
        None, None, 3, True]


def test_status_json():
    msg = SimpleNamespace(
        state=3, message="", task_names=["scapula", "handle_position"],
        manipulability=[1.0, math.nan], manipulability_bound=[0.02, 0.02],
        transition_bound=[0.02, 0.02], reconstructing=[False, True], task_active=[True, True],
        task_error=[0.0, 1e-3], velocity_saturated=False, joint_limit_active=True,
        velocity_scale=1.0, solve_time=1e-4, rejected_commands=2)
    out = protocol.status_json(msg)
    json.dumps(out, allow_nan=False)
    assert out["state_name"] == "TRACKING" and out["manipulability"] == [1.0, None]
    assert out["reconstructing"] == [False, True] and out["joint_limit_active"] is True


def test_settings():
    ok = {"allow_out_of_range": True}  # the default lengths are the paper's simulation set
    s = build_console_settings(ok)
    assert s.bind == "127.0.0.1" and s.port == 8080 and s.token is None
    s = build_console_settings({**ok, "bind": "0.0.0.0"})
    assert s.token and len(s.token) >= 32  # a network: a random token
    assert build_console_settings({**ok, "token": "my-long-token"}).token == "my-long-token"
    for bad, name in (({"token": "short"}, "token"), ({"port": 70000}, "port"),
                      ({"bind": " "}, "bind"), ({"jog_linear_speed": 2.0}, "jog_linear_speed"),
                      ({"link_lengths.forearm": 0.0}, "link_lengths.forearm")):
        with pytest.raises(ParameterError, match=name):
            build_console_settings({**ok, **bad})
    with pytest.raises(ParameterError, match="adjustment range"):
        build_console_settings({})
    assert console_url("0.0.0.0", 8080, "abc") == "http://127.0.0.1:8080/#token=abc"
    assert console_url("::1", 81) == "http://[::1]:81/"


# ============================================================================ the server
aiohttp = pytest.importorskip("aiohttp", reason="aiohttp not installed (pip install aiohttp)")


@pytest.fixture
def server(tmp_path):
    from mgaxos_trajectory.console.server import ConsoleServer, find_web_dir

    web = find_web_dir()
    three = tmp_path / "three"
    (three / "build").mkdir(parents=True)
    (three / "build" / "three.module.js").write_text("export const REVISION = 'test';\n")
    (tmp_path / "secret.js").write_text("secret\n")
    got = {"requests": [], "gone": []}
    srv = ConsoleServer(web, three, "127.0.0.1", 0,
                        lambda c, r: got["requests"].append((c, r)),
                        lambda c: got["gone"].append(c),
                        lambda: {"token_required": False})
    srv.start()
    yield srv, got
    srv.stop()


def _get(port, path, host=None):
    async def run():
        headers = {"Host": host} if host else {}
        async with aiohttp.ClientSession() as s:
            async with s.get(f"http://127.0.0.1:{port}{path}", headers=headers) as r:
                return r.status, r.headers, await r.text()
    return asyncio.run(run())


def test_server_serves_the_page_and_refuses_other_hosts_and_paths(server):
    srv, _ = server
    status, headers, text = _get(srv.port, "/")
    assert status == 200 and "MGAXOS operator console" in text
    assert headers["X-Frame-Options"] == "DENY" and "text/html" in headers["Content-Type"]
    assert _get(srv.port, "/static/console.js")[0] == 200
    status, headers, text = _get(srv.port, "/vendor/three/build/three.module.js")
    assert status == 200 and "REVISION" in text and "javascript" in headers["Content-Type"]
    assert _get(srv.port, "/", host="evil.example:8080")[0] == 403  # DNS rebinding
    for path in ("/vendor/three/../secret.js", "/vendor/three/build/../../secret.js",
                 "/static/..%2Fsecret.js", "/vendor/three/package.json", "/nothing"):
        assert _get(srv.port, path)[0] == 404, path


def test_server_websocket(server):
    srv, got = server

    async def run():
        async with aiohttp.ClientSession() as s:
            bad = await s.get(f"http://127.0.0.1:{srv.port}/ws",
                              headers={"Origin": "http://evil.example", "Connection": "Upgrade",
                                       "Upgrade": "websocket", "Sec-WebSocket-Version": "13",
                                       "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="})
            assert bad.status == 403
            async with s.ws_connect(f"http://127.0.0.1:{srv.port}/ws") as ws:
                hello = json.loads((await ws.receive(timeout=5)).data)
                assert hello["type"] == "hello" and hello["token_required"] is False
                await ws.send_str("not json")
                r1 = json.loads((await ws.receive(timeout=5)).data)
                await ws.send_str(json.dumps({"type": "jog", "linear": [0, 9, 0], "id": 4}))
                r2 = json.loads((await ws.receive(timeout=5)).data)
                await ws.send_str(json.dumps({"type": "ping", "t": 12.5}))
                pong = json.loads((await ws.receive(timeout=5)).data)
                await ws.send_str(json.dumps({"type": "jog", "linear": [0, 1, 0]}))
                srv.send(hello["client"], {"type": "reply", "ok": True, "message": "hi"})
                r3 = json.loads((await ws.receive(timeout=5)).data)
                srv.broadcast({"type": "state", "n": 1})
                state = json.loads((await ws.receive(timeout=5)).data)
            return hello, r1, r2, pong, r3, state

    hello, r1, r2, pong, r3, state = asyncio.run(run())
    assert not r1["ok"] and "not JSON" in r1["message"]
    assert not r2["ok"] and r2["id"] == 4 and "linear[1]" in r2["message"]
    assert pong == {"type": "pong", "t": 12.5}
    assert r3["message"] == "hi" and state == {"type": "state", "n": 1}
    for _ in range(100):
        if got["gone"]:
            break
        asyncio.run(asyncio.sleep(0.02))
    assert [r.kind for _, r in got["requests"]] == ["jog"]  # only the valid one
    assert got["gone"] == [hello["client"]] and srv.invalid_requests == 2
