"""The long run of the library campaign: one long-lived solver, servo and random command schedule
in the runner's loop (sample -> step -> command -> advance) with O(1) memory; measures held-task
drift, RSS and the step time per window (see :mod:`mgaxos_campaigns.library`)."""

from __future__ import annotations

import copy
import math
import resource
import sys
import time
import traceback

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator
from mgaxos_trajectory import primitives as prim
from mgaxos_trajectory.rhythm import ScapulohumeralRhythm

from .circle import CircularMove
from .common import (
    BOUND_SETS,
    DT,
    HOLD_SETTLE,
    HOLD_TOLERANCE,
    PRIORITY_SWAPPED,
    _loguniform,
    _model,
    _perpendicular,
    _unit,
)
from .monitor import SafetyMonitor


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

    def _maybe_reconfigure(self) -> None:
        """At some cycle starts: a new bound set (A/B) and priority (default/swapped)."""
        rng = self.rng
        if rng.random() < 0.15:
            self.bound_set = "A" if rng.random() < 0.5 else "B"
            b = BOUND_SETS[self.bound_set]
            prio = TASK_NAMES if rng.random() < 0.7 else PRIORITY_SWAPPED
            self.solver.reconfigure(manipulability_bounds=b, transition_bounds=b, priority=prio)
            self.reconfigurations += 1
            self.reset_next = True

    def _move_within(self, t, q, xi, p, R, phi):
        """To the task values of a random configuration near q [rad] (reachable): returns the
        duration T [s], the tasks and the goal (configuration, targets)."""
        rng, lim = self.rng, self.model.limits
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
        return T, {"scapula": scap, "position": pos, "rotation": rot, "sew": sew}, goal

    def _move_circle(self, t, q, xi, p, R, phi):
        """Whole turns of a circle from the handle position p [m] (ends where it began)."""
        rng = self.rng
        radius = float(rng.uniform(0.02, 0.12))
        u = _unit(rng)
        speed = _loguniform(rng, 0.02, 0.3)
        rate = speed / radius * (1.0 if rng.random() < 0.5 else -1.0)
        turns = int(rng.integers(1, 3))
        T = turns * 2.0 * math.pi / abs(rate)
        pos = CircularMove(p, p + radius * u, _perpendicular(rng, u), rate, T, start_time=t)
        rot, sew = prim.RotationHold(R), prim.ScalarHold(phi)
        scap = (ScapulohumeralRhythm(self.model) if rng.random() < 0.2 else prim.ScalarHold(xi))
        goal = (np.asarray(q, dtype=float).copy(),
                TaskTargets(scapula=xi, handle_position=p, handle_rotation=R, sew_angle=phi))
        return T, {"scapula": scap, "position": pos, "rotation": rot, "sew": sew}, goal

    def _move_out(self, t, q, xi, p, R, phi):
        """Beyond the reach (away from the shoulder), at a random speed, bounded or not."""
        rng = self.rng
        S = self.model.forward(q).shoulder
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
        return T, {"scapula": scap, "position": pos, "rotation": rot, "sew": sew}, None

    def _move_extreme(self, t, q, xi, p, R, phi):
        """Valid but huge targets (1e3-1e9 m and rad away) and a near-half-turn rotation."""
        rng = self.rng
        T = float(rng.uniform(0.5, 3.0))
        big = 10.0 ** float(rng.uniform(3.0, 9.0))
        pos = prim.PositionHold(p + big * _unit(rng))
        rot = prim.RotationHold(so3.exp(_unit(rng) * float(rng.uniform(2.0, 3.1))) @ R)
        sew = prim.ScalarHold(phi + big)
        scap = prim.ScalarHold(xi + big)
        return T, {"scapula": scap, "position": pos, "rotation": rot, "sew": sew}, None

    def _plan_move(self, k, t, q):
        """Start the move of a cycle at step k (time t [s], measured q [rad]); the draws keep
        their order (reconfiguration, a task off, the kind, the kind's parameters, garbage)."""
        rng = self.rng
        self._maybe_reconfigure()
        off: set[str] = set()
        if rng.random() < 0.15:
            off = {str(rng.choice(["scapula", "rotation", "sew"]))}
            self.tasks_off_cycles += 1
        values = self._values(q)
        r = rng.random()
        kind = "within" if r < 0.45 else "circle" if r < 0.65 else "out" if r < 0.95 else "extreme"
        self.kinds[kind] += 1
        self.extreme = kind == "extreme"
        move = {"within": self._move_within, "circle": self._move_circle,
                "out": self._move_out, "extreme": self._move_extreme}[kind]
        T, tasks, goal = move(t, q, *values)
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


class _Batch:
    """The long run's last (up to) ``SIZE`` control steps, checked by the monitor in one go
    (positions [rad], velocities [rad/s], solver outputs in TASK_NAMES order)."""

    SIZE = 1000

    def __init__(self) -> None:
        B = self.SIZE
        self.qt, self.qm, self.qd = (np.zeros((B, 8)) for _ in range(3))
        self.ok, self.valid, self.reset, self.lim = (np.zeros(B, dtype=bool) for _ in range(4))
        self.vs = np.ones(B)
        self.m, self.w, self.b, self.r = (np.zeros((B, 4)) for _ in range(4))
        self.j = 0

    def store(self, q_true, qm, qd, res, valid: bool, reset: bool, config) -> bool:
        """Record one step (``res`` None when the stack raised); returns whether the solver
        accepted it."""
        j = self.j
        self.qt[j], self.qm[j], self.qd[j] = q_true, qm, qd
        ok = bool(res is not None and res.ok)
        self.ok[j], self.valid[j] = ok, valid
        self.reset[j] = reset
        if res is not None:
            self.m[j], self.w[j] = res.manipulability, res.task_weights
            self.lim[j], self.vs[j] = bool(res.joint_limited.any()), res.velocity_scale
        else:
            self.m[j], self.w[j], self.lim[j], self.vs[j] = np.nan, 0.0, False, 1.0
        self.b[j] = config.manipulability_bounds
        prio = config.priority
        self.r[j] = [prio.index(x) if x in prio else 9 for x in TASK_NAMES]
        self.j += 1
        return ok

    def flush(self, mon: SafetyMonitor, errors: list[str], k: int, sched) -> None:
        """Feed the stored steps (the last one is step ``k``) to the monitor and empty the
        batch; the first manipulability violation gets the step before it described."""
        j = self.j
        # extreme (huge but valid) commands: refusals are reported apart, not violations
        had = "manipulability_below_bound" in mon.first
        mon.feed(self.qt[:j], self.qm[:j], self.qd[:j], self.ok[:j], self.m[:j], self.w[:j],
                 self.b[:j], ranks=self.r[:j], valid=self.valid[:j], reset=self.reset[:j],
                 errors=errors[-3:], joint_limited=self.lim[:j])
        first = mon.first.get("manipulability_below_bound")
        if first is not None and not had:
            i = first["step"] - (k + 1 - j) - 1  # the step before, in this batch
            if i >= 0:
                first["detail"] += (
                    f"; step before: a joint locked at a stop {bool(self.lim[i])}, velocity "
                    f"scale {self.vs[i]:.3g}, bounds {self.b[i].tolist()}, move "
                    f"{sched._move_kind}/{sched.phase}")
        self.j = 0


def _window(index: int, step_t: np.ndarray, solve_t: np.ndarray, cnt: int, k: int,
            dt: float) -> dict:
    """Step-time figures [us] of the window of ``cnt`` steps ending at step ``k``."""
    st = step_t[:cnt] * 1e6
    return {
        "window": index,
        "t_start": round((k + 1 - cnt) * dt, 6),
        "t_end": round((k + 1) * dt, 6),
        "steps": cnt,
        "mean_us": float(st.mean()),
        "median_us": float(np.median(st)),
        "p99_us": float(np.percentile(st, 99)),
        "max_us": float(st.max()),
        "solver_mean_us": float(solve_t[:cnt].mean() * 1e6),
    }


def _check_holds(holds: list[_Hold], n: int, dt: float, mon: SafetyMonitor) -> list[str]:
    """Count ``hold_drift`` in the complete, reachable, clear and reached holds; returns the
    first 50 messages."""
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
    return drift_records


def _holds_summary(holds: list[_Hold], n: int, drift_records: list[str]) -> tuple[dict, int]:
    """The ``holds`` figures of the long run's result, and the number of complete holds."""
    complete = [h for h in holds if h.k_end <= n]
    checked = [h for h in complete if h.reachable and h.clear and h.reached]

    def err_max(hs, i):
        vals = [float(h.max_err[i]) for h in hs if h.active[i] and np.isfinite(h.max_err[i])]
        return max(vals) if vals else None

    return {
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
    }, len(complete)


def _long_result(n: int, dt: float, seed: int, mon: SafetyMonitor, sched: _LongRunSchedule,
                 extreme_refused: int, rss: list[dict], windows: list[dict], wall: float,
                 errors: list[str]) -> dict:
    """The JSON-ready result of a long run of ``n`` steps."""
    drift_records = _check_holds(sched.holds, n, dt, mon)
    holds, n_complete = _holds_summary(sched.holds, n, drift_records)
    rss_start = rss[0]["rss_kib"]
    warm = rss[1]["rss_kib"] if len(rss) > 1 else rss_start
    rss_end = rss[-1]["rss_kib"]
    med = [w["median_us"] for w in windows]
    summary = mon.summary()
    summary["violations"].setdefault("hold_drift", 0)
    summary["steps"] = n  # the final-state check is not a control step
    return {
        "simulated_s": n * dt,
        "seed": seed,
        "servo": "first-order, tau 5 ms, 1 kHz, noise-free",
        **summary,
        "commands": {
            **{f"moves_{k}": v for k, v in sched.kinds.items()},
            "holds": n_complete,
            "garbage_steps": sched.garbage_steps,
            "extreme_steps": sched.extreme_steps,
            "extreme_refused": extreme_refused,
            "reconfigurations": sched.reconfigurations,
            "tasks_off_cycles": sched.tasks_off_cycles,
        },
        "holds": holds,
        "rss_kib": {"start": rss_start, "after_first_sample": warm, "end": rss_end,
                    "max": max(r["rss_kib"] for r in rss), "growth_after_warmup": rss_end - warm,
                    "samples": rss},
        "windows": windows,
        "slowdown_last_over_first_median": (med[-1] / med[0]) if len(med) > 1 else 1.0,
        "wall_time_s": wall,
        "errors": errors[:20],
    }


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
    batch = _Batch()
    step_t = np.zeros(wn)
    solve_t = np.zeros(wn)
    windows: list[dict] = []
    rss = [{"t": 0.0, "rss_kib": _rss_kib()}]
    rss_k = max(1, round(rss_every / dt))
    extreme_refused = 0
    errors: list[str] = []
    state = servo.state()
    zeros = np.zeros(8)
    t_wall = time.perf_counter()
    perf = time.perf_counter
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
        ok = batch.store(q_true, qm, qd, res, valid, sched.reset_next, solver.config)
        sched.reset_next = False
        if sched.extreme and valid and not ok:
            extreme_refused += 1
        if res is not None and not res.ok and valid and len(errors) < 20:
            errors.append(f"t={t:.2f} s: {res.error}")
        sched.observe(k, res, q_true)
        if batch.j == _Batch.SIZE or k == n - 1:
            batch.flush(mon, errors, k, sched)
        if (k + 1) % rss_k == 0:
            rss.append({"t": round((k + 1) * dt, 6), "rss_kib": _rss_kib()})
        if w == wn - 1 or k == n - 1:
            windows.append(_window(len(windows), step_t, solve_t, w + 1, k, dt))
            if progress:
                progress(f"[long run] {(k + 1) * dt:.0f}/{n * dt:.0f} s simulated, "
                         f"median step {windows[-1]['median_us']:.0f} us, "
                         f"RSS {rss[-1]['rss_kib'] / 1024:.1f} MiB, "
                         f"violations {sum(mon.counts.values())}")
    wall = time.perf_counter() - t_wall
    # final state
    mon.feed(state.true_position[None], state.position[None], zeros[None], [True],
             np.full((1, 4), np.nan), np.zeros((1, 4)), np.zeros(4))
    return _long_result(n, dt, seed, mon, sched, extreme_refused, rss, windows, wall, errors)
