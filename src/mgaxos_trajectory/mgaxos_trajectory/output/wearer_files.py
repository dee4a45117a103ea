"""Outputs of a wearer run: its CSV logs and columns.txt.

Layout of one wearer scenario's folder ``DIR/<scenario>/`` (written by
:func:`mgaxos_trajectory.sim.transparency.run_and_write_wearer`):

========================  ====================================================================
``log.csv``               this project's wearer mode, one row per control step, columns in
                          :data:`WEARER_CSV_COLUMNS`
``log_baseline.csv``      the baseline controller with the same wearer (same columns), when
                          the scenario runs it
``columns.txt``           the column list with units and meanings
``summary.json``          :func:`mgaxos_trajectory.sim.wearer_runner.wearer_summary`; every
                          field in ``WEARER_SUMMARY_FIELDS`` and ``WEARER_METRIC_FIELDS``
``*.png``                 :data:`mgaxos_trajectory.output.wearer_plots.WEARER_FIGURES`
========================  ====================================================================

Units: SI (s, m, rad, N, N m, W, J); base frame 0 (z0 up, -y0 forward, the arm at x < 0);
wrenches in the sensor frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mgaxos_kinematics.dh import JOINT_NAMES, SENSOR_NAMES
from mgaxos_kinematics.tasks import TASK_NAMES

from ..sim.runner import MANIPULABILITY_UNITS
from ..sim.wearer_runner import WearerRunLog

__all__ = ["WEARER_CSV_COLUMNS", "wearer_csv_table", "write_wearer_csv"]

_AXES = ("fx", "fy", "fz", "mx", "my", "mz")
_UNITS = ("N", "N", "N", "N m", "N m", "N m")

#: (name, unit, meaning) of every column of a wearer log.csv, in order.
WEARER_CSV_COLUMNS: list[tuple[str, str, str]] = (
    [("t", "s", "time of the control step")]
    + [(f"q{i}", "rad", f"true joint position theta_{i} ({n})")
       for i, n in enumerate(JOINT_NAMES, 1)]
    + [(f"qm{i}", "rad", f"measured joint position {i} (what the controller gets)")
       for i in range(1, 9)]
    + [(f"qd{i}", "rad/s", f"commanded joint velocity {i} (the controller's output)")
       for i in range(1, 9)]
    + [(f"p{a}", "m", f"the arm's handle point {a}0 (forward kinematics of q)") for a in "xyz"]
    + [(f"hand_{a}", "m", f"the person's hand point {a}0") for a in "xyz"]
    + [(f"intended_{a}", "m", f"where the person's intention puts the hand, {a}0")
       for a in "xyz"]
    + [(f"{s}_{ax}", u, f"{s} sensor: true coupling wrench {ax} (sensor frame)")
       for s in SENSOR_NAMES for ax, u in zip(_AXES, _UNITS, strict=True)]
    + [(f"{s}_meas_{ax}", u, f"{s} sensor: its reading {ax} (noise, bias, lag; sensor frame)")
       for s in SENSOR_NAMES for ax, u in zip(_AXES, _UNITS, strict=True)]
    + [(f"{s}_force", "N", f"{s}: magnitude of the true force |f|") for s in SENSOR_NAMES]
    + [(f"{s}_power", "W", f"{s} port: power w . v the wearer puts in (measured)")
       for s in SENSOR_NAMES]
    + [(f"{s}_energy", "J", f"{s} port: its integral since the start (the observer's)")
       for s in SENSOR_NAMES]
    + [(f"m{i}", u, f"manipulability of task {i} ({n})") for i, (n, u) in
       enumerate(zip(TASK_NAMES, MANIPULABILITY_UNITS, strict=True), 1)]
    + [(f"held{i}", "0/1", f"anti-windup re-anchored task {i} (baseline: 0)")
       for i in range(1, 5)]
    + [
        ("limited", "0/1", "a joint locked at (baseline: clipped to) its stop less the margin"),
        ("past_limit", "0/1", "a joint outside its hard stops"),
        ("damping_factor", "-", "the passivity controller's damping factor (baseline: 1)"),
        ("vscale", "-", "uniform joint-velocity scale of the solver (baseline: 1)"),
        ("wall_distance", "m", "signed distance of the handle to the nearest wall (> 0 "
         "outside; NaN without walls)"),
        ("ok", "0/1", "the controller accepted its input"),
    ]
)


def wearer_csv_table(log: WearerRunLog) -> np.ndarray:
    """The CSV rows of a wearer log as an (n, len(WEARER_CSV_COLUMNS)) float array."""
    n = log.n
    cols = [
        log.t[:, None], log.q, log.q_meas, log.qd_cmd, log.handle, log.hand, log.intended,
        log.true_wrench.reshape(n, -1), log.meas_wrench.reshape(n, -1), log.force,
        log.port_power, log.port_energy, log.m, log.held.astype(float),
        log.joint_limited[:, None].astype(float), log.past_limit[:, None].astype(float),
        log.damping[:, None], log.velocity_scale[:, None], log.wall_distance[:, None],
        log.ok[:, None].astype(float),
    ]
    table = np.hstack(cols)
    assert table.shape[1] == len(WEARER_CSV_COLUMNS)
    return table


def write_wearer_csv(log: WearerRunLog, path: Path) -> Path:
    """Write a wearer log as CSV (a header line of column names, one row per step) and
    ``columns.txt`` beside it."""
    path = Path(path)
    header = ",".join(c[0] for c in WEARER_CSV_COLUMNS)
    np.savetxt(path, wearer_csv_table(log), delimiter=",", header=header, comments="",
               fmt="%.10g")
    with path.with_name("columns.txt").open("w", encoding="utf-8") as f:
        f.write("Columns of log.csv (this project's wearer mode) and log_baseline.csv (the "
                "baseline controller, same wearer), one row per control step; base frame 0: "
                "z0 up, -y0 forward; wrenches in the sensor frames\n")
        for name, unit, meaning in WEARER_CSV_COLUMNS:
            f.write(f"{name:22s} [{unit}]  {meaning}\n")
    return path
