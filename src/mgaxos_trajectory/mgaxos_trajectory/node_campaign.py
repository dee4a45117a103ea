"""Node-level reliability campaign (issue 6): hostile input, faults, latency and rate.

    python3 -m mgaxos_trajectory.node_campaign --out DIR [--duration S] [--cycles N]
        [--domain-id 82] [--seed 0]

Run it under ROS 2 Jazzy after ``colcon build`` and ``source install/setup.bash``. It starts
its own ``tpik``, ``servo_sim`` and ``trajectory_generator`` processes (the installed
executables, with the parameter files of ``share/mgaxos_trajectory/config``), talks to them from
one rclpy node of its own, kills and restarts them, and writes

* ``DIR/node_campaign.json``: every figure, every violation with a reproducer;
* ``DIR/node_campaign.md``: the table (what was tried, how many, violations, figures);
* ``DIR/logs/*.log``: the output of every node process it started.

DDS stays on this host: before rclpy is imported the environment is set as scripts/env.sh
sets it (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, Cyclone DDS with the loopback-only
profile ``cyclonedds-localhost.xml``, multicast off), in a domain of its own (``--domain-id``,
default 82); the campaign refuses to run without that profile. The child processes inherit it.

``--duration`` [s] is the time budget of the timed phases (rate windows, latency, stop cycles,
hostile stream); the kill/restart cycles (``--cycles`` of each) and the probes add a fixed
~10 s per cycle. The long versions of the launch tests (src/*/test/test_*faults_launch.py):

=====================  ====================================================================
rate_100, rate_1k      achieved TPIK rate (``rate_hz`` 100 and 1000) while tracking a moving
                       command stream; from the TpikStatus header stamps (node clock)
latency_100, _1k       command-in -> velocity-out latency (method below)
stop_100, stop_1k      ``tpik/stop`` while the arm moves: every velocity command published
                       after the stop's zero command (the node publishes it before it sends
                       the response) must be zero until ``tpik/resume``, by DDS source
                       timestamp; delay request -> that zero, against one control period
hostile                malformed/hostile TaskCommands at ~1 kHz (NaN, inf, non-unit and zero
                       quaternions, huge targets and rates, joint-1 limits, wrong frame ids,
                       bad and stale stamps) interleaved with a valid command at 50 Hz
params                 bursts of bad SetParameters / SetParametersAtomically requests and
                       mixed good+bad atomic sets: all rejected, every parameter unchanged
servo_kill             SIGKILL of servo_sim while tracking: zero velocity within the joint
                       state timeout, state HOLD_STALE_JOINT_STATES; restart (at the last
                       measured position): tracking resumes
generator_kill         SIGKILL of trajectory_generator during a goal move: command timeout
                       -> HOLD_STALE_COMMAND, zero velocity, the arm stays put
tpik_sigterm           probe: SIGTERM to tpik while tracking: its last velocity command must
                       be zero (it says so: "used on stop and on shutdown")
tpik_sigkill           probe: SIGKILL of tpik: the servo watchdog stops the joints
stamp probes           a negative stamp and a far-future stamp (see the report)
=====================  ====================================================================

**Latency, as measured.** The campaign alternates a *move* command (handle position 1 cm from
the arm, alternating sides) and a *HOLD* command (no task active), each published once, after
the previous one's effect was seen. ``t_pub`` = ``time.time_ns()`` just before ``publish()``
(also the command's header stamp). The velocity command *produced by* it is the first one on
``mgaxos/velocity_controller/commands`` whose DDS source timestamp is later than ``t_pub``
and which matches it (non-zero after a move, all zeros after a HOLD): every earlier one still
shows the previous command. ``e2e`` = its DDS reception timestamp in the campaign process
minus ``t_pub`` (command transport + wait for the next control tick + solve + velocity
transport); ``in_node`` = its source timestamp (the tpik node's publish) minus ``t_pub``.
Both clocks are this host's system clock (MessageInfo timestamps of rmw_cyclonedds_cpp). The
wait for the tick is uniform in [0, 1/rate] (random pauses between samples decorrelate the
phase), so the median is about half a period plus transport.

The pure helpers at the top (statistics, rates, latency matching, hostile commands and bad
parameter sets, the report) need neither rclpy nor a ROS installation and are unit-tested in
tests/test_node_campaign.py.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mgaxos_kinematics.dh import JOINT_NAMES, N_JOINTS
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.node_logic import (
    BASE_FRAME_ID,
    CommandRejected,
    ParameterError,
    build_tpik_settings,
    command_to_targets,
    merge_parameters,
    tpik_param_specs,
)

__all__ = [
    "HOSTILE_CATEGORIES",
    "NOT_SET",
    "ScheduledCommand",
    "Violation",
    "bad_parameter_requests",
    "blank_command",
    "expected_rejection",
    "first_matching",
    "hold_command",
    "hostile_command",
    "hostile_schedule",
    "log_line_bound",
    "main",
    "measure_latency",
    "rate_from_stamps",
    "rate_within",
    "render_markdown",
    "set_stamp",
    "stamp_ns",
    "summarize",
    "valid_command",
    "velocity_problem",
    "write_report",
]

#: Relative slack of the velocity limit check (the tpik node's own, node_logic).
VELOCITY_SLACK = 1e-9
#: Period of the tpik node's log throttle (LogThrottle(1.0) in tpik_node) [s].
LOG_THROTTLE_PERIOD = 1.0
#: The text of the tpik node's throttled rejection warning.
REJECTION_LOG_TEXT = "rejected task command"
#: Tolerance of the achieved rate [relative].
RATE_TOLERANCE = 0.10


# ============================================================================ statistics
def summarize(values: Iterable[float], scale: float = 1.0) -> dict[str, Any]:
    """n, min, median, p99, max and mean of the finite ``values`` times ``scale``.

    p99 is numpy's linear-interpolation percentile; every figure is None when there are no
    finite values.
    """
    a = np.array([float(v) for v in values if v is not None and math.isfinite(float(v))])
    if a.size == 0:
        return {"n": 0, "min": None, "median": None, "p99": None, "max": None, "mean": None}
    a = a * scale
    return {
        "n": int(a.size),
        "min": float(a.min()),
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def rate_from_stamps(stamps_s: Sequence[float]) -> dict[str, Any]:
    """Achieved rate of a periodic publisher from its message stamps [s].

    Returns n, window_s, ``rate_hz`` = (n - 1) / (last - first), the period statistics in ms
    (median, p99, max: :func:`summarize`) and the rates at the median and at the p99 period.
    A missed or late cycle shows as a long period; the stamps are sorted first.
    """
    s = np.sort(np.asarray([float(x) for x in stamps_s], dtype=float))
    out: dict[str, Any] = {"n": int(s.size), "window_s": None, "rate_hz": None,
                           "period_ms": summarize([]), "rate_at_median_period_hz": None,
                           "rate_at_p99_period_hz": None}
    if s.size < 2 or s[-1] <= s[0]:
        return out
    d = np.diff(s)
    out["window_s"] = float(s[-1] - s[0])
    out["rate_hz"] = float((s.size - 1) / (s[-1] - s[0]))
    out["period_ms"] = summarize(d, 1e3)
    med, p99 = float(np.median(d)), float(np.percentile(d, 99))
    out["rate_at_median_period_hz"] = 1.0 / med if med > 0 else None
    out["rate_at_p99_period_hz"] = 1.0 / p99 if p99 > 0 else None
    return out


def rate_within(measured: float | None, nominal: float, tolerance: float = RATE_TOLERANCE) -> bool:
    """True if ``measured`` [Hz] is within ``tolerance`` (relative) of ``nominal``."""
    return measured is not None and abs(measured - nominal) <= tolerance * nominal


def velocity_problem(data: Sequence[float], max_velocity, slack: float = VELOCITY_SLACK):
    """None if ``data`` is 8 finite joint velocities within ``max_velocity`` [rad/s], else why."""
    try:
        v = np.array([float(x) for x in data], dtype=float)
    except (TypeError, ValueError):
        return "not numbers"
    if v.shape != (N_JOINTS,):
        return f"{v.size} entries, not {N_JOINTS}"
    if not np.all(np.isfinite(v)):
        return "non-finite"
    over = np.abs(v) > np.asarray(max_velocity, dtype=float) * (1.0 + slack)
    if np.any(over):
        return "over the limit on " + ", ".join(JOINT_NAMES[i] for i in np.flatnonzero(over))
    return None


@dataclass(frozen=True)
class VelocityRecord:
    """One received velocity command: DDS source/reception stamps [ns], non-zero or not."""

    source_ns: int
    received_ns: int
    nonzero: bool


def first_matching(records: Sequence, t_pub_ns: int, nonzero: bool, start: int = 0):
    """Index of the first record (from ``start``) published after ``t_pub_ns`` whose
    zero/non-zero-ness is ``nonzero``; None if there is none yet.

    Records are objects with ``source_ns`` and ``nonzero`` (e.g. :class:`VelocityRecord`),
    in reception order.
    """
    for i in range(start, len(records)):
        r = records[i]
        if r.source_ns > t_pub_ns and r.nonzero == nonzero:
            return i
    return None


def measure_latency(send: Callable[[bool], int], records: list, lock, seconds: float,
                    pause: Callable[[], float], min_samples: int = 0, timeout: float = 0.5):
    """The latency loop of the module docstring: ``send(True)`` (a move) and ``send(False)``
    (a HOLD) in turn, each returning its ``t_pub`` [ns]; after each, the first of ``records``
    (:class:`VelocityRecord` s appended under ``lock`` by a subscription) that it produced
    (:func:`first_matching`, waited for up to ``timeout`` [s]), then ``pause()`` [s] of sleep.
    Runs for ``seconds``, and longer (up to 4 times) until ``min_samples`` were sent.

    Returns:
        (e2e_ms, in_node_ms, count, missed): reception and source stamps minus ``t_pub`` [ms]
        of the matched ones, how many were sent and how many matched nothing.
    """
    e2e, in_node = [], []
    count = missed = 0
    t_start = time.monotonic()
    while (time.monotonic() < t_start + seconds
           or (count < min_samples and time.monotonic() < t_start + 4 * seconds)):
        for move in (True, False):
            with lock:
                start = len(records)
            t_pub = send(move)
            found = None
            deadline = time.monotonic() + timeout
            while found is None and time.monotonic() < deadline:
                with lock:
                    idx = first_matching(records, t_pub, move, start)
                    found = None if idx is None else records[idx]
                if found is None:
                    time.sleep(0.0002)
            count += 1
            if found is None:
                missed += 1
            else:
                e2e.append((found.received_ns - t_pub) * 1e-6)
                in_node.append((found.source_ns - t_pub) * 1e-6)
            time.sleep(pause())
    return e2e, in_node, count, missed


def log_line_bound(n_keys: int, window_s: float, period_s: float = LOG_THROTTLE_PERIOD) -> int:
    """Most throttled log lines ``n_keys`` keys may give in ``window_s``: one per key and
    period, plus one per key for the window's ends."""
    return int(n_keys) * (math.ceil(max(window_s, 0.0) / period_s) + 1)


# ============================================================================ task commands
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

    This runs the node's own validation (``node_logic.command_to_targets``) with the previous
    accepted stamp, i.e. the throttle key of the node's rejection warning.
    """
    try:
        command_to_targets(msg, limits or JointLimits(), previous_stamp=previous_stamp_s)
    except CommandRejected as exc:
        return exc.field
    return None


# ============================================================================ parameters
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
    value-level ones are checked here with the node's own validation (node_logic); wrong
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


# ============================================================================ the report
@dataclass
class Violation:
    """One violation found: the case, what went wrong, and how to reproduce it."""

    case: str
    what: str
    detail: str = ""
    reproducer: str = ""

    def as_dict(self) -> dict[str, str]:
        return {"case": self.case, "what": self.what, "detail": self.detail,
                "reproducer": self.reproducer}


def _fmt(x, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "n/a"
    return f"{x:.{digits}f}{unit}"


def _load(meta: dict, which: str) -> str:
    la = meta.get(f"load_average_{which}")
    try:
        return f"{float(la[0]):.2f}"
    except (TypeError, ValueError, IndexError):
        return "?"


def render_markdown(report: dict[str, Any]) -> str:
    """The Markdown report: the table of cases, the latency/rate table, the violations."""
    meta = report.get("meta", {})
    lines = [
        "# Node-level reliability campaign (issue 6)",
        "",
        f"{meta.get('date', '')}: ROS 2 {meta.get('ros_distro', '?')}, "
        f"{meta.get('rmw', '?')} on loopback (domain {meta.get('domain_id', '?')}), "
        f"Python {meta.get('python', '?')}, numpy {meta.get('numpy', '?')}, "
        f"numba {'yes' if meta.get('numba') else 'no'}, {meta.get('cpus', '?')} CPUs "
        f"(1-min load average {_load(meta, 'start')} at the start, {_load(meta, 'end')} at "
        "the end); "
        f"timed-phase budget {meta.get('duration_s', '?')} s, wall time "
        f"{_fmt(meta.get('wall_time_s'), ' s', 0)}.",
        "",
        "| case | what was tried | how many | violations | figures |",
        "| --- | --- | --- | --- | --- |",
    ]
    for case in report.get("cases", []):
        cells = [case.get("name", ""), case.get("tried", ""), str(case.get("count", "")),
                 str(len(case.get("violations", []))), case.get("figures", "")]
        lines.append("| " + " | ".join(c.replace("|", "\\|").replace("\n", " ")
                                        for c in cells) + " |")
    perf = report.get("performance", [])
    if perf:
        lines += [
            "",
            "Latency (command-in -> velocity-out) and rate, median / p99:",
            "",
            "| TPIK `rate_hz` | achieved rate [Hz] | period [ms] | latency e2e [ms] "
            "| latency in node [ms] | solve time [ms] | samples |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for p in perf:
            r, e, n, s = p["rate"], p["latency_e2e_ms"], p["latency_in_node_ms"], p["solve_ms"]
            lines.append(
                f"| {p['rate_hz']:g} | {_fmt(r.get('rate_hz'), '', 1)} | "
                f"{_fmt(r['period_ms'].get('median'), '', 3)} / "
                f"{_fmt(r['period_ms'].get('p99'), '', 3)} | "
                f"{_fmt(e.get('median'), '', 3)} / {_fmt(e.get('p99'), '', 3)} | "
                f"{_fmt(n.get('median'), '', 3)} / {_fmt(n.get('p99'), '', 3)} | "
                f"{_fmt(s.get('median'), '', 3)} / {_fmt(s.get('p99'), '', 3)} | "
                f"{e.get('n', 0)} |")
    violations = [v for c in report.get("cases", []) for v in c.get("violations", [])]
    lines += ["", f"Violations: {len(violations)}."]
    for v in violations:
        lines.append(f"- **{v['case']}**: {v['what']}"
                     + (f" ({v['detail']})" if v.get("detail") else "")
                     + (f". Reproducer: {v['reproducer']}" if v.get("reproducer") else ""))
    notes = report.get("notes", [])
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else str(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, _NotSet):
        return "NOT_SET"
    return x


def write_report(out_dir, report: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``node_campaign.json`` and ``node_campaign.md`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, mpath = out / "node_campaign.json", out / "node_campaign.md"
    jpath.write_text(json.dumps(_jsonable(report), indent=2, allow_nan=False) + "\n")
    mpath.write_text(render_markdown(report))
    return jpath, mpath


# ============================================================================ under ROS
def _loopback_environment(domain_id: int) -> dict[str, str]:
    """The scripts/env.sh environment for ``domain_id``; RuntimeError without the profile."""
    from . import goal_logic

    for d in goal_logic.default_config_dirs():
        try:
            env = goal_logic.loopback_dds_environment(d)
        except FileNotFoundError:
            continue
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
        return env
    raise RuntimeError("no cyclonedds-localhost.xml found: refusing to run DDS off loopback")


def _config_dir() -> Path:
    from . import goal_logic

    for d in goal_logic.default_config_dirs():
        if (Path(d) / "tpik.yaml").is_file():
            return Path(d)
    raise RuntimeError("config directory with tpik.yaml not found")


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process [s] (Linux /proc), None where unavailable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


class _Proc:
    """A node process started by the campaign (stdout and stderr to a log file)."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log: Path) -> None:
        self.name = name
        self.log_path = log
        self._log = open(log, "w")  # closed in stop()
        self.popen = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL)
        self.started = time.monotonic()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.popen.send_signal(sig)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout``; returns the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGTERM)
            if self.wait(timeout) is None:
                self.popen.kill()
                self.wait(timeout)
        self._log.close()
        return self.popen.returncode


class _Rig:
    """The campaign's rclpy node, its recorders and the node processes."""

    def __init__(self, out_dir: Path, env: dict[str, str], seed: int) -> None:
        import rclpy
        from rcl_interfaces.msg import Log
        from rcl_interfaces.srv import (
            GetParameters,
            ListParameters,
            SetParameters,
            SetParametersAtomically,
        )
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger

        from mgaxos_msgs.msg import TaskCommand, TpikStatus

        self.rclpy = rclpy
        self.TaskCommand, self.Trigger = TaskCommand, Trigger
        self.SetParameters, self.SetParametersAtomically = SetParameters, SetParametersAtomically
        self.GetParameters, self.ListParameters = GetParameters, ListParameters
        self.out_dir = out_dir
        self.env = env
        self.rng = random.Random(seed)
        self.config = _config_dir()
        self.log_dir = out_dir / "logs"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, _Proc] = {}
        self.spawned = Counter()
        self.limits = JointLimits()
        self.lock = threading.Lock()
        # recorders (guarded by lock)
        self.velocities: list[VelocityRecord] = []
        self.vel_mono: list[float] = []
        self.vel_after_stop: list[bool] = []
        self.unsafe: list[dict[str, Any]] = []
        self.statuses: list[tuple] = []  # (mono, stamp_s, state, message, rejected, solve_time)
        self.last_status = None
        self.joint_states: list[tuple] = []  # (mono, positions, velocities)
        self.js_stamp_ns: list[int] = []  # their header stamps (the servo's clock)
        self.rosout: list[tuple] = []  # (mono, level, text)
        self.commands_seen: list[float] = []  # mono of every TaskCommand on the topic
        self.stop_future = None

        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("node_campaign")
        n = self.node
        self.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        self.goal_pub = n.create_publisher(TaskCommand, "trajectory_generator/goal", 10)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              self._on_velocity, 1000)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", self._on_status, 1000)
        n.create_subscription(JointState, "joint_states", self._on_joint_state, 1000)
        n.create_subscription(TaskCommand, "mgaxos/task_command", self._on_command, 1000)
        n.create_subscription(Log, "/rosout", self._on_rosout,
                              QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.clients = {
            "stop": n.create_client(Trigger, "tpik/stop"),
            "resume": n.create_client(Trigger, "tpik/resume"),
            "set": n.create_client(SetParameters, "tpik/set_parameters"),
            "set_atomic": n.create_client(SetParametersAtomically,
                                          "tpik/set_parameters_atomically"),
            "get": n.create_client(GetParameters, "tpik/get_parameters"),
            "list": n.create_client(ListParameters, "tpik/list_parameters"),
            "servo_set": n.create_client(SetParameters, "servo_sim/set_parameters"),
        }
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.model = _paper_model()

    # -- recorders -------------------------------------------------------------------------
    def _on_velocity(self, msg, info) -> None:
        mono = time.monotonic()
        data = tuple(msg.data)
        rec = VelocityRecord(int(info["source_timestamp"]), int(info["received_timestamp"]),
                             any(x != 0.0 for x in data))
        problem = velocity_problem(data, self.limits.max_velocity)
        fut = self.stop_future
        with self.lock:
            self.velocities.append(rec)
            self.vel_mono.append(mono)
            self.vel_after_stop.append(fut is not None and fut.done())
            if problem is not None:
                self.unsafe.append({"t": mono, "problem": problem, "data": list(data)})

    def _on_status(self, msg, info) -> None:
        mono = time.monotonic()
        st = msg.header.stamp
        rec = (mono, st.sec + 1e-9 * st.nanosec, int(msg.state), msg.message,
               int(msg.rejected_commands), float(msg.solve_time))
        with self.lock:
            self.statuses.append(rec)
            self.last_status = msg

    def _on_joint_state(self, msg) -> None:
        rec = (time.monotonic(), np.array(msg.position, dtype=float),
               np.array(msg.velocity, dtype=float))
        st = msg.header.stamp
        with self.lock:
            self.joint_states.append(rec)
            self.js_stamp_ns.append(st.sec * 1_000_000_000 + st.nanosec)

    def _on_command(self, msg) -> None:
        with self.lock:
            self.commands_seen.append(time.monotonic())

    def _on_rosout(self, msg) -> None:
        if msg.name != "tpik":
            return
        with self.lock:
            self.rosout.append((time.monotonic(), int(msg.level), msg.msg))

    # -- processes -------------------------------------------------------------------------
    def _executable(self, package: str, name: str) -> str:
        from ament_index_python.packages import get_package_prefix

        return str(Path(get_package_prefix(package)) / "lib" / package / name)

    def _spawn(self, key: str, package: str, exe: str, files: list[Path], overrides: dict):
        import yaml

        self.spawned[key] += 1
        tag = f"{key}-{self.spawned[key]}"
        argv = [self._executable(package, exe), "--ros-args", "-r", f"__node:={key}"]
        for f in files:
            argv += ["--params-file", str(f)]
        if overrides:
            pfile = self.log_dir / f"{tag}.params.yaml"
            pfile.write_text(yaml.safe_dump({"/**": {"ros__parameters": overrides}}))
            argv += ["--params-file", str(pfile)]
        env = {**os.environ, **self.env}
        env.pop("ROS_LOCALHOST_ONLY", None)
        env.pop("ROS_STATIC_PEERS", None)
        self.procs[key] = _Proc(key, argv, env, self.log_dir / f"{tag}.log")
        return self.procs[key]

    def start_tpik(self, **overrides) -> _Proc:
        return self._spawn("tpik", "mgaxos_kinematics", "tpik_node",
                           [self.config / "tpik.yaml"], overrides)

    def start_servo(self, **overrides) -> _Proc:
        return self._spawn("servo_sim", "mgaxos_servo_sim", "servo_sim_node",
                           [self.config / "servo_sim.yaml"], overrides)

    def start_generator(self, **overrides) -> _Proc:
        return self._spawn("trajectory_generator", "mgaxos_trajectory",
                           "trajectory_generator_node",
                           [self.config / "trajectory_generator.yaml"],
                           {"scenario": "none", **overrides})

    def shutdown(self) -> dict[str, int | None]:
        codes = {name: p.stop() for name, p in self.procs.items()}
        try:
            self.executor.shutdown(timeout_sec=2.0)
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown()
        self.thread.join(timeout=2.0)
        return codes

    # -- helpers ---------------------------------------------------------------------------
    def now_ns(self) -> int:
        return time.time_ns()

    def wait(self, predicate, timeout: float, step: float = 0.002) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(step)
        return bool(predicate())

    def status_state(self):
        with self.lock:
            return None if self.last_status is None else int(self.last_status.state)

    def q(self):
        with self.lock:
            return None if not self.joint_states else self.joint_states[-1][1].copy()

    def handle(self):
        q = self.q()
        return None if q is None else self.model.forward(q).handle_position

    def call(self, client_key: str, request, timeout: float = 5.0):
        client = self.clients[client_key]
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f"service of {client_key!r} not available")
        fut = client.call_async(request)
        if not self.wait(fut.done, timeout, 0.0005):
            raise RuntimeError(f"{client_key!r} did not answer in {timeout} s")
        return fut.result()

    def trigger(self, key: str) -> bool:
        return bool(self.call(key, self.Trigger.Request()).success)

    def publish_valid(self, position, velocity=(0.0, 0.0, 0.0)) -> int:
        t = self.now_ns()
        self.cmd_pub.publish(valid_command(self.TaskCommand(), t, position, velocity))
        return t

    def publish_hold(self) -> int:
        t = self.now_ns()
        self.cmd_pub.publish(hold_command(self.TaskCommand(), t))
        return t

    def counts(self) -> tuple[int, int, int, int]:
        with self.lock:
            return (len(self.velocities), len(self.statuses), len(self.joint_states),
                    len(self.rosout))

    # -- parameters ------------------------------------------------------------------------
    def param_snapshot(self) -> dict[str, Any]:
        from rclpy.parameter import parameter_value_to_python

        names = list(self.call("list", self.ListParameters.Request()).result.names)
        values = self.call("get", self.GetParameters.Request(names=names)).values
        out = {}
        for n, v in zip(names, values, strict=True):
            x = parameter_value_to_python(v)
            out[n] = list(x) if isinstance(x, (list, tuple)) or hasattr(x, "tolist") else x
        return out

    def set_params(self, service: str, changes: dict[str, Any], node: str = "tpik"):
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.msg import ParameterValue
        from rclpy.parameter import Parameter

        msgs = []
        for name, value in changes.items():
            if value is NOT_SET:
                msgs.append(ParameterMsg(name=name, value=ParameterValue()))
            else:
                msgs.append(Parameter(name, value=value).to_parameter_msg())
        if service == "set_parameters_atomically":
            req = self.SetParametersAtomically.Request(parameters=msgs)
            return [self.call("set_atomic", req).result]
        req = self.SetParameters.Request(parameters=msgs)
        return list(self.call("servo_set" if node == "servo_sim" else "set", req).results)


def _paper_model():
    import warnings

    from mgaxos_kinematics.dh import LinkLengths
    from mgaxos_kinematics.model import ExoskeletonModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(), allow_out_of_range=True)


class _Streamer:
    """A thread publishing valid commands from ``target(t) -> (position, velocity)``."""

    def __init__(self, rig: _Rig, target, rate: float = 100.0) -> None:
        self.rig, self.target, self.period = rig, target, 1.0 / rate
        self._stop = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            p, v = self.target(time.monotonic() - t0)
            self.rig.publish_valid(p, v)
            self.sent += 1
            k += 1
            delay = t0 + k * self.period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)


def _circle(center, radius: float = 0.02, period: float = 4.0):
    c = np.asarray(center, dtype=float)
    w = 2.0 * math.pi / period

    def target(t: float):
        p = c + radius * np.array([0.0, math.cos(w * t) - 1.0, math.sin(w * t)])
        v = radius * w * np.array([0.0, -math.sin(w * t), math.cos(w * t)])
        return p, v

    return target


# ============================================================================ the phases
class _Campaign:
    """The phases; each appends a case dict (name, tried, count, violations, figures)."""

    def __init__(self, rig: _Rig, duration: float, cycles: int) -> None:
        self.rig = rig
        self.duration = duration
        self.cycles = cycles
        self.cases: list[dict[str, Any]] = []
        self.performance: list[dict[str, Any]] = []
        self.notes: list[str] = []
        self.home = None  # handle position at the start
        self.tpik_rate = 100.0

    def budget(self, fraction: float, minimum: float = 1.0) -> float:
        return max(minimum, fraction * self.duration)

    def case(self, name: str, tried: str, count, violations: list[Violation], figures: str,
             **details) -> dict[str, Any]:
        c = {"name": name, "tried": tried, "count": count,
             "violations": [v.as_dict() for v in violations], "figures": figures, **details}
        self.cases.append(c)
        print(f"[node_campaign] {name}: {count} tried, {len(violations)} violation(s); {figures}",
              flush=True)
        return c

    # -- set-up ----------------------------------------------------------------------------
    def start_system(self) -> None:
        rig = self.rig
        rig.start_servo()
        rig.start_tpik()
        if not rig.wait(lambda: rig.status_state() is not None and rig.q() is not None, 30.0):
            raise RuntimeError("tpik or servo_sim did not come up (see logs/)")
        self.home = rig.handle()

    def ensure_tpik(self) -> None:
        rig = self.rig
        p = rig.procs.get("tpik")
        if p is None or not p.alive():
            n0 = rig.counts()[1]
            rig.start_tpik(rate_hz=self.tpik_rate)
            if not rig.wait(lambda: rig.counts()[1] > n0 + 5, 30.0):
                raise RuntimeError("tpik did not restart")
        rig.trigger("resume")

    def go_home(self, seconds: float = 1.5) -> None:
        """Track back to the start handle position (the arm stays in a good region)."""
        with _Streamer(self.rig, lambda t: (self.home, (0.0, 0.0, 0.0))):
            time.sleep(seconds)

    def _window_statuses(self, t0: float, t1: float):
        with self.rig.lock:
            return [s for s in self.rig.statuses if t0 <= s[0] <= t1]

    def _unsafe_since(self, t0: float):
        with self.rig.lock:
            return [u for u in self.rig.unsafe if u["t"] >= t0]

    # -- rate ------------------------------------------------------------------------------
    def rate(self, label: str, nominal: float, seconds: float, servo_rate: float):
        rig = self.rig
        t_start = time.monotonic()
        pid = rig.procs["tpik"].pid
        with _Streamer(rig, _circle(self.home)):
            time.sleep(0.5)
            t0, c0 = time.monotonic(), _cpu_seconds(pid)
            time.sleep(seconds)
            t1, c1 = time.monotonic(), _cpu_seconds(pid)
        cpu = None if c0 is None or c1 is None else (c1 - c0) / (t1 - t0)
        sts = self._window_statuses(t0, t1)
        r = rate_from_stamps([s[1] for s in sts])
        solve = summarize([s[5] for s in sts if s[2] == 3], 1e3)
        tracking = sum(1 for s in sts if s[2] == 3)
        v = []
        if not rate_within(r["rate_hz"], nominal):
            v.append(Violation(label, f"achieved rate {_fmt(r['rate_hz'], ' Hz', 1)} not within "
                               f"10% of {nominal:g} Hz",
                               f"period median {_fmt(r['period_ms']['median'], ' ms', 3)}, p99 "
                               f"{_fmt(r['period_ms']['p99'], ' ms', 3)}; solve median "
                               f"{_fmt(solve['median'], ' ms', 3)}; tpik CPU "
                               f"{_fmt(None if cpu is None else 100 * cpu, ' %', 0)} of a core; "
                               f"numba {'installed' if _has_numba() else 'not installed'}",
                               f"tpik with rate_hz:={nominal:g}, servo_sim publish_rate_hz:="
                               f"{servo_rate:g}, a 100 Hz command stream; count TpikStatus"))
        for u in self._unsafe_since(t_start):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        if tracking < 0.99 * len(sts):
            v.append(Violation(label, f"only {tracking} of {len(sts)} statuses TRACKING"))
        fig = (f"{_fmt(r['rate_hz'], ' Hz', 1)}; period median/p99 "
               f"{_fmt(r['period_ms']['median'], '', 3)}/{_fmt(r['period_ms']['p99'], ' ms', 3)}"
               f" (max {_fmt(r['period_ms']['max'], ' ms', 2)}); solve median/p99 "
               f"{_fmt(solve['median'], '', 3)}/{_fmt(solve['p99'], ' ms', 3)}; tpik CPU "
               f"{_fmt(None if cpu is None else 100 * cpu, ' %', 0)} of a core; load average "
               f"{os.getloadavg()[0]:.2f}")
        self.case(label, f"TPIK rate_hz {nominal:g} tracking a moving 100 Hz command stream for "
                  f"{seconds:.0f} s (joint states at {servo_rate:g} Hz)", r["n"], v, fig,
                  rate=r, solve_ms=solve, servo_rate_hz=servo_rate, tpik_cpu_fraction=cpu,
                  load_average_1min=os.getloadavg()[0])
        return r, solve

    # -- latency ---------------------------------------------------------------------------
    def latency(self, label: str, nominal: float, seconds: float):
        rig = self.rig
        period = 1.0 / nominal
        t_start = time.monotonic()
        # start from a HOLD whose zero velocity was seen
        rig.publish_hold()
        time.sleep(0.05)
        side = [1.0]

        def send(move: bool) -> int:
            if not move:
                return rig.publish_hold()
            side[0] = -side[0]
            return rig.publish_valid(rig.handle() + np.array([0.0, 0.01 * side[0], 0.0]))

        e2e, in_node, count, missed = measure_latency(
            send, rig.velocities, rig.lock, seconds, lambda: rig.rng.uniform(0.0, 2.0 * period))
        v = []
        if missed:
            v.append(Violation(label, f"{missed} of {count} commands produced no matching "
                               "velocity command within 0.5 s"))
        for u in self._unsafe_since(t_start):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        se, sn = summarize(e2e), summarize(in_node)
        fig = (f"e2e median/p99 {_fmt(se['median'], '', 3)}/{_fmt(se['p99'], ' ms', 3)}, "
               f"in node {_fmt(sn['median'], '', 3)}/{_fmt(sn['p99'], ' ms', 3)} "
               f"(max e2e {_fmt(se['max'], ' ms', 2)})")
        self.case(label, f"alternating move/HOLD commands at TPIK rate_hz {nominal:g}; the first "
                  "matching velocity command after each", count, v, fig,
                  latency_e2e_ms=se, latency_in_node_ms=sn)
        return se, sn

    # -- stop service ----------------------------------------------------------------------
    def stop_cycles(self, label: str, nominal: float, n: int):
        rig = self.rig
        period = 1.0 / nominal
        delays_pub, delays_recv, delays_resp, over_period = [], [], [], 0
        reordered = before_resp = 0
        v: list[Violation] = []
        t_start = time.monotonic()
        done = 0
        with _Streamer(rig, _circle(self.home, 0.03, 3.0)):
            for i in range(n):
                rig.stop_future = None
                rig.trigger("resume")
                with rig.lock:
                    k0 = len(rig.velocities)
                moving = rig.wait(lambda k0=k0: any(r.nonzero for r in rig.velocities[k0:]), 2.0)
                if not moving:
                    v.append(Violation(label, f"cycle {i}: no motion after resume"))
                    continue
                time.sleep(rig.rng.uniform(0.02, 0.08))
                with rig.lock:
                    k1 = len(rig.velocities)
                t_req_ns, t_req = time.time_ns(), time.monotonic()
                fut = rig.clients["stop"].call_async(rig.Trigger.Request())
                rig.stop_future = fut
                if not rig.wait(fut.done, 2.0, 0.0002):
                    v.append(Violation(label, f"cycle {i}: stop did not answer"))
                    continue
                t_resp, t_resp_ns = time.monotonic(), time.time_ns()
                time.sleep(max(0.05, 5 * period))
                state = rig.status_state()
                with rig.lock:
                    recs = list(zip(rig.velocities[k1:], rig.vel_after_stop[k1:], strict=True))
                done += 1
                fz = next((r for r, _ in recs if not r.nonzero and r.source_ns > t_req_ns), None)
                if fz is None:
                    v.append(Violation(label, f"cycle {i}: no zero velocity command after stop"))
                    continue
                # publication order (one writer keeps it): nothing but zeros after the zero
                # that the stop published, hence also after the response it sent next
                later = [r for r, _ in recs if r.source_ns > fz.source_ns and r.nonzero]
                if later:
                    v.append(Violation(label, f"cycle {i}: {len(later)} non-zero velocity "
                                       "commands published after the stop's zero command"))
                # taken here after the response but published before the zero: rclpy's
                # executor took the service response before older queued messages
                reordered += sum(1 for r, a in recs if a and r.nonzero
                                 and r.source_ns < fz.source_ns)
                before_resp += fz.source_ns <= t_resp_ns
                if state != 4:
                    v.append(Violation(label, f"cycle {i}: state {state} after stop, not STOPPED"))
                delays_resp.append((t_resp - t_req) * 1e3)
                d = (fz.source_ns - t_req_ns) * 1e-6
                delays_pub.append(d)
                delays_recv.append((fz.received_ns - t_req_ns) * 1e-6)
                over_period += d > period * 1e3
        rig.stop_future = None
        rig.trigger("resume")
        for u in self._unsafe_since(t_start):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        sp, sr, ss = summarize(delays_pub), summarize(delays_recv), summarize(delays_resp)
        fig = (f"request -> zero published median/p99/max {_fmt(sp['median'], '', 2)}/"
               f"{_fmt(sp['p99'], '', 2)}/{_fmt(sp['max'], ' ms', 2)} ({over_period} of "
               f"{sp['n']} over one period, {period * 1e3:g} ms); -> received median "
               f"{_fmt(sr['median'], ' ms', 2)}; -> response median "
               f"{_fmt(ss['median'], ' ms', 2)}; zero published before the response arrived "
               f"{before_resp}/{sp['n']}")
        if reordered:
            self.notes.append(
                f"{label}: {reordered} non-zero velocity command(s) published before the stop "
                "were taken by the campaign's executor after the service response (rclpy does "
                "not keep the order across a subscription and a client); by DDS source "
                "timestamp every command published after the stop's zero was zero.")
        self.case(label, f"tpik/stop during motion at rate_hz {nominal:g}; every velocity "
                  "command published after the stop's zero (so after the response) must be "
                  "zero", done, v, fig,
                  stop_to_zero_published_ms=sp, stop_to_zero_received_ms=sr,
                  stop_to_response_ms=ss, delays_over_one_period=over_period,
                  taken_after_response_but_published_before=reordered)

    # -- hostile commands ------------------------------------------------------------------
    def hostile(self, seconds: float):
        rig = self.rig
        label = "hostile"
        target = self.home + np.array([0.0, -0.03, 0.02])
        decoy = self.home + np.array([0.05, 0.04, -0.05])
        # converge on the valid target while the stream is built; the stream's stamps start
        # when the valid stream stops (so they are newer than every command before them)
        with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
            time.sleep(1.0)
            reference_ns = rig.now_ns()  # every later valid command is newer
            margin = 0.5 + 200e-6 * 1000.0 * seconds  # building takes ~60 us a command
            while True:
                start_ns = rig.now_ns() + int(margin * 1e9)
                schedule = hostile_schedule(rig.TaskCommand, rig.rng, seconds=seconds,
                                            start_ns=start_ns, reference_ns=reference_ns,
                                            position=target, decoy=decoy)
                if rig.now_ns() < start_ns - 20_000_000:
                    break
                margin *= 2.0
            time.sleep(max(0.0, (start_ns - rig.now_ns()) * 1e-9 - 0.015))
        lib_accepts = sorted({c.category for c in schedule
                              if c.category != "valid" and c.rejected_field is None})
        lib_rejects_valid = sum(1 for c in schedule
                                if c.category == "valid" and c.rejected_field is not None)
        with rig.lock:
            rejected0 = rig.last_status.rejected_commands
        sent, keys = Counter(), Counter()
        valid = 0
        late = []
        t0 = time.monotonic() + (start_ns - rig.now_ns()) * 1e-9  # start_ns on this clock
        for c in schedule:
            if c.category != "valid" and c.rejected_field is None:
                continue  # the validation would accept it: reported, not sent
            delay = t0 + c.offset_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                late.append(-delay)
            rig.cmd_pub.publish(c.msg)
            if c.category == "valid":
                valid += 1
            else:
                sent[c.category] += 1
                keys[c.rejected_field] += 1
        t1 = time.monotonic()
        rig.publish_valid(target)
        time.sleep(0.3)
        t_end = time.monotonic()
        n_hostile = sum(sent.values())
        sts = self._window_statuses(t0, t1)
        with rig.lock:
            rejected1 = rig.last_status.rejected_commands
            js = [(m, q) for m, q, _ in rig.joint_states if t0 <= m <= t_end]
            logs = [r for r in rig.rosout if t0 <= r[0] <= t_end + 1.5
                    and REJECTION_LOG_TEXT in r[2]]
        r = rate_from_stamps([s[1] for s in sts])
        not_tracking = [s for s in sts if s[2] != 3]
        errs = [float(np.linalg.norm(self.rig.model.forward(q).handle_position - target))
                for _, q in js]
        counted = rejected1 - rejected0
        bound = log_line_bound(len(keys), t1 - t0 + 1.5)
        v = []
        if not rig.procs["tpik"].alive():
            v.append(Violation(label, "tpik process died"))
        if not rate_within(r["rate_hz"], 100.0):
            v.append(Violation(label, f"status rate {_fmt(r['rate_hz'], ' Hz', 1)} not within "
                               "10% of 100 Hz"))
        if not_tracking:
            v.append(Violation(label, f"{len(not_tracking)} of {len(sts)} statuses not TRACKING",
                               f"first: state {not_tracking[0][2]} {not_tracking[0][3]!r}"))
        if counted > n_hostile:
            v.append(Violation(label, f"rejected_commands grew by {counted}, more than the "
                               f"{n_hostile} hostile commands sent (valid ones rejected)"))
        if errs and max(errs) > 0.002:
            v.append(Violation(label, f"handle left the valid target by {max(errs) * 1e3:.2f} mm",
                               "a hostile command was accepted"))
        if len(logs) > bound or not logs:
            v.append(Violation(label, f"{len(logs)} rejection log lines (bound {bound}, >= 1)"))
        for cat in lib_accepts:
            v.append(Violation(label, f"the validation accepts a hostile {cat} command"))
        if lib_rejects_valid:
            v.append(Violation(label, f"the validation rejects {lib_rejects_valid} valid commands"))
        for u in self._unsafe_since(t0):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        achieved = (n_hostile + valid) / (t1 - t0)
        dropped = n_hostile - counted
        fig = (f"{achieved:.0f} msg/s for {t1 - t0:.1f} s; rejected_commands +{counted} "
               f"({dropped} not seen: lost from the node's command queue while it was off the "
               f"CPU, or still in flight); status rate {_fmt(r['rate_hz'], ' Hz', 1)}; "
               f"{len(keys)} rejection fields, {len(logs)} log lines (bound {bound}); "
               f"handle error max {_fmt(max(errs) * 1e3 if errs else None, ' mm', 3)}")
        self.case(label, "malformed TaskCommands (" + ", ".join(HOSTILE_CATEGORIES)
                  + f") at ~1 kHz with a valid one every 20 ms; {valid} valid",
                  n_hostile, v, fig, by_category=dict(sent), rejection_fields=dict(keys),
                  rate=r, log_lines=len(logs), log_bound=bound, rejected_counted=counted,
                  not_seen=dropped, send_late_ms=summarize(late, 1e3))

    # -- parameters ------------------------------------------------------------------------
    def params(self, n: int):
        rig = self.rig
        label = "params"
        before = rig.param_snapshot()
        with rig.lock:
            st = rig.last_status
            bounds0 = (list(st.manipulability_bound), list(st.transition_bound))
        reqs = bad_parameter_requests(before, rig.rng, n)
        v: list[Violation] = []
        kinds = Counter()
        t0 = time.monotonic()
        with _Streamer(rig, _circle(self.home)):
            for k, req in enumerate(reqs):
                kinds[req["service"]] += 1
                results = rig.set_params(req["service"], req["changes"])
                ok = [r.successful for r in results]
                if any(ok):
                    v.append(Violation(label, f"request {k} accepted: {req['what']}",
                                       f"{req['service']} {req['changes']}",
                                       "ros2 service call /tpik/" + req["service"]))
            t1 = time.monotonic()
            after = rig.param_snapshot()
            with rig.lock:
                st = rig.last_status
                bounds1 = (list(st.manipulability_bound), list(st.transition_bound))
            changed = {k: (before.get(k), after.get(k)) for k in set(before) | set(after)
                       if _differs(before.get(k), after.get(k))}
            if changed:
                v.append(Violation(label, f"parameters changed by rejected requests: {changed}"))
            if bounds1 != bounds0:
                v.append(Violation(label, "the solver's bounds changed", f"{bounds0} -> {bounds1}"))
            # control: a good atomic set applies whole, and is restored
            good = {"gain": 9.0, "manipulability_bound.position": 0.03}
            res = rig.set_params("set_parameters_atomically", good)
            now = rig.param_snapshot()
            if not res[0].successful or any(now[k] != x for k, x in good.items()):
                v.append(Violation(label, "a good atomic set was not applied", str(res[0])))
            rig.set_params("set_parameters_atomically",
                           {k: before[k] for k in good})
        r = rate_from_stamps([s[1] for s in self._window_statuses(t0, t1)])
        if not rate_within(r["rate_hz"], self.tpik_rate):
            v.append(Violation(label, f"status rate {_fmt(r['rate_hz'], ' Hz', 1)} during the "
                               "burst"))
        for u in self._unsafe_since(t0):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        mixed = sum(1 for q in reqs if q["what"].startswith("mixed"))
        fig = (f"{kinds['set_parameters']} SetParameters, {kinds['set_parameters_atomically']} "
               f"SetParametersAtomically ({mixed} mixed good+bad) in {t1 - t0:.1f} s; "
               f"{len(before)} parameters compared after: {len(changed)} changed; status rate "
               f"{_fmt(r['rate_hz'], ' Hz', 1)}")
        self.case(label, "bad parameter requests: out of range, non-finite, wrong type, "
                  "inconsistent sets, NOT_SET, undeclared names; then get all", len(reqs), v,
                  fig, requests=[{**q, "changes": q["changes"]} for q in reqs[:50]])

    # -- servo kill / restart --------------------------------------------------------------
    def servo_kill(self, cycles: int):
        rig = self.rig
        label = "servo_kill"
        js_timeout, period = 0.1, 1.0 / self.tpik_rate
        v: list[Violation] = []
        detect, resume_s, restart_s = [], [], []
        t_start = time.monotonic()
        for i in range(cycles):
            side = 1.0 if i % 2 == 0 else -1.0
            tgt = self.home + np.array([0.0, -0.02, 0.02 * side])
            with _Streamer(rig, _circle(tgt, 0.03, 2.0)):
                time.sleep(0.4)
                q_last = rig.q()
                t_kill, t_kill_ns = time.monotonic(), time.time_ns()
                rig.procs["servo_sim"].signal(signal.SIGKILL)
                rig.procs["servo_sim"].wait(5.0)
                time.sleep(0.6)
                # by the publishers' stamps (system clock), not by the arrival here
                settled_ns = t_kill_ns + int((js_timeout + 2 * period + 0.03) * 1e9)
                with rig.lock:
                    js_after = [t for t in rig.js_stamp_ns if t > t_kill_ns]
                    q_last = rig.joint_states[-1][1].copy() if rig.joint_states else q_last
                    vel = [r for r in rig.velocities if r.source_ns > t_kill_ns]
                sts = [st for st in self._window_statuses(t_kill - 1.0, time.monotonic())
                       if st[1] * 1e9 > settled_ns]
                late = [r for r in vel if r.source_ns > settled_ns and r.nonzero]
                first_zero = next((r.source_ns for r in vel if not r.nonzero), None)
                if js_after:
                    v.append(Violation(label, f"cycle {i}: joint states after SIGKILL?"))
                if late:
                    v.append(Violation(label, f"cycle {i}: {len(late)} non-zero velocity "
                                       "commands later than the joint state timeout"))
                if not sts or any(st[2] != 2 or "joint states" not in st[3] for st in sts):
                    v.append(Violation(label, f"cycle {i}: not HOLD_STALE_JOINT_STATES "
                                       "throughout", str({st[2] for st in sts})))
                if first_zero is not None:
                    detect.append((first_zero - t_kill_ns) * 1e-6)
                # restart where the arm is (a real arm does not jump back to its start pose)
                deg = [round(float(x), 6) for x in np.degrees(q_last)]
                n0 = rig.counts()[2]
                rig.start_servo(initial_position_deg=deg)
                t_restart = time.monotonic()
                if not rig.wait(lambda n0=n0: rig.counts()[2] > n0, 30.0):
                    v.append(Violation(label, f"cycle {i}: servo did not come back"))
                    continue
                t_js = time.monotonic()
                ok = rig.wait(lambda: rig.status_state() == 3, 2.0)
                if not ok:
                    v.append(Violation(label, f"cycle {i}: no TRACKING after the restart"))
                else:
                    resume_s.append((time.monotonic() - t_js) * 1e3)
                time.sleep(0.5)
                with rig.lock:
                    moved = [m for m, r in zip(rig.vel_mono, rig.velocities, strict=True)
                             if m > t_js and r.nonzero]
                if not moved:
                    v.append(Violation(label, f"cycle {i}: the arm did not move after restart"))
                restart_s.append(t_js - t_restart)
        self.go_home()
        for u in self._unsafe_since(t_start):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        sd, sr = summarize(detect), summarize(resume_s)
        fig = (f"kill -> first zero velocity median/max {_fmt(sd['median'], '', 1)}/"
               f"{_fmt(sd['max'], ' ms', 1)} (joint state timeout 100 ms); first joint state "
               f"after restart -> TRACKING median {_fmt(sr['median'], ' ms', 1)}; process "
               f"restart {_fmt(summarize(restart_s)['median'], ' s', 1)}")
        self.case(label, "SIGKILL servo_sim while tracking a moving command; restart it at the "
                  "last measured position", cycles, v, fig, kill_to_zero_ms=sd,
                  restart_to_tracking_ms=sr)

    # -- generator kill --------------------------------------------------------------------
    def generator_kill(self, cycles: int):
        rig = self.rig
        label = "generator_kill"
        timeout, period = 0.2, 1.0 / self.tpik_rate
        v: list[Violation] = []
        detect, drift = [], []
        t_start = time.monotonic()
        for i in range(cycles):
            rig.publish_hold()  # the previous cycle's command must not linger
            gen = rig.start_generator()
            ok = rig.wait(lambda: any(
                n.endswith("trajectory_generator") for n in rig.node.get_node_names()), 30.0)
            time.sleep(0.5)
            here = rig.handle()
            goal = rig.TaskCommand()
            goal.header.frame_id = BASE_FRAME_ID
            p = here + np.array([0.0, 0.04 if i % 2 else -0.04, 0.0])
            _set_xyz(goal.handle_position, p)
            goal.handle_position_active = True
            with rig.lock:
                c0 = len(rig.commands_seen)
            for _ in range(10):  # until the generator's subscription has matched
                rig.goal_pub.publish(goal)
                if rig.wait(lambda c0=c0: len(rig.commands_seen) > c0 + 5, 0.3):
                    break
            ok = ok and rig.wait(lambda: rig.status_state() == 3, 2.0)
            time.sleep(0.3)
            with rig.lock:
                moving = bool(rig.velocities) and rig.velocities[-1].nonzero
            if not ok or not moving:
                v.append(Violation(label, f"cycle {i}: the goal move did not start"))
            t_kill, t_kill_ns = time.monotonic(), time.time_ns()
            gen.signal(signal.SIGKILL)
            gen.wait(5.0)
            time.sleep(0.6)
            settled_ns = t_kill_ns + int((timeout + 2 * period + 0.03) * 1e9)
            with rig.lock:
                vel = [r for r in rig.velocities if r.source_ns > t_kill_ns]
                q_hold = [q for (_, q, _), t in zip(rig.joint_states, rig.js_stamp_ns,
                                                    strict=True)
                          if t > settled_ns + 50_000_000]
            sts = [st for st in self._window_statuses(t_kill - 1.0, time.monotonic())
                   if st[1] * 1e9 > settled_ns]
            late = [r for r in vel if r.source_ns > settled_ns and r.nonzero]
            first_zero = next((r.source_ns for r in vel if not r.nonzero), None)
            if late:
                v.append(Violation(label, f"cycle {i}: {len(late)} non-zero velocity commands "
                                   "after the command timeout"))
            if not sts or any(st[2] != 1 for st in sts):
                v.append(Violation(label, f"cycle {i}: not HOLD_STALE_COMMAND throughout",
                                   str({st[2] for st in sts})))
            if first_zero is not None:
                detect.append((first_zero - t_kill_ns) * 1e-6)
            if len(q_hold) > 1:
                drift.append(float(np.max(np.abs(q_hold[-1] - q_hold[0]))))
                if drift[-1] > 1e-9:
                    v.append(Violation(label, f"cycle {i}: the arm moved {drift[-1]:.3g} rad "
                                       "while holding"))
        for u in self._unsafe_since(t_start):
            v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
        self.go_home()
        sd = summarize(detect)
        fig = (f"kill -> first zero velocity median/max {_fmt(sd['median'], '', 1)}/"
               f"{_fmt(sd['max'], ' ms', 1)} (command timeout 200 ms); joint drift while "
               f"holding max {_fmt(max(drift) if drift else None, ' rad', 3)}")
        self.case(label, "SIGKILL trajectory_generator during a 4 cm goal move", cycles, v, fig,
                  kill_to_zero_ms=sd)

    # -- tpik termination probes -----------------------------------------------------------
    def tpik_signal(self, sig: int, label: str):
        rig = self.rig
        self.ensure_tpik()
        v: list[Violation] = []
        with _Streamer(rig, _circle(self.home, 0.03, 2.0)):
            time.sleep(0.5)
            p = rig.procs["tpik"]
            t_kill, t_kill_ns = time.monotonic(), time.time_ns()
            p.signal(sig)
            code = p.wait(5.0)
        time.sleep(0.4)
        with rig.lock:
            vel = [r for m, r in zip(rig.vel_mono, rig.velocities, strict=True) if m > t_kill - 1]
            js = [(t, q, qd) for (_, q, qd), t in zip(rig.joint_states, rig.js_stamp_ns,
                                                      strict=True) if t > t_kill_ns]
        last_nonzero = bool(vel) and vel[-1].nonzero
        stop_ns = next((t for t, _, qd in js if qd.size and not np.any(qd)), None)
        moved = float(np.max(np.abs(js[-1][1] - js[0][1]))) if len(js) > 1 else None
        if sig == signal.SIGTERM:
            if last_nonzero:
                v.append(Violation(
                    label, "the last velocity command tpik published before exiting on SIGTERM "
                    "is not zero (its shutdown zero command never goes out)",
                    f"exit code {code}; the servo keeps that velocity until its watchdog",
                    "ros2 run mgaxos_kinematics tpik_node while tracking; kill -TERM <pid>; "
                    "ros2 topic echo /mgaxos/velocity_controller/commands"))
            if code != 0:
                v.append(Violation(label, f"exit code {code} on SIGTERM (traceback in "
                                   f"{rig.procs['tpik'].log_path.name})"))
        rest_ms = None if stop_ns is None else (stop_ns - t_kill_ns) * 1e-6
        if rest_ms is None or rest_ms > 100.0 + 50.0:
            v.append(Violation(label, "the servo did not stop the joints within its watchdog "
                               "(0.1 s) + 50 ms"))
        fig = (f"exit code {code}; last velocity command "
               f"{'non-zero' if last_nonzero else 'zero'}; joints at rest "
               f"{_fmt(rest_ms, ' ms', 0)} after the signal, moved {_fmt(moved, ' rad', 4)} "
               "meanwhile")
        self.case(label, f"{signal.Signals(sig).name} to tpik while it tracks a moving command "
                  f"(rate_hz {self.tpik_rate:g})", 1, v, fig, exit_code=code)

    # -- stamp probes ----------------------------------------------------------------------
    def stamp_probes(self):
        rig = self.rig
        self.ensure_tpik()
        target = self.home + np.array([0.0, -0.02, 0.0])
        decoy = self.home + np.array([0.0, 0.03, 0.03])
        with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
            time.sleep(1.0)
        v: list[Violation] = []
        # 1) a negative stamp (older than every valid command) aiming at the decoy
        with rig.lock:
            rej0 = rig.last_status.rejected_commands
        t_valid = rig.publish_valid(target)
        time.sleep(0.02)
        msg = valid_command(rig.TaskCommand(), -5_000_000_000, decoy)
        rig.cmd_pub.publish(msg)
        # ... then a positive stamp older than the valid command
        time.sleep(0.02)
        rig.cmd_pub.publish(valid_command(rig.TaskCommand(), t_valid - 1_000_000_000, decoy))
        time.sleep(0.15)
        with rig.lock:
            rej1 = rig.last_status.rejected_commands
        h = rig.handle()
        moved_to_decoy = float(np.linalg.norm(h - target))
        if rej1 - rej0 < 2:
            v.append(Violation(
                "stamp_negative", f"{2 - (rej1 - rej0)} of 2 out-of-order commands accepted "
                "(a negative stamp, then a stamp 1 s older than the last valid one)",
                f"handle {moved_to_decoy * 1e3:.1f} mm off the valid target after 0.15 s",
                "TaskCommand with header.stamp.sec = -5 (valid otherwise) after a valid one"))
        self.case("stamp_negative", "a command stamped -5 s, then one stamped 1 s before the "
                  "last valid one, both aiming 5 cm away", 2, v,
                  f"rejected_commands +{rej1 - rej0} (expected +2); handle moved "
                  f"{moved_to_decoy * 1e3:.1f} mm")
        # 2) a far-future stamp, then valid commands again
        v = []
        with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
            time.sleep(0.5)
            rig.cmd_pub.publish(valid_command(rig.TaskCommand(),
                                              rig.now_ns() + 3600 * 10**9, target))
            time.sleep(0.6)
            state = rig.status_state()
        if state != 3:
            v.append(Violation(
                "stamp_future", "after one valid-looking command stamped 1 h ahead, every later "
                "valid command is rejected as out of order: the node holds (safe, but it cannot "
                f"be commanded until its clock passes that stamp); state {state}",
                "", "TaskCommand stamped now + 3600 s, then normal commands"))
        self.case("stamp_future", "one command stamped 1 h in the future, then the 50 Hz valid "
                  "stream", 1, v, f"state afterwards {state} (3 = TRACKING)")
        # recover: a restart clears the ordering reference
        rig.procs["tpik"].stop()
        self.ensure_tpik()


def _differs(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return not (a == b or (math.isnan(a) and math.isnan(b)))
    return a != b


def run(out_dir: Path, duration: float, cycles: int, domain_id: int, seed: int) -> dict:
    """Run the whole campaign (needs ROS 2 and the built packages); returns the report."""
    env = _loopback_environment(domain_id)
    os.environ.update(env)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    t_wall = time.monotonic()
    load_start = os.getloadavg()
    out_dir.mkdir(parents=True, exist_ok=True)
    rig = _Rig(out_dir, env, seed)
    camp = _Campaign(rig, duration, cycles)
    exit_codes: dict[str, Any] = {}
    error = None
    try:
        camp.start_system()
        camp.rate("rate_100", 100.0, camp.budget(0.08, 2.0), 100.0)
        r100, s100 = camp.cases[-1]["rate"], camp.cases[-1]["solve_ms"]
        e100, n100 = camp.latency("latency_100", 100.0, camp.budget(0.12, 2.0))
        camp.stop_cycles("stop_100", 100.0, max(3, int(camp.budget(0.12) / 0.35)))
        camp.hostile(camp.budget(0.2, 2.0))
        camp.params(max(20, int(camp.budget(0.05) * 40)))
        camp.servo_kill(cycles)
        camp.generator_kill(cycles)
        # 1 kHz: the tpik node's rate_hz set at run time (joint states at servo_sim.yaml's
        # 100 Hz), then also the joint states at 1 kHz (a stress variant)
        (res,) = rig.set_params("set_parameters", {"rate_hz": 1000.0})
        if not res.successful:
            raise RuntimeError(f"rate_hz 1000 refused: {res.reason}")
        camp.tpik_rate = 1000.0
        camp.rate("rate_1k", 1000.0, camp.budget(0.08, 2.0), 100.0)
        r1k, s1k = camp.cases[-1]["rate"], camp.cases[-1]["solve_ms"]
        e1k, n1k = camp.latency("latency_1k", 1000.0, camp.budget(0.1, 2.0))
        camp.stop_cycles("stop_1k", 1000.0, max(3, int(camp.budget(0.04) / 0.3)))
        rig.set_params("set_parameters", {"publish_rate_hz": 1000.0}, node="servo_sim")
        camp.rate("rate_1k_js1k", 1000.0, camp.budget(0.06, 2.0), 1000.0)
        rig.set_params("set_parameters", {"publish_rate_hz": 100.0}, node="servo_sim")
        camp.tpik_signal(signal.SIGTERM, "tpik_sigterm_1k")
        camp.tpik_rate = 100.0
        camp.ensure_tpik()
        camp.tpik_signal(signal.SIGTERM, "tpik_sigterm_100")
        camp.tpik_signal(signal.SIGKILL, "tpik_sigkill_100")
        camp.stamp_probes()
        camp.performance = [
            {"rate_hz": 100.0, "rate": r100, "solve_ms": s100, "latency_e2e_ms": e100,
             "latency_in_node_ms": n100},
            {"rate_hz": 1000.0, "rate": r1k, "solve_ms": s1k, "latency_e2e_ms": e1k,
             "latency_in_node_ms": n1k},
        ]
    except Exception as exc:  # report what was done, then fail
        error = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        exit_codes = rig.shutdown()
        report = _report(camp, duration, domain_id, seed, time.monotonic() - t_wall,
                         exit_codes, error, load_start)
        write_report(out_dir, report)
    return report


def _has_numba() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _report(camp: _Campaign, duration, domain_id, seed, wall, exit_codes, error,
            load_start=(math.nan,) * 3) -> dict:
    has_numba = _has_numba()
    notes = list(camp.notes)
    notes.append("Latency: move/HOLD commands published one at a time; the velocity command "
                 "produced is the first one with a later DDS source timestamp that matches "
                 "(non-zero / all zeros); e2e = its DDS reception time here - publish time, in "
                 "node = its source time - publish time (module docstring).")
    notes.append("Rate: from TpikStatus header stamps (the tpik node's clock) while tracking a "
                 "moving 100 Hz command stream.")
    if error:
        notes.append(f"The campaign stopped early: {error}")
    return {
        "meta": {
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "duration_s": duration, "cycles": camp.cycles, "seed": seed,
            "wall_time_s": wall, "domain_id": domain_id,
            "ros_distro": os.environ.get("ROS_DISTRO", "?"),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "?"),
            "discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "?"),
            "cyclonedds_uri": os.environ.get("CYCLONEDDS_URI", ""),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": has_numba, "cpus": os.cpu_count(),
            "load_average_start": list(load_start), "load_average_end": list(os.getloadavg()),
            "exit_codes_at_end": exit_codes, "error": error,
        },
        "cases": camp.cases,
        "performance": camp.performance,
        "violations": sum(len(c["violations"]) for c in camp.cases),
        "notes": notes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m mgaxos_trajectory.node_campaign",
        description="Node-level reliability campaign under ROS 2 (loopback DDS only).")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--duration", type=float, default=90.0,
                        help="time budget of the timed phases [s] (default 90)")
    parser.add_argument("--cycles", type=int, default=3,
                        help="kill/restart cycles of the servo and of the generator (default 3)")
    parser.add_argument("--domain-id", type=int, default=82, help="ROS_DOMAIN_ID (default 82)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.cycles < 1:
        parser.error("--duration must be > 0 and --cycles >= 1")

    def _terminate(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _terminate)
    report = run(args.out, args.duration, args.cycles, args.domain_id, args.seed)
    print(render_markdown(report))
    print(f"[node_campaign] wrote {args.out / 'node_campaign.json'} and "
          f"{args.out / 'node_campaign.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
