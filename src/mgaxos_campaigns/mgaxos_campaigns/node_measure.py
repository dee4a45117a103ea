"""Measurements of the node campaign, without ROS: statistics, achieved rates from stamps, the
velocity-command check, the latency matching of command-in -> velocity-out, and the bound on
throttled log lines (times in s or ns as named, rates in Hz)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mgaxos_kinematics.dh import JOINT_NAMES, N_JOINTS

#: Relative slack of the velocity limit check (the tpik node's own, mgaxos_kinematics.control).
VELOCITY_SLACK = 1e-9
#: Period of the tpik node's log throttle (LogThrottle(1.0) in tpik_node) [s].
LOG_THROTTLE_PERIOD = 1.0
#: The text of the tpik node's throttled rejection warning.
#: Tolerance of the achieved rate [relative].
RATE_TOLERANCE = 0.10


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
