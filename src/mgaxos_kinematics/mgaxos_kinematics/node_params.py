"""Node parameters and logging helpers shared by every MGAXOS node, without rclpy.

* :class:`ParamSpec` (name, default, description, range, unit) declares one node parameter;
  the rclpy side (:mod:`mgaxos_kinematics.ros.node_tools`) turns it into a
  ``ParameterDescriptor``. The nodes' own logic modules define their parameters with it, so
  they stay testable without ROS.
* :func:`merge_parameters` validates a WHOLE parameter set after a change (type and range of
  every value) or raises :class:`ParameterError` naming the parameter: a node applies a
  change all-or-nothing.
* :class:`LogThrottle`: rate-limited logging with a count of what was suppressed;
  :class:`CallbackLoad`: callbacks and time per input, logged on exit.
* :func:`next_deadline`: the schedule of a periodic control cycle (as an rcl timer keeps it).

Import these through :mod:`mgaxos_kinematics.ros.node_tools` in a node; rclpy-free code (the
nodes' logic modules, tests) imports them from here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CallbackLoad", "LogThrottle", "ParamSpec", "ParameterError", "merge_parameters",
           "next_deadline"]


# ============================================================================ logging
class LogThrottle:
    """At most one message per ``period`` [s] per key; counts what it suppressed.

    ``check(key, now)`` returns None when the message must be suppressed, else the number of
    messages suppressed for that key since the last one let through (to append to it).
    """

    def __init__(self, period: float = 1.0) -> None:
        if not (math.isfinite(period) and period >= 0.0):
            raise ValueError(f"period must be finite and >= 0 s, got {period}")
        self.period = float(period)
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def check(self, key: str, now: float) -> int | None:
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        self._last[key] = now
        return self._suppressed.pop(key, 0)


def next_deadline(deadline: float, now: float, period: float) -> float:
    """The deadline [s] after ``deadline`` for a cycle of ``period`` [s] that ran at ``now``.

    One period on, as an rcl timer schedules its callback; a cycle that ran later than that
    skips the deadlines it missed (the first one after ``now`` on the same grid) rather than
    running them back to back on the same inputs. ``period`` must be positive and finite.
    """
    if not (period > 0.0 and math.isfinite(period)):
        raise ValueError(f"period must be positive and finite, not {period!r}")
    nxt = deadline + period
    if nxt <= now:
        nxt += period * (math.floor((now - nxt) / period) + 1)
        if nxt <= now:  # rounding of the division
            nxt += period
    return nxt


class CallbackLoad:
    """Callbacks run and time spent per input, for the line a node logs on exit.

    ``add(key, count, seconds)`` after each callback (``count`` messages handled in
    ``seconds`` [s]); :meth:`summary` gives one line, e.g. ``callback load over 30.0 s:
    task_command 3012 x, 41 us each, 0.4 %; timer 3000 x, 310 us each, 3.1 %``.

    Args:
        clock: a monotonic clock [s] (``time.monotonic`` in the nodes).
    """

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._start = clock()
        self._load: dict[str, list[float]] = {}

    def add(self, key: str, count: int, seconds: float) -> None:
        entry = self._load.setdefault(key, [0, 0.0])
        entry[0] += count
        entry[1] += seconds

    def totals(self) -> dict[str, tuple[int, float]]:
        """key -> (count, seconds) so far."""
        return {k: (int(n), float(s)) for k, (n, s) in self._load.items()}

    def summary(self) -> str:
        wall = max(self._clock() - self._start, 1e-9)
        parts = [
            f"{key} {int(n)} x, {1e6 * s / n:.0f} us each, {100 * s / wall:.1f} %"
            for key, (n, s) in self._load.items() if n
        ]
        return f"callback load over {wall:.1f} s: " + ("; ".join(parts) or "none")


# ============================================================================ parameters
class ParameterError(ValueError):
    """A parameter set is invalid; the message names the parameter(s)."""


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: the contract the adapter turns into a ParameterDescriptor.

    Attributes:
        name: parameter name (dots for groups, e.g. ``manipulability_bound.position``).
        default: default value; its type is the parameter's type (float, int, bool, str,
            list of float, list of str). None: declared by ``type_name`` only (optional).
        description: what it is, with its unit.
        low, high: inclusive numeric range (scalars only), or None.
        read_only: cannot be changed at run time.
        type_name: "double", "integer", "bool", "string", "double_array", "string_array";
            inferred from ``default`` when not given.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    type_name: str = ""

    def __post_init__(self) -> None:
        if not self.type_name:
            object.__setattr__(self, "type_name", _type_name(self.default))

    def check(self, value) -> Any:
        """``value`` converted to this parameter's Python type; ParameterError if it is not."""
        return _coerce(self, value)


def _type_name(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)) and value:
        if all(isinstance(v, str) for v in value):
            return "string_array"
        if all(isinstance(v, float) for v in value):
            return "double_array"
    raise TypeError(f"cannot infer a parameter type from {value!r}")


def _coerce(spec: ParamSpec, value):
    name, kind = spec.name, spec.type_name
    if value is None:
        if spec.default is None:
            return None
        raise ParameterError(f"{name}: a value is required")
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ParameterError(f"{name}: expected true or false, got {value!r}")
        return bool(value)
    if kind in ("double", "integer"):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise ParameterError(f"{name}: expected a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise ParameterError(f"{name}: must be finite, got {x}")
        if kind == "integer":
            if x != int(x):
                raise ParameterError(f"{name}: expected an integer, got {value!r}")
            x = int(x)
        if (spec.low is not None and x < spec.low) or (spec.high is not None and x > spec.high):
            raise ParameterError(f"{name}: {x} outside [{spec.low}, {spec.high}]")
        return x
    if kind == "string":
        if not isinstance(value, str):
            raise ParameterError(f"{name}: expected a string, got {value!r}")
        return value
    try:
        items = list(value)
    except TypeError:
        raise ParameterError(f"{name}: expected a list, got {value!r}") from None
    if kind == "string_array":
        if not all(isinstance(v, str) for v in items):
            raise ParameterError(f"{name}: expected a list of strings, got {value!r}")
        return items
    out = []
    for v in items:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
            raise ParameterError(f"{name}: expected a list of numbers, got {value!r}")
        if not math.isfinite(float(v)):
            raise ParameterError(f"{name}: must be finite, got {value!r}")
        out.append(float(v))
    return out


def merge_parameters(
    specs: Iterable[ParamSpec], current: Mapping[str, Any], changes: Mapping[str, Any]
) -> dict[str, Any]:
    """The whole parameter set after ``changes``, every value type-checked against its spec.

    Raises:
        ParameterError: for an unknown name or a value of the wrong type / out of its range.
    """
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(changes) - set(by_name))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown}")
    merged = {}
    for name, spec in by_name.items():
        value = changes[name] if name in changes else current.get(name, spec.default)
        merged[name] = spec.check(value)
    return merged
