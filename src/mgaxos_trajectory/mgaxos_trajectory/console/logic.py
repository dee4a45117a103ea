"""Plain logic of the operator console (no rclpy, no aiohttp): everything the console decides.

The console (``console_node``, docs/console.md) is a web page served by the suite on the
command computer: a 3D view of the arm, the TPIK status, jog controls, a goal form, Stop /
Resume and the scenario player. This module holds what can be decided without ROS or a web
server, so that it is unit-tested on the plain path (tests/test_console.py):

* who may do what: :func:`is_loopback`, :func:`token_required`, :func:`token_ok` (constant
  time), :func:`host_allowed` / :func:`origin_allowed` (DNS rebinding and cross-site
  websocket requests from another page in the same browser);
* what a page may ask: :func:`parse_request` turns one websocket message (JSON) into a typed
  request or raises :class:`ConsoleRequestError` naming the field;
* what to do about it: :class:`ConsoleLogic` returns *actions* (publish a jog, call a
  service, send a goal, reply) for the node to carry out. It owns the jog (one page at a
  time, a watchdog that sends zero rates when the page goes quiet or disconnects), the rate
  limits, and the command *mux*: the teleop node and the trajectory generator both produce
  task commands, and only one of them may reach the TPIK node (see :class:`ConsoleLogic`);
* what a page is sent: :func:`status_json`, :func:`arm_json` (the link frames from the
  project's own forward kinematics: the one source of geometry), all JSON-safe (NaN -> null).

Units: SI (m, rad, s); vectors in the base frame 0 (``mgaxos_base``).
"""

from __future__ import annotations

import hmac
import ipaddress
import math
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.node_logic import (
    BASE_FRAME_ID,
    MAX_TARGET_DISTANCE,
    STATE_NAMES,
)
from mgaxos_kinematics.urdf import HANDLE_LINK

__all__ = [
    "CONTROL_TYPES",
    "DEFAULT_BIND",
    "DEFAULT_PORT",
    "Action",
    "ConsoleConfig",
    "ConsoleLogic",
    "ConsoleRequestError",
    "ConsoleSettings",
    "RateLimiter",
    "Request",
    "arm_json",
    "build_console_settings",
    "command_targets_json",
    "console_param_specs",
    "console_url",
    "host_allowed",
    "is_loopback",
    "json_safe",
    "new_token",
    "origin_allowed",
    "parse_request",
    "status_json",
    "token_ok",
    "token_required",
]

DEFAULT_PORT = 8080
DEFAULT_BIND = "127.0.0.1"
#: Frames a jog may be expressed in (the teleop node's input frames).
JOG_FRAMES = (BASE_FRAME_ID, HANDLE_LINK)
#: Request types that move or stop the arm: each needs the token when one is required.
CONTROL_TYPES = ("jog", "jog_stop", "stop", "resume", "goal", "scenario")
SCENARIO_ACTIONS = ("start", "stop", "reset")
#: A refused jog is answered at most this often per page [s].
JOG_REFUSAL_PERIOD = 0.5
#: Longest websocket message a page may send [bytes] (a jog is ~150).
MAX_MESSAGE_BYTES = 4096

# sources of the task command that reaches the TPIK node
TELEOP = "teleop"
GENERATOR = "generator"
#: teleop is being re-anchored at the measured pose before it may drive the arm again
PRIMING = "priming"


# ============================================================================ access
def is_loopback(bind: str) -> bool:
    """True if ``bind`` (an address or ``localhost``) only accepts connections from this host."""
    b = bind.strip().strip("[]")
    if b.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(b).is_loopback
    except ValueError:
        return False  # a host name: treat as a network address


def token_required(bind: str, token: str | None) -> bool:
    """A token is needed for control actions when the page is reachable from a network, or
    when one was given explicitly."""
    return bool(token) or not is_loopback(bind)


def new_token() -> str:
    """A fresh random token (192 bits, URL-safe)."""
    return secrets.token_urlsafe(24)


def token_ok(expected: str | None, given: Any) -> bool:
    """``given`` equals ``expected`` (constant-time compare); always True if none expected."""
    if not expected:
        return True
    if not isinstance(given, str):
        return False
    return hmac.compare_digest(expected.encode("utf-8"), given.encode("utf-8"))


def _host_name(host: str) -> str:
    """The name part of a Host header value (``[::1]:8080`` -> ``::1``)."""
    h = host.strip()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h[1:]
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def host_allowed(host: str | None, bind: str) -> bool:
    """Whether an HTTP ``Host`` header may be served.

    Bound to loopback, only loopback names are accepted: a page of another site that a DNS
    rebinding attack pointed at 127.0.0.1 sends its own host name and is refused. Bound to a
    network, any host is served (viewing may stay open; control needs the token).
    """
    if not is_loopback(bind):
        return True
    if not host:
        return False
    return is_loopback(_host_name(host))


def origin_allowed(origin: str | None, host: str | None) -> bool:
    """Whether a websocket handshake's ``Origin`` may connect: absent (not a browser, e.g. a
    script or a test) or the console's own origin (``http://<Host>``). A page of another site
    open in the same browser is refused."""
    if origin is None:
        return True
    if not host:
        return False
    return origin.strip().lower() in (f"http://{host.strip().lower()}",
                                      f"https://{host.strip().lower()}")


# ============================================================================ requests
class ConsoleRequestError(ValueError):
    """A page request that is refused; ``field`` names the offending part."""

    def __init__(self, field_name: str, reason: str) -> None:
        super().__init__(f"{field_name}: {reason}")
        self.field = field_name
        self.reason = reason


@dataclass(frozen=True)
class Request:
    """One validated page request.

    ``kind`` is one of ``hello``, ``ping`` and CONTROL_TYPES. For ``jog``: ``linear``,
    ``angular`` (fractions in [-1, 1] of the jog speeds, per component), ``sew``, ``scapula``
    (fractions), ``frame`` and ``speed`` (overall fraction in (0, 1]). For ``goal``: any of
    ``handle_position`` (m), ``handle_orientation`` (quaternion x, y, z, w), ``sew_angle``,
    ``scapula`` (rad). For ``scenario``: ``action``. ``id`` is echoed in the reply.
    """

    kind: str
    id: int | None = None
    token: str | None = None
    linear: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sew: float = 0.0
    scapula: float = 0.0
    frame: str = BASE_FRAME_ID
    speed: float = 1.0
    action: str = ""
    goal: dict[str, Any] = field(default_factory=dict)
    t: float | None = None  # page time of a ping [ms]

    @property
    def is_control(self) -> bool:
        return self.kind in CONTROL_TYPES


def _number(value: Any, name: str, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConsoleRequestError(name, f"expected a number, got {type(value).__name__}")
    x = float(value)
    if not math.isfinite(x):
        raise ConsoleRequestError(name, f"not finite ({x})")
    if not low <= x <= high:
        raise ConsoleRequestError(name, f"{x:g} outside [{low:g}, {high:g}]")
    return x


def _vector(value: Any, name: str, n: int, low: float = -math.inf,
            high: float = math.inf) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ConsoleRequestError(name, f"expected a list of {n} numbers")
    return tuple(_number(v, f"{name}[{i}]", low, high) for i, v in enumerate(value))


def parse_request(obj: Any) -> Request:
    """Validate one decoded websocket message (a JSON object) into a :class:`Request`.

    Raises:
        ConsoleRequestError: unknown type, missing or malformed fields (named), values out of
            range (jog fractions outside [-1, 1], a goal farther than the TPIK node accepts, a
            quaternion far from unit norm).
    """
    if not isinstance(obj, Mapping):
        raise ConsoleRequestError("message", "expected a JSON object")
    kind = obj.get("type")
    if kind not in ("hello", "ping", *CONTROL_TYPES):
        raise ConsoleRequestError("type", f"unknown request type {kind!r}")
    rid = obj.get("id")
    if rid is not None and (isinstance(rid, bool) or not isinstance(rid, int)):
        raise ConsoleRequestError("id", "expected an integer")
    token = obj.get("token")
    if token is not None and not isinstance(token, str):
        raise ConsoleRequestError("token", "expected a string")
    base = {"kind": kind, "id": rid, "token": token}
    if kind == "ping":
        t = obj.get("t")
        return Request(**base, t=None if t is None else _number(t, "t"))
    if kind == "jog":
        frame = obj.get("frame", BASE_FRAME_ID)
        if frame not in JOG_FRAMES:
            raise ConsoleRequestError("frame", f"expected one of {list(JOG_FRAMES)}, got {frame!r}")
        return Request(
            **base,
            linear=_vector(obj.get("linear", [0, 0, 0]), "linear", 3, -1.0, 1.0),
            angular=_vector(obj.get("angular", [0, 0, 0]), "angular", 3, -1.0, 1.0),
            sew=_number(obj.get("sew", 0.0), "sew", -1.0, 1.0),
            scapula=_number(obj.get("scapula", 0.0), "scapula", -1.0, 1.0),
            frame=frame,
            speed=_number(obj.get("speed", 1.0), "speed", 0.01, 1.0),
        )
    if kind == "scenario":
        action = obj.get("action")
        if action not in SCENARIO_ACTIONS:
            raise ConsoleRequestError("action", f"expected one of {list(SCENARIO_ACTIONS)}, "
                                                f"got {action!r}")
        return Request(**base, action=action)
    if kind == "goal":
        goal: dict[str, Any] = {}
        if obj.get("handle_position") is not None:
            p = np.array(_vector(obj["handle_position"], "handle_position", 3))
            if np.linalg.norm(p) > MAX_TARGET_DISTANCE:
                raise ConsoleRequestError(
                    "handle_position", f"{np.linalg.norm(p):.3f} m from the base origin, more "
                                       f"than {MAX_TARGET_DISTANCE} m")
            goal["handle_position"] = p
        if obj.get("handle_orientation") is not None:
            qv = np.array(_vector(obj["handle_orientation"], "handle_orientation", 4))
            if abs(np.linalg.norm(qv) - 1.0) > 1e-3:
                raise ConsoleRequestError("handle_orientation",
                                          f"quaternion norm {np.linalg.norm(qv):.4f}, not 1")
            goal["handle_orientation"] = qv
        if obj.get("sew_angle") is not None:
            goal["sew_angle"] = _number(obj["sew_angle"], "sew_angle", -math.pi, math.pi)
        if obj.get("scapula") is not None:
            goal["scapula"] = _number(obj["scapula"], "scapula", -math.pi, math.pi)
        if not goal:
            raise ConsoleRequestError("goal", "no target given")
        return Request(**base, goal=goal)
    return Request(**base)


class RateLimiter:
    """Token bucket: at most ``rate`` events per second on average, bursts of ``burst``."""

    def __init__(self, rate: float, burst: float) -> None:
        if not (rate > 0.0 and burst >= 1.0):
            raise ValueError("rate must be > 0 and burst >= 1")
        self.rate, self.burst = float(rate), float(burst)
        self._level = float(burst)
        self._time: float | None = None

    def allow(self, now: float) -> bool:
        if self._time is not None:
            self._level = min(self.burst, self._level + (now - self._time) * self.rate)
        self._time = now
        if self._level >= 1.0:
            self._level -= 1.0
            return True
        return False


# ============================================================================ the logic
@dataclass(frozen=True)
class ConsoleConfig:
    """Settings of the console.

    Attributes:
        jog_linear_speed: handle speed of a full jog [m/s].
        jog_angular_speed: handle angular speed of a full jog [rad/s].
        jog_sew_rate, jog_scapula_rate: SEW angle and scapula rate of a full jog [rad/s].
        jog_timeout: a jogging page silent this long gets zero rates sent for it [s] (the
            page repeats a held jog at ~40 Hz; below the teleop node's ``input_timeout``).
        teleop_input_timeout: the teleop node's ``input_timeout`` [s]: how long after its last
            input it re-anchors its targets at the measured pose.
        anchor_tolerance: teleop targets within this of the measured pose count as anchored
            [m, rad] (before teleop may drive the arm again after the trajectory generator).
        prime_timeout: re-prime teleop if it has not anchored after this long [s].
        jog_rate: most jog messages forwarded per second (more are dropped).
        action_rate: most other control actions per second and page (Stop is never limited).
    """

    jog_linear_speed: float = 0.05
    jog_angular_speed: float = 0.3
    jog_sew_rate: float = 0.3
    jog_scapula_rate: float = 0.1
    jog_timeout: float = 0.25
    teleop_input_timeout: float = 0.3
    anchor_tolerance: tuple[float, float] = (0.002, 0.02)
    prime_timeout: float = 1.5
    jog_rate: float = 100.0
    action_rate: float = 5.0

    def __post_init__(self) -> None:
        for name in ("jog_linear_speed", "jog_angular_speed", "jog_sew_rate",
                     "jog_scapula_rate", "jog_timeout", "teleop_input_timeout",
                     "prime_timeout", "jog_rate", "action_rate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")


@dataclass(frozen=True)
class Action:
    """Something the node must do.

    kinds: ``jog`` (publish ``linear`` [m/s], ``angular`` [rad/s] in ``frame``, ``sew``,
    ``scapula`` [rad/s]; all zero = stop jogging), ``call`` (service ``name``: ``tpik_stop``,
    ``tpik_resume``, ``generator_start``, ``generator_stop``, ``generator_reset``; reply to
    ``client``/``id`` with its answer), ``goal`` (send ``goal`` to the trajectory generator,
    reply), ``reply`` (``ok``, ``message`` to ``client``/``id``).
    """

    kind: str
    client: int | None = None
    id: int | None = None
    name: str = ""
    linear: tuple[float, ...] = (0.0, 0.0, 0.0)
    angular: tuple[float, ...] = (0.0, 0.0, 0.0)
    sew: float = 0.0
    scapula: float = 0.0
    frame: str = BASE_FRAME_ID
    goal: dict[str, Any] = field(default_factory=dict)
    ok: bool = True
    message: str = ""


_ZERO_JOG = Action("jog")


class ConsoleLogic:
    """Requests in, actions out; the jog owner, the watchdog and the command mux.

    **The mux.** The teleop node publishes task commands all the time (targets frozen at the
    measured pose when no input comes), and so does the trajectory generator once it has a
    goal (its final targets, held). Both reach the TPIK node only through the console, which
    forwards one source: ``teleop`` (the default, and whenever a page jogs) or ``generator``
    (after a goal or a scenario start from a page). Teleop's frozen targets are where the arm
    was when teleop last drove it, so after the generator moved the arm teleop must not drive
    it before it has re-anchored: on the first jog the generator is paused, one zero jog is
    sent (teleop becomes active), and teleop's commands are forwarded again only once their
    targets are within ``anchor_tolerance`` of the measured pose (teleop re-anchors there
    ``teleop_input_timeout`` after that input). Meanwhile the generator's hold is forwarded.

    **The jog.** One page jogs at a time (the first to press; the others are told so). A jog
    is repeated by the page while the button is held; a release, a disconnect or
    ``jog_timeout`` without a repeat sends zero rates at once (so the arm stops then, not
    ``input_timeout`` later), and then nothing: teleop freezes its targets. While the TPIK
    node is stopped a jog is refused (Resume first).
    """

    def __init__(self, config: ConsoleConfig | None = None,
                 token: str | None = None) -> None:
        self.config = config if config is not None else ConsoleConfig()
        self.token = token or None
        self.source = TELEOP
        self.tpik_stopped = False
        self._jog_owner: int | None = None
        self._jog_time = -math.inf
        self._jog_rate = RateLimiter(self.config.jog_rate, max(2.0, self.config.jog_rate / 10))
        self._action_rates: dict[int, RateLimiter] = {}
        self._prime_time: float | None = None
        self._jog_refused: dict[int, float] = {}
        self.refused = 0

    # -- helpers ----------------------------------------------------------------------
    def _reply(self, client: int, req: Request, ok: bool, message: str) -> Action:
        if not ok:
            self.refused += 1
        return Action("reply", client=client, id=req.id, ok=ok, message=message)

    def _jog_action(self, req: Request) -> Action:
        c = self.config
        s = req.speed
        return Action(
            "jog",
            linear=tuple(s * c.jog_linear_speed * v for v in req.linear),
            angular=tuple(s * c.jog_angular_speed * v for v in req.angular),
            sew=s * c.jog_sew_rate * req.sew,
            scapula=s * c.jog_scapula_rate * req.scapula,
            frame=req.frame,
        )

    def _end_jog(self) -> list[Action]:
        if self._jog_owner is None:
            return []
        self._jog_owner = None
        return [_ZERO_JOG]

    def _prime(self, now: float) -> list[Action]:
        """Make teleop re-anchor: one zero input now; it anchors input_timeout later."""
        self._prime_time = now
        return [_ZERO_JOG]

    @property
    def jog_owner(self) -> int | None:
        return self._jog_owner

    @property
    def forwarding(self) -> str:
        """Which source's commands reach the TPIK node: teleop, generator (also while teleop
        is priming: the paused generator's hold)."""
        return GENERATOR if self.source in (GENERATOR, PRIMING) else TELEOP

    # -- requests ---------------------------------------------------------------------
    def handle(self, client: int, req: Request, now: float) -> list[Action]:
        """Actions for one validated request of page ``client``."""
        if req.kind in ("hello", "ping"):
            return []
        if req.is_control and not token_ok(self.token, req.token):
            text = ("refused: a valid token is needed for control actions (see the console's "
                    "start-up output)")
            if req.kind == "jog":
                return self._refuse_jog(client, req, now, text)
            return [self._reply(client, req, False, text)]
        if req.kind == "stop":  # never rate-limited
            actions = self._end_jog()
            return [*actions, Action("call", client=client, id=req.id, name="tpik_stop"),
                    Action("call", name="generator_stop")]
        if req.kind == "jog":
            return self._handle_jog(client, req, now)
        if req.kind == "jog_stop":
            if self._jog_owner == client:
                return self._end_jog()
            return []
        limiter = self._action_rates.setdefault(
            client, RateLimiter(self.config.action_rate, max(1.0, self.config.action_rate)))
        if not limiter.allow(now):
            return [self._reply(client, req, False, "refused: too many requests")]
        if req.kind == "resume":
            return [Action("call", client=client, id=req.id, name="tpik_resume")]
        if req.kind == "goal":
            if self.tpik_stopped:
                return [self._reply(client, req, False, "refused: stopped (press Resume)")]
            # the source switches when the node has sent it (goal_sent): it may refuse it
            return [*self._end_jog(), Action("goal", client=client, id=req.id, goal=req.goal)]
        # scenario player
        if req.action == "start":
            if self.tpik_stopped:
                return [self._reply(client, req, False, "refused: stopped (press Resume)")]
            self.source = GENERATOR
            return [*self._end_jog(),
                    Action("call", client=client, id=req.id, name="generator_start")]
        name = "generator_" + req.action
        actions = [Action("call", client=client, id=req.id, name=name)]
        if req.action == "reset" and self.source == GENERATOR:
            self.source = PRIMING  # the generator goes idle: teleop holds the arm again
            actions += self._prime(now)
        return actions

    def _refuse_jog(self, client: int, req: Request, now: float, text: str) -> list[Action]:
        """A refused jog is answered once per ``JOG_REFUSAL_PERIOD`` (a held button repeats
        it at 40 Hz)."""
        self.refused += 1
        if now - self._jog_refused.get(client, -math.inf) < JOG_REFUSAL_PERIOD:
            return []
        self._jog_refused[client] = now
        return [Action("reply", client=client, id=req.id, ok=False, message=text)]

    def _handle_jog(self, client: int, req: Request, now: float) -> list[Action]:
        if self.tpik_stopped:
            return [*self._end_jog(),
                    *self._refuse_jog(client, req, now, "refused: stopped (press Resume)")]
        if self._jog_owner is not None and self._jog_owner != client:
            return self._refuse_jog(client, req, now, "refused: another console is jogging")
        if self.source == GENERATOR:
            self.source = PRIMING
            self._jog_owner = client
            self._jog_time = now
            return [Action("call", name="generator_stop"), *self._prime(now)]
        self._jog_owner = client
        self._jog_time = now
        if self.source == PRIMING:
            return []  # teleop not anchored yet: the jog waits (the page keeps repeating)
        if not self._jog_rate.allow(now):
            return []
        return [self._jog_action(req)]

    def goal_sent(self) -> None:
        """The node sent a goal to the trajectory generator: its commands drive the arm."""
        self.source = GENERATOR
        self._prime_time = None

    def disconnected(self, client: int) -> list[Action]:
        """A page's connection closed: its jog ends at once."""
        self._action_rates.pop(client, None)
        self._jog_refused.pop(client, None)
        if self._jog_owner == client:
            return self._end_jog()
        return []

    # -- inputs from ROS --------------------------------------------------------------
    def on_tpik_state(self, state: int) -> None:
        """The TPIK node's state (TpikStatus.state)."""
        self.tpik_stopped = int(state) == 4  # STATE_STOPPED

    def on_teleop_command(self, anchored: bool, now: float) -> bool:
        """A teleop command arrived; ``anchored``: its targets are within anchor_tolerance of
        the measured pose (see :meth:`anchored`). Returns whether to forward it."""
        if self.source == PRIMING and self._prime_time is not None:
            settled = now - self._prime_time >= self.config.teleop_input_timeout
            if settled and anchored:
                self.source = TELEOP
                self._prime_time = None
        return self.source == TELEOP

    def on_generator_command(self) -> bool:
        """A trajectory generator command arrived: whether to forward it."""
        return self.forwarding == GENERATOR

    def tick(self, now: float) -> list[Action]:
        """Periodic duties: the jog watchdog, re-priming a teleop that did not anchor."""
        actions: list[Action] = []
        if self._jog_owner is not None and now - self._jog_time > self.config.jog_timeout:
            actions += self._end_jog()
        if (self.source == PRIMING and self._prime_time is not None
                and now - self._prime_time > self.config.prime_timeout):
            actions += self._prime(now)
        return actions

    def anchored(self, target_position, target_rotation, position, rotation) -> bool:
        """Whether teleop targets (position [m], rotation matrix) are at the measured pose."""
        tol_p, tol_r = self.config.anchor_tolerance
        if float(np.linalg.norm(np.asarray(target_position) - np.asarray(position))) > tol_p:
            return False
        err = so3.rotation_error(np.asarray(target_rotation), np.asarray(rotation))
        return float(np.linalg.norm(err)) <= tol_r


# ============================================================================ to the page
def json_safe(x: Any) -> Any:
    """``x`` with NaN/inf replaced by None and numpy values by Python ones (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return f if math.isfinite(f) else None
    return x


def status_json(msg) -> dict[str, Any]:
    """A TpikStatus-like message as the page's ``status`` object."""
    state = int(msg.state)
    return json_safe({
        "state": state,
        "state_name": STATE_NAMES.get(state, str(state)),
        "message": str(msg.message),
        "task_names": list(msg.task_names),
        "manipulability": list(msg.manipulability),
        "manipulability_bound": list(msg.manipulability_bound),
        "transition_bound": list(msg.transition_bound),
        "reconstructing": list(msg.reconstructing),
        "task_active": list(msg.task_active),
        "task_error": list(msg.task_error),
        "velocity_saturated": bool(msg.velocity_saturated),
        "joint_limit_active": bool(msg.joint_limit_active),
        "velocity_scale": float(msg.velocity_scale),
        "solve_time": float(msg.solve_time),
        "rejected_commands": int(msg.rejected_commands),
    })


def arm_json(model, q: Sequence[float]) -> dict[str, Any]:
    """What the 3D view draws, from the model's forward kinematics at ``q`` [rad].

    ``frames``: the 9 D-H frames T_0i as row-major 4x4 lists (frame 0 = base); ``shoulder``,
    ``elbow``, ``wrist``, ``handle``: the points S, E, W, p_h; ``handle_rotation``: R_h
    (rows); ``sew_angle``: phi (None where undefined).
    """
    q = np.asarray(q, dtype=float)
    fk = model.forward(q)
    sew = model.sew(q)
    return json_safe({
        "q": q,
        "frames": fk.frames.reshape(len(fk.frames), 16),
        "shoulder": fk.shoulder,
        "elbow": fk.elbow,
        "wrist": fk.wrist,
        "handle": fk.handle_position,
        "handle_rotation": fk.handle_rotation,
        "sew_angle": sew.angle if sew.defined else None,
    })


def command_targets_json(msg) -> dict[str, Any]:
    """The targets of a TaskCommand-like message for the page (handle target, active flags)."""
    p = msg.handle_position
    o = msg.handle_orientation
    out: dict[str, Any] = {
        "handle_position": [p.x, p.y, p.z] if msg.handle_position_active else None,
        "handle_rotation": None,
        "sew_angle": msg.sew_angle if msg.sew_active else None,
        "scapula": msg.scapula_elevation if msg.scapula_active else None,
    }
    if msg.handle_rotation_active:
        try:
            out["handle_rotation"] = so3.quaternion_to_matrix([o.x, o.y, o.z, o.w])
        except ValueError:
            out["handle_rotation"] = None
    return json_safe(out)


# ============================================================================ parameters
@dataclass(frozen=True)
class ConsoleSettings:
    """A validated console parameter set."""

    values: dict[str, Any]
    config: ConsoleConfig
    model: Any  # ExoskeletonModel of the TPIK node's lengths (forward kinematics of the view)
    bind: str
    port: int
    token: str | None  # None: control actions need no token (loopback, none given)
    warnings: tuple[str, ...] = ()


def console_param_specs() -> list:
    """Parameters of the console node (defaults from ConsoleConfig and dh.LinkLengths)."""
    from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengths
    from mgaxos_kinematics.node_logic import ParamSpec

    c = ConsoleConfig()
    lengths = LinkLengths()
    specs = [
        ParamSpec("bind", DEFAULT_BIND,
                  "address the web server listens on (127.0.0.1: this computer only; any "
                  "other address makes every control action need the token)", read_only=True),
        ParamSpec("port", DEFAULT_PORT, "TCP port of the web server (0: any free port)",
                  0, 65535, read_only=True),
        ParamSpec("token", "",
                  "token for control actions ('' = a random one when bound to a network, none "
                  "on loopback); printed at start-up", read_only=True),
        ParamSpec("url_file", "", "write the page's URL to this file once serving ('' = no)",
                  read_only=True),
        ParamSpec("web_dir", "", "the page's files ('' = installed share/.../web)",
                  read_only=True),
        ParamSpec("three_dir", "",
                  "three.js npm package directory ('' = web/node_modules/three)", read_only=True),
        ParamSpec("state_rate_hz", 30.0, "rate of the state sent to the pages [Hz]", 1.0, 100.0,
                  read_only=True),
        ParamSpec("jog_linear_speed", c.jog_linear_speed, "handle speed of a full jog [m/s]",
                  1e-3, 0.5),
        ParamSpec("jog_angular_speed", c.jog_angular_speed,
                  "handle angular speed of a full jog [rad/s]", 1e-3, 2.0),
        ParamSpec("jog_sew_rate", c.jog_sew_rate, "SEW angle rate of a full jog [rad/s]",
                  1e-3, 2.0),
        ParamSpec("jog_scapula_rate", c.jog_scapula_rate,
                  "scapula rate of a full jog [rad/s]", 1e-3, 1.0),
        ParamSpec("jog_timeout", c.jog_timeout,
                  "a jogging page silent this long: zero rates sent for it [s]", 0.05, 1.0),
        ParamSpec("teleop_input_timeout", c.teleop_input_timeout,
                  "the teleop node's input_timeout [s] (config/teleop.yaml)", 0.01, 5.0),
        ParamSpec("allow_out_of_range", False,
                  "model: accept link lengths outside their adjustment ranges"),
    ]
    for name in LENGTH_RANGES:
        specs.append(ParamSpec(f"link_lengths.{name}", float(getattr(lengths, name)),
                               f"model: passive {name} length [m] (the TPIK node's)", 0.01, 1.0,
                               read_only=True))
    return specs


def build_console_settings(values: Mapping[str, Any]) -> ConsoleSettings:
    """Validate a whole console parameter set (missing names take their defaults).

    A network bind without a token gets a fresh random one (:func:`new_token`).

    Raises:
        ParameterError: naming the parameter at fault.
    """
    import warnings

    from mgaxos_kinematics.dh import LENGTH_RANGES, LinkLengthError, LinkLengths
    from mgaxos_kinematics.model import ExoskeletonModel
    from mgaxos_kinematics.node_logic import ParameterError, merge_parameters

    v = merge_parameters(console_param_specs(), {}, values)
    bind = v["bind"].strip()
    if not bind:
        raise ParameterError("bind: must not be empty (127.0.0.1 for this computer only)")
    token = v["token"].strip() or None
    if token is not None and len(token) < 8:
        raise ParameterError("token: at least 8 characters")
    if token is None and token_required(bind, None):
        token = new_token()
    try:
        config = ConsoleConfig(
            jog_linear_speed=v["jog_linear_speed"], jog_angular_speed=v["jog_angular_speed"],
            jog_sew_rate=v["jog_sew_rate"], jog_scapula_rate=v["jog_scapula_rate"],
            jog_timeout=v["jog_timeout"], teleop_input_timeout=v["teleop_input_timeout"])
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    lengths = LinkLengths(**{n: v[f"link_lengths.{n}"] for n in LENGTH_RANGES})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = ExoskeletonModel(lengths, allow_out_of_range=v["allow_out_of_range"])
        except LinkLengthError as exc:
            raise ParameterError(f"link_lengths.*: {exc}") from None
    return ConsoleSettings(v, config, model, bind, int(v["port"]), token,
                           tuple(str(w.message) for w in caught))


def console_url(bind: str, port: int, token: str | None = None) -> str:
    """The URL to open (the token, if any, in the fragment: it never reaches a server log)."""
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    if ":" in host and not host.startswith("["):
        host = f"[{host}]"
    return f"http://{host}:{port}/" + (f"#token={token}" if token else "")
