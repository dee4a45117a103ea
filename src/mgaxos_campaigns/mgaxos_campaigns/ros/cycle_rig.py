"""The rclpy side of the cycle profile (:mod:`mgaxos_campaigns.ros.cycle_profile`): the
executor floor, the tpik node run in this process with its parts timed, and the command
stream its child process publishes. Imported only when the profile runs."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mgaxos_kinematics.control import STATE_NAMES, STATE_TRACKING
from mgaxos_kinematics.ros import tpik_node
from mgaxos_kinematics.ros.node_tools import SPIN_POLL_PERIOD, spin_step
from mgaxos_msgs.msg import TaskCommand

from ..cycle_parts import PartTimer, late_periods, measurement
from ..node_cases import _circle, _paper_model, valid_command
from ..node_processes import _cpu_seconds, _Proc

#: Longest wait for the tpik node to track the stream before the measurement [s].
TRACKING_TIMEOUT = 30.0
#: Time tracking before the parts are counted (numba kernels loaded, queues settled) [s].
WARM_UP = 2.0
#: Longest wait for a starting tpik_node's first velocity command [s].
STARTUP_TIMEOUT = 60.0


class _Spinner:
    """Spins one node as :func:`mgaxos_kinematics.ros.node_tools.run_node` does: with its
    control ``cycle`` at the cycle's deadlines, or (``cycle`` None) its timers' own."""

    def __init__(self, executor: SingleThreadedExecutor, node: Node, cycle=None) -> None:
        self.executor, self.node, self.cycle = executor, node, cycle
        self.deadline = time.monotonic()

    def spin_for(self, seconds: float, until=lambda: False) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end and not until():
            if self.cycle is None:
                self.executor.spin_once(timeout_sec=SPIN_POLL_PERIOD)
            else:
                self.deadline = spin_step(self.executor, self.node, self.cycle, self.deadline)


def executor_floor(seconds: float, rate_hz: float, loop: bool) -> dict[str, Any]:
    """An rclpy node doing nothing at ``rate_hz``: an empty rclpy timer (``loop`` False, as a
    node composed into an executor) or an empty control cycle run by run_node's loop."""
    node = Node("cycle_floor")
    starts: list[float] = []

    def empty_cycle(_node=None) -> float:
        starts.append(time.monotonic())
        return 1.0 / rate_hz

    if not loop:
        node.create_timer(1.0 / rate_hz, empty_cycle)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = _Spinner(executor, node, empty_cycle if loop else None)
    name = ("run_node cycle loop floor: empty cycle" if loop
            else "rclpy timer floor: empty timer")
    try:
        spinner.spin_for(0.5)
        starts.clear()
        t0, c0 = time.monotonic(), time.process_time()
        spinner.spin_for(seconds)
        row = measurement(name, starts, time.process_time() - c0, time.monotonic() - t0)
    finally:
        executor.remove_node(node)
        node.destroy_node()
    row["late"] = late_periods(starts, 1.0 / rate_hz)
    return row


def _wrap_tpik(timer: PartTimer, node: tpik_node.TpikNode) -> None:
    timer.wrap(node, "_take_commands", "take_commands", "task commands taken and validated",
               top_level=True)
    timer.wrap(node, "_take_joint_states", "take_joint_states", "joint states taken",
               top_level=True)
    timer.wrap(node.core, "tick", "tick", "solve and checks (TpikCore.tick)", top_level=True,
               stamps=True)
    timer.wrap(node, "_publish", "publish", "publish (TpikNode._publish)", top_level=True)
    timer.wrap(tpik_node, "velocity_message", "velocity_message", "velocity message built")
    timer.wrap(node._vel_pub, "publish", "velocity_publish", "velocity command published")
    timer.wrap(tpik_node, "status_fields", "status_fields", "status fields computed")
    timer.wrap(tpik_node, "TpikStatus", "status_message", "status message built")
    timer.wrap(node._status_pub, "publish", "status_publish", "status published")


def tpik_cycle(seconds: float, rate_hz: float, others: dict[str, int],
               loop: bool = True) -> dict[str, Any]:
    """The tpik node in this process at ``rate_hz``, its parts timed while it tracks: spun as
    its executable spins it (``loop``: run_node's cycle loop) or, composed, by its own rclpy
    timer.

    The caller has started rclpy (with config/tpik.yaml), servo_sim and the command stream.
    Returns the measurement row, the part rows, the node's state at the end and the CPU
    fraction of the ``others`` processes (name: pid) over the same window.
    """
    node = tpik_node.TpikNode(timer=not loop,
                              parameter_overrides=[Parameter("rate_hz", value=float(rate_hz))])
    timer = PartTimer(time.perf_counter)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = _Spinner(executor, node, tpik_node.TpikNode.control_cycle if loop else None)
    try:
        _wrap_tpik(timer, node)
        spinner.spin_for(TRACKING_TIMEOUT, lambda: node._last_state == STATE_TRACKING)
        if node._last_state != STATE_TRACKING:
            raise RuntimeError("the tpik node never tracked the command stream (state "
                               f"{STATE_NAMES.get(node._last_state, node._last_state)})")
        spinner.spin_for(WARM_UP)
        timer.reset()
        rejected0 = node.core.rejected_commands
        o0 = {name: _cpu_seconds(pid) for name, pid in others.items()}
        t0, c0 = time.monotonic(), time.process_time()
        spinner.spin_for(seconds)
        cpu, wall = time.process_time() - c0, time.monotonic() - t0
        o1 = {name: _cpu_seconds(pid) for name, pid in others.items()}
        starts = timer.stamps("tick")
        row = measurement("tpik node, run_node cycle loop (as tpik_node runs)" if loop
                          else "tpik node, rclpy timer (as composed)", starts, cpu, wall)
        row["late"] = late_periods(starts, 1.0 / rate_hz)
        parts = timer.rows(max(len(starts), 1), cpu)
        state = STATE_NAMES.get(node._last_state, str(node._last_state))
        rejected = node.core.rejected_commands - rejected0
    finally:
        timer.restore()
        executor.remove_node(node)
        node.destroy_node()
    other_cpu = {name: None if o0[name] is None or o1[name] is None
                 else (o1[name] - o0[name]) / wall for name in others}
    return {"row": row, "parts": parts, "state": state, "rejected": rejected,
            "other_cpu_fraction": other_cpu}


def startup(tpik_argv: list[str], cache_dir: Path, log: Path) -> float | None:
    """Seconds from starting the ``tpik_node`` process (``tpik_argv``, numba's cache in
    ``cache_dir``) to its first velocity command here; None if none came in STARTUP_TIMEOUT."""
    node = Node("cycle_profile_startup")
    got: list[float] = []
    node.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                             lambda m: got or got.append(time.monotonic()), 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    try:
        t0 = time.monotonic()
        proc = _Proc("tpik_node", tpik_argv, env, log)
        try:
            while not got and time.monotonic() - t0 < STARTUP_TIMEOUT and proc.alive():
                executor.spin_once(timeout_sec=0.01)
        finally:
            proc.stop()
    finally:
        executor.remove_node(node)
        node.destroy_node()
    return got[0] - t0 if got else None


def init(args: list[str]) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


def shutdown() -> None:
    rclpy.try_shutdown()


def stream(seconds: float) -> int:
    """Publish the node campaign's moving handle command (a 2 cm circle around the handle at
    the first joint state) at 100 Hz on ``mgaxos/task_command`` for ``seconds``."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("cycle_profile_stream")
    first: list[list[float]] = []
    node.create_subscription(JointState, "joint_states",
                             lambda m: first or first.append(list(m.position)), 10)
    pub = node.create_publisher(TaskCommand, "mgaxos/task_command", 10)
    try:
        t_give_up = time.monotonic() + TRACKING_TIMEOUT
        while not first and time.monotonic() < t_give_up:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not first:
            return 1
        target = _circle(_paper_model().forward(first[0]).handle_position)
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < seconds:
            p, v = target(time.monotonic() - t0)
            pub.publish(valid_command(TaskCommand(), time.time_ns(), p, v))
            k += 1
            delay = t0 + 0.01 * k - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
