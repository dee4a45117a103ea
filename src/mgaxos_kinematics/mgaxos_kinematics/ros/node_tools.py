"""The one module every MGAXOS node imports its helpers from (rclpy).

* Parameters with descriptors and atomic updates: :func:`declare_specs` declares a node's
  :class:`ParamSpec` list (descriptions, ranges, read-only flags via :func:`descriptor_for`);
  :func:`parameter_changes` and :func:`merge_parameters` turn a set-parameters callback into
  one validated whole set, applied all-or-nothing; :func:`integers_as_doubles` lets ``ros2
  param set`` give ``5`` for a double.
* The signal-safe main: :func:`run_node` (spin until SIGINT / SIGTERM / shutdown, then the
  node's ``on_exit`` with the context still valid; optionally run the node's control cycle at
  its deadlines) and :func:`take_pending` (empty a subscription's queue in one callback).
* Throttled logging and callback load: :class:`LogThrottle`, :class:`CallbackLoad`.
* Loopback DDS set-up: :func:`use_loopback_dds`.

The rclpy-free pieces live outside ``ros/``, in :mod:`mgaxos_kinematics.node_params` and
:mod:`mgaxos_kinematics.dds` (tested without ROS), and are re-exported here, so that a node
needs this one import.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidHandle, ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from ..dds import use_loopback_dds
from ..node_params import (
    CallbackLoad,
    LogThrottle,
    ParameterError,
    ParamSpec,
    merge_parameters,
    next_deadline,
)

__all__ = [
    "SPIN_POLL_PERIOD",
    "CallbackLoad",
    "LogThrottle",
    "ParamSpec",
    "ParameterError",
    "declare_specs",
    "descriptor_for",
    "integers_as_doubles",
    "merge_parameters",
    "next_deadline",
    "parameter_changes",
    "parameter_value",
    "run_node",
    "spin_step",
    "take_pending",
    "use_loopback_dds",
]

# ============================================================================ parameters
_PARAM_TYPES = {
    "bool": Parameter.Type.BOOL,
    "integer": Parameter.Type.INTEGER,
    "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}


def descriptor_for(spec: ParamSpec) -> ParameterDescriptor:
    """ParameterDescriptor of a :class:`ParamSpec` (description, range, read-only)."""
    desc = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.low is not None and spec.high is not None:
        if spec.type_name == "double":
            desc.floating_point_range = [
                FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
            ]
        elif spec.type_name == "integer":
            desc.integer_range = [
                IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)
            ]
    return desc


def declare_specs(node: Node, specs: list[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` (YAML overrides apply) and return the values by name.

    A spec without a default is declared by type only; its value is None until set.
    """
    for spec in specs:
        desc = descriptor_for(spec)
        if spec.default is None:
            node.declare_parameter(spec.name, _PARAM_TYPES[spec.type_name], desc)
        else:
            node.declare_parameter(spec.name, spec.default, desc)
    return {spec.name: parameter_value(node, spec.name) for spec in specs}


def parameter_value(node: Node, name: str):
    """A declared parameter's value, None if it has no value yet; arrays as lists."""
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        return None
    if value is not None and not isinstance(value, (str, bytes, bool, int, float)):
        value = list(value)
    return value


def parameter_changes(params: list[Parameter], names) -> dict[str, Any]:
    """The new values of those ``params`` (of a set-parameters callback) named in ``names``,
    by name; arrays as lists, as :func:`parameter_value` gives them."""
    changes = {}
    for p in params:
        if p.name in names:
            v = p.value
            changes[p.name] = (v if v is None or isinstance(v, (str, bytes, bool, int, float))
                               else list(v))
    return changes


def integers_as_doubles(specs: list[ParamSpec]):
    """A pre-set-parameters callback that turns integers given for double parameters into
    doubles, so ``ros2 param set /tpik gain 5`` works like ``gain 5.0`` (YAML files still
    need the decimal point: declaration does not go through this callback)."""
    doubles = {s.name for s in specs if s.type_name == "double"}
    double_arrays = {s.name for s in specs if s.type_name == "double_array"}

    def callback(params: list[Parameter]) -> list[Parameter]:
        out = []
        for p in params:
            if p.name in doubles and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif p.name in double_arrays and p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    return callback


# ============================================================================ main
_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Longest time [s] the spin loop waits before it looks at the shutdown request again. A node
#: with a timer (all of ours) wakes up more often anyway; this bounds the exit delay of one
#: without.
SPIN_POLL_PERIOD = 0.05


def run_node(factory: Callable[[], Node], on_exit: Callable[[Node], None] | None = None,
             args=None, cycle: Callable[[Node], float] | None = None) -> None:
    """Create the node with ``factory`` and spin it until Ctrl-C, SIGTERM or shutdown.

    ``cycle``, if given, is the node's periodic control cycle, run by this loop at its
    deadlines (:func:`next_deadline`), the first one at once: ``cycle(node)`` runs one cycle
    and returns the period [s] to the next, so a rate changed by a parameter applies from the
    next deadline. Between deadlines the executor handles the node's callbacks, waiting at
    most until the next deadline. An rclpy timer would do the same at 0.08-0.25 ms more per
    cycle on the 2-core test host: every callback the executor runs triggers its guard
    condition, so each cycle costs two wait-set rebuilds in Python, while a spin that times
    out costs one (docs/method.md, "Where a 1 kHz cycle goes"). The cycle runs on
    time.monotonic(), as the node's timeouts do, not on the ROS clock.

    SIGINT and SIGTERM are handled here, not by rclpy, and the handler only *records* the
    request: the spin loop below looks at it between callbacks. Two earlier designs failed:
    rclpy's own handlers shut the context down at once, so ``on_exit`` could never publish
    (the tpik node's zero velocity never went out); a handler that raised KeyboardInterrupt
    could raise it inside rclpy's message conversion (``_take_subscription`` -> "Unable to
    convert call argument to Python object"), which is a RuntimeError, and the node exited 1.
    A recorded request cannot interrupt anything, so a signal that arrives while a message is
    being taken ends the loop after that callback, ``on_exit`` runs (e.g. to publish zero
    velocity) with the context still valid, the node is destroyed and the process exits 0.
    Further signals are ignored from then on so that they cannot cut ``on_exit`` short.
    Exceptions raised once shutdown was requested or the context is no longer ok are not
    failures; ``on_exit``'s own errors are ignored. A real error in a callback still ends the
    process with a traceback and exit code 1.
    """
    requested = threading.Event()

    def _request(signum, frame):  # runs in the main thread between bytecodes: no raise here
        requested.set()

    for sig in _SIGNALS:
        signal.signal(sig, _request)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = time.monotonic()
        while not requested.is_set() and rclpy.ok():
            if cycle is None:
                executor.spin_once(timeout_sec=SPIN_POLL_PERIOD)
            else:
                deadline = spin_step(executor, node, cycle, deadline)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and not requested.is_set():
            raise
    finally:
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)  # a second signal must not cut on_exit short
        if node is not None:
            if on_exit is not None:
                try:
                    on_exit(node)
                except Exception:  # the context may already be shut down externally
                    pass
            if executor is not None:
                try:
                    executor.shutdown(timeout_sec=1.0)
                except Exception:
                    pass
            node.destroy_node()
        rclpy.try_shutdown()


def spin_step(executor: SingleThreadedExecutor, node: Node, cycle: Callable[[Node], float],
              deadline: float) -> float:
    """One step of :func:`run_node`'s loop with a control cycle: the cycle if it is due at
    ``deadline`` (time.monotonic() [s]), returning the next deadline; else the executor's
    ready callbacks, waiting for them until the deadline at most, returning it unchanged."""
    now = time.monotonic()
    if now >= deadline:
        return next_deadline(deadline, now, cycle(node))
    executor.spin_once(timeout_sec=min(deadline - now, SPIN_POLL_PERIOD))
    return deadline


def take_pending(subscription, limit: int, with_info: bool = False) -> list:
    """The messages already queued on ``subscription``, oldest first, at most ``limit``.

    rclpy's executor takes one message per subscription per wait, and each wait costs far
    more than a take (it rebuilds the wait set of every entity of the node, in Python). A node
    whose input floods at 1 kHz would spend its time waiting, let its queue overflow and lose
    the one valid message among many bad ones. A callback that calls this after its own
    message empties the queue in one go, at the cost of a take each (the same
    ``take_message`` that the executor and ``rclpy.wait_for_message`` use). ``limit`` bounds
    the time one callback can hold the executor. ``with_info``: (message, MessageInfo dict)
    pairs instead of the messages (source and reception stamps), for a recorder.
    """
    taken = []
    try:
        with subscription.handle:
            while len(taken) < limit:
                info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if info is None:
                    break
                taken.append(info if with_info else info[0])
    except InvalidHandle:  # destroyed while shutting down
        pass
    return taken
