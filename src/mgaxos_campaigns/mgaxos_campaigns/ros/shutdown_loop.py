"""Start, flood, signal: does every node exit 0 when a signal lands while it takes messages?

    python3 -m mgaxos_campaigns.ros.shutdown_loop [--cycles 200] [--nodes tpik,servo_sim,...]
        [--signal INT|TERM|both] [--rate 2000] [--domain-id 86] [--out DIR] [--seed 0]

Run it under ROS 2 Jazzy after ``colcon build`` and ``source install/setup.bash``. For each
node (``tpik``, ``servo_sim``, ``trajectory_generator``) and each cycle it starts the
installed executable, floods every topic the node subscribes to from one rclpy node of its own
(task commands, joint states, velocity commands, goals; ``--rate`` messages per second per
topic), waits until the node is in the graph plus a random 0-0.5 s (so the signal lands at any
phase of its spin, most likely while a message is being taken), sends the signal and records
the exit code. For ``tpik`` it also checks that the last velocity command it published is all
zeros (the zero it owes the servo on shutdown). It prints one line per failure and a tally;
the logs of failed cycles are kept in ``--out`` (default: a temporary directory). Exit status:
0 when every cycle exited 0 (and tpik's last command was zero), 1 otherwise.

DDS stays on this host (the loopback profile, as scripts/env.sh sets it), in a domain of its
own (``--domain-id``); child processes inherit it.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from mgaxos_campaigns.node_processes import _config_dir, _loopback_environment, _Proc

#: node -> (package, executable, parameter file in config/)
NODES = {
    "tpik": ("mgaxos_kinematics", "tpik_node", "tpik.yaml"),
    "servo_sim": ("mgaxos_servo_sim", "servo_sim_node", "servo_sim.yaml"),
    "trajectory_generator": ("mgaxos_trajectory", "trajectory_generator_node",
                             "trajectory_generator.yaml"),
}


@dataclass
class Tally:
    """Outcome of the cycles of one node."""

    cycles: int = 0
    nonzero_exits: list[tuple[int, int | None, str]] = field(default_factory=list)
    nonzero_last_velocity: list[int] = field(default_factory=list)

    @property
    def failures(self) -> int:
        return len(self.nonzero_exits) + len(self.nonzero_last_velocity)


class _Flooder:
    """One rclpy node that floods the nodes' inputs and records tpik's velocity commands."""

    def __init__(self, rate: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from mgaxos_kinematics.dh import JOINT_NAMES, READY_POSE
        from mgaxos_msgs.msg import TaskCommand

        rclpy.init()
        self.rclpy = rclpy
        self.node = n = rclpy.create_node("shutdown_loop")
        self.period = 1.0 / rate
        self.lock = threading.Lock()
        self.velocities: list[list[float]] = []
        self.flood_joint_states = True
        cmd = TaskCommand()
        cmd.header.frame_id = TaskCommand.BASE_FRAME_ID
        cmd.handle_position.y, cmd.handle_position.z = -0.5, -0.3
        cmd.handle_position_active = True
        js = JointState()
        js.name = list(JOINT_NAMES)
        js.position = [float(x) for x in READY_POSE]
        vel = Float64MultiArray()
        vel.data = [0.01] * len(JOINT_NAMES)
        self.messages = [
            (n.create_publisher(TaskCommand, "mgaxos/task_command", 10), cmd, True),
            (n.create_publisher(TaskCommand, "trajectory_generator/goal", 10), cmd, False),
            (n.create_publisher(JointState, "joint_states", 10), js, True),
            (n.create_publisher(Float64MultiArray, "mgaxos/velocity_controller/commands", 10),
             vel, False),
        ]
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              self._on_velocity, 1000)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self.executor.spin, daemon=True),
                         threading.Thread(target=self._flood, daemon=True)]
        for t in self._threads:
            t.start()

    def _on_velocity(self, msg) -> None:
        data = list(msg.data)
        if data == [0.01] * len(data):  # our own flood
            return
        with self.lock:
            self.velocities.append(data)

    def _flood(self) -> None:
        while not self._stop.is_set():
            t = time.monotonic()
            stamp = self.node.get_clock().now().to_msg()
            for pub, msg, stamped in self.messages:
                if msg.__class__.__name__ == "JointState" and not self.flood_joint_states:
                    continue
                if stamped:
                    msg.header.stamp = stamp
                pub.publish(msg)
            time.sleep(max(0.0, self.period - (time.monotonic() - t)))

    def node_names(self) -> list[str]:
        return self.node.get_node_names()

    def clear(self) -> None:
        with self.lock:
            self.velocities.clear()

    def last_velocity(self) -> list[float] | None:
        with self.lock:
            return self.velocities[-1] if self.velocities else None

    def close(self) -> None:
        self._stop.set()
        self.executor.shutdown()
        for t in self._threads:
            t.join(timeout=5.0)
        self.node.destroy_node()
        self.rclpy.shutdown()


def _executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix(package)) / "lib" / package / name)


def run_cycles(flooder: _Flooder, node: str, cycles: int, signals: list[int], out: Path,
               env: dict[str, str], rng: random.Random, verbose: bool = True) -> Tally:
    """Start/flood/signal ``node`` ``cycles`` times; failed cycles keep their logs in out."""
    package, exe, params = NODES[node]
    argv = [_executable(package, exe), "--ros-args", "-r", f"__node:={node}",
            "--params-file", str(_config_dir() / params)]
    if node == "trajectory_generator":
        argv += ["-p", "scenario:=none"]
    tally = Tally()
    # the servo publishes joint states itself: a flood of them would hide nothing, but the
    # test should see the servo's own output only
    flooder.flood_joint_states = node != "servo_sim"
    for i in range(cycles):
        sig = signals[i % len(signals)]
        log = out / f"{node}-{i:04d}.log"
        flooder.clear()
        proc = _Proc(node, argv, env, log)
        deadline = time.monotonic() + 180.0  # a cold start compiles numba kernels
        while node not in flooder.node_names() and proc.alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        # tpik: until its velocity commands reach us, else its zero on exit could be lost to
        # discovery still under way (not a failure of the node)
        while (node == "tpik" and flooder.last_velocity() is None and proc.alive()
               and time.monotonic() < deadline):
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.5))
        proc.signal(sig)
        rc = proc.wait(15.0)
        reason = ""
        if rc is None:
            reason = "did not exit within 15 s"
        rc_final = proc.stop(2.0)  # SIGTERM/SIGKILL only if it is still running
        tally.cycles += 1
        if rc is None or rc_final != 0:
            tally.nonzero_exits.append((i, rc_final, reason))
            if verbose:
                print(f"[{node} {i}] {signal.Signals(sig).name}: exit {rc_final} {reason} "
                      f"(log {log})", flush=True)
            continue
        if node == "tpik":
            time.sleep(0.2)  # the zero command in flight
            last = flooder.last_velocity()
            if last is None or any(v != 0.0 for v in last):
                tally.nonzero_last_velocity.append(i)
                if verbose:
                    print(f"[{node} {i}] last velocity command not zero: {last} (log {log})",
                          flush=True)
                continue
        log.unlink(missing_ok=True)
    return tally


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m mgaxos_campaigns.ros.shutdown_loop",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=200, help="cycles per node (200)")
    parser.add_argument("--nodes", default=",".join(NODES),
                        help="comma-separated nodes (default: all three)")
    parser.add_argument("--signal", choices=["INT", "TERM", "both"], default="INT")
    parser.add_argument("--rate", type=float, default=2000.0,
                        help="flood rate per topic [msg/s] (2000)")
    parser.add_argument("--domain-id", type=int, default=86)
    parser.add_argument("--out", type=Path, default=None, help="where failed cycles' logs go")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    nodes = [n.strip() for n in args.nodes.split(",") if n.strip()]
    unknown = [n for n in nodes if n not in NODES]
    if unknown or not nodes:
        parser.error(f"--nodes: unknown node(s) {unknown}; choose from {list(NODES)}")
    if args.cycles < 1:
        parser.error("--cycles must be >= 1")
    if not 1.0 <= args.rate <= 20000.0:
        parser.error("--rate must be in [1, 20000] msg/s")
    try:
        env = _loopback_environment(args.domain_id)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    os.environ.update(env)  # before rclpy starts DDS in this process
    for key in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        os.environ.pop(key, None)
    child_env = dict(os.environ)
    out = args.out or Path(tempfile.mkdtemp(prefix="mgaxos-shutdown-loop-"))
    out.mkdir(parents=True, exist_ok=True)
    signals = {"INT": [signal.SIGINT], "TERM": [signal.SIGTERM],
               "both": [signal.SIGINT, signal.SIGTERM]}[args.signal]
    rng = random.Random(args.seed)
    flooder = _Flooder(args.rate)
    total = failed = 0
    t0 = time.monotonic()
    try:
        for node in nodes:
            tally = run_cycles(flooder, node, args.cycles, signals, out, child_env, rng)
            total += tally.cycles
            failed += tally.failures
            print(f"{node}: {tally.cycles} cycles, {len(tally.nonzero_exits)} non-zero exits"
                  + (f", {len(tally.nonzero_last_velocity)} with a non-zero last velocity"
                     if node == "tpik" else ""), flush=True)
    finally:
        flooder.close()
    print(f"shutdown loop: {total - failed} passed, {failed} failed "
          f"({args.signal}, flood {args.rate:g} msg/s per topic, {time.monotonic() - t0:.0f} s;"
          f" logs of failures in {out})")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
