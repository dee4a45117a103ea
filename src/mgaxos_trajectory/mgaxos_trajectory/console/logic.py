"""What the operator console decides (no rclpy, no aiohttp): requests in, actions out.

:class:`ConsoleLogic` returns *actions* (publish a jog, call a service, send a goal, reply) for
the node to carry out. It owns the jog (one page at a time, a watchdog that sends zero rates
when the page goes quiet or disconnects), the rate limits, and the command *mux*: the teleop
node and the trajectory generator both produce task commands, and only one of them may reach
the TPIK node (see :class:`ConsoleLogic`).

Units: SI (m, rad, s); vectors in the base frame 0 (``mgaxos_base``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import BASE_FRAME_ID

from .access import token_ok
from .protocol import Request

__all__ = [
    "Action",
    "ConsoleConfig",
    "ConsoleLogic",
    "RateLimiter",
]

#: A refused jog is answered at most this often per page [s].
JOG_REFUSAL_PERIOD = 0.5

# sources of the task command that reaches the TPIK node
TELEOP = "teleop"
GENERATOR = "generator"
#: teleop is being re-anchored at the measured pose before it may drive the arm again
PRIMING = "priming"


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
