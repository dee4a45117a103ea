"""The eyes and hands of the two-host test (issue 11) on one host: a probe process.

    python3 -m mgaxos_campaigns.ros.two_hosts probe --name cmd_probe

Started by src/mgaxos_campaigns/test/test_two_hosts.py inside one of the test's network
namespaces (``ip netns exec mgaxos_cmd ...``) or, for the loopback reference, in this host's
own namespace; its DDS environment comes from the caller (a two-machine profile pinned to the
namespace's veth, or the loopback profile). It runs one rclpy node (``--name``) that records
what reaches this host and publishes task commands on request, and answers requests given as
one JSON object per line on stdin with one JSON line on stdout (logs go to stderr):

================  ==============================================================================
``last``          counts, the last TPIK status (state, message) and joint positions
``since``         the records of ``streams`` received after monotonic time ``t``: ``status``
                  [t, stamp_ns, state, message, rejected, task_error], ``velocity`` [t,
                  source_ns, received_ns, nonzero], ``joint`` [t, stamp_ns, positions,
                  velocities],
                  ``command`` [t, stamp_ns, fields], ``rosout`` [t, node, level, text]
``wait``          the first record of ``stream`` after ``after`` that matches (``state`` in a
                  list, ``stamp_after_ns``, ``text`` in the message, regular expression
                  ``pattern`` found in it, ``node``), or None after ``timeout`` s
``stream``        publish valid handle-position commands at ``rate`` Hz for ``seconds``, aimed
                  at the handle position measured now (``circle``: a 2 cm circle around it),
                  stamped with this host's clock plus ``offset_s`` (a skewed command computer)
``stream_start``  the same in the background until ``stream_stop`` (which returns the count)
``latency``       command-in -> velocity-out: alternating move / HOLD commands, each the first
                  matching velocity command after it (node_campaign's method)
``set_rate``      set the tpik node's ``rate_hz`` (its parameter service)
``rate``          the TPIK's achieved rate over ``seconds`` while a 100 Hz circle is streamed,
                  from the status header stamps (the tpik node's clock)
``quit``          end the process
================  ==============================================================================

All times are this machine's clocks: network namespaces share them, so the records of probes
in different namespaces (and the test's own times) compare directly. The pure helpers
(:func:`command_fields`, :func:`stamp_offset_ns`, :func:`match_request`) need no ROS and are
unit-tested in tests/test_two_hosts_logic.py.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mgaxos_campaigns.node_cases import (
    _circle,
    _paper_model,
    hold_command,
    set_stamp,
    valid_command,
)
from mgaxos_campaigns.node_measure import (
    VelocityRecord,
    measure_latency,
    rate_from_stamps,
    summarize,
)
from mgaxos_kinematics.dh import READY_POSE

__all__ = ["COMMAND_FIELDS", "Probe", "command_fields", "main", "match_request",
           "stamp_offset_ns"]

#: The TaskCommand fields compared between the host that sent a command and the one that
#: received it, in this order (header stamp first).
COMMAND_FIELDS = (
    "header.stamp.sec", "header.stamp.nanosec", "header.frame_id", "scapula_elevation",
    "handle_position.x", "handle_position.y", "handle_position.z",
    "handle_orientation.x", "handle_orientation.y", "handle_orientation.z",
    "handle_orientation.w", "sew_angle", "scapula_rate", "handle_linear_velocity.x",
    "handle_linear_velocity.y", "handle_linear_velocity.z", "handle_angular_velocity.x",
    "handle_angular_velocity.y", "handle_angular_velocity.z", "sew_rate", "scapula_active",
    "handle_position_active", "handle_rotation_active", "sew_active",
)
#: Queue depth of every recording subscription (the probe never drops what arrived).
RECORD_DEPTH = 1000
#: Nodes whose /rosout lines are recorded.
ROSOUT_NODES = ("trajectory_generator", "tpik", "servo_sim")


def command_fields(msg) -> list:
    """The :data:`COMMAND_FIELDS` of a TaskCommand-like message, as JSON-able values."""
    out = []
    for path in COMMAND_FIELDS:
        value: Any = msg
        for part in path.split("."):
            value = getattr(value, part)
        out.append(value if isinstance(value, (bool, str)) else
                   (int(value) if isinstance(value, int) else float(value)))
    return out


def stamp_offset_ns(offset_s: float) -> int:
    """A clock offset [s] in whole ns (the skewed stamps of a simulated command computer)."""
    if not math.isfinite(offset_s):
        raise ValueError(f"offset must be finite, got {offset_s}")
    return round(offset_s * 1e9)


def match_request(record: Sequence, stream: str, spec: dict) -> bool:
    """Does ``record`` of ``stream`` match the ``wait`` request ``spec``? (See the table.)"""
    if stream in ("status", "rosout"):
        if stream == "status" and "state" in spec and record[2] not in spec["state"]:
            return False
        if stream == "status" and "stamp_after_ns" in spec and record[1] <= spec["stamp_after_ns"]:
            return False
        if stream == "rosout" and "node" in spec and record[1] != spec["node"]:
            return False
        if "pattern" in spec and not re.search(spec["pattern"], record[3]):
            return False
        return "text" not in spec or spec["text"] in record[3]
    if stream in ("joint", "command"):
        return "stamp_after_ns" not in spec or record[1] > spec["stamp_after_ns"]
    if stream == "velocity":
        return "nonzero" not in spec or record[3] == spec["nonzero"]
    raise ValueError(f"unknown stream {stream!r}")


class Probe:
    """The probe's rclpy node, recorders and actions (see the module docstring)."""

    def __init__(self, name: str) -> None:
        import rclpy
        from rcl_interfaces.msg import Log
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from mgaxos_msgs.msg import TaskCommand, TpikStatus

        self.rclpy, self.TaskCommand, self.SetParameters = rclpy, TaskCommand, SetParameters
        self.lock = threading.Lock()
        self.records: dict[str, list] = {k: [] for k in
                                         ("status", "velocity", "joint", "command", "rosout")}
        self.velocity_records: list[VelocityRecord] = []
        self.model = _paper_model()
        self.model.forward(READY_POSE)  # compile or load the kernels now, not in a measurement
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = n = rclpy.create_node(name)
        self.pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        n.create_subscription(TpikStatus, "mgaxos/tpik_status", self._on_status, RECORD_DEPTH)
        n.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                              self._on_velocity, RECORD_DEPTH)
        n.create_subscription(JointState, "joint_states", self._on_joint, RECORD_DEPTH)
        n.create_subscription(TaskCommand, "mgaxos/task_command", self._on_command,
                              RECORD_DEPTH)
        n.create_subscription(Log, "/rosout", self._on_rosout,
                              QoSProfile(depth=RECORD_DEPTH,
                                         reliability=ReliabilityPolicy.RELIABLE))
        self.set_params = n.create_client(SetParameters, "tpik/set_parameters")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    # -- recorders -------------------------------------------------------------------------
    def _add(self, stream: str, rec: list) -> None:
        with self.lock:
            self.records[stream].append(rec)

    def _on_status(self, msg) -> None:
        st = msg.header.stamp
        self._add("status", [time.monotonic(), st.sec * 1_000_000_000 + st.nanosec,
                             int(msg.state), msg.message, int(msg.rejected_commands),
                             [float(e) for e in msg.task_error]])

    def _on_velocity(self, msg, info) -> None:
        mono = time.monotonic()
        rec = VelocityRecord(int(info["source_timestamp"]), int(info["received_timestamp"]),
                             any(x != 0.0 for x in msg.data))
        with self.lock:
            self.velocity_records.append(rec)
            self.records["velocity"].append([mono, rec.source_ns, rec.received_ns, rec.nonzero])

    def _on_joint(self, msg) -> None:
        st = msg.header.stamp
        self._add("joint", [time.monotonic(), st.sec * 1_000_000_000 + st.nanosec,
                            [float(x) for x in msg.position], [float(x) for x in msg.velocity]])

    def _on_command(self, msg) -> None:
        st = msg.header.stamp
        self._add("command", [time.monotonic(), st.sec * 1_000_000_000 + st.nanosec,
                              command_fields(msg)])

    def _on_rosout(self, msg) -> None:
        if msg.name in ROSOUT_NODES:
            self._add("rosout", [time.monotonic(), msg.name, int(msg.level), msg.msg])

    # -- requests --------------------------------------------------------------------------
    def handle(self, req: dict) -> Any:
        op = req.get("op")
        fn = getattr(self, f"op_{op}", None)
        if fn is None:
            raise ValueError(f"unknown op {op!r}")
        return fn(**{k: v for k, v in req.items() if k not in ("op", "id")})

    def op_last(self) -> dict:
        with self.lock:
            st = self.records["status"][-1] if self.records["status"] else None
            js = self.records["joint"][-1] if self.records["joint"] else None
            counts = {k: len(v) for k, v in self.records.items()}
        return {"counts": counts, "status": st, "joint": js}

    def op_since(self, t: float, streams: Sequence[str]) -> dict:
        with self.lock:
            return {s: [r for r in self.records[s] if r[0] > t] for s in streams}

    def op_wait(self, stream: str, after: float, timeout: float, **spec) -> list | None:
        end = time.monotonic() + timeout
        start = 0
        while True:
            with self.lock:
                recs = self.records[stream]
                for i in range(start, len(recs)):
                    if recs[i][0] > after and match_request(recs[i], stream, spec):
                        return recs[i]
                start = len(recs)
            if time.monotonic() >= end:
                return None
            time.sleep(0.002)

    def _handle_position(self) -> np.ndarray:
        with self.lock:
            js = self.records["joint"][-1] if self.records["joint"] else None
        if js is None:
            raise RuntimeError("no joint state received yet")
        return self.model.forward(np.array(js[2])).handle_position

    def _wait_matched(self, timeout: float = 15.0) -> None:
        end = time.monotonic() + timeout
        while self.pub.get_subscription_count() == 0:
            if time.monotonic() > end:
                raise RuntimeError("no subscriber of mgaxos/task_command (tpik) discovered")
            time.sleep(0.01)

    def op_stream(self, seconds: float, rate: float = 100.0, offset_s: float = 0.0,
                  circle: bool = False, stop: threading.Event | None = None) -> dict:
        self._wait_matched()
        offset = stamp_offset_ns(offset_s)
        here = self._handle_position()
        target = _circle(here) if circle else (lambda t: (here, (0.0, 0.0, 0.0)))
        stop = stop or threading.Event()
        t0 = time.monotonic()
        k = 0
        while not stop.is_set():
            now = time.monotonic()
            if now - t0 >= seconds:
                break
            p, v = target(now - t0)
            self.pub.publish(valid_command(self.TaskCommand(), time.time_ns() + offset, p, v))
            k += 1
            delay = t0 + k / rate - time.monotonic()
            if delay > 0:
                stop.wait(delay)
        return {"sent": k, "t0": t0, "t1": time.monotonic()}

    def op_stream_start(self, **kw) -> dict:
        self.op_stream_stop()
        self._wait_matched()
        stop, result = threading.Event(), {}
        thread = threading.Thread(
            target=lambda: result.update(self.op_stream(math.inf, stop=stop, **kw)), daemon=True)
        self._streamer = (stop, thread, result)
        thread.start()
        return {"t0": time.monotonic()}

    def op_stream_stop(self) -> dict | None:
        streamer, self._streamer = getattr(self, "_streamer", None), None
        if streamer is None:
            return None
        stop, thread, result = streamer
        stop.set()
        thread.join(timeout=10.0)
        return result

    def op_latency(self, seconds: float, rate_hz: float = 100.0, min_samples: int = 0) -> dict:
        """node_campaign's latency method (``node_campaign.measure_latency``): a move 1 cm from
        the arm and a HOLD in turn, each the first matching velocity command published after
        it (DDS source timestamp); ``min_samples``: run longer (up to 4 times ``seconds``)
        until that many were sent."""
        self._wait_matched()
        period = 1.0 / rate_hz
        side = [1.0]
        rng = np.random.default_rng(0)

        def send(move: bool) -> int:
            msg = self.TaskCommand()
            if move:
                side[0] = -side[0]
                target = self._handle_position() + np.array([0.0, 0.01 * side[0], 0.0])
                valid_command(msg, 0, target)
            else:
                hold_command(msg, 0)
            t_pub = time.time_ns()
            self.pub.publish(set_stamp(msg, t_pub))
            return t_pub

        self.pub.publish(hold_command(self.TaskCommand(), time.time_ns()))
        time.sleep(0.05)
        e2e, in_node, count, missed = measure_latency(
            send, self.velocity_records, self.lock, seconds,
            lambda: float(rng.uniform(0.0, 2.0 * period)), min_samples)
        # received - published of the velocity command: its transport from the tpik to here
        transport = [a - b for a, b in zip(e2e, in_node, strict=True)]
        return {"count": count, "missed": missed, "e2e_ms": summarize(e2e),
                "in_node_ms": summarize(in_node), "transport_ms": summarize(transport)}

    def op_set_rate(self, rate_hz: float, timeout: float = 10.0) -> dict:
        from rclpy.parameter import Parameter

        if not self.set_params.wait_for_service(timeout_sec=timeout):
            return {"ok": False, "reason": "tpik/set_parameters not available"}
        req = self.SetParameters.Request(
            parameters=[Parameter("rate_hz", value=float(rate_hz)).to_parameter_msg()])
        fut = self.set_params.call_async(req)
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.005)
        if not fut.done():
            return {"ok": False, "reason": f"no answer in {timeout} s"}
        res = fut.result().results[0]
        return {"ok": bool(res.successful), "reason": res.reason}

    def op_rate(self, seconds: float, settle: float = 0.5) -> dict:
        """Statuses stamped in the window (after ``settle`` s for what is still on its way),
        and how many of them this host received while it lasted (``received_in_window``)."""
        w0 = time.time_ns()
        self.op_stream(seconds, circle=True)
        t1, w1 = time.monotonic(), time.time_ns()
        time.sleep(settle)
        lo = w0 + 200_000_000  # the rate change has taken effect
        with self.lock:
            sts = [r for r in self.records["status"] if lo < r[1] <= w1]
        out = rate_from_stamps([r[1] * 1e-9 for r in sts])
        out["received_in_window"] = sum(1 for r in sts if r[0] <= t1)
        return out

    def shutdown(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=2.0)
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown()


def _serve(probe: Probe, inp, out) -> None:
    out.write(json.dumps({"ready": True}) + "\n")
    out.flush()
    for line in inp:
        if not line.strip():
            continue
        req = json.loads(line)
        if req.get("op") == "quit":
            out.write(json.dumps({"id": req.get("id"), "ok": True, "result": None}) + "\n")
            out.flush()
            return
        try:
            reply = {"id": req.get("id"), "ok": True, "result": probe.handle(req)}
        except Exception as exc:  # reported to the test, which fails with it
            reply = {"id": req.get("id"), "ok": False, "error": f"{type(exc).__name__}: {exc}"}
        out.write(json.dumps(reply) + "\n")
        out.flush()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m mgaxos_campaigns.ros.two_hosts",
                                 description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("probe", help="record and act on one host; requests on stdin")
    p.add_argument("--name", required=True, help="ROS node name of the probe")
    args = ap.parse_args(argv)
    probe = Probe(args.name)
    try:
        _serve(probe, sys.stdin, sys.stdout)
    finally:
        probe.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
