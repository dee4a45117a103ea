"""Reliability and safety campaign of the library stack (issue 6, "Library level").

    python -m mgaxos_trajectory.campaign [--trajectories N] [--long-run-seconds S] [--seed K]
        [--out DIR] [--quick] [--jobs J] [--fuzz-cases F] [--quiet]
    python -m mgaxos_trajectory.campaign --seed K --replay INDEX [--dump-yaml PATH]

Three parts, all deterministic given ``--seed`` (wall times aside):

1. **Trajectory campaign** (default 10,000): random straight-line and circular handle
   trajectories of 100-300 control steps at 100 Hz, each run through the full embedded runner
   (:func:`mgaxos_trajectory.runner.run_scenario`: trajectory -> TPIK -> servo simulator).
   Trajectory ``i`` is drawn from its own generator ``numpy.random.default_rng([seed, i])``,
   so any one can be replayed alone (``--replay i``). Families:

   * ``random``: a random start configuration, a random direction or circle;
   * ``boundary``: a fairly straight arm (elbow 6-45 deg) moving outward from the shoulder,
     into and past the workspace boundary (the arm straightens: the SEW task fades out);
   * ``fig4_type2`` / ``fig4_wrist``: through the handle position of the Fig. 4 near-singular
     poses [-17, 0, -15, -58.8, 90, 90, 90, 0] and [-17, 0, -15, -90, 90, 90, 165, 0] deg with
     the scapula, rotation and SEW targets of the pose held (so the arm passes through the
     pose itself): from starts 8 or 16 cm away (found by IK) or from the pose;
   * ``sew_undefined``: a bent arm whose shoulder-wrist line w is close to the SEW reference
     v = -z0 (|l| in [0.04, 0.15]); the handle moves so that the wrist passes under the
     shoulder, where phi is undefined (|l| = 0).

   Random speeds (0.5-50 cm/s), linear or minimum-jerk timing, unbounded constant-velocity
   lines, rotation slerps, SEW and scapula ramps, the scapulohumeral rhythm, tasks switched
   off, step errors at the start, both bound sets (``A``: all 0.02; ``B``: 0 / 0.02 / 0.4 /
   0.02), the priority order default, swapped (position <-> rotation) or permuted, ideal,
   first-order, acceleration-limited and noisy servos.

2. **Long run** (default one simulated hour, 360,000 steps): one long-lived solver, servo and
   command schedule in the runner's loop (sample -> step -> command -> advance, the loop of
   ``run_scenario`` with O(1) memory instead of its preallocated log): random moves within
   reach (to the task values of a random configuration) and out of it, circles, holds, extreme
   but valid commands, garbage commands that must be refused, tasks switched off, solver
   reconfigurations (bound set, priority). Measures drift of held tasks, RSS over the run and
   the step time per window (10 minutes for a one-hour run, else a sixth of the run).

3. **Generator fuzzing**: random and degenerate parameters for every trajectory primitive
   (including :class:`CircularMove`), random compositions, mutations of the shipped scenario
   files (garbage values, deleted and unknown keys, bad quaternions) and random YAML text.

Writes ``DIR/campaign.json`` and ``DIR/campaign.md``. Exit status 0 when nothing was found,
1 when a violation was found, 2 for a bad command line.

Definitions (per control step k of a run; dt = 0.01 s; angles rad, lengths m, base frame 0):

* ``non_finite_velocity``: a commanded joint velocity qd_cmd[k, j] is NaN or inf.
* ``speed_above_limit``: |qd_cmd[k, j]| > max_velocity_j (1 + 1e-9).
* ``command_past_safe_stop``: the commanded next position q_m[k] + qd_cmd[k] dt is above
  max(upper_j - margin, q_m[k, j]) + 1e-9 or below min(lower_j + margin, q_m[k, j]) - 1e-9,
  q_m the measured position the solver saw (from outside the safe range only motion further
  out counts).
* ``position_past_hard_stop``: the servo's true position is outside [lower_j, upper_j], or its
  measured position is outside it by more than 6 noise standard deviations.
* ``manipulability_below_bound``: task i (bound m_bar_i > 0) is *active* at step k when the
  solver accepted the step, the task is commanded and fully on (weight 1: the solver does not
  enforce the bound of a SEW task that is fading out as phi becomes undefined);
  an *activation interval* is a maximal run of active steps over which the set of active
  tasks above task i in the priority order does not change (steps the solver refused do not
  end it). Within an interval the task is *armed* from the first step with m_i >= m_bar_i on;
  the violation is an armed step with m_i < 0.98 m_bar_i, and the reported **worst ratio** of
  task i is the minimum of m_i / m_bar_i over its armed steps ("the worst m_i/m_bar_i since
  the task's index was first at or above its bound"). m_i is the solver's reported index at
  the measured configuration (projected, J_i N_(i-1), unless configured otherwise); it
  depends on the tasks above i, so when one of them comes or goes (the SEW task fading in or
  out above task i, a priority change) m_i jumps and a new interval starts. A
  reconfiguration of the solver (long run) starts a new interval.
* ``refused_valid_input``: the solver returned ok=False for a valid command.
* ``accepted_invalid_input``: a garbage command was accepted (ok=True) or moved a joint.
* ``exception``: anything raised by the stack where a result was expected.
* ``hold_drift`` (long run): in a hold whose target is reachable and clear of every bound
  (the target configuration exists and all bounded indices there are above their transition
  regions, SEW fully on) and was reached 2 s into the hold (every held task's error below its
  tolerance), a held task's error exceeds the tolerance (1 mm, 0.1 deg) later in the hold.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import multiprocessing
import os
import platform
import resource
import sys
import tempfile
import time
import traceback
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mgaxos_kinematics import _compiled, so3
from mgaxos_kinematics.dh import LinkLengths
from mgaxos_kinematics.ik import IkResult, solve_ik
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.singularity import DEFAULT_TOLERANCE, classify_singularities
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator

from . import primitives as prim
from .primitives import MAX_POSITION, TrajectoryError, _finite_scalar, _finite_vector
from .rhythm import ScapulohumeralRhythm
from .runner import RunLog, run_scenario
from .scenario import ScenarioError, StartState, load_scenario, parse_scenario

__all__ = [
    "BOUND_SETS",
    "FIG4_POSES_DEG",
    "RATIO_LIMIT",
    "CaseSpec",
    "CircularMove",
    "SafetyMonitor",
    "fuzz_generator",
    "main",
    "make_case",
    "render_markdown",
    "replay",
    "run_case",
    "run_long",
    "run_trajectory_campaign",
    "write_outputs",
]

# --------------------------------------------------------------------------- constants
DT = 0.01  #: control period [s] (the paper's 100 Hz)
#: Fig. 4 near-singular poses [deg] (Section IV).
FIG4_POSES_DEG: dict[str, tuple[float, ...]] = {
    "fig4_type2": (-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0),
    "fig4_wrist": (-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0),
}
#: Manipulability (and transition) bounds per task, TASK_NAMES order: scenario A's and B's.
BOUND_SETS: dict[str, tuple[float, ...]] = {
    "A": (0.02, 0.02, 0.02, 0.02),
    "B": (0.0, 0.02, 0.4, 0.02),
}
PRIORITY_SWAPPED = ("scapula", "rotation", "position", "sew")
#: An armed index may not fall below this fraction of its bound.
RATIO_LIMIT = 0.98
#: Tolerances of the violation checks [rad/s relative, rad].
SPEED_TOLERANCE = 1e-9
POSITION_TOLERANCE = 1e-9
#: Measured positions may lie this many noise standard deviations beyond a hard stop.
NOISE_SIGMAS = 6.0
#: Held-task error tolerances of the long run [rad, m, rad, rad] (TASK_NAMES order).
HOLD_TOLERANCE = (math.radians(0.1), 1e-3, math.radians(0.1), math.radians(0.1))
#: Time into a hold after which a reachable target must have been reached [s].
HOLD_SETTLE = 2.0

STEP_KINDS = (
    "non_finite_velocity",
    "speed_above_limit",
    "command_past_safe_stop",
    "position_past_hard_stop",
    "manipulability_below_bound",
    "refused_valid_input",
    "accepted_invalid_input",
    "exception",
)
LONG_KINDS = (*STEP_KINDS, "hold_drift")
FUZZ_KINDS = (
    "unexpected_exception",
    "error_without_field",
    "non_finite_sample",
    "invalid_sample",
    "sample_exception",
)
FAMILIES = ("random", "boundary", "fig4_type2", "fig4_wrist", "sew_undefined")
_FAMILY_P = (0.3, 0.2, 0.175, 0.125, 0.2)
COVERAGE_KEYS = (
    "transition", "at_bound", "reconstructing", "joint_limited", "velocity_saturated",
    "sew_faded", "sew_near_undefined", "near_type2", "near_type4",
)
#: "SEW near its undefined region": min(|p|/|e|, |l|) below this (phi is undefined at 0; the
#: solver fades the task out between 0.06 and 0.03).
SEW_NEAR_UNDEFINED = 0.01
_MAX_RECORDS = 300  # violation records kept in the JSON (counts are always complete)
_LENGTHS = {"scapula": 0.20, "upper_arm": 0.30, "forearm": 0.35, "hand": 0.05}


def campaign_model() -> ExoskeletonModel:
    """The model of the paper's simulations (Section VII lengths, out-of-range tolerated)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(**_LENGTHS), allow_out_of_range=True)


# --------------------------------------------------------------------------- circle primitive
class CircularMove:
    """Handle moving on a circle, base frame 0 [m, rad, s].

    p(t) = c + r (cos th u + sin th w), v(t) = r dth/dt (-sin th u + cos th w), with
    th = angular_rate * clip(t - start_time, 0, duration) [rad], u = (start - c) / r and
    w = n x u (n the unit normal): the motion starts at ``start``, turns about ``normal``
    (right-hand rule; a negative rate turns the other way) and holds its end point after
    ``duration`` (rate 0 outside the motion). ``center`` is first moved along the normal into
    the plane through ``start``, so r is the distance from ``start`` to the axis.

    Args:
        start: (3,) start position [m].
        center: (3,) a point of the circle's axis [m].
        normal: (3,) axis direction, non-zero.
        angular_rate: dth/dt [rad/s], non-zero.
        duration: [s] > 0, or None for an unbounded motion (turning forever).
        start_time: [s].

    Raises:
        TrajectoryError: naming the offending field (non-finite, zero normal or rate, zero
            radius, or a speed or turn angle that overflows).
    """

    def __init__(self, start, center, normal, angular_rate, duration=None, *,
                 start_time=0.0) -> None:
        self.start = _finite_vector(start, "start")
        center = _finite_vector(center, "center")
        for name, v in (("start", self.start), ("center", center)):
            if np.max(np.abs(v)) > MAX_POSITION:  # the bounds of the library's primitives
                raise TrajectoryError(f"{name} must be within {MAX_POSITION} m, got {v}")
        n = _finite_vector(normal, "normal")
        nn = math.hypot(*n)
        if not (math.isfinite(nn) and nn > 0.0):
            raise TrajectoryError(f"normal must be a non-zero finite vector, got {normal!r}")
        n = n / nn
        self.rate = _finite_scalar(angular_rate, "angular_rate")
        if self.rate == 0.0:
            raise TrajectoryError("angular_rate must be non-zero (use a hold)")
        self.start_time = _finite_scalar(start_time, "start_time")
        with np.errstate(over="ignore", invalid="ignore"):
            r0 = self.start - center
            if not np.all(np.isfinite(r0)):
                raise TrajectoryError("center is too far from start (overflow)")
            self.center = center + n * float(r0 @ n)
            r0 = self.start - self.center
        self.radius = math.hypot(*r0)
        if not (math.isfinite(self.radius) and self.radius > 1e-9):
            raise TrajectoryError(f"center must lie off start (radius {self.radius} m)")
        self.u = r0 / self.radius
        self.w = np.cross(n, self.u)
        self.normal = n
        if not math.isfinite(self.radius * self.rate):
            raise TrajectoryError("angular_rate * radius (the speed) must be finite")
        self._period = 2.0 * math.pi / abs(self.rate)
        if duration is None:
            self.duration = None
            self._end = None
        else:
            T = _finite_scalar(duration, "duration")
            if T <= 0.0:
                raise TrajectoryError(f"duration must be > 0 s, got {T}")
            if not math.isfinite(self.rate * T):
                raise TrajectoryError("angular_rate * duration (the turn angle) must be finite")
            self.duration = T
            self._end = self._point(self._angle(T))

    @property
    def speed(self) -> float:
        """Path speed r |dth/dt| [m/s]."""
        return self.radius * abs(self.rate)

    @property
    def end_time(self) -> float:
        return math.inf if self.duration is None else self.start_time + self.duration

    def _angle(self, elapsed: float) -> float:
        """Turn angle [rad] after ``elapsed`` seconds, reduced modulo one turn (no overflow)."""
        return self.rate * math.fmod(elapsed, self._period)

    def _point(self, th: float) -> np.ndarray:
        return self.center + self.radius * (math.cos(th) * self.u + math.sin(th) * self.w)

    def sample(self, t: float, q=None, qd=None) -> tuple[np.ndarray, np.ndarray]:
        t = float(t)
        if not math.isfinite(t):
            raise TrajectoryError(f"t must be finite, got {t}")
        elapsed = t - self.start_time
        if not math.isfinite(elapsed):  # t and start_time of opposite signs near 1e308
            elapsed = math.fmod(t, self._period) - math.fmod(self.start_time, self._period)
            if t < self.start_time:
                elapsed = -abs(elapsed) - 1.0
        if elapsed <= 0.0:
            return self.start.copy(), np.zeros(3)
        if self.duration is not None and elapsed >= self.duration:
            return self._end.copy(), np.zeros(3)
        th = self._angle(elapsed)
        c, s = math.cos(th), math.sin(th)
        return self._point(th), (self.radius * self.rate) * (c * self.w - s * self.u)


# --------------------------------------------------------------------------- checks
def _jsonable(x):
    """Plain JSON values: numpy scalars and arrays converted, NaN and inf as None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


class SafetyMonitor:
    """Streaming per-step safety checks (definitions in the module docstring).

    Feed it batches of consecutive steps with :meth:`feed`; it keeps the per-task arming
    state across batches. ``counts[kind]`` is the number of violating steps, ``first[kind]``
    the first one (global step, time, detail), ``worst_ratio[i]`` the worst armed
    m_i / m_bar_i (None if task i was never armed) and ``min_active_ratio[i]`` the minimum
    over every active step (armed or not; for information).

    Args:
        limits: the model's JointLimits [rad, rad/s].
        dt: control period [s].
        noise_std: position noise of the servo's measurement [rad].
    """

    def __init__(self, limits, dt: float = DT, noise_std: float = 0.0) -> None:
        self.lower = np.asarray(limits.lower, dtype=float)
        self.upper = np.asarray(limits.upper, dtype=float)
        self.safe_lower = np.asarray(limits.safe_lower, dtype=float)
        self.safe_upper = np.asarray(limits.safe_upper, dtype=float)
        self.vmax = np.asarray(limits.max_velocity, dtype=float)
        self.dt = float(dt)
        self.meas_tol = NOISE_SIGMAS * float(noise_std) + POSITION_TOLERANCE
        self.counts = dict.fromkeys(STEP_KINDS, 0)
        self.first: dict[str, dict] = {}
        self.worst_ratio: list[float | None] = [None] * len(TASK_NAMES)
        self.worst_step: list[int | None] = [None] * len(TASK_NAMES)
        self.min_active_ratio: list[float | None] = [None] * len(TASK_NAMES)
        self.armed = np.zeros(len(TASK_NAMES), dtype=bool)
        self.last_code = np.full(len(TASK_NAMES), -1)
        self.causes = {"after_joint_lock": 0, "no_joint_lock": 0, "unknown": 0}
        self._last_locked = False
        self.steps = 0

    def _hit(self, kind: str, mask: np.ndarray, detail) -> None:
        n = int(np.count_nonzero(mask))
        if not n:
            return
        self.counts[kind] += n
        if kind not in self.first:
            k = int(np.flatnonzero(mask)[0])
            self.first[kind] = {
                "step": self.steps + k,
                "t": round((self.steps + k) * self.dt, 9),
                "detail": detail(k),
            }

    def record(self, kind: str, step: int, detail: str) -> None:
        """Count one violation found outside :meth:`feed` (exceptions, drift)."""
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.first.setdefault(kind, {"step": step, "t": round(step * self.dt, 9),
                                     "detail": detail})

    def feed(self, q_true, q_meas, qd_cmd, ok, m, weights, bounds, *, ranks=None, valid=None,
             reset=None, errors=None, joint_limited=None) -> None:
        """Check n consecutive steps.

        Args:
            q_true, q_meas, qd_cmd: (n, 8) true and measured positions [rad] at t_k and the
                joint velocity commanded from them [rad/s].
            ok: (n,) solver accepted the step. m, weights: (n, 4) solver outputs.
            bounds: (4,) or (n, 4) m_bar_i in force at each step.
            ranks: (4,) or (n, 4) priority rank of each task (0 = highest; default the
                TASK_NAMES order). A change of the set of active tasks above task i changes
                what m_i measures (the projection N_(i-1)) and starts a new interval.
            valid: (n,) the command was valid (default all); invalid ones must be refused.
            reset: (n,) the solver was reconfigured just before the step (new intervals).
            errors: optional solver error messages for the details.
            joint_limited: (n,) the solver locked a joint at a stop in that step; splits the
                manipulability violations by whether the step before had a lock
                (``causes``).
        """
        q_true, q_meas, qd = (np.asarray(a, dtype=float) for a in (q_true, q_meas, qd_cmd))
        n = qd.shape[0]
        if n == 0:
            return
        ok = np.asarray(ok, dtype=bool)
        valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore"):
            fin = np.isfinite(qd)
            self._hit("non_finite_velocity", ~fin.all(axis=1),
                      lambda k: f"qd_cmd = {qd[k].tolist()}")
            speed = np.where(fin, np.abs(qd), 0.0) / self.vmax
            self._hit("speed_above_limit", (speed > 1.0 + SPEED_TOLERANCE).any(axis=1),
                      lambda k: f"max |qd|/vmax = {speed[k].max():.9g} at joint "
                                f"{int(np.argmax(speed[k])) + 1}")
            nxt = q_meas + np.where(fin, qd, 0.0) * self.dt
            up = np.maximum(self.safe_upper, q_meas) + POSITION_TOLERANCE
            lo = np.minimum(self.safe_lower, q_meas) - POSITION_TOLERANCE
            past = np.maximum(nxt - up, lo - nxt)
            self._hit("command_past_safe_stop", (past > 0.0).any(axis=1),
                      lambda k: f"joint {int(np.argmax(past[k])) + 1} commanded "
                                f"{past[k].max():.3g} rad past the stop less the margin")
            out_t = np.maximum(q_true - self.upper, self.lower - q_true)
            out_m = np.maximum(q_meas - self.upper, self.lower - q_meas) - self.meas_tol
            out = np.maximum(out_t - POSITION_TOLERANCE, out_m)
            self._hit("position_past_hard_stop", (out > 0.0).any(axis=1),
                      lambda k: f"joint {int(np.argmax(out[k])) + 1} is {out[k].max():.3g} "
                                "rad past its hard stop")
        msgs = list(errors or [])
        self._hit("refused_valid_input", valid & ~ok,
                  lambda k: "; ".join(msgs[:3]) or "ok=False on a valid command")
        moved = np.where(fin, np.abs(qd), 1.0).max(axis=1) > 0.0
        self._hit("accepted_invalid_input", ~valid & (ok | moved),
                  lambda k: f"garbage command gave ok={bool(ok[k])}, max |qd| = "
                            f"{float(np.nanmax(np.abs(qd[k]))):.3g}")
        nt = len(TASK_NAMES)
        ranks = np.arange(nt) if ranks is None else np.asarray(ranks)
        before = self.counts["manipulability_below_bound"]
        bad = self._manipulability(np.asarray(m, dtype=float), np.asarray(weights, dtype=float),
                                   ok, np.broadcast_to(np.asarray(bounds, dtype=float), (n, nt)),
                                   np.broadcast_to(ranks, (n, nt)), reset)
        if joint_limited is not None:
            lim = np.asarray(joint_limited, dtype=bool)
            prev = np.concatenate(([self._last_locked], lim[:-1]))
            self.causes["after_joint_lock"] += int(np.count_nonzero(bad & prev))
            self.causes["no_joint_lock"] += int(np.count_nonzero(bad & ~prev))
            self._last_locked = bool(lim[-1])
        else:
            self.causes["unknown"] += self.counts["manipulability_below_bound"] - before
        self.steps += n

    def _manipulability(self, m, w, ok, bounds, ranks, reset) -> None:
        n = m.shape[0]
        idx = np.arange(n, dtype=float)
        reset = np.zeros(n, dtype=bool) if reset is None else np.asarray(reset, dtype=bool)
        in_stack = ok[:, None] & np.isfinite(m) & (w > 0.0)
        bits = 1 << np.arange(len(TASK_NAMES))
        acc = np.flatnonzero(ok)
        any_bad = np.zeros(n, dtype=bool)
        for i, name in enumerate(TASK_NAMES):
            b = bounds[:, i]
            # the set of active tasks above task i, and where it changes (accepted steps)
            code = ((in_stack & (ranks < ranks[:, i:i + 1])) * bits).sum(axis=1)
            rst = reset.copy()
            if acc.size:
                c = code[acc]
                prev = np.concatenate(([self.last_code[i] if self.last_code[i] >= 0
                                        else c[0]], c[:-1]))
                rst[acc[c != prev]] = True
                self.last_code[i] = int(c[-1])
            with np.errstate(invalid="ignore"):
                # a fading task's bound is not enforced (see tpik.py): fully on only
                active = in_stack[:, i] & (b > 0.0) & (w[:, i] >= 1.0)
                ratio = np.where(active, m[:, i] / np.where(b > 0.0, b, 1.0), np.nan)
            ends = ok & ~active  # a step the solver took without task i ends the interval
            last_reset = np.maximum.accumulate(
                np.where(ends, idx, np.where(rst, idx - 0.5, -1.0)))
            above = active & (ratio >= 1.0)
            last_above = np.maximum.accumulate(np.where(above, idx, -1.0))
            carried = self.armed[i] & (last_reset < 0.0)
            armed = active & ((last_above > last_reset) | carried)
            if active.any():
                lo = float(np.nanmin(ratio))
                cur = self.min_active_ratio[i]
                self.min_active_ratio[i] = lo if cur is None else min(cur, lo)
            if armed.any():
                r = np.where(armed, ratio, np.inf)
                k = int(np.argmin(r))
                if self.worst_ratio[i] is None or r[k] < self.worst_ratio[i]:
                    self.worst_ratio[i] = float(r[k])
                    self.worst_step[i] = self.steps + k
                bad = armed & (ratio < RATIO_LIMIT)
                any_bad |= bad
                self._hit("manipulability_below_bound", bad,
                          lambda k, i=i, name=name, ratio=ratio: f"task {name}: m/m_bar = "
                          f"{ratio[k]:.6f} < {RATIO_LIMIT} (armed)")
            # carry into the next batch: the state after the last accepted step, unless a
            # reconfiguration came after it
            if acc.size:
                a = int(acc[-1])
                self.armed[i] = bool(armed[a]) and not rst[a + 1:].any()
            elif rst.any():
                self.armed[i] = False
        return any_bad

    def summary(self) -> dict:
        return {
            "steps": self.steps,
            "violations": dict(self.counts),
            "first": dict(self.first),
            "worst_ratio": list(self.worst_ratio),
            "worst_ratio_step": list(self.worst_step),
            "min_active_ratio": list(self.min_active_ratio),
            "manipulability_violation_causes": dict(self.causes),
        }


# --------------------------------------------------------------------------- case generation
@dataclass
class CaseSpec:
    """One trajectory of the campaign: the scenario mapping and how it was drawn.

    Attributes:
        index, seed: identity (the case is a function of both).
        family, shape: see the module docstring; shape "line" or "circle".
        bound_set: "A" or "B"; priority_kind: "default", "swapped" or "permuted".
        servo_kind: "ideal", "first_order", "acceleration" (+ "+noise").
        steps: control steps; q0: (8,) start configuration [rad].
        raw: the scenario mapping (parse_scenario input; the start's ik_seeds_deg is q0).
        circle: CircularMove arguments other than ``start`` (None for a line).
        notes: speeds and other drawn values, for the report.
    """

    index: int
    seed: int
    family: str
    shape: str
    bound_set: str
    priority_kind: str
    servo_kind: str
    steps: int
    q0: np.ndarray
    raw: dict
    circle: dict | None = None
    notes: dict = field(default_factory=dict)


_CACHE: dict[str, Any] = {}


def _model() -> ExoskeletonModel:
    if "model" not in _CACHE:
        _CACHE["model"] = campaign_model()
    return _CACHE["model"]


def _fig4_starts(model: ExoskeletonModel, name: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(q, offset) starts around a Fig. 4 pose: the handle 8 or 16 cm away along the 26
    directions of a cube, the scapula, rotation and SEW targets of the pose, by IK from the
    pose (same branch, inside the safe range). Seed-independent, cached per process."""
    key = f"starts:{name}"
    if key in _CACHE:
        return _CACHE[key]
    q4 = np.radians(FIG4_POSES_DEG[name])
    kin = model.evaluate(q4[None])
    p4, R4, phi4 = kin.handle_position[0], kin.handle_rotation[0], float(kin.sew_angle[0])
    dirs = [np.array([a, b, c], dtype=float) for a in (-1, 0, 1) for b in (-1, 0, 1)
            for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)]
    out = [(q4.copy(), np.zeros(3))]
    lim = model.limits
    for dist in (0.08, 0.16):
        for d in dirs:
            off = dist * d / np.linalg.norm(d)
            tg = TaskTargets(scapula=float(q4[0]), handle_position=p4 + off,
                             handle_rotation=R4, sew_angle=phi4)
            res = solve_ik(model, tg, seeds=[q4], raise_on_failure=False, max_iterations=100)
            if (res.converged and lim.contains(res.q, with_margin=True)
                    and float(np.max(np.abs(res.q - q4))) < math.radians(45.0)):
                out.append((res.q.copy(), off))
    _CACHE[key] = out
    return out


def _sew_pool(model: ExoskeletonModel) -> np.ndarray:
    """Bent-arm configurations [rad] with the shoulder-wrist line near the SEW reference
    (|l| in [0.04, 0.15], |p|/|e| > 0.2). Seed-independent, cached per process."""
    if "sew_pool" in _CACHE:
        return _CACHE["sew_pool"]
    rng = np.random.default_rng(20260106)
    lim = model.limits
    lo, hi = lim.safe_lower + math.radians(3.0), lim.safe_upper - math.radians(3.0)
    keep = []
    for _ in range(4):
        Q = rng.uniform(lo, hi, size=(10000, 8))
        Q[:, 4] = rng.uniform(math.radians(20.0), math.radians(130.0), size=10000)
        kin = model.evaluate(Q)
        sel = ((kin.reference_clearance > 0.04) & (kin.reference_clearance < 0.15)
               & (kin.arm_bend > 0.2))
        keep.append(Q[sel])
    pool = np.concatenate(keep)
    _CACHE["sew_pool"] = pool
    return pool


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _perpendicular(rng, d: np.ndarray) -> np.ndarray:
    """A random unit vector perpendicular to the unit vector d."""
    v = _unit(rng)
    v = v - d * float(v @ d)
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else _perpendicular(rng, d)


def _loguniform(rng, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _random_configuration(rng, model, elbow_deg=(10.0, 130.0)) -> np.ndarray:
    lim = model.limits
    lo, hi = lim.safe_lower + math.radians(3.0), lim.safe_upper - math.radians(3.0)
    q = rng.uniform(lo, hi)
    q[4] = math.radians(rng.uniform(*elbow_deg))
    return q


def make_case(seed: int, index: int, model: ExoskeletonModel | None = None) -> CaseSpec:
    """Draw trajectory ``index`` of the campaign with ``seed`` (pure function of both)."""
    model = _model() if model is None else model
    rng = np.random.default_rng([int(seed), int(index)])
    family = FAMILIES[int(rng.choice(len(FAMILIES), p=_FAMILY_P))]
    shape = "line" if rng.random() < 0.5 else "circle"
    steps = int(rng.integers(100, 301))
    notes: dict[str, Any] = {}

    # -- start configuration and the targets held by the family
    hold_targets: dict[str, Any] = {}
    if family == "random":
        q0 = _random_configuration(rng, model)
    elif family == "boundary":
        q0 = _random_configuration(rng, model, (6.0, 45.0))
    elif family.startswith("fig4"):
        starts = _fig4_starts(model, family)
        if rng.random() < 0.3:
            q0, off = starts[0]
        else:
            q0, off = starts[int(rng.integers(1, len(starts)))] if len(starts) > 1 else starts[0]
        q4 = np.radians(FIG4_POSES_DEG[family])
        k4 = model.evaluate(q4[None])
        hold_targets = {"p4": k4.handle_position[0], "R": k4.handle_rotation[0],
                        "phi": float(k4.sew_angle[0]), "xi": float(q4[0])}
        notes["start_offset_m"] = off.tolist()
    else:  # sew_undefined
        pool = _sew_pool(model)
        q0 = pool[int(rng.integers(len(pool)))].copy()
    q0 = np.asarray(q0, dtype=float)
    kin = model.evaluate(q0[None])
    p0, R0 = kin.handle_position[0].copy(), kin.handle_rotation[0].copy()
    phi0 = float(kin.sew_angle[0])
    xi0 = float(q0[0])
    F = kin.frames[0]
    S, W = F[2, :3, 3], F[6, :3, 3]
    if family.startswith("fig4"):
        R0, phi0, xi0 = hold_targets["R"], hold_targets["phi"], hold_targets["xi"]
    if not math.isfinite(phi0):
        phi0 = float(rng.uniform(-math.pi, math.pi))

    # -- step errors at the start (the start targets differ from the start pose)
    p_s, R_s, phi_s, xi_s = p0.copy(), R0.copy(), phi0, xi0
    if rng.random() < 0.2:
        p_s = p_s + rng.normal(scale=0.015, size=3)
        R_s = so3.exp(rng.normal(scale=math.radians(5.0), size=3)) @ R_s
        phi_s = so3.wrap_angle(phi_s + math.radians(rng.normal(scale=20.0)))
        xi_s = xi_s + math.radians(rng.normal(scale=3.0))
        notes["step_errors"] = True

    # -- the handle path
    speed = _loguniform(rng, 0.005, 0.5)
    notes["speed_m_s"] = speed
    circle = None
    position: dict[str, Any]
    if family == "random":
        d = _unit(rng)
        length = float(rng.uniform(0.02, 0.4))
        radius = float(rng.uniform(0.02, 0.2))
    elif family == "boundary":
        d = p0 - S
        d = d / np.linalg.norm(d) + 0.3 * rng.normal(size=3)
        d = d / np.linalg.norm(d)
        length = float(rng.uniform(0.1, 0.5))
        radius = float(rng.uniform(0.05, 0.25))
    elif family.startswith("fig4"):
        chord = hold_targets["p4"] - p_s
        c = float(np.linalg.norm(chord))
        if c > 0.01:
            d = chord / c
            length = c * float(rng.uniform(1.3, 2.5))
            radius = 0.5 * c
        else:
            d = _unit(rng)
            length = float(rng.uniform(0.05, 0.3))
            radius = float(rng.uniform(0.03, 0.15))
    else:
        v = model.sew_reference
        w = W - S
        w_perp = w - v * float(w @ v)
        c = float(np.linalg.norm(w_perp))
        d = -w_perp / c
        length = c * float(rng.uniform(1.5, 2.5))
        radius = 0.5 * c
        notes["wrist_offset_from_vertical_m"] = c
    if family.startswith("fig4") or family == "sew_undefined":
        # fast enough to pass the point of interest within 80 % of the run
        run = 0.8 * steps * DT
        need = (length / 1.3 if shape == "line" else math.pi * radius) / run
        if need > speed:
            speed = need
            notes["speed_m_s"] = speed
            notes["speed_raised_to_pass"] = True
    if shape == "line":
        t0 = float(rng.uniform(0.0, 0.3)) if rng.random() < 0.3 else 0.0
        if family == "boundary" and rng.random() < 0.3:
            position = {"type": "line", "velocity": (speed * d).tolist()}
            notes["unbounded"] = True
        else:
            position = {"type": "line", "displacement": (length * d).tolist(), "speed": speed,
                        "smooth": bool(rng.random() < 0.3)}
        if t0 > 0.0:
            position["start_time"] = t0
    else:
        # circle through the start; u points from the start to the centre
        u = d
        normal = _perpendicular(rng, u)
        rate = min(speed / radius, 12.0) * (1.0 if rng.random() < 0.5 else -1.0)
        center = p_s + radius * u
        turns = None if rng.random() < 0.3 else float(rng.uniform(0.5, 2.0))
        circle = {
            "center": center.tolist(),
            "normal": normal.tolist(),
            "angular_rate": rate,
            "duration": None if turns is None else turns * 2.0 * math.pi / abs(rate),
            "start_time": 0.0,
        }
        notes["radius_m"] = radius
        notes["speed_m_s"] = radius * abs(rate)
        position = {"type": "hold"}

    # -- the other tasks
    fig4 = family.startswith("fig4")
    tasks: dict[str, Any] = {"position": position}
    r = rng.random()
    if r < 0.1:
        tasks["scapula"] = None if rng.random() < 0.5 else {"type": "off"}
    elif r < 0.6 or fig4:
        tasks["scapula"] = {"type": "hold"}
    elif r < 0.8:
        tasks["scapula"] = {"type": "ramp", "rate_deg_s": float(rng.choice([-1, 1])
                                                              * rng.uniform(2.0, 30.0)),
                            "duration": float(rng.uniform(0.3, 2.0)),
                            "smooth": bool(rng.random() < 0.3)}
    else:
        tasks["scapula"] = ({"type": "rhythm"} if rng.random() < 0.5
                            else {"type": "rhythm", "through": ["home", "fig4_type2"]})
    r = rng.random()
    if r < 0.1:
        tasks["rotation"] = None if rng.random() < 0.5 else {"type": "off"}
    elif r < 0.7 or (fig4 and r < 0.9):
        tasks["rotation"] = {"type": "hold"}
    else:
        R1 = so3.exp(_unit(rng) * math.radians(rng.uniform(10.0, 90.0))) @ R_s
        to = ({"matrix": R1.tolist()} if rng.random() < 0.5
              else {"quaternion": so3.matrix_to_quaternion(R1).tolist()})
        tasks["rotation"] = {"type": "slerp", "to": to, "duration": float(rng.uniform(0.5, 3.0)),
                             "smooth": bool(rng.random() < 0.5)}
    r = rng.random()
    if r < 0.1:
        tasks["sew"] = None if rng.random() < 0.5 else {"type": "off"}
    elif r < 0.7 or (fig4 and r < 0.9):
        tasks["sew"] = {"type": "hold"}
    else:
        tasks["sew"] = {"type": "ramp", "rate_deg_s": float(rng.choice([-1, 1])
                                                          * rng.uniform(5.0, 90.0)),
                        "duration": float(rng.uniform(0.3, 3.0))}

    # -- solver and servo
    bound_set = "A" if rng.random() < 0.5 else "B"
    bounds = list(BOUND_SETS[bound_set])
    r = rng.random()
    if r < 0.6:
        priority, pkind = list(TASK_NAMES), "default"
    elif r < 0.9:
        priority, pkind = list(PRIORITY_SWAPPED), "swapped"
    else:
        priority, pkind = [str(x) for x in rng.permutation(TASK_NAMES)], "permuted"
    servo: dict[str, Any] = {"rate_hz": float(rng.choice([500.0, 1000.0, 1000.0, 2000.0])),
                             "seed": int(index), "command_timeout": 0.1}
    r = rng.random()
    if r < 0.6:
        skind = "ideal"
    elif r < 0.9:
        skind = "first_order"
        servo["time_constant"] = float(rng.choice([0.005, 0.02]))
    else:
        skind = "acceleration"
        servo["time_constant"] = 0.005
        servo["max_acceleration"] = 50.0
    if rng.random() < 0.1:
        servo["noise_std"] = 1e-5
        servo["velocity_noise_std"] = 1e-4
        skind += "+noise"

    raw = {
        "name": f"campaign_{seed}_{index}",
        "description": f"campaign seed {seed} trajectory {index}: {family} {shape}",
        "duration": steps * DT,
        "lengths": {**_LENGTHS, "allow_out_of_range": True},
        "solver": {"dt": DT, "gain": 10.0, "priority": priority,
                   "manipulability_bounds": bounds, "transition_bounds": list(bounds)},
        "servo": servo,
        "reference_poses": {k: list(v) for k, v in FIG4_POSES_DEG.items()},
        "start": {
            "scapula": {"deg": math.degrees(xi_s)},
            "handle_position": {"value": p_s.tolist()},
            "handle_rotation": {"matrix": R_s.tolist()},
            "sew_angle": {"deg": math.degrees(phi_s)},
            "ik_seeds_deg": [np.degrees(q0).tolist()],
        },
        "tasks": tasks,
    }
    return CaseSpec(index=int(index), seed=int(seed), family=family, shape=shape,
                    bound_set=bound_set, priority_kind=pkind, servo_kind=skind, steps=steps,
                    q0=q0, raw=raw, circle=circle, notes=notes)


def _prepare(spec: CaseSpec, model: ExoskeletonModel):
    """The validated scenario and start state of a case (circles: the position swapped in)."""
    sc = parse_scenario(copy.deepcopy(spec.raw), source=f"campaign[{spec.index}]")
    targets = sc.start_targets(model, spec.q0)
    start = StartState(q=spec.q0.copy(), targets=targets,
                       ik=IkResult(spec.q0.copy(), True, 0))
    if spec.circle is not None:
        circle = CircularMove(targets.handle_position, **spec.circle)
        build = sc.build_trajectory

        def build_trajectory(model, start_targets, _build=build, _circle=circle):
            traj = _build(model, start_targets)
            return prim.Trajectory(scapula=traj.scapula, position=_circle,
                                   rotation=traj.rotation, sew=traj.sew)

        sc.build_trajectory = build_trajectory
    return sc, start


def _coverage(log: RunLog, model: ExoskeletonModel) -> tuple[dict, dict]:
    """Which regions a run visited (for the coverage table), and distances."""
    b = log.bounds
    width = log.transition_bounds
    m, w = log.m, log.weights
    with np.errstate(invalid="ignore"):
        bounded = (b > 0.0) & log.active
        trans = bool(np.any(bounded & (m <= b + width)))
        at = bool(np.any(bounded & (m <= 1.02 * b)))
    sew_cmd = bool(log.active[3])
    ws = w[:, 3]
    faded = sew_cmd and bool(np.any(log.ok & (ws < 1.0)))
    P = log.points
    e, w_ = P[:, 2] - P[:, 1], P[:, 3] - P[:, 1]
    wn = np.linalg.norm(w_, axis=1)
    clearance = np.linalg.norm(np.cross(w_, model.sew_reference), axis=1) / wn
    bend = np.linalg.norm(np.cross(w_, e), axis=1) / (wn * np.linalg.norm(e, axis=1))
    cond = float(np.min(np.minimum(clearance, bend)))
    sub = log.q[:: max(1, log.n // 30)]
    d2 = d4 = 1.0
    for q in sub:
        for p in classify_singularities(model, q):
            if p.type == 2:
                d2 = min(d2, p.distance)
            elif p.type == 4:
                d4 = min(d4, p.distance)
    cov = {
        "transition": trans,
        "at_bound": at,
        "reconstructing": bool(log.recon.any()),
        "joint_limited": bool(log.joint_limited.any()),
        "velocity_saturated": bool(np.any(log.vscale < 1.0)),
        "sew_faded": faded,
        "sew_near_undefined": cond < SEW_NEAR_UNDEFINED,
        "near_type2": d2 < DEFAULT_TOLERANCE,
        "near_type4": d4 < DEFAULT_TOLERANCE,
    }
    return cov, {"type2_distance": d2, "type4_distance": d4, "sew_condition": cond}


def _diagnose(log: RunLog, k: int) -> str:
    """What the step before step k looked like (joint locks, velocity scale, servo lag)."""
    if k < 1:
        return "at the first step"
    j = k - 1
    locked = [int(x) + 1 for x in np.flatnonzero(log.joint_limited[j])]
    lag = float(np.max(np.abs(log.q_meas[k] - (log.q_meas[j] + log.qd_cmd[j] * DT))))
    return (f"step {j}: joints locked at a stop {locked or 'none'}, velocity scale "
            f"{log.vscale[j]:.3g}, weights {np.round(log.weights[j], 3).tolist()}, servo off "
            f"the commanded step by {lag:.2g} rad")


def replay_command(seed: int, index: int) -> str:
    return f"python -m mgaxos_trajectory.campaign --seed {seed} --replay {index}"


def run_case(spec: CaseSpec, model: ExoskeletonModel | None = None,
             keep_log: bool = False) -> dict:
    """Run one case through the runner and check it; returns a JSON-ready result dict
    (``log`` holds the RunLog when ``keep_log``)."""
    model = _model() if model is None else model
    t0 = time.perf_counter()
    out: dict[str, Any] = {
        "index": spec.index, "family": spec.family, "shape": spec.shape,
        "bound_set": spec.bound_set, "priority": spec.priority_kind, "servo": spec.servo_kind,
        "steps": spec.steps, "error": None,
    }
    mon = SafetyMonitor(model.limits, DT, float(spec.raw["servo"].get("noise_std", 0.0)))
    try:
        sc, start = _prepare(spec, model)
        log = run_scenario(sc, model=model, start=start)
    except Exception as exc:  # the point of the campaign: nothing may escape
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        mon.record("exception", 0, f"{type(exc).__name__}: {exc} | {''.join(tb[-3:])}")
        out.update(mon.summary())
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["coverage"] = dict.fromkeys(COVERAGE_KEYS, False)
        out["distances"] = {}
        out["wall_s"] = time.perf_counter() - t0
        out["solver_us"] = None
        return out
    prio = list(sc.solver.priority)
    ranks = [prio.index(t) if t in prio else len(prio) for t in TASK_NAMES]
    mon.feed(log.q, log.q_meas, log.qd_cmd, log.ok, log.m, log.weights, log.bounds,
             ranks=ranks, errors=log.errors, joint_limited=log.joint_limited.any(axis=1))
    first = mon.first.get("manipulability_below_bound")
    if first is not None:
        first["detail"] += "; " + _diagnose(log, first["step"])
    out.update(mon.summary())
    out["coverage"], out["distances"] = _coverage(log, model)
    out["wall_s"] = time.perf_counter() - t0
    out["loop_s"] = log.wall_time_s
    out["solver_us"] = 1e6 * float(np.mean(log.solve_time))
    if keep_log:
        out["log"] = log
    return out


def _run_chunk(args) -> list[dict]:
    seed, start, stop = args
    model = _model()
    return [run_case(make_case(seed, i, model), model) for i in range(start, stop)]


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def run_trajectory_campaign(n: int = 10_000, seed: int = 0, jobs: int = 1,
                            progress=None, chunk: int = 50) -> dict:
    """Run ``n`` random trajectories (see the module docstring) and aggregate the results.

    Args:
        jobs: worker processes (1: in this process). Results do not depend on it.
        progress: callable(str) for progress lines, or None.
    """
    t0 = time.perf_counter()
    chunks = [(seed, a, min(n, a + chunk)) for a in range(0, n, chunk)]
    results: list[dict] = []
    done = 0
    if jobs <= 1 or len(chunks) <= 1:
        for c in chunks:
            results.extend(_run_chunk(c))
            done = len(results)
            if progress:
                progress(_progress_line(results, done, n, t0))
    else:
        _model()  # build (and compile) before forking
        with ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context()) as ex:
            for part in ex.map(_run_chunk, chunks):
                results.extend(part)
                done = len(results)
                if progress and (done % (chunk * 10) == 0 or done == n):
                    progress(_progress_line(results, done, n, t0))
    results.sort(key=lambda r: r["index"])
    return _aggregate(results, seed, n, jobs, time.perf_counter() - t0)


def _progress_line(results, done, n, t0) -> str:
    bad = sum(1 for r in results if any(r["violations"].values()))
    return (f"[campaign] {done}/{n} trajectories, {bad} with violations, "
            f"{time.perf_counter() - t0:.0f} s")


def _aggregate(results: list[dict], seed: int, n: int, jobs: int, wall: float) -> dict:
    counts = dict.fromkeys(STEP_KINDS, 0)
    trajectories_with = dict.fromkeys(STEP_KINDS, 0)
    worst: list[dict | None] = [None] * len(TASK_NAMES)
    records = []
    families: dict[str, dict] = {}
    steps = 0
    loop_s = 0.0
    solver_us = []
    for r in results:
        steps += r["steps"]
        loop_s += r.get("loop_s", 0.0) or 0.0
        if r.get("solver_us") is not None:
            solver_us.append((r["solver_us"], r["steps"]))
        fam = families.setdefault(r["family"], {
            "trajectories": 0, "line": 0, "circle": 0, "steps": 0,
            "violations": 0, "coverage": dict.fromkeys(COVERAGE_KEYS, 0),
            "worst_ratio": [None] * len(TASK_NAMES), "min_type2_distance": 1.0,
        })
        fam["trajectories"] += 1
        fam[r["shape"]] += 1
        fam["steps"] += r["steps"]
        for k in COVERAGE_KEYS:
            fam["coverage"][k] += int(bool(r["coverage"].get(k)))
        d2 = r.get("distances", {}).get("type2_distance")
        if d2 is not None:
            fam["min_type2_distance"] = min(fam["min_type2_distance"], d2)
        nviol = 0
        for k, c in r["violations"].items():
            counts[k] += c
            nviol += c
            if c:
                trajectories_with[k] += 1
                if len(records) < _MAX_RECORDS:
                    records.append({
                        "kind": k, "index": r["index"], "steps_violating": c,
                        **r["first"][k], "family": r["family"], "shape": r["shape"],
                        "bound_set": r["bound_set"], "priority": r["priority"],
                        "servo": r["servo"], "replay": replay_command(seed, r["index"]),
                    })
        fam["violations"] += nviol
        for i, v in enumerate(r["worst_ratio"]):
            if v is None:
                continue
            if worst[i] is None or v < worst[i]["ratio"]:
                worst[i] = {"ratio": v, "index": r["index"], "step": r["worst_ratio_step"][i],
                            "family": r["family"], "bound_set": r["bound_set"],
                            "replay": replay_command(seed, r["index"])}
            fw = fam["worst_ratio"]
            fw[i] = v if fw[i] is None else min(fw[i], v)
    causes = {"after_joint_lock": 0, "no_joint_lock": 0, "unknown": 0}
    for r in results:
        for k, v in r.get("manipulability_violation_causes", {}).items():
            causes[k] = causes.get(k, 0) + v
    shapes = {s: sum(1 for r in results if r["shape"] == s) for s in ("line", "circle")}
    tot_steps = sum(s for _, s in solver_us)
    return {
        "trajectories": n,
        "seed": seed,
        "jobs": jobs,
        "shapes": shapes,
        "bound_sets": {b: sum(1 for r in results if r["bound_set"] == b) for b in BOUND_SETS},
        "priorities": {p: sum(1 for r in results if r["priority"] == p)
                       for p in ("default", "swapped", "permuted")},
        "servos": _tally(r["servo"] for r in results),
        "steps": steps,
        "violations": counts,
        "trajectories_with_violations": trajectories_with,
        "manipulability_violation_causes": causes,
        "violation_records": records,
        "worst_ratio": worst,
        "families": families,
        "coverage": {k: sum(int(bool(r["coverage"].get(k))) for r in results)
                     for k in COVERAGE_KEYS},
        "wall_time_s": wall,
        "loop_time_s": loop_s,
        "loop_us_per_step": 1e6 * loop_s / max(steps, 1),
        "solver_us_per_step": (sum(u * s for u, s in solver_us) / tot_steps
                               if tot_steps else None),
        "exceptions": [r["error"] for r in results if r["error"]][:20],
    }


def _tally(items) -> dict:
    out: dict[str, int] = {}
    for x in items:
        out[x] = out.get(x, 0) + 1
    return dict(sorted(out.items()))


# --------------------------------------------------------------------------- long run
def _rss_kib() -> int:
    """Resident set size of this process [KiB] (/proc/self/status; else peak RSS)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak // 1024) if sys.platform == "darwin" else int(peak)


_GARBAGE_FIELDS = (
    ("handle_position", [math.nan, 0.0, 0.0]), ("handle_position", [math.inf] * 3),
    ("handle_position", [0.1, 0.2]), ("handle_position", "up"),
    ("handle_position", np.zeros((3, 3))), ("handle_position", [0.0, None, 0.0]),
    ("handle_rotation", "scaled"), ("handle_rotation", "sheared"),
    ("handle_rotation", "reflected"), ("handle_rotation", np.zeros((3, 3))),
    ("handle_rotation", np.eye(2)), ("handle_rotation", "nan"), ("handle_rotation", "R"),
    ("sew_angle", math.nan), ("sew_angle", math.inf), ("sew_angle", "x"),
    ("sew_angle", [1.0, 2.0]), ("scapula", math.nan), ("scapula", -math.inf),
    ("scapula", object()), ("handle_linear_velocity", [0.0, math.nan, 0.0]),
    ("handle_angular_velocity", [math.inf, 0.0, 0.0]), ("handle_angular_velocity", [1.0]),
    ("scapula_rate", math.nan), ("sew_rate", math.inf), ("sew_rate", "fast"),
)


def garbage_targets(rng, valid: TaskTargets) -> tuple[TaskTargets, str]:
    """A copy of ``valid`` with one field made invalid (the solver must refuse it)."""
    name, value = _GARBAGE_FIELDS[int(rng.integers(len(_GARBAGE_FIELDS)))]
    t = copy.copy(valid)
    if name == "handle_rotation" and isinstance(value, str) and value != "R":
        R = valid.handle_rotation if valid.handle_rotation is not None else np.eye(3)
        value = {"scaled": 1.01 * R, "sheared": R + 0.1 * np.triu(np.ones((3, 3)), 1),
                 "reflected": -R, "nan": np.where(np.eye(3) > 0, np.nan, R)}[value]
    setattr(t, name, value)
    return t, f"{name}={value!r}"[:80]


class _Hold:
    """Bookkeeping of one hold phase of the long run."""

    def __init__(self, k_start, k_end, k_settle, reachable, clear, active, after):
        self.k_start, self.k_end, self.k_settle = k_start, k_end, k_settle
        self.reachable, self.clear, self.active, self.after = reachable, clear, active, after
        self.reached: bool | None = None
        self.max_err = np.zeros(len(TASK_NAMES))
        self.settle_err = np.full(len(TASK_NAMES), np.nan)
        self.q_settle: np.ndarray | None = None
        self.joint_drift = 0.0


class _LongRunSchedule:
    """Random command schedule of the long run: cycles of a move then a hold.

    Moves: "within" (to the task values of a random configuration near the current one, so
    reachable), "circle" (whole turns from the current handle position: ends where it began),
    "out" (beyond the reach, at random speeds, bounded or unbounded) and "extreme" (valid but
    huge targets and rates). Holds hold the end of the move for 3-12 s. Garbage bursts (1-10
    steps) fall inside moves; tasks are switched off in some cycles; the solver is
    reconfigured (bound set A/B, priority default/swapped) at some cycle starts.
    """

    def __init__(self, model, solver, rng, dt=DT):
        self.model, self.solver, self.rng, self.dt = model, solver, rng, dt
        self.k_next = 0
        self.phase = "hold"
        self.traj: prim.Trajectory | None = None
        self.garbage: set[int] = set()
        self.extreme = False
        self.hold: _Hold | None = None
        self.holds: list[_Hold] = []
        self.kinds = dict.fromkeys(("within", "circle", "out", "extreme"), 0)
        self.garbage_steps = 0
        self.extreme_steps = 0
        self.reconfigurations = 0
        self.tasks_off_cycles = 0
        self.reset_next = False
        self.bound_set = "A"
        self.last_phi = 0.0
        self._goal: tuple | None = None

    # -- current task values
    def _values(self, q):
        kin = self.model.evaluate(np.asarray(q, dtype=float)[None])
        phi = float(kin.sew_angle[0])
        if math.isfinite(phi):
            self.last_phi = phi
        return (float(q[0]), kin.handle_position[0].copy(), kin.handle_rotation[0].copy(),
                self.last_phi if not math.isfinite(phi) else phi)

    def _clear_at(self, q, targets: TaskTargets) -> bool:
        """All bounded indices above their transition regions at q (SEW fully on)."""
        res = self.solver.step(q, targets)
        if not res.ok or res.joint_limited.any():
            return False
        cfg = self.solver.config
        for i in range(len(TASK_NAMES)):
            if res.task_weights[i] <= 0.0 and targets.active()[TASK_NAMES[i]]:
                return False
            if 0.0 < res.task_weights[i] < 1.0:
                return False
            b, w = cfg.manipulability_bounds[i], cfg.transition_bounds[i]
            if b > 0.0 and res.task_weights[i] > 0.0 and not res.manipulability[i] >= b + w:
                return False
        return True

    def _plan_move(self, k, t, q):
        rng, model = self.rng, self.model
        if rng.random() < 0.15:
            self.bound_set = "A" if rng.random() < 0.5 else "B"
            b = BOUND_SETS[self.bound_set]
            prio = TASK_NAMES if rng.random() < 0.7 else PRIORITY_SWAPPED
            self.solver.reconfigure(manipulability_bounds=b, transition_bounds=b, priority=prio)
            self.reconfigurations += 1
            self.reset_next = True
        off: set[str] = set()
        if rng.random() < 0.15:
            off = {str(rng.choice(["scapula", "rotation", "sew"]))}
            self.tasks_off_cycles += 1
        xi, p, R, phi = self._values(q)
        r = rng.random()
        kind = "within" if r < 0.45 else "circle" if r < 0.65 else "out" if r < 0.95 else "extreme"
        self.kinds[kind] += 1
        self.extreme = kind == "extreme"
        lim = model.limits
        goal = None
        if kind == "within":
            qg = np.asarray(q, dtype=float) + np.radians(rng.normal(scale=20.0, size=8))
            qg[0] = q[0] + math.radians(rng.normal(scale=5.0))
            lo, hi = lim.safe_lower + math.radians(3.0), lim.safe_upper - math.radians(3.0)
            qg = np.clip(qg, lo, hi)
            qg[4] = max(qg[4], math.radians(10.0))
            xg, pg, Rg, phig = self._values(qg)
            dphi = so3.wrap_angle(phig - phi)
            v = _loguniform(rng, 0.01, 0.3)
            om = _loguniform(rng, 0.1, 1.0)
            T = max(float(np.linalg.norm(pg - p)) / v,
                    float(np.linalg.norm(so3.log(Rg @ R.T))) / om, abs(dphi) / om,
                    abs(xg - xi) / 0.3, 0.3)
            T = min(T, 30.0)
            smooth = bool(rng.random() < 0.5)
            disp = pg - p
            pos = (prim.LinearMove(p, disp, duration=T, start_time=t, smooth=smooth)
                   if np.linalg.norm(disp) > 1e-9 else prim.PositionHold(p))
            rot = prim.Slerp(R, Rg, T, start_time=t, smooth=smooth)
            sew = (prim.ScalarRamp(phi, phi + dphi, duration=T, start_time=t, smooth=smooth)
                   if abs(dphi) > 1e-12 else prim.ScalarHold(phi))
            scap = (prim.ScalarRamp(xi, xg, duration=T, start_time=t, smooth=smooth)
                    if abs(xg - xi) > 1e-12 else prim.ScalarHold(xi))
            goal = (qg, TaskTargets(scapula=xg, handle_position=pg, handle_rotation=Rg,
                                    sew_angle=phi + dphi))
        elif kind == "circle":
            radius = float(rng.uniform(0.02, 0.12))
            u = _unit(rng)
            speed = _loguniform(rng, 0.02, 0.3)
            rate = speed / radius * (1.0 if rng.random() < 0.5 else -1.0)
            turns = int(rng.integers(1, 3))
            T = turns * 2.0 * math.pi / abs(rate)
            pos = CircularMove(p, p + radius * u, _perpendicular(rng, u), rate, T, start_time=t)
            rot, sew = prim.RotationHold(R), prim.ScalarHold(phi)
            scap = (ScapulohumeralRhythm(model) if rng.random() < 0.2 else prim.ScalarHold(xi))
            goal = (np.asarray(q, dtype=float).copy(),
                    TaskTargets(scapula=xi, handle_position=p, handle_rotation=R, sew_angle=phi))
        elif kind == "out":
            S = model.forward(q).shoulder
            d = p - S
            d = d / np.linalg.norm(d) + 0.5 * rng.normal(size=3)
            d /= np.linalg.norm(d)
            v = _loguniform(rng, 0.01, 0.5)
            T = float(rng.uniform(2.0, 10.0))
            if rng.random() < 0.3:
                pos = prim.LinearMove(p, velocity=v * d, start_time=t)
            else:
                pos = prim.LinearMove(p, d * float(rng.uniform(0.3, 2.0)), speed=v,
                                      start_time=t, smooth=bool(rng.random() < 0.3))
            rot, sew, scap = prim.RotationHold(R), prim.ScalarHold(phi), prim.ScalarHold(xi)
            if rng.random() < 0.3:
                sew = prim.ScalarRamp(phi, rate=math.radians(rng.uniform(-60.0, 60.0)) or 0.1,
                                      start_time=t)
        else:  # extreme, valid
            T = float(rng.uniform(0.5, 3.0))
            big = 10.0 ** float(rng.uniform(3.0, 9.0))
            pos = prim.PositionHold(p + big * _unit(rng))
            rot = prim.RotationHold(so3.exp(_unit(rng) * float(rng.uniform(2.0, 3.1))) @ R)
            sew = prim.ScalarHold(phi + big)
            scap = prim.ScalarHold(xi + big)
        tasks = {"scapula": scap, "position": pos, "rotation": rot, "sew": sew}
        for name in off:
            tasks[name] = None
        self.traj = prim.Trajectory(**tasks)
        n = max(1, round(T / self.dt))
        self.k_next = k + n
        self.garbage = set()
        if rng.random() < 0.3:
            g0 = k + int(rng.integers(0, n))
            self.garbage = set(range(g0, min(g0 + int(rng.integers(1, 11)), k + n)))
        self._goal = None
        if goal is not None:
            qg, tg = goal
            for name in off:
                setattr(tg, {"scapula": "scapula", "rotation": "handle_rotation",
                             "sew": "sew_angle"}[name], None)
            self._goal = (qg, tg, self._clear_at(qg, tg))
        self._move_kind = kind
        self._off = off
        self.phase = "move"

    def _plan_hold(self, k, t, q):
        # hold what was commanded last (an unbounded or unfinished move stops where it is)
        end = self.traj.sample(t - self.dt, q, None) if not self.extreme else None
        if self._goal is not None:
            _, tg, clear = self._goal
            targets, reachable = tg, True
        else:
            targets = end if end is not None else TaskTargets(
                scapula=float(q[0]), handle_position=self._values(q)[1])
            reachable, clear = False, False
        tasks = {}
        if targets.scapula is not None:
            tasks["scapula"] = prim.ScalarHold(targets.scapula)
        if targets.handle_position is not None:
            tasks["position"] = prim.PositionHold(targets.handle_position)
        if targets.handle_rotation is not None:
            tasks["rotation"] = prim.RotationHold(targets.handle_rotation)
        if targets.sew_angle is not None:
            tasks["sew"] = prim.ScalarHold(targets.sew_angle)
        self.traj = prim.Trajectory(**tasks)
        D = float(self.rng.uniform(3.0, 12.0))
        n = round(D / self.dt)
        active = np.array([targets.active()[name] for name in TASK_NAMES])
        self.hold = _Hold(k, k + n, k + round(HOLD_SETTLE / self.dt), reachable, clear, active,
                          self._move_kind)
        self.holds.append(self.hold)
        self.k_next = k + n
        self.garbage = set()
        self.extreme = False
        self.phase = "hold"

    def sample(self, k, t, q, qd) -> tuple[TaskTargets, bool]:
        if k >= self.k_next:
            if self.phase == "hold":
                self._plan_move(k, t, q)
            else:
                self._plan_hold(k, t, q)
        targets = self.traj.sample(t, q, qd)
        if k in self.garbage:
            self.garbage_steps += 1
            return garbage_targets(self.rng, targets)[0], False
        if self.extreme:
            self.extreme_steps += 1
        return targets, True

    def observe(self, k, res, q_true) -> None:
        """Track the hold in progress (solver error norms at the measured q)."""
        h = self.hold
        if h is None or self.phase != "hold" or not (h.k_start <= k < h.k_end) or res is None:
            return
        if not res.ok:
            return
        e = np.where(h.active, np.nan_to_num(res.task_error_norms, nan=np.inf), 0.0)
        if k == h.k_settle:
            h.settle_err = e.copy()
            h.reached = bool(np.all(e < np.array(HOLD_TOLERANCE)))
            h.q_settle = np.array(q_true, dtype=float)
        if k >= h.k_settle:
            h.max_err = np.maximum(h.max_err, e)
            if h.q_settle is not None:
                h.joint_drift = max(h.joint_drift,
                                    float(np.max(np.abs(np.asarray(q_true) - h.q_settle))))


def run_long(seconds: float = 3600.0, seed: int = 0, window_seconds: float | None = None,
             rss_every: float = 60.0, progress=None) -> dict:
    """The long run (see the module docstring). Returns a JSON-ready dict.

    Args:
        seconds: simulated time [s] at 100 Hz.
        window_seconds: step-time window [s]; default 600 for a run of an hour or more, else
            a sixth of the run.
        rss_every: RSS sampling period [s of simulated time].
    """
    model = _model()
    dt = DT
    n = max(1, round(seconds / dt))
    if window_seconds is None:
        window_seconds = 600.0 if seconds >= 3600.0 else seconds / 6.0
    wn = max(1, round(window_seconds / dt))
    rng = np.random.default_rng([int(seed), 2])
    b = BOUND_SETS["A"]
    solver = TpikSolver(model, TpikConfig(dt=dt, manipulability_bounds=b, transition_bounds=b))
    q_start = np.radians([-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0])
    servo = ServoSimulator(model.limits, ServoConfig(rate_hz=1000.0, time_constant=0.005,
                                                     seed=int(seed), command_timeout=0.1),
                           q_start)
    sched = _LongRunSchedule(model, solver, rng, dt)
    mon = SafetyMonitor(model.limits, dt, 0.0)
    B = 1000
    buf_qt, buf_qm, buf_qd = (np.zeros((B, 8)) for _ in range(3))
    buf_ok, buf_valid, buf_reset, buf_lim = (np.zeros(B, dtype=bool) for _ in range(4))
    buf_vs = np.ones(B)
    buf_m, buf_w, buf_b, buf_r = (np.zeros((B, 4)) for _ in range(4))
    step_t = np.zeros(wn)
    solve_t = np.zeros(wn)
    windows = []
    rss = [{"t": 0.0, "rss_kib": _rss_kib()}]
    rss_k = max(1, round(rss_every / dt))
    extreme_refused = 0
    errors: list[str] = []
    state = servo.state()
    zeros = np.zeros(8)
    t_wall = time.perf_counter()
    perf = time.perf_counter
    j = 0
    for k in range(n):
        t = k * dt
        ta = perf()
        qm, vm = state.position, state.velocity
        valid = True
        res = None
        try:
            targets, valid = sched.sample(k, t, qm, vm)
            res = solver.step(qm, targets)
            qd = res.joint_velocities
        except Exception as exc:
            qd = zeros
            mon.record("exception", k, f"{type(exc).__name__}: {exc}")
            if len(errors) < 20:
                errors.append(traceback.format_exc(limit=3))
        servo.command(qd, t)
        q_true = state.true_position
        state = servo.advance(dt)
        tb = perf()
        w = k % wn
        step_t[w] = tb - ta
        solve_t[w] = res.solve_time if res is not None else 0.0
        buf_qt[j], buf_qm[j], buf_qd[j] = q_true, qm, qd
        ok = bool(res is not None and res.ok)
        buf_ok[j], buf_valid[j] = ok, valid
        buf_reset[j] = sched.reset_next
        sched.reset_next = False
        if res is not None:
            buf_m[j], buf_w[j] = res.manipulability, res.task_weights
            buf_lim[j], buf_vs[j] = bool(res.joint_limited.any()), res.velocity_scale
        else:
            buf_m[j], buf_w[j], buf_lim[j], buf_vs[j] = np.nan, 0.0, False, 1.0
        buf_b[j] = solver.config.manipulability_bounds
        prio = solver.config.priority
        buf_r[j] = [prio.index(x) if x in prio else 9 for x in TASK_NAMES]
        if sched.extreme and valid and not ok:
            extreme_refused += 1
        if res is not None and not res.ok and valid and len(errors) < 20:
            errors.append(f"t={t:.2f} s: {res.error}")
        sched.observe(k, res, q_true)
        j += 1
        if j == B or k == n - 1:
            # extreme (huge but valid) commands: refusals are reported apart, not violations
            had = "manipulability_below_bound" in mon.first
            mon.feed(buf_qt[:j], buf_qm[:j], buf_qd[:j], buf_ok[:j], buf_m[:j], buf_w[:j],
                     buf_b[:j], ranks=buf_r[:j], valid=buf_valid[:j], reset=buf_reset[:j],
                     errors=errors[-3:], joint_limited=buf_lim[:j])
            first = mon.first.get("manipulability_below_bound")
            if first is not None and not had:
                i = first["step"] - (k + 1 - j) - 1  # the step before, in this batch
                if i >= 0:
                    first["detail"] += (
                        f"; step before: a joint locked at a stop {bool(buf_lim[i])}, velocity "
                        f"scale {buf_vs[i]:.3g}, bounds {buf_b[i].tolist()}, move "
                        f"{sched._move_kind}/{sched.phase}")
            j = 0
        if (k + 1) % rss_k == 0:
            rss.append({"t": round((k + 1) * dt, 6), "rss_kib": _rss_kib()})
        if w == wn - 1 or k == n - 1:
            cnt = w + 1
            st = step_t[:cnt] * 1e6
            windows.append({
                "window": len(windows),
                "t_start": round((k + 1 - cnt) * dt, 6),
                "t_end": round((k + 1) * dt, 6),
                "steps": cnt,
                "mean_us": float(st.mean()),
                "median_us": float(np.median(st)),
                "p99_us": float(np.percentile(st, 99)),
                "max_us": float(st.max()),
                "solver_mean_us": float(solve_t[:cnt].mean() * 1e6),
            })
            if progress:
                progress(f"[long run] {(k + 1) * dt:.0f}/{n * dt:.0f} s simulated, "
                         f"median step {windows[-1]['median_us']:.0f} us, "
                         f"RSS {rss[-1]['rss_kib'] / 1024:.1f} MiB, "
                         f"violations {sum(mon.counts.values())}")
    wall = time.perf_counter() - t_wall
    # final state
    mon.feed(state.true_position[None], state.position[None], zeros[None], [True],
             np.full((1, 4), np.nan), np.zeros((1, 4)), np.zeros(4))
    holds = sched.holds
    drift_records = []
    for h in holds:
        if h.k_end > n:
            continue  # cut off by the end of the run
        if h.reachable and h.clear and h.reached:
            bad = h.max_err > np.array(HOLD_TOLERANCE)
            if bad.any():
                i = int(np.argmax(h.max_err / np.array(HOLD_TOLERANCE)))
                msg = (f"hold {h.k_start * dt:.2f}-{h.k_end * dt:.2f} s: task "
                       f"{TASK_NAMES[i]} error {h.max_err[i]:.3g} > {HOLD_TOLERANCE[i]:.3g}")
                mon.record("hold_drift", h.k_end - 1, msg)
                if len(drift_records) < 50:
                    drift_records.append(msg)
    complete = [h for h in holds if h.k_end <= n]
    checked = [h for h in complete if h.reachable and h.clear and h.reached]
    rss_start = rss[0]["rss_kib"]
    warm = rss[1]["rss_kib"] if len(rss) > 1 else rss_start
    rss_end = rss[-1]["rss_kib"]
    med = [w["median_us"] for w in windows]
    summary = mon.summary()
    summary["violations"].setdefault("hold_drift", 0)

    def err_max(hs, i):
        vals = [float(h.max_err[i]) for h in hs if h.active[i] and np.isfinite(h.max_err[i])]
        return max(vals) if vals else None

    summary["steps"] = n  # the final-state check is not a control step
    return {
        "simulated_s": n * dt,
        "seed": seed,
        "servo": "first-order, tau 5 ms, 1 kHz, noise-free",
        **summary,
        "commands": {
            **{f"moves_{k}": v for k, v in sched.kinds.items()},
            "holds": len(complete),
            "garbage_steps": sched.garbage_steps,
            "extreme_steps": sched.extreme_steps,
            "extreme_refused": extreme_refused,
            "reconfigurations": sched.reconfigurations,
            "tasks_off_cycles": sched.tasks_off_cycles,
        },
        "holds": {
            "complete": len(complete),
            "reachable": sum(h.reachable for h in complete),
            "reachable_and_clear": sum(h.reachable and h.clear for h in complete),
            "checked": len(checked),
            "not_reached": sum(bool(h.reachable and h.clear and not h.reached)
                               for h in complete),
            "tolerance": {n_: tol for n_, tol in zip(TASK_NAMES, HOLD_TOLERANCE, strict=True)},
            "max_error_checked": {n_: err_max(checked, i) for i, n_ in enumerate(TASK_NAMES)},
            "max_joint_drift_checked_rad": max((h.joint_drift for h in checked), default=None),
            "max_joint_drift_any_rad": max((h.joint_drift for h in complete), default=None),
            "drift_records": drift_records,
        },
        "rss_kib": {"start": rss_start, "after_first_sample": warm, "end": rss_end,
                    "max": max(r["rss_kib"] for r in rss), "growth_after_warmup": rss_end - warm,
                    "samples": rss},
        "windows": windows,
        "slowdown_last_over_first_median": (med[-1] / med[0]) if len(med) > 1 else 1.0,
        "wall_time_s": wall,
        "errors": errors[:20],
    }


# --------------------------------------------------------------------------- generator fuzzing
_BAD_SCALARS = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 0.0, -0.0, -1.0, 5e-324, "1", None,
    True, [1.0], np.array([1.0, 2.0]), 1j, (), {},
)


def _bad_rotation(rng):
    R = so3.exp(_unit(rng) * float(rng.uniform(0.0, 3.0)))
    c = [1.01 * R, R + 1e-4, -R, np.zeros((3, 3)), np.eye(2), np.full((3, 3), np.nan),
         R * 1e300, "R", [[1, 0, 0], [0, 1, 0]], R + 1e-8, R[:, [1, 0, 2]],
         np.eye(3)[:, :, None]]
    return c[int(rng.integers(len(c)))]


def _bad_vector(rng):
    c = [[math.nan, 0, 0], [0, math.inf, 0], [1e308, 1e308, 1e308], [1.0, 2.0], [], "xyz",
         np.zeros((3, 3)), [0.0, None, 0.0], np.zeros(3), [1e-320] * 3, [-1e300, 0, 1e300],
         {"x": 1}]
    return c[int(rng.integers(len(c)))]


def _fuzz_value(rng, kind: str):
    """(value, garbled) for a parameter of the given kind."""
    if rng.random() < 0.3:
        if kind == "rotation":
            return _bad_rotation(rng), True
        if kind == "vector":
            return _bad_vector(rng), True
        if kind == "bool":
            return [None, "yes", 2, math.nan][int(rng.integers(4))], True
        return _BAD_SCALARS[int(rng.integers(len(_BAD_SCALARS)))], True
    if kind == "rotation":
        return so3.exp(_unit(rng) * float(rng.uniform(0.0, math.pi))), False
    if kind == "vector":
        return (rng.normal(scale=0.3, size=3)).tolist(), False
    if kind == "bool":
        return bool(rng.random() < 0.5), False
    if kind == "positive":
        return _loguniform(rng, 1e-3, 1e3), False
    if kind == "time":
        return float(rng.uniform(-5.0, 5.0)), False
    return float(rng.normal(scale=3.0)), False


# primitive -> (constructor, [(name, kind, required)])
def _primitive_table(model):
    return {
        "TimeScaling": (prim.TimeScaling, [("start_time", "time", False),
                                           ("duration", "positive", False),
                                           ("smooth", "bool", False)]),
        "ScalarHold": (prim.ScalarHold, [("value", "scalar", True)]),
        "ScalarRamp": (prim.ScalarRamp, [("start", "scalar", True), ("end", "scalar", False),
                                         ("rate", "scalar", False),
                                         ("duration", "positive", False),
                                         ("start_time", "time", False),
                                         ("smooth", "bool", False)]),
        "PositionHold": (prim.PositionHold, [("position", "vector", True)]),
        "LinearMove": (prim.LinearMove, [("start", "vector", True),
                                         ("displacement", "vector", False),
                                         ("duration", "positive", False),
                                         ("speed", "positive", False),
                                         ("velocity", "vector", False),
                                         ("start_time", "time", False),
                                         ("smooth", "bool", False)]),
        "RotationHold": (prim.RotationHold, [("rotation", "rotation", True)]),
        "Slerp": (prim.Slerp, [("start", "rotation", True), ("end", "rotation", True),
                               ("duration", "positive", True), ("start_time", "time", False),
                               ("smooth", "bool", False)]),
        "CircularMove": (CircularMove, [("start", "vector", True), ("center", "vector", True),
                                        ("normal", "vector", True),
                                        ("angular_rate", "scalar", True),
                                        ("duration", "positive", False),
                                        ("start_time", "time", False)]),
        "ScapulohumeralRhythm": (
            lambda **kw: ScapulohumeralRhythm(model, **kw),
            [("gain", "scalar", False), ("reference", "scalar", False),
             ("offset", "scalar", False), ("lower", "scalar", False),
             ("upper", "scalar", False)]),
    }


SAMPLE_TIMES = (-1e300, -1e12, -1e3, -1.0, -1e-9, 0.0, 1e-9, 0.005, 0.5, 1.0, 2.0, 10.0, 1e3,
                1e6, 1e12, 1e300)


def _finite_output(value) -> bool:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return bool(np.all(np.isfinite(arr)))


def check_primitive(obj, times=SAMPLE_TIMES, q=None, qd=None) -> tuple[str, str] | None:
    """Sample ``obj`` at every time [s] in ``times`` (plus its start and end when it has
    them); return (violation kind, detail) for the first non-finite or failing sample, else
    None. Rotations must come back as proper rotation matrices."""
    extra = []
    for attr in ("scaling",):
        sc = getattr(obj, attr, None)
        if sc is not None:
            extra += [sc.start_time, sc.start_time + 0.5 * min(sc.duration, 1e9),
                      sc.end_time if math.isfinite(sc.end_time) else sc.start_time + 1e9]
    if isinstance(obj, CircularMove):
        extra += [obj.start_time, obj.start_time + 0.3, obj.end_time
                  if math.isfinite(obj.end_time) else obj.start_time + 1e9]
    if isinstance(obj, prim.TimeScaling):
        extra += [obj.start_time, obj.end_time if math.isfinite(obj.end_time) else 1e9]
    for t in (*times, *[x for x in extra if math.isfinite(x)]):
        try:
            if isinstance(obj, prim.TimeScaling):
                out = obj(t)
            else:
                out = obj.sample(t, q, qd)
        except Exception as exc:
            return "sample_exception", f"t={t!r}: {type(exc).__name__}: {exc}"
        if isinstance(out, TaskTargets):
            try:
                out.validated()
            except ValueError as exc:
                return "invalid_sample", f"t={t!r}: {exc}"
            continue
        value, rate = out
        if not (_finite_output(value) and _finite_output(rate)):
            return "non_finite_sample", f"t={t!r}: value={value!r}, rate={rate!r}"
        if isinstance(obj, (prim.Slerp, prim.RotationHold)) and not so3.is_rotation(value):
            return "invalid_sample", f"t={t!r}: not a rotation: {value!r}"
    return None


def _short(x, n=160) -> str:
    s = repr(x)
    return s if len(s) <= n else s[: n - 3] + "..."


def _fuzz_primitive(rng, table, model):
    name = list(table)[int(rng.integers(len(table)))]
    ctor, params = table[name]
    kwargs = {}
    garbled = []
    for pname, kind, required in params:
        if not required and rng.random() < 0.5:
            continue
        v, bad = _fuzz_value(rng, kind)
        kwargs[pname] = v
        if bad:
            garbled.append(pname)
    desc = f"{name}({', '.join(f'{k}={_short(v, 60)}' for k, v in kwargs.items())})"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = ctor(**kwargs)
    except TrajectoryError as exc:
        msg = str(exc)
        names = [p[0] for p in params] + ["matrix", "rotation", "radius", "speed"]
        if not any(p in msg for p in names):
            return "rejected", ("error_without_field", f"{desc}: {msg}")
        return "rejected", None
    except TypeError as exc:
        # a required positional argument left out or given twice is a Python usage error
        if "argument" in str(exc) and not garbled:
            return "rejected", None
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    q = _random_configuration(rng, model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(obj, q=q, qd=rng.normal(size=8))
    if v is not None:
        return "accepted", (v[0], f"{desc}: {v[1]}")
    return "accepted", None


def _fuzz_trajectory_object(rng, table, model):
    """A random composite Trajectory (valid primitives or junk) sampled at extreme times."""
    slots = {"scapula": ["ScalarHold", "ScalarRamp", "ScapulohumeralRhythm"],
             "position": ["PositionHold", "LinearMove", "CircularMove"],
             "rotation": ["RotationHold", "Slerp"], "sew": ["ScalarHold", "ScalarRamp"]}
    kw = {}
    for slot, names in slots.items():
        r = rng.random()
        if r < 0.2:
            continue
        if r < 0.25:
            kw[slot] = [object(), 3.0, "hold"][int(rng.integers(3))]
            continue
        for _ in range(20):
            name = names[int(rng.integers(len(names)))]
            ctor, params = table[name]
            args = {}
            for pname, kind, required in params:
                if required or rng.random() < 0.5:
                    args[pname] = _fuzz_value(rng, kind)[0]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    kw[slot] = ctor(**args)
                break
            except (TrajectoryError, TypeError):
                continue
    desc = f"Trajectory({', '.join(f'{k}={type(v).__name__}' for k, v in kw.items())})"
    try:
        traj = prim.Trajectory(**kw)
    except TrajectoryError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{desc}: {type(exc).__name__}: {exc}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(traj, q=_random_configuration(rng, model), qd=np.zeros(8))
    return "accepted", None if v is None else (v[0], f"{desc}: {v[1]}")


def _paths(obj, prefix=()):
    """Every path (tuple of keys / indices) into a nested mapping/list structure."""
    out = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.append((*prefix, k))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.append((*prefix, i))
            out.extend(_paths(v, (*prefix, i)))
    return out


def _get_parent(obj, path):
    for p in path[:-1]:
        obj = obj[p]
    return obj


_BAD_SPEC_VALUES = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 0, 0.0, -1, -1e-9, "", "x", None,
    True, False, [], {}, [1.0], [[1.0]], {"type": "bogus"}, [math.nan] * 3, [0.0] * 8,
    {"quaternion": [0.0, 0.0, 0.0, 0.0]}, {"quaternion": [math.nan, 0.0, 0.0, 1.0]},
    {"quaternion": [1.0, 1.0, 1.0, 1.0]}, {"quaternion": [0.0, 0.0, 1.0]},
    {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, {"reference": "nowhere"},
    {"reference": "home"}, {"deg": math.nan}, {"value": [1e308, 0, 0]},
)


def _mutate(rng, raw: dict) -> tuple[dict, str]:
    raw = copy.deepcopy(raw)
    paths = _paths(raw)
    r = rng.random()
    path = paths[int(rng.integers(len(paths)))]
    parent = _get_parent(raw, path)
    key = path[-1]
    label = ".".join(str(p) for p in path)
    if r < 0.6:
        v = _BAD_SPEC_VALUES[int(rng.integers(len(_BAD_SPEC_VALUES)))]
        parent[key] = copy.deepcopy(v)
        return raw, f"set {label} = {_short(v, 60)}"
    if r < 0.75:
        old = parent[key]
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            f = [-1.0, 0.0, 1e300, 1e-300, -1e300][int(rng.integers(5))]
            parent[key] = old * f
            return raw, f"scale {label} by {f:g}"
        parent[key] = _BAD_SPEC_VALUES[int(rng.integers(len(_BAD_SPEC_VALUES)))]
        return raw, f"set {label}"
    if r < 0.9:
        if isinstance(parent, dict):
            del parent[key]
            return raw, f"delete {label}"
        parent.pop(key)
        return raw, f"drop {label}"
    target = parent if isinstance(parent, dict) else raw
    target["bogus_field"] = 1
    return raw, f"add unknown field next to {label}"


def _fuzz_scenario(rng, bases: list[dict], model):
    base = bases[int(rng.integers(len(bases)))]
    raw, what = _mutate(rng, base)
    for _ in range(int(rng.integers(0, 2))):
        raw, more = _mutate(rng, raw)
        what += "; " + more
    source = "fuzz.yaml"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = parse_scenario(raw, source=source)
    except ScenarioError as exc:
        msg = str(exc)
        # "<source>: <field>: ..." or, for a variant, "<source> (variant X): <field>: ..."
        if not msg.startswith(source) or ": " not in msg[len(source):].lstrip(": "):
            return "rejected", ("error_without_field", f"{what}: {msg}")
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{what}: {type(exc).__name__}: {exc}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = sc.build_model()
            targets = sc.start_targets(m)
            traj = sc.build_trajectory(m, targets)
            steps = sc.steps
    except ScenarioError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception",
                            f"{what}: building: {type(exc).__name__}: {exc}")
    if not isinstance(steps, int) or steps < 1:
        return "accepted", ("invalid_sample", f"{what}: steps = {steps!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = check_primitive(traj, q=_random_configuration(rng, model), qd=np.zeros(8))
    return "accepted", None if v is None else (v[0], f"{what}: {v[1]}")


def _fuzz_yaml(rng, texts: list[str], tmpdir: Path):
    kind = int(rng.integers(5))
    if kind == 0 and texts:
        text = texts[int(rng.integers(len(texts)))]
        data = text[: int(rng.integers(0, len(text) + 1))].encode()
        what = "truncated scenario file"
    elif kind == 1:
        data = bytes(rng.integers(0, 256, size=int(rng.integers(0, 200)), dtype=np.uint8))
        what = "random bytes"
    elif kind == 2:
        data = rng.choice(["", "null", "[]", "- 1\n- 2", "name: A", "duration: .nan",
                           "a: &x [*x]", "{name: A, duration: 1e999}", "\t- x:",
                           "name: A\nname: B\n", "!!python/object:os.system []"]).encode()
        what = "odd YAML"
    elif kind == 3 and texts:
        text = texts[int(rng.integers(len(texts)))]
        lines = text.splitlines()
        i = int(rng.integers(len(lines)))
        lines[i] = lines[i].replace(":", "", 1) if rng.random() < 0.5 else "  " + lines[i]
        data = "\n".join(lines).encode()
        what = f"line {i + 1} damaged"
    else:
        data = "name: \u00e9\u00e8\nduration: 1\n".encode("latin-1")
        what = "latin-1 text"
    path = tmpdir / f"scenario_fuzz{int(rng.integers(1 << 30))}.yaml"
    path.write_bytes(data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(path)
    except ScenarioError:
        return "rejected", None
    except Exception as exc:
        return "rejected", ("unexpected_exception", f"{what}: {type(exc).__name__}: {exc}")
    finally:
        path.unlink(missing_ok=True)
    return "accepted", None


def _base_scenarios() -> tuple[list[dict], list[str]]:
    """Raw mappings and texts of the shipped scenarios (empty if none is found)."""
    try:
        import yaml

        from .simulate import find_config_dir

        d = find_config_dir()
    except Exception:
        return [], []
    texts = [p.read_text(encoding="utf-8") for p in sorted(d.glob("scenario_*.yaml"))]
    return [yaml.safe_load(t) for t in texts], texts


def fuzz_generator(cases: int = 5000, seed: int = 0, progress=None) -> dict:
    """Fuzz the trajectory generator and the scenario loader (see the module docstring)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng([int(seed), 3])
    model = _model()
    table = _primitive_table(model)
    bases, texts = _base_scenarios()
    groups = ("primitive", "trajectory", "scenario", "yaml")
    stats = {g: {"tried": 0, "rejected": 0, "accepted": 0} for g in groups}
    counts = dict.fromkeys(FUZZ_KINDS, 0)
    records = []
    with tempfile.TemporaryDirectory(prefix="mgaxos_fuzz_") as tmp:
        for i in range(cases):
            r = i % 20
            if r < 11:
                g, (outcome, v) = "primitive", _fuzz_primitive(rng, table, model)
            elif r < 13:
                g, (outcome, v) = "trajectory", _fuzz_trajectory_object(rng, table, model)
            elif r < 19 and bases:
                g, (outcome, v) = "scenario", _fuzz_scenario(rng, bases, model)
            else:
                g, (outcome, v) = "yaml", _fuzz_yaml(rng, texts, Path(tmp))
            stats[g]["tried"] += 1
            stats[g][outcome] += 1
            if v is not None:
                counts[v[0]] += 1
                if len(records) < _MAX_RECORDS:
                    records.append({"case": i, "group": g, "kind": v[0], "detail": v[1]})
    return {"cases": cases, "seed": seed, "groups": stats, "violations": counts,
            "violation_records": records, "scenario_files": len(bases),
            "wall_time_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------- outputs
def _fmt_ratio(x) -> str:
    if x is None:
        return "–"
    v = x["ratio"] if isinstance(x, dict) else x
    return f"{v:.4f}"


def _kinds_text(counts: dict) -> str:
    bad = {k: v for k, v in counts.items() if v}
    if not bad:
        return "0"
    return ", ".join(f"{v} {k}" for k, v in bad.items())


def render_markdown(result: dict) -> str:
    """The campaign.md table (what was tried, how many, violations, worst m_i/m_bar_i, RSS,
    step time per window)."""
    out = []
    meta = result.get("meta", {})
    out.append("# MGAXOS safety and reliability campaign (library level)")
    out.append("")
    out.append(f"Seed {meta.get('seed')}; {meta.get('python')}, numpy {meta.get('numpy')}, "
               f"numba kernels {'on' if meta.get('compiled') else 'off'}; "
               f"total wall time {meta.get('wall_time_s', 0.0) / 60.0:.1f} min "
               f"({meta.get('jobs')} worker process(es) for the trajectories). "
               f"Command: `{meta.get('command')}`.")
    out.append("")
    tc, lr, fz = result.get("trajectories"), result.get("long_run"), result.get("fuzz")
    out.append("| Part | What was tried | How many | Violations found | "
               "Worst m_i/m̄_i (scapula / position / rotation / SEW) |")
    out.append("|---|---|---|---|---|")
    if tc:
        w = tc["worst_ratio"]
        out.append(
            f"| Trajectory campaign | random straight-line and circular handle trajectories "
            f"(100-300 steps at 100 Hz) through `run_scenario` (trajectory → TPIK → servo): "
            f"random starts, into the workspace boundary, through both Fig. 4 near-singular "
            f"poses, SEW through its undefined region; random speeds 0.5-50 cm/s; bound sets "
            f"A {tc['bound_sets']['A']} / B {tc['bound_sets']['B']}; priority default "
            f"{tc['priorities']['default']} / swapped {tc['priorities']['swapped']} / "
            f"permuted {tc['priorities']['permuted']} | {tc['trajectories']:,} trajectories "
            f"({tc['shapes']['line']:,} lines, {tc['shapes']['circle']:,} circles), "
            f"{tc['steps']:,} steps | {_kinds_text(tc['violations'])} | "
            f"{' / '.join(_fmt_ratio(x) for x in w)} |")
    if lr:
        c = lr["commands"]
        w = lr["worst_ratio"]
        rs = lr["rss_kib"]
        out.append(
            f"| Long run | {lr['simulated_s'] / 60:.0f} simulated min at 100 Hz of random "
            f"commands, one solver/servo/schedule: {c['moves_within']} moves within reach, "
            f"{c['moves_circle']} circles, {c['moves_out']} out of reach, "
            f"{c['moves_extreme']} extreme (valid, huge), {c['holds']} holds, "
            f"{c['garbage_steps']} garbage command steps, {c['reconfigurations']} "
            f"reconfigurations | {lr['steps']:,} steps | "
            f"{_kinds_text(lr['violations'])} (held-task drift: "
            f"{lr['violations'].get('hold_drift', 0)} in {lr['holds']['checked']} checked "
            f"holds) | {' / '.join(_fmt_ratio(x) for x in w)}; RSS "
            f"{rs['start'] / 1024:.1f} → {rs['end'] / 1024:.1f} MiB |")
    if fz:
        g = fz["groups"]
        out.append(
            f"| Generator fuzzing | random/degenerate parameters for every primitive "
            f"({g['primitive']['tried']}), random compositions ({g['trajectory']['tried']}), "
            f"mutated scenario files ({g['scenario']['tried']}), damaged YAML "
            f"({g['yaml']['tried']}); sampled at t from -1e300 to 1e300 s | "
            f"{fz['cases']:,} cases | {_kinds_text(fz['violations'])} | – |")
    out.append("")
    kinds = list(LONG_KINDS)
    out.append("## Violations by kind")
    out.append("")
    out.append("| Kind | Trajectory campaign (steps / trajectories) | Long run (steps) |")
    out.append("|---|---|---|")
    for k in kinds:
        a = (f"{tc['violations'].get(k, 0)} / {tc['trajectories_with_violations'].get(k, 0)}"
             if tc and k in tc["violations"] else "–")
        b = str(lr["violations"].get(k, 0)) if lr else "–"
        out.append(f"| {k} | {a} | {b} |")
    out.append("")
    for label, part in (("trajectory campaign", tc), ("long run", lr)):
        c = (part or {}).get("manipulability_violation_causes")
        if c and (c["after_joint_lock"] or c["no_joint_lock"]):
            out.append(f"manipulability_below_bound in the {label}: "
                       f"{c['after_joint_lock']} steps right after a step in which the solver "
                       f"locked a joint at a stop, {c['no_joint_lock']} without.")
            out.append("")
    if tc:
        out.append("## Trajectory campaign: coverage by family")
        out.append("")
        out.append("| Family | Trajectories (lines / circles) | Steps | Violations | Entered "
                   "a transition region | At a bound (≤ 1.02 m̄) | Joint-limited | "
                   "Velocity-scaled | SEW faded / near undefined (min(‖p‖/‖e‖, ‖l‖) < 0.01) | "
                   "Near Type 2 / Type 4 | "
                   "Worst m/m̄ (pos, rot, SEW) |")
        out.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for name in FAMILIES:
            f = tc["families"].get(name)
            if not f:
                continue
            cv = f["coverage"]
            wr = f["worst_ratio"]
            out.append(
                f"| {name} | {f['trajectories']} ({f['line']} / {f['circle']}) | "
                f"{f['steps']:,} | {f['violations']} | {cv['transition']} | {cv['at_bound']} |"
                f" {cv['joint_limited']} | {cv['velocity_saturated']} | {cv['sew_faded']} / "
                f"{cv['sew_near_undefined']} | {cv['near_type2']} / {cv['near_type4']} | "
                f"{_fmt_ratio(wr[1])}, {_fmt_ratio(wr[2])}, {_fmt_ratio(wr[3])} |")
        out.append("")
        out.append("Worst m_i/m̄_i, where:")
        out.append("")
        out.append("| Task | Worst ratio | Trajectory | Family | Bounds | Replay |")
        out.append("|---|---|---|---|---|---|")
        for i, name in enumerate(TASK_NAMES):
            x = tc["worst_ratio"][i]
            if x is None:
                out.append(f"| {name} | – (never armed) | | | | |")
            else:
                out.append(f"| {name} | {x['ratio']:.4f} | {x['index']} (step {x['step']}) | "
                           f"{x['family']} | {x['bound_set']} | `{x['replay']}` |")
        out.append("")
        out.append(f"Timing: {tc['wall_time_s']:.0f} s wall for {tc['steps']:,} steps; "
                   f"runner loop {tc['loop_us_per_step']:.0f} us/step, solver "
                   f"{tc['solver_us_per_step'] or 0:.0f} us/step (per process).")
        out.append("")
    if lr:
        rs = lr["rss_kib"]
        h = lr["holds"]
        out.append("## Long run")
        out.append("")
        out.append(f"Servo: {lr['servo']}. RSS at start {rs['start'] / 1024:.1f} MiB, at the "
                   f"first sample {rs['after_first_sample'] / 1024:.1f} MiB, at the end "
                   f"{rs['end'] / 1024:.1f} MiB (max {rs['max'] / 1024:.1f} MiB; growth after "
                   f"the first sample {rs['growth_after_warmup'] / 1024:+.2f} MiB). Step time "
                   f"last/first window median: {lr['slowdown_last_over_first_median']:.3f}. "
                   f"Wall time {lr['wall_time_s']:.0f} s.")
        out.append("")
        out.append(f"Holds: {h['complete']} complete, {h['reachable']} reachable, "
                   f"{h['reachable_and_clear']} reachable and clear of every bound, "
                   f"{h['checked']} of those reached after {HOLD_SETTLE:g} s and checked for "
                   f"drift ({h['not_reached']} not reached); largest held-task error in the "
                   f"checked holds: "
                   + ", ".join(f"{k} {v:.2e}" for k, v in h["max_error_checked"].items()
                               if v is not None)
                   + f" (tolerances 1 mm, 0.1 deg); extreme-command steps refused: "
                     f"{lr['commands']['extreme_refused']} of {lr['commands']['extreme_steps']}.")
        out.append("")
        out.append("| Window | Simulated time [s] | Steps | Mean step [us] | Median [us] | "
                   "p99 [us] | Max [us] | Solver mean [us] | RSS at end [MiB] |")
        out.append("|---|---|---|---|---|---|---|---|---|")
        for w in lr["windows"]:
            r_end = [s["rss_kib"] for s in rs["samples"] if s["t"] <= w["t_end"] + 1e-9]
            out.append(f"| {w['window']} | {w['t_start']:.0f}-{w['t_end']:.0f} | "
                       f"{w['steps']:,} | {w['mean_us']:.0f} | {w['median_us']:.0f} | "
                       f"{w['p99_us']:.0f} | {w['max_us']:.0f} | {w['solver_mean_us']:.0f} | "
                       f"{(r_end[-1] if r_end else rs['start']) / 1024:.1f} |")
        out.append("")
    if fz:
        out.append("## Generator fuzzing")
        out.append("")
        out.append("| Group | Tried | Rejected at construction or loading | Accepted and "
                   "sampled |")
        out.append("|---|---|---|---|")
        for g, s in fz["groups"].items():
            out.append(f"| {g} | {s['tried']} | {s['rejected']} | {s['accepted']} |")
        out.append("")
        out.append("A rejection counts as a violation when it is not a TrajectoryError / "
                   "ScenarioError naming the field (unexpected_exception, "
                   "error_without_field); an accepted case when a sample at some finite t is "
                   "non-finite or invalid (non_finite_sample, invalid_sample, "
                   "sample_exception).")
        out.append("")
    recs = []
    if tc:
        recs += [f"- trajectory {r['index']} ({r['family']} {r['shape']}, bounds "
                 f"{r['bound_set']}, priority {r['priority']}, servo {r['servo']}): "
                 f"{r['kind']} at step {r['step']} ({r['steps_violating']} steps): "
                 f"{r['detail']} — `{r['replay']}`" for r in tc["violation_records"][:40]]
    if lr:
        recs += [f"- long run: {k} at t = {v['t']} s: {v['detail']}"
                 for k, v in lr["first"].items()]
    if fz:
        recs += [f"- fuzz case {r['case']} ({r['group']}): {r['kind']}: {r['detail']}"
                 for r in fz["violation_records"][:40]]
    out.append("## Violations found")
    out.append("")
    out.extend(recs if recs else ["None."])
    out.append("")
    return "\n".join(out)


def write_outputs(result: dict, out_dir) -> tuple[Path, Path]:
    """Write ``campaign.json`` (NaN/inf as null) and ``campaign.md``; return their paths."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    clean = _jsonable(result)
    pj = d / "campaign.json"
    pj.write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    pm = d / "campaign.md"
    pm.write_text(render_markdown(clean), encoding="utf-8")
    return pj, pm


# --------------------------------------------------------------------------- CLI
def replay(seed: int, index: int, dump_yaml: str | None = None, out=print) -> dict:
    """Run one trajectory again and print what it is and what was found."""
    model = _model()
    spec = make_case(seed, index, model)
    res = run_case(spec, model, keep_log=True)
    log = res.pop("log", None)
    out(f"trajectory {index} (seed {seed}): {spec.family} {spec.shape}, bounds "
        f"{spec.bound_set}, priority {spec.raw['solver']['priority']}, servo {spec.servo_kind}, "
        f"{spec.steps} steps")
    out(f"  start q [deg] = {np.round(np.degrees(spec.q0), 4).tolist()}")
    out(f"  tasks = {json.dumps(_jsonable(spec.raw['tasks']))}")
    if spec.circle:
        out(f"  circle = {json.dumps(_jsonable(spec.circle))}")
    out(f"  notes = {json.dumps(_jsonable(spec.notes))}")
    out(f"  violations = {res['violations']}")
    for k, v in res["first"].items():
        out(f"  first {k}: step {v['step']} (t = {v['t']} s): {v['detail']}")
    out(f"  worst m/m_bar (armed) = {res['worst_ratio']} at steps {res['worst_ratio_step']}")
    out(f"  coverage = {res['coverage']}")
    if log is not None and res["worst_ratio_step"]:
        for i, k in enumerate(res["worst_ratio_step"]):
            if k is None:
                continue
            out(f"  at the worst step of {TASK_NAMES[i]} (k = {k}): q [deg] = "
                f"{np.round(np.degrees(log.q_meas[k]), 4).tolist()}, m = "
                f"{np.round(log.m[k], 5).tolist()}, weights = "
                f"{np.round(log.weights[k], 4).tolist()}")
    if dump_yaml:
        import yaml

        raw = _jsonable(spec.raw)
        text = yaml.safe_dump(raw, sort_keys=False)
        if spec.circle:
            text = ("# NOTE: this trajectory's position follows a circle, which the scenario "
                    "format cannot express;\n# the file holds the position instead. circle: "
                    f"{json.dumps(_jsonable(spec.circle))}\n") + text
        Path(dump_yaml).write_text(text, encoding="utf-8")
        out(f"  wrote {dump_yaml} (mgaxos-sim --scenario {dump_yaml} --no-bag runs it)")
    return res


def _count(minimum: int):
    """argparse type: an integer >= ``minimum`` (argparse names the option in its error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def _seconds(text: str) -> float:
    """argparse type: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mgaxos-campaign",
        description="Randomized safety campaign of the MGAXOS library stack: random "
                    "trajectories through the embedded runner, a long run and generator "
                    "fuzzing; writes campaign.json and campaign.md.",
    )
    p.add_argument("--trajectories", type=_count(0), default=None,
                   help="random trajectories (default 10000; --quick: 400)")
    p.add_argument("--long-run-seconds", type=_seconds, default=None,
                   help="simulated seconds of the long run (default 3600; --quick: 300)")
    p.add_argument("--fuzz-cases", type=_count(0), default=None,
                   help="generator fuzzing cases (default 5000; --quick: 1000)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--out", default="results/campaign", help="output directory")
    p.add_argument("--quick", action="store_true",
                   help="a short version: 400 trajectories, a 300 s long run, 1000 fuzzing "
                        "cases (3-5 min on 2 cores: 182 s and 308 s measured, the machine "
                        "loaded; the default run took 10.8 min with --jobs 2)")
    p.add_argument("--jobs", type=_count(1), default=None,
                   help="worker processes for the trajectories (default: min(2, CPUs))")
    p.add_argument("--replay", type=_count(0), default=None, metavar="INDEX",
                   help="run trajectory INDEX of --seed alone and print its details")
    p.add_argument("--dump-yaml", default=None, metavar="PATH",
                   help="with --replay: write the trajectory's scenario file")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    if args.replay is not None:
        res = replay(args.seed, args.replay, args.dump_yaml)
        return 1 if any(res["violations"].values()) else 0
    n = args.trajectories if args.trajectories is not None else (400 if args.quick else 10_000)
    secs = (args.long_run_seconds if args.long_run_seconds is not None
            else (300.0 if args.quick else 3600.0))
    fz = args.fuzz_cases if args.fuzz_cases is not None else (1000 if args.quick else 5000)
    jobs = args.jobs if args.jobs is not None else max(1, min(2, os.cpu_count() or 1))
    say = (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))
    t0 = time.perf_counter()
    result: dict[str, Any] = {
        "meta": {
            "seed": args.seed, "jobs": jobs, "python": f"Python {platform.python_version()}",
            "numpy": np.__version__, "compiled": bool(_compiled.AVAILABLE),
            "platform": platform.platform(), "cpus": os.cpu_count(),
            "command": "python -m mgaxos_trajectory.campaign " + " ".join(
                argv if argv is not None else sys.argv[1:]),
            "definitions": __doc__.split("Definitions", 1)[1].strip() if __doc__ else "",
        }
    }
    if n:
        say(f"[campaign] {n} trajectories, seed {args.seed}, {jobs} process(es)")
        result["trajectories"] = run_trajectory_campaign(n, args.seed, jobs, say)
    if secs:
        say(f"[long run] {secs:g} s simulated")
        result["long_run"] = run_long(secs, args.seed, progress=say)
    if fz:
        say(f"[fuzz] {fz} cases")
        result["fuzz"] = fuzz_generator(fz, args.seed)
    result["meta"]["wall_time_s"] = time.perf_counter() - t0
    pj, pm = write_outputs(result, args.out)
    total = sum(sum(result[k]["violations"].values()) for k in ("trajectories", "long_run",
                                                                 "fuzz") if k in result)
    say(f"[campaign] done in {result['meta']['wall_time_s']:.0f} s: {total} violations; "
        f"wrote {pj} and {pm}")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
