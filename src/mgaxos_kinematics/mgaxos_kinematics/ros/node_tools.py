"""The one ``main()`` of every MGAXOS node: spin until shutdown, exit cleanly on a signal."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Longest time [s] the spin loop waits before it looks at the shutdown request again. A node
#: with a timer (all of ours) wakes up more often anyway; this bounds the exit delay of one
#: without.
SPIN_POLL_PERIOD = 0.05


def run_node(factory: Callable[[], Node], on_exit: Callable[[Node], None] | None = None,
             args=None) -> None:
    """Create the node with ``factory`` and spin it until Ctrl-C, SIGTERM or shutdown.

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
        while not requested.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_POLL_PERIOD)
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


def take_pending(subscription, limit: int) -> list:
    """The messages already queued on ``subscription``, oldest first, at most ``limit``.

    rclpy's executor takes one message per subscription per wait, and each wait costs far
    more than a take (it rebuilds the wait set of every entity of the node, in Python). A node
    whose input floods at 1 kHz would spend its time waiting, let its queue overflow and lose
    the one valid message among many bad ones. A callback that calls this after its own
    message empties the queue in one go, at the cost of a take each (the same
    ``take_message`` that the executor and ``rclpy.wait_for_message`` use). ``limit`` bounds
    the time one callback can hold the executor.
    """
    from rclpy.exceptions import InvalidHandle

    taken = []
    try:
        with subscription.handle:
            while len(taken) < limit:
                info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
                if info is None:
                    break
                taken.append(info[0])
    except InvalidHandle:  # destroyed while shutting down
        pass
    return taken
