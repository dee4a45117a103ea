"""The operator console's websocket messages (no rclpy, no aiohttp): requests in, state out.

* what a page may ask: :func:`parse_request` turns one websocket message (JSON) into a typed
  :class:`Request` or raises :class:`ConsoleRequestError` naming the field;
* what a page is sent: :func:`status_json`, :func:`arm_json` (the link frames from the
  project's own forward kinematics: the one source of geometry), :func:`command_targets_json`,
  all JSON-safe (:func:`json_safe`: NaN -> null).

Units: SI (m, rad, s); vectors in the base frame 0 (``mgaxos_base``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import BASE_FRAME_ID, MAX_TARGET_DISTANCE, STATE_NAMES
from mgaxos_kinematics.urdf import HANDLE_LINK

__all__ = [
    "CONTROL_TYPES",
    "MAX_MESSAGE_BYTES",
    "ConsoleRequestError",
    "Request",
    "arm_json",
    "command_targets_json",
    "json_safe",
    "parse_request",
    "status_json",
]

#: Frames a jog may be expressed in (the teleop node's input frames).
JOG_FRAMES = (BASE_FRAME_ID, HANDLE_LINK)
#: Request types that move or stop the arm: each needs the token when one is required.
CONTROL_TYPES = ("jog", "jog_stop", "stop", "resume", "goal", "scenario")
SCENARIO_ACTIONS = ("start", "stop", "reset")
#: Longest websocket message a page may send [bytes] (a jog is ~150).
MAX_MESSAGE_BYTES = 4096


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
