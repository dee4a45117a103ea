"""What the node campaign sends, without ROS: task commands (valid, HOLD, hostile), the hostile
stream, the node's own verdict on them, bad parameter requests, and the moving targets and
model of the paper it tracks with (positions m, base frame 0; stamps ns)."""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    CommandRejected,
    build_tpik_settings,
    command_to_targets,
    tpik_param_specs,
)
from mgaxos_kinematics.dh import JOINT_NAMES, LinkLengths
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.node_params import ParameterError, merge_parameters


def blank_command() -> SimpleNamespace:
    """A TaskCommand-shaped object with the message's default values (no ROS needed)."""
    ns = SimpleNamespace
    return ns(
        header=ns(stamp=ns(sec=0, nanosec=0), frame_id=""),
        scapula_elevation=0.0,
        handle_position=ns(x=0.0, y=0.0, z=0.0),
        handle_orientation=ns(x=0.0, y=0.0, z=0.0, w=1.0),
        sew_angle=0.0,
        scapula_rate=0.0,
        handle_linear_velocity=ns(x=0.0, y=0.0, z=0.0),
        handle_angular_velocity=ns(x=0.0, y=0.0, z=0.0),
        sew_rate=0.0,
        scapula_active=False,
        handle_position_active=False,
        handle_rotation_active=False,
        sew_active=False,
    )


def set_stamp(msg, t_ns: int):
    """Set ``msg.header.stamp`` to ``t_ns`` [ns] (floor division: sec may be negative)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    msg.header.stamp.sec = int(sec)
    msg.header.stamp.nanosec = int(nsec)
    return msg


def stamp_ns(msg) -> int:
    """``msg.header.stamp`` in ns."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _set_xyz(obj, v) -> None:
    obj.x, obj.y, obj.z = (float(c) for c in v)


def valid_command(msg, t_ns: int, position, velocity=(0.0, 0.0, 0.0)):
    """Fill ``msg`` as a valid handle-position command stamped ``t_ns`` (others inactive)."""
    set_stamp(msg, t_ns)
    msg.header.frame_id = BASE_FRAME_ID
    _set_xyz(msg.handle_position, position)
    _set_xyz(msg.handle_linear_velocity, velocity)
    msg.handle_position_active = True
    return msg


def hold_command(msg, t_ns: int):
    """Fill ``msg`` as a HOLD command (no task active) stamped ``t_ns``."""
    set_stamp(msg, t_ns)
    msg.header.frame_id = BASE_FRAME_ID
    msg.scapula_active = msg.handle_position_active = False
    msg.handle_rotation_active = msg.sew_active = False
    return msg


_WRONG_FRAMES = ("", "world", "base_link", "MGAXOS_BASE", "mgaxos_base ", " mgaxos_base",
                 "mgaxos_base/", "/mgaxos_base", "mgaxos_base\n", "mgaxos_base.", "mgaxos")

#: Hostile command categories of :func:`hostile_command` (each must be rejected).
HOSTILE_CATEGORIES = (
    "nan_position", "inf_position", "nan_inactive_field", "nan_rate", "inf_rate",
    "non_unit_quaternion", "zero_quaternion", "nan_quaternion", "huge_target", "huge_rate",
    "scapula_out_of_limits", "wrong_frame_id", "bad_nanosec", "stale_stamp", "multiple_faults",
)


def _random_unit(rng: random.Random, n: int = 3) -> np.ndarray:
    while True:
        v = np.array([rng.gauss(0.0, 1.0) for _ in range(n)])
        norm = float(np.linalg.norm(v))
        if norm > 1e-6:
            return v / norm


def hostile_command(
    make: Callable[[], Any],
    category: str,
    rng: random.Random,
    *,
    now_ns: int,
    last_valid_ns: int,
    position,
    decoy,
    limits: JointLimits | None = None,
):
    """A malformed task command of ``category`` (one of :data:`HOSTILE_CATEGORIES`).

    Each starts as a valid handle-position command toward ``position`` stamped ``now_ns`` and
    is then broken in one way (two for ``multiple_faults``). ``stale_stamp`` is stamped 1 us to
    100 s before ``last_valid_ns`` (a stamp the node has already accepted) and aims at
    ``decoy`` instead, so a wrongly accepted one would visibly move the arm. ``make`` builds an
    empty message (``TaskCommand`` or :func:`blank_command`).
    """
    limits = limits or JointLimits()
    msg = valid_command(make(), now_ns, position)
    if category == "multiple_faults":
        pair = rng.sample([c for c in HOSTILE_CATEGORIES if c != "multiple_faults"], 2)
        # stale_stamp re-aims the command at the decoy: break it first, then the other
        for cat in sorted(pair, key=lambda c: c != "stale_stamp"):
            msg = _break(msg, cat, rng, now_ns, last_valid_ns, decoy, limits)
        return msg
    if category not in HOSTILE_CATEGORIES:
        raise ValueError(f"unknown hostile category {category!r}")
    return _break(msg, category, rng, now_ns, last_valid_ns, decoy, limits)


def _break(msg, category, rng, now_ns, last_valid_ns, decoy, limits):
    axis = rng.choice("xyz")
    if category == "nan_position":
        setattr(msg.handle_position, axis, math.nan)
    elif category == "inf_position":
        setattr(msg.handle_position, axis, rng.choice([math.inf, -math.inf]))
    elif category == "nan_inactive_field":
        field = rng.choice(["sew_angle", "scapula_elevation", "scapula_rate", "sew_rate"])
        setattr(msg, field, rng.choice([math.nan, math.inf, -math.inf]))
    elif category == "nan_rate":
        setattr(msg.handle_linear_velocity, axis, math.nan)
    elif category == "inf_rate":
        setattr(msg.handle_angular_velocity, axis, rng.choice([math.inf, -math.inf]))
    elif category in ("non_unit_quaternion", "zero_quaternion", "nan_quaternion"):
        if category == "non_unit_quaternion":
            norm = rng.choice([0.0011, 0.5, 0.9, 0.99, 1.01, 1.1, 2.0, 1e3, 1e150])
            q = _random_unit(rng, 4) * norm
        elif category == "zero_quaternion":
            q = np.zeros(4)
        else:
            q = _random_unit(rng, 4)
            q[rng.randrange(4)] = math.nan
        o = msg.handle_orientation
        o.x, o.y, o.z, o.w = (float(c) for c in q)
        msg.handle_rotation_active = True
    elif category == "huge_target":
        _set_xyz(msg.handle_position,
                 _random_unit(rng) * rng.choice([2.001, 2.5, 10.0, 1e3, 1e9, 1e300]))
    elif category == "huge_rate":
        if rng.random() < 0.5:
            _set_xyz(msg.handle_linear_velocity,
                     _random_unit(rng) * rng.choice([1.001, 5.0, 1e6, 1e300]))
        else:
            msg.handle_rotation_active = True  # identity orientation: a valid quaternion
            _set_xyz(msg.handle_angular_velocity,
                     _random_unit(rng) * rng.choice([6.3, 100.0, 1e300]))
    elif category == "scapula_out_of_limits":
        lo, hi = float(limits.lower[0]), float(limits.upper[0])
        msg.scapula_active = True
        msg.scapula_elevation = rng.choice(
            [hi + 1e-6, hi + 0.5, lo - 1e-6, lo - 0.5, 1e10, -1e300])
    elif category == "wrong_frame_id":
        msg.header.frame_id = rng.choice(_WRONG_FRAMES) if rng.random() > 0.02 else "x" * 10000
    elif category == "bad_nanosec":
        msg.header.stamp.nanosec = rng.choice([1_000_000_000, 1_999_999_999, 2**32 - 1])
    elif category == "stale_stamp":
        # at least 1 us: the node compares stamps as float seconds (~0.24 us resolution now)
        back = rng.choice([1000, 1_000_000, 50_000_000, 1_000_000_000, 100_000_000_000])
        set_stamp(msg, max(last_valid_ns - back, 1))
        _set_xyz(msg.handle_position, decoy)
    else:  # pragma: no cover - guarded by the caller
        raise ValueError(category)
    return msg


@dataclass
class ScheduledCommand:
    """One command of a :func:`hostile_schedule`: send it ``offset_s`` after the start."""

    offset_s: float
    category: str  # "valid" or one of HOSTILE_CATEGORIES
    msg: Any
    rejected_field: str | None  # what the node's validation rejects it for (None: accepted)


def hostile_schedule(
    make: Callable[[], Any],
    rng: random.Random,
    *,
    seconds: float,
    start_ns: int,
    reference_ns: int,
    position,
    decoy,
    rate_hz: float = 1000.0,
    valid_every: int = 20,
    limits: JointLimits | None = None,
) -> list[ScheduledCommand]:
    """The hostile stream, built before it is sent: ``rate_hz`` commands for ``seconds``.

    Every ``valid_every``-th one is the valid command toward ``position``; the others are
    random :func:`hostile_command` s. Stamps follow the planned send times from ``start_ns``
    (so they increase like a real sender's); ``stale_stamp`` ones are older than
    ``reference_ns``, a stamp the node accepted before the stream (older than anything it can
    hold later, even if it drops valid commands under the flood). Each is checked with the
    node's own validation (:func:`expected_rejection`, previous stamp ``reference_ns``): a
    hostile command it would accept keeps ``rejected_field`` None (the caller must not send
    it and report it).
    """
    limits = limits or JointLimits()
    out = []
    n = round(seconds * rate_hz)
    for i in range(1, n + 1):
        offset = i / rate_hz
        t_ns = start_ns + int(offset * 1e9)
        if i % valid_every == 0:
            msg = valid_command(make(), t_ns, position)
            out.append(ScheduledCommand(offset, "valid", msg,
                                        expected_rejection(msg, reference_ns * 1e-9, limits)))
            continue
        cat = rng.choice(HOSTILE_CATEGORIES)
        msg = hostile_command(make, cat, rng, now_ns=t_ns, last_valid_ns=reference_ns,
                              position=position, decoy=decoy, limits=limits)
        out.append(ScheduledCommand(offset, cat, msg,
                                    expected_rejection(msg, reference_ns * 1e-9, limits)))
    return out


def expected_rejection(msg, previous_stamp_s: float | None, limits: JointLimits | None = None):
    """The field the tpik node's validation rejects ``msg`` for, or None if it accepts it.

    This runs the node's own validation (``control.command_to_targets``) with the previous
    accepted stamp, i.e. the throttle key of the node's rejection warning.
    """
    try:
        command_to_targets(msg, limits or JointLimits(), previous_stamp=previous_stamp_s)
    except CommandRejected as exc:
        return exc.field
    return None
class _NotSet:
    """Marker of a parameter set to NOT_SET (an attempt to undeclare it)."""

    def __repr__(self) -> str:
        return "NOT_SET"


NOT_SET = _NotSet()


def _is_invalid_set(current: dict[str, Any], changes: dict[str, Any]) -> bool:
    """True if the node's own validation refuses ``changes`` on top of ``current``."""
    try:
        build_tpik_settings(merge_parameters(tpik_param_specs(), current, changes))
    except ParameterError:
        return True
    return False


def _bad_value_changes(current: dict[str, Any], rng: random.Random) -> list[tuple[dict, str]]:
    """Candidate single changes that the validation must refuse, with what they try."""
    specs = {s.name: s for s in tpik_param_specs()}
    cands: list[tuple[dict, str]] = []
    for name, s in specs.items():
        if s.type_name == "double" and s.low is not None and s.high is not None:
            span = s.high - s.low
            cands.append(({name: s.high + max(span, 1.0) * rng.uniform(0.01, 2.0)},
                          "above its range"))
            cands.append(({name: s.low - max(span, 1.0) * rng.uniform(0.01, 2.0)},
                          "below its range"))
            cands.append(({name: rng.choice([math.nan, math.inf, -math.inf])}, "non-finite"))
    lo, hi = current["sew_fade_low"], current["sew_fade_high"]
    cands += [
        ({"sew_fade_low": min(hi + 0.01, 1.0)}, "sew_fade_low above sew_fade_high"),
        ({"sew_fade_high": max(lo - 0.01, 0.0)}, "sew_fade_high below sew_fade_low"),
        ({"priority": ["position", "handle_position"]}, "priority: a task twice (alias)"),
        ({"priority": ["scapula", "elbow"]}, "priority: unknown task"),
        ({"manipulability_source": rng.choice(["both", "", "PROJECTED"])},
         "manipulability_source: unknown"),
        ({"sew_reference": [0.0, 0.0, 0.0]}, "sew_reference: zero vector"),
        ({"sew_reference": [1.0, 0.0]}, "sew_reference: 2 entries"),
        ({"sew_reference": [0.0, math.nan, -1.0]}, "sew_reference: NaN"),
        ({"allow_out_of_range": False}, "allow_out_of_range off with the paper's lengths"),
    ]
    joint = rng.choice(JOINT_NAMES)
    cands.append(({f"joints.{joint}.lower": current[f"joints.{joint}.upper"] + 0.1},
                  "joint lower stop above its upper stop"))
    cands.append(({f"joints.{joint}.upper": current[f"joints.{joint}.lower"] - 0.1},
                  "joint upper stop below its lower stop"))
    return [(c, what) for c, what in cands if _is_invalid_set(current, c)]


_WRONG_TYPES: tuple[tuple[str, Any], ...] = (
    ("gain", "fast"), ("gain", True), ("rate_hz", [100.0]), ("priority", "position"),
    ("reconstruction", 1.0), ("manipulability_source", 3), ("sew_reference", "down"),
    ("command_timeout", [0.2, 0.3]), ("joints.elbow_flexion.max_velocity", "1"),
)

_GOOD_CHANGES: tuple[tuple[str, Callable[[random.Random], Any]], ...] = (
    ("gain", lambda r: round(r.uniform(5.0, 15.0), 3)),
    ("manipulability_bound.position", lambda r: round(r.uniform(0.01, 0.05), 4)),
    ("command_timeout", lambda r: round(r.uniform(0.15, 0.3), 3)),
    ("joint_state_timeout", lambda r: round(r.uniform(0.08, 0.12), 3)),
)


def bad_parameter_requests(current: dict[str, Any], rng: random.Random, n: int):
    """``n`` bad parameter requests for the tpik node, as dicts with

    ``service`` ("set_parameters" or "set_parameters_atomically"), ``changes`` (name -> value,
    :data:`NOT_SET` for an undeclare attempt), ``what`` and ``good`` (the names of the valid
    changes mixed into it, usually none). Every request must be refused:
    value-level ones are checked here with the node's own validation (control); wrong
    types, undeclaring a statically typed parameter and undeclared names are refused by rclpy.
    A third of the atomic ones mix good changes with a bad one (the set must change nothing).
    """
    value_bad = _bad_value_changes(current, rng)
    requests = []
    for i in range(n):
        kind = rng.random()
        if kind < 0.15:
            name, value = rng.choice(_WRONG_TYPES)
            changes, what = {name: value}, f"wrong type for {name}"
        elif kind < 0.22:
            changes, what = {rng.choice(["gain", "rate_hz", "priority"]): NOT_SET}, \
                "undeclare a parameter (NOT_SET)"
        elif kind < 0.28:
            changes, what = {"no_such_parameter": 1.0}, "undeclared parameter"
        else:
            k = rng.randint(1, 3)
            picked = rng.sample(value_bad, min(k, len(value_bad)))
            changes, whats = {}, []
            for c, what in picked:
                if not set(c) & set(changes):
                    changes.update(c)
                    whats.append(what)
            what = "; ".join(whats)
            if not _is_invalid_set(current, changes):  # two bad ones cancelled out: skip
                changes, what = picked[0]
        service = "set_parameters" if i % 2 == 0 else "set_parameters_atomically"
        good: dict[str, Any] = {}
        if service == "set_parameters_atomically" and rng.random() < 0.35:
            good = {name: fn(rng) for name, fn in rng.sample(_GOOD_CHANGES, 2)
                    if name not in changes}
            changes = {**good, **changes}
            what = f"mixed: good {sorted(good)} + bad ({what})"
        requests.append({"service": service, "changes": changes, "what": what,
                         "good": sorted(good)})
    return requests


def _paper_model():


    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


def _circle(center, radius: float = 0.02, period: float = 4.0):
    c = np.asarray(center, dtype=float)
    w = 2.0 * math.pi / period

    def target(t: float):
        p = c + radius * np.array([0.0, math.cos(w * t) - 1.0, math.sin(w * t)])
        v = radius * w * np.array([0.0, -math.sin(w * t), math.cos(w * t)])
        return p, v

    return target
