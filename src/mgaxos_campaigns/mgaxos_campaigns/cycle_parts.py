"""The measuring parts of the cycle profile (:mod:`.cycle_profile`), without ROS: a timer of
named parts wrapped around callables, the deadline loop of the sleep floor, and the report
(times in s unless named, rates in Hz)."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from mgaxos_kinematics.node_params import next_deadline

from .node_measure import rate_from_stamps
from .node_report import _fmt

#: Name of the row that holds what the wrapped parts do not account for.
REST = "rest"


@dataclass
class _Part:
    label: str
    top_level: bool
    seconds: float = 0.0
    calls: int = 0
    starts: list[float] = field(default_factory=list)


class PartTimer:
    """Wall time and calls of named parts of a loop, each a wrapped callable.

    :meth:`wrap` replaces ``owner.attribute`` with a version that adds its wall time to the
    part (nested parts count in their own row and in their caller's). :meth:`restore` puts the
    originals back. ``top_level`` parts are the ones the loop calls directly: what the process
    spent beyond their sum is the :data:`REST` row of :meth:`rows`.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._parts: dict[str, _Part] = {}
        self._wrapped: list[tuple[Any, str, Any, bool]] = []

    def wrap(self, owner: Any, attribute: str, part: str, label: str = "",
             top_level: bool = False, stamps: bool = False) -> None:
        """Time every call of ``owner.attribute`` as ``part``; ``stamps`` keeps each call's
        start time (the cycle stamps of the loop)."""
        if part in self._parts:
            raise ValueError(f"part {part!r} is wrapped already")
        original = getattr(owner, attribute)
        had_own = attribute in getattr(owner, "__dict__", {})
        rec = self._parts[part] = _Part(label or part, top_level)
        clock = self._clock

        def timed(*args, **kwargs):
            t0 = clock()
            if stamps:
                rec.starts.append(t0)
            try:
                return original(*args, **kwargs)
            finally:
                rec.seconds += clock() - t0
                rec.calls += 1

        setattr(owner, attribute, timed)
        self._wrapped.append((owner, attribute, original, had_own))

    def restore(self) -> None:
        """Undo every :meth:`wrap` (a bound method goes back to the class's)."""
        for owner, attribute, original, had_own in reversed(self._wrapped):
            if had_own:
                setattr(owner, attribute, original)
            else:
                delattr(owner, attribute)
        self._wrapped.clear()

    def reset(self) -> None:
        """Start counting afresh (after a warm-up)."""
        for rec in self._parts.values():
            rec.seconds, rec.calls, rec.starts = 0.0, 0, []

    def stamps(self, part: str) -> list[float]:
        return list(self._parts[part].starts)

    def rows(self, cycles: int, cpu_seconds: float) -> list[dict[str, Any]]:
        """Per part: microseconds per cycle, calls, microseconds per call; then the
        :data:`REST` row (``cpu_seconds`` of the process minus the top-level parts, per cycle)
        and the total. ``cycles`` must be positive."""
        if cycles <= 0:
            raise ValueError("no cycles to divide by")
        out = []
        top = 0.0
        for name, rec in self._parts.items():
            if rec.top_level:
                top += rec.seconds
            out.append({"part": name, "label": rec.label, "top_level": rec.top_level,
                        "us_per_cycle": 1e6 * rec.seconds / cycles, "calls": rec.calls,
                        "us_per_call": 1e6 * rec.seconds / rec.calls if rec.calls else None})
        out.append({"part": REST, "label": "the rest: executor, DDS threads, timers",
                    "top_level": True, "us_per_cycle": 1e6 * (cpu_seconds - top) / cycles,
                    "calls": None, "us_per_call": None})
        out.append({"part": "total", "label": "CPU of the process", "top_level": True,
                    "us_per_cycle": 1e6 * cpu_seconds / cycles, "calls": None,
                    "us_per_call": None})
        return out


def deadline_loop(seconds: float, period: float, work: Callable[[], None] = lambda: None,
                  clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> list[float]:
    """Run ``work`` every ``period`` for ``seconds`` sleeping to absolute deadlines
    (:func:`mgaxos_kinematics.node_params.next_deadline`, the tpik node's schedule: a late
    cycle skips the deadlines it missed). Returns each cycle's start."""
    if not (period > 0 and seconds > 0):
        raise ValueError("period and seconds must be positive")
    t0 = clock()
    deadline = t0 + period
    starts: list[float] = []
    while True:
        now = clock()
        if now - t0 >= seconds:
            return starts
        if now < deadline:
            sleep(deadline - now)
            continue
        starts.append(now)
        work()
        deadline = next_deadline(deadline, now, period)


def measurement(name: str, stamps: Sequence[float], cpu_seconds: float,
                window_s: float) -> dict[str, Any]:
    """One row of the profile: achieved rate and period statistics from ``stamps`` [s], CPU
    as a fraction of a core over ``window_s`` and per cycle [us]."""
    r = rate_from_stamps(stamps)
    cycles = max(len(stamps), 1)
    return {"name": name, "rate": r, "cpu_fraction": cpu_seconds / window_s,
            "cpu_us_per_cycle": 1e6 * cpu_seconds / cycles}


def render(report: dict[str, Any]) -> str:
    """The profile as Markdown: the rate table (floors and the node), then, per node
    measurement, where its CPU went (``report["parts"]``: measurement name -> part rows)."""
    m = report["meta"]
    lines = [
        "# TPIK control cycle profile (issue 12)", "",
        f"{m['date']}: ROS 2 {m['ros_distro']}, {m['rmw']}, Python {m['python']}, numpy "
        f"{m['numpy']}, numba {'yes' if m['numba'] else 'no'}, {m['cpus']} CPUs, 1-min load "
        f"average {m['load_average_start'][0]:.2f} at the start, "
        f"{m['load_average_end'][0]:.2f} at the end; {m['seconds']:g} s each at "
        f"{m['rate_hz']:g} Hz.", "",
        "| measurement | rate [Hz] | period median / p99 / max [ms] | periods > 1.5 periods "
        "| CPU [% of a core] | CPU per cycle [us] |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for row in report["measurements"]:
        r, p = row["rate"], row["rate"]["period_ms"]
        lines.append(
            f"| {row['name']} | {_fmt(r['rate_hz'], '', 1)} | {_fmt(p['median'], '', 3)} / "
            f"{_fmt(p['p99'], '', 3)} / {_fmt(p['max'], '', 2)} | {row.get('late', '-')} | "
            f"{_fmt(100 * row['cpu_fraction'], '', 0)} | {_fmt(row['cpu_us_per_cycle'], '', 0)} |")
    for name, parts in report["parts"].items():
        lines += ["", f"Where the CPU goes, per control cycle: {name} (indented parts are "
                  "inside the one above them):", "",
                  "| part | us per cycle | calls | us per call |", "| --- | ---: | ---: | ---: |"]
        for row in parts:
            label = row["label"] if row["top_level"] else f"&nbsp;&nbsp;{row['label']}"
            calls = "" if row["calls"] is None else str(row["calls"])
            lines.append(f"| {label} | {_fmt(row['us_per_cycle'], '', 1)} | {calls} | "
                         f"{_fmt(row['us_per_call'], '', 1)} |")
    lines += ["", *[f"- {n}" for n in report["notes"]], ""]
    return "\n".join(lines)


def late_periods(stamps: Sequence[float], period: float, factor: float = 1.5) -> int:
    """How many periods between consecutive ``stamps`` exceed ``factor`` x ``period``."""
    return sum(1 for a, b in itertools.pairwise(stamps) if b - a > factor * period)
