"""Streaming per-step safety checks of the library campaign (:class:`SafetyMonitor`).

The library campaign (:mod:`mgaxos_campaigns.library`) copies the definitions
below into its JSON (``meta.definitions``).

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

import numpy as np

from mgaxos_kinematics.tasks import TASK_NAMES

from .common import (
    DT,
    NOISE_SIGMAS,
    POSITION_TOLERANCE,
    RATIO_LIMIT,
    SPEED_TOLERANCE,
    STEP_KINDS,
)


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
        fin = self._check_motion(q_true, q_meas, qd)
        self._check_inputs(qd, fin, ok, valid, errors)
        nt = len(TASK_NAMES)
        ranks = np.arange(nt) if ranks is None else np.asarray(ranks)
        before = self.counts["manipulability_below_bound"]
        bad = self._manipulability(np.asarray(m, dtype=float), np.asarray(weights, dtype=float),
                                   ok, np.broadcast_to(np.asarray(bounds, dtype=float), (n, nt)),
                                   np.broadcast_to(ranks, (n, nt)), reset)
        self._count_causes(bad, joint_limited, before)
        self.steps += n

    def _check_motion(self, q_true, q_meas, qd) -> np.ndarray:
        """Velocity, safe-stop and hard-stop checks of n steps; returns which commanded
        velocities are finite ((n, 8) bool)."""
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
        return fin

    def _check_inputs(self, qd, fin, ok, valid, errors) -> None:
        """Valid commands must be accepted, invalid ones refused without motion."""
        msgs = list(errors or [])
        self._hit("refused_valid_input", valid & ~ok,
                  lambda k: "; ".join(msgs[:3]) or "ok=False on a valid command")
        moved = np.where(fin, np.abs(qd), 1.0).max(axis=1) > 0.0
        self._hit("accepted_invalid_input", ~valid & (ok | moved),
                  lambda k: f"garbage command gave ok={bool(ok[k])}, max |qd| = "
                            f"{float(np.nanmax(np.abs(qd[k]))):.3g}")

    def _count_causes(self, bad, joint_limited, before: int) -> None:
        """Split the manipulability violations by a joint lock in the step before."""
        if joint_limited is not None:
            lim = np.asarray(joint_limited, dtype=bool)
            prev = np.concatenate(([self._last_locked], lim[:-1]))
            self.causes["after_joint_lock"] += int(np.count_nonzero(bad & prev))
            self.causes["no_joint_lock"] += int(np.count_nonzero(bad & ~prev))
            self._last_locked = bool(lim[-1])
        else:
            self.causes["unknown"] += self.counts["manipulability_below_bound"] - before

    def _manipulability(self, m, w, ok, bounds, ranks, reset) -> np.ndarray:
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

