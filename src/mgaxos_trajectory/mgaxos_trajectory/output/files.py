"""Outputs of a run: CSV log, PNG figures, summary.json, a ROS 2 bag and the run's report.

Layout of one scenario folder ``DIR/<scenario>/``:

=========================  ===================================================================
``log.csv``                one row per control step, columns in :data:`CSV_COLUMNS`
``columns.txt``            the column list with units and meanings
``summary.json``           :func:`mgaxos_trajectory.sim.runner.summarize`; every field, with
                           its unit and meaning, in
                           :data:`mgaxos_trajectory.sim.runner.SUMMARY_FIELDS`
``*.png``                  the figures of
                           :data:`mgaxos_trajectory.output.plots.SCENARIO_FIGURES`
                           (paper Figs. 9-13, task errors, joint angles, stick figure)
``bag/``                   rosbag2 (MCAP storage, Jazzy types): ``/joint_states``,
                           ``/mgaxos/task_command``, ``/mgaxos/tpik_status``
``variants.png``           only for scenarios with variants (other readings of the paper)
``paper_comparison.png``   only for scenarios with a ``paper`` section: readings vs the paper
=========================  ===================================================================

and ``DIR/index.html`` (:mod:`mgaxos_trajectory.output.report`): every scenario of ``DIR`` on
one page, summary tables and figures.

Units: s, m, rad in files (plots label degrees and millimetres where used); base frame 0 (z0
up, -y0 forward, right arm at x < 0).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import JOINT_NAMES
from mgaxos_kinematics.tasks import TASK_NAMES

from ..sim.runner import MANIPULABILITY_UNITS, RunLog
from .plots import plot_all, plot_paper_comparison, plot_variants

__all__ = [
    "BAG_TOPICS",
    "CSV_COLUMNS",
    "BagError",
    "find_msg_dir",
    "plot_all",
    "plot_paper_comparison",
    "plot_variants",
    "write_bag",
    "write_csv",
    "write_summary",
]

#: (name, unit, meaning) of every CSV column, in order.
CSV_COLUMNS: list[tuple[str, str, str]] = (
    [("t", "s", "time of the control step")]
    + [(f"q{i}", "rad", f"true joint position theta_{i} ({n})") for i, n in
       enumerate(JOINT_NAMES, 1)]
    + [(f"qd{i}", "rad/s", f"commanded joint velocity {i} (TPIK output)") for i in range(1, 9)]
    + [(f"qm{i}", "rad", f"measured joint position {i} (servo output, fed back)")
       for i in range(1, 9)]
    + [(f"p{a}", "m", f"handle position {a}0 (forward kinematics of q)") for a in "xyz"]
    + [(f"p{a}_cmd", "m", f"commanded handle position {a}0") for a in "xyz"]
    + [(f"v{a}_cmd", "m/s", f"commanded handle velocity {a}0 (feed-forward)") for a in "xyz"]
    + [(f"e{a}", "m", f"handle position error p{a}_cmd - p{a}") for a in "xyz"]
    + [
        ("rot_err", "rad", "handle rotation error |log(R_cmd R^T)|"),
        ("rot_mag", "rad", "magnitude of the handle angle-axis rotation vector |log(R)| "
         "(Fig. 12)"),
        ("rot_mag_cmd", "rad", "same, commanded rotation"),
        ("phi", "rad", "SEW angle (reference v = -z0), NaN where undefined"),
        ("phi_err", "rad", "SEW angle error wrap(phi_cmd - phi)"),
        ("phi_cmd", "rad", "commanded SEW angle"),
        ("xi", "rad", "scapula elevation xi = theta_1"),
        ("xi_cmd", "rad", "commanded scapula elevation"),
        ("xi_err", "rad", "scapula error xi_cmd - xi"),
        ("elevation", "rad", "upper-arm elevation: angle of E - S from -z0"),
    ]
    + [(f"m{i}", u, f"manipulability of task {i} ({n})") for i, (n, u) in
       enumerate(zip(TASK_NAMES, MANIPULABILITY_UNITS, strict=True), 1)]
    + [(f"recon{i}", "0/1", f"task {i} reconstructed to protect its own bound")
       for i in range(1, 5)]
    + [(f"w{i}", "-", f"task {i} weight (0 inactive, SEW fade in (0, 1))") for i in range(1, 5)]
    + [(f"e{i}", "m or rad", f"task {i} error norm as seen by the solver") for i in range(1, 5)]
    + [
        ("vscale", "-", "uniform joint-velocity scale for the velocity limits (1 = none)"),
        ("limited", "bitmask", "joints locked at a hard stop this step (bit i-1 = joint i)"),
        ("ok", "0/1", "solver accepted the inputs"),
        ("solve_time", "s", "solver wall time of the step"),
    ]
)

#: Topics of the bag: name -> message type.
BAG_TOPICS = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/mgaxos/task_command": "mgaxos_msgs/msg/TaskCommand",
    "/mgaxos/tpik_status": "mgaxos_msgs/msg/TpikStatus",
}
#: Task names used in TpikStatus.task_names (TASK_NAMES -> message names).
STATUS_TASK_NAMES = {
    "scapula": "scapula",
    "position": "handle_position",
    "rotation": "handle_rotation",
    "sew": "sew",
}
_STATE_TRACKING = 3
_STATE_ERROR = 5


class BagError(RuntimeError):
    """The bag could not be written (missing rosbags or message definitions)."""


# --------------------------------------------------------------------------- CSV + summary
def csv_table(log: RunLog) -> np.ndarray:
    """The CSV rows as an (n, len(CSV_COLUMNS)) float array."""
    n = log.n
    rot_err = log.rotation_error()
    rot_mag = log.rotation_magnitude()
    rot_cmd = log.rotation_magnitude(commanded=True) if log.active[2] else np.full(n, np.nan)
    bits = (log.joint_limited.astype(np.int64) << np.arange(8)).sum(axis=1)
    cols = [
        log.t[:, None], log.q, log.qd_cmd, log.q_meas, log.p, log.p_cmd, log.v_cmd,
        log.p_cmd - log.p, rot_err[:, None], rot_mag[:, None], rot_cmd[:, None],
        log.phi[:, None], log.sew_error()[:, None], log.phi_cmd[:, None], log.q[:, :1],
        log.xi_cmd[:, None], (log.xi_cmd - log.q[:, 0])[:, None], log.elevation[:, None],
        log.m, log.recon.astype(float), log.weights, log.err_norm, log.vscale[:, None],
        bits[:, None].astype(float), log.ok[:, None].astype(float), log.solve_time[:, None],
    ]
    table = np.hstack(cols)
    assert table.shape[1] == len(CSV_COLUMNS)
    return table


def write_csv(log: RunLog, path: Path) -> Path:
    """Write ``log.csv`` (header line of column names, then one row per step)."""
    path = Path(path)
    header = ",".join(c[0] for c in CSV_COLUMNS)
    np.savetxt(path, csv_table(log), delimiter=",", header=header, comments="", fmt="%.10g")
    cols = path.with_name("columns.txt")
    with cols.open("w", encoding="utf-8") as f:
        f.write(f"Columns of {path.name} (one row per control step; base frame 0: z0 up, "
                "-y0 forward)\n")
        for name, unit, meaning in CSV_COLUMNS:
            f.write(f"{name:12s} [{unit}]  {meaning}\n")
    return path


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def _clean(obj):
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def write_summary(summary: dict, path: Path) -> Path:
    path = Path(path)
    path.write_text(
        json.dumps(_clean(summary), indent=2, default=_json_default, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    return path


# --------------------------------------------------------------------------- bag
def _repo_root() -> Path | None:
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "src" / "mgaxos_msgs" / "msg").is_dir():
            return parent
    return None


def find_msg_dir() -> Path | None:
    """Directory holding TaskCommand.msg and TpikStatus.msg: env MGAXOS_MSG_DIR, the source
    checkout's src/mgaxos_msgs/msg, the ament share directory, or <prefix>/share."""
    candidates: list[Path] = []
    env = os.environ.get("MGAXOS_MSG_DIR")
    if env:
        candidates.append(Path(env))
    root = _repo_root()
    if root is not None:
        candidates.append(root / "src" / "mgaxos_msgs" / "msg")
    try:  # an installed ROS 2 workspace
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("mgaxos_msgs")) / "msg")
    except Exception:
        pass
    candidates.append(Path(sys.prefix) / "share" / "mgaxos_msgs" / "msg")
    for c in candidates:
        if (c / "TaskCommand.msg").is_file() and (c / "TpikStatus.msg").is_file():
            return c
    return None


def _typestore(msg_dir: Path):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in ("TaskCommand", "TpikStatus"):
        text = (msg_dir / f"{name}.msg").read_text(encoding="utf-8")
        types.update(get_types_from_msg(text, f"mgaxos_msgs/msg/{name}"))
    store.register(types)
    return store


def write_bag(
    log: RunLog, folder: Path, msg_dir: Path | None = None, start_ns: int | None = None
) -> Path:
    """Write the run as a rosbag2 (MCAP storage, metadata version 9, Jazzy type store).

    One message per control step on each of :data:`BAG_TOPICS`; header stamps and bag
    timestamps are ``start_ns`` (default: now) plus the step time. TpikStatus arrays follow
    the priority order in force, as its definition says.

    Raises:
        BagError: if rosbags or the message definitions are missing.
    """
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
    except ImportError as exc:  # pragma: no cover - dependency missing
        raise BagError("the 'rosbags' package is needed for the bag (pip install rosbags)") from exc
    msg_dir = find_msg_dir() if msg_dir is None else Path(msg_dir)
    if msg_dir is None:
        raise BagError("TaskCommand.msg/TpikStatus.msg not found (set MGAXOS_MSG_DIR)")
    store = _typestore(msg_dir)
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    JointState = T["sensor_msgs/msg/JointState"]
    TaskCommand, TpikStatus = T["mgaxos_msgs/msg/TaskCommand"], T["mgaxos_msgs/msg/TpikStatus"]
    Point, Quat, Vec3 = (T[f"geometry_msgs/msg/{n}"] for n in ("Point", "Quaternion", "Vector3"))
    base_frame = getattr(TaskCommand, "BASE_FRAME_ID", "mgaxos_base")

    path = Path(folder) / "bag"
    if path.exists():
        shutil.rmtree(path)
    start_ns = time.time_ns() if start_ns is None else int(start_ns)
    sc = log.scenario
    prio = list(sc.solver.priority)
    order = [TASK_NAMES.index(p) for p in prio]
    names = [STATUS_TASK_NAMES[p] for p in prio]
    bounds = np.array(sc.solver.manipulability_bounds)[order]
    widths = np.array(sc.solver.transition_bounds)[order]
    active = log.active[order]
    empty = np.zeros(0)
    ser = store.serialize_cdr
    nan0 = lambda x: 0.0 if not math.isfinite(x) else float(x)  # noqa: E731
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            topic: writer.add_connection(topic, mt, typestore=store)
            for topic, mt in BAG_TOPICS.items()
        }
        for k in range(log.n):
            ns = start_ns + round(float(log.t[k]) * 1e9)
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            js = JointState(
                header=Header(stamp=stamp, frame_id=""),
                name=list(JOINT_NAMES),
                position=log.q_meas[k].copy(),
                velocity=log.qd_meas[k].copy(),
                effort=empty,
            )
            writer.write(conns["/joint_states"], ns, ser(js, JointState.__msgtype__))
            if log.active[2]:
                qx, qy, qz, qw = so3.matrix_to_quaternion(log.R_cmd[k])
            else:
                qx, qy, qz, qw = 0.0, 0.0, 0.0, 1.0
            p, v, w = log.p_cmd[k], log.v_cmd[k], log.w_cmd[k]
            cmd = TaskCommand(
                header=Header(stamp=stamp, frame_id=base_frame),
                scapula_elevation=nan0(log.xi_cmd[k]),
                handle_position=Point(x=nan0(p[0]), y=nan0(p[1]), z=nan0(p[2])),
                handle_orientation=Quat(x=float(qx), y=float(qy), z=float(qz), w=float(qw)),
                sew_angle=nan0(log.phi_cmd[k]),
                scapula_rate=nan0(log.xi_rate[k]),
                handle_linear_velocity=Vec3(x=nan0(v[0]), y=nan0(v[1]), z=nan0(v[2])),
                handle_angular_velocity=Vec3(x=nan0(w[0]), y=nan0(w[1]), z=nan0(w[2])),
                sew_rate=nan0(log.phi_rate[k]),
                scapula_active=bool(log.active[0]),
                handle_position_active=bool(log.active[1]),
                handle_rotation_active=bool(log.active[2]),
                sew_active=bool(log.active[3]),
            )
            writer.write(conns["/mgaxos/task_command"], ns, ser(cmd, TaskCommand.__msgtype__))
            ok = bool(log.ok[k])
            st = TpikStatus(
                header=Header(stamp=stamp, frame_id=base_frame),
                state=_STATE_TRACKING if ok else _STATE_ERROR,
                message="" if ok else "input rejected by the solver",
                task_names=names,
                manipulability=np.nan_to_num(log.m[k][order], nan=0.0),
                manipulability_bound=bounds,
                transition_bound=widths,
                reconstructing=log.recon[k][order].copy(),
                task_active=active.copy(),
                task_error=np.nan_to_num(log.err_norm[k][order], nan=0.0),
                velocity_saturated=bool(log.vscale[k] < 1.0),
                joint_limit_active=bool(log.joint_limited[k].any()),
                velocity_scale=float(log.vscale[k]),
                solve_time=float(log.solve_time[k]),
                rejected_commands=int(np.count_nonzero(~log.ok[: k + 1])),
            )
            writer.write(conns["/mgaxos/tpik_status"], ns, ser(st, TpikStatus.__msgtype__))
    return path
