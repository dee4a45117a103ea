"""The node campaign's rclpy node: its publishers, recorders (velocity commands, statuses, joint
states, the tpik node's log), service clients, and the node processes it starts."""

from __future__ import annotations

import os
import random
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from ament_index_python.packages import get_package_prefix
from rcl_interfaces.msg import Log, ParameterValue
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import (
    GetParameters,
    ListParameters,
    SetParameters,
    SetParametersAtomically,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.ros.node_tools import take_pending
from mgaxos_msgs.msg import TaskCommand, TpikStatus

from ..node_cases import NOT_SET, _paper_model, hold_command, valid_command
from ..node_measure import VelocityRecord, velocity_problem
from ..node_processes import _config_dir, _Proc

#: Queue depth of the polled recorders (1 s of a 1 kHz topic); how often they are polled [s].
RECORDER_DEPTH = 1000
POLL_PERIOD = 0.002


def _never(msg) -> None:  # the polled subscriptions' callback, never called (never spun)
    raise AssertionError("a polled subscription was spun")


def _received_mono(info) -> float:
    """time.monotonic() of a message's reception (its MessageInfo received_timestamp, this
    host's system clock [ns]); now where the middleware gives no stamp. rmw_cyclonedds_cpp
    stamps reception at the take, so here that is the poll: up to POLL_PERIOD late."""
    now_mono, now_ns = time.monotonic(), time.time_ns()
    received = int(info.get("received_timestamp", 0) or 0)
    return now_mono - max(0.0, (now_ns - received) * 1e-9) if received > 0 else now_mono


class _Rig:
    """The campaign's rclpy node, its recorders and the node processes."""

    def __init__(self, out_dir: Path, env: dict[str, str], seed: int) -> None:
        # the message and service types, for the phases (which do not import ROS packages)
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
        self.unsafe: list[dict[str, Any]] = []
        self.statuses: list[tuple] = []  # (mono, stamp_s, state, message, rejected, solve_time)
        self.last_status = None
        self.joint_states: list[tuple] = []  # (mono, positions, velocities)
        self.js_stamp_ns: list[int] = []  # their header stamps (the servo's clock)
        self.rosout: list[tuple] = []  # (mono, level, text)
        self.commands_seen: list[float] = []  # mono of every TaskCommand on the topic
        self._start_node()
        self.model = _paper_model()

    def _start_node(self) -> None:
        """The rclpy nodes: publishers, service clients and the /rosout recorder on one,
        spun by an executor in a daemon thread (rclpy's signal handlers off: the campaign's
        main handles SIGTERM); the high-rate recorders on another, polled (:meth:`_poll`)."""
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("node_campaign")
        n = self.node
        self.cmd_pub = n.create_publisher(TaskCommand, "mgaxos/task_command", 10)
        self.goal_pub = n.create_publisher(TaskCommand, "trajectory_generator/goal", 10)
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
        # Velocity commands and statuses come at up to 1 kHz each. Through an executor every
        # message costs a wait-set rebuild (~0.3 ms of Python here): the recorder took 3/4 of
        # a core and starved the nodes it measured on a 2-core host. This node is never spun;
        # a thread takes what queued every POLL_PERIOD (queues hold 1000 messages, 1 s).
        self.recorder = rclpy.create_node("node_campaign_recorder")
        r = self.recorder
        self._polled = [
            (r.create_subscription(Float64MultiArray, "mgaxos/velocity_controller/commands",
                                   _never, RECORDER_DEPTH), self._on_velocity),
            (r.create_subscription(TpikStatus, "mgaxos/tpik_status", _never, RECORDER_DEPTH),
             self._on_status),
            (r.create_subscription(JointState, "joint_states", _never, RECORDER_DEPTH),
             self._on_joint_state),
            (r.create_subscription(TaskCommand, "mgaxos/task_command", _never, RECORDER_DEPTH),
             self._on_command),
        ]
        self._poll_stop = threading.Event()
        self.poll_thread = threading.Thread(target=self._poll, daemon=True)
        self.poll_thread.start()
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _poll(self) -> None:
        while not self._poll_stop.is_set():
            for sub, handler in self._polled:
                for msg, info in take_pending(sub, RECORDER_DEPTH, with_info=True):
                    handler(msg, info)
            self._poll_stop.wait(POLL_PERIOD)

    # -- recorders -------------------------------------------------------------------------
    def _on_velocity(self, msg, info) -> None:
        mono = _received_mono(info)
        data = tuple(msg.data)
        rec = VelocityRecord(int(info["source_timestamp"]), int(info["received_timestamp"]),
                             any(x != 0.0 for x in data))
        problem = velocity_problem(data, self.limits.max_velocity)
        with self.lock:
            self.velocities.append(rec)
            self.vel_mono.append(mono)
            if problem is not None:
                self.unsafe.append({"t": mono, "problem": problem, "data": list(data)})

    def _on_status(self, msg, info) -> None:
        mono = _received_mono(info)
        st = msg.header.stamp
        rec = (mono, st.sec + 1e-9 * st.nanosec, int(msg.state), msg.message,
               int(msg.rejected_commands), float(msg.solve_time))
        with self.lock:
            self.statuses.append(rec)
            self.last_status = msg

    def _on_joint_state(self, msg, info) -> None:
        rec = (_received_mono(info), np.array(msg.position, dtype=float),
               np.array(msg.velocity, dtype=float))
        st = msg.header.stamp
        with self.lock:
            self.joint_states.append(rec)
            self.js_stamp_ns.append(st.sec * 1_000_000_000 + st.nanosec)

    def _on_command(self, msg, info) -> None:
        with self.lock:
            self.commands_seen.append(_received_mono(info))

    def _on_rosout(self, msg) -> None:
        if msg.name != "tpik":
            return
        with self.lock:
            self.rosout.append((time.monotonic(), int(msg.level), msg.msg))

    # -- processes -------------------------------------------------------------------------
    def _executable(self, package: str, name: str) -> str:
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
        self._poll_stop.set()
        self.poll_thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=2.0)
            self.recorder.destroy_node()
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
        names = list(self.call("list", self.ListParameters.Request()).result.names)
        values = self.call("get", self.GetParameters.Request(names=names)).values
        out = {}
        for n, v in zip(names, values, strict=True):
            x = parameter_value_to_python(v)
            out[n] = list(x) if isinstance(x, (list, tuple)) or hasattr(x, "tolist") else x
        return out

    def set_params(self, service: str, changes: dict[str, Any], node: str = "tpik"):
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
