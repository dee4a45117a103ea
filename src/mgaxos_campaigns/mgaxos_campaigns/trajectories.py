"""The trajectory campaign: each case through the embedded runner (trajectory -> TPIK -> servo
simulator), checked by the :class:`SafetyMonitor`, its coverage recorded, the results of every
case aggregated (in worker processes or not: the results do not depend on it)."""

from __future__ import annotations

import multiprocessing
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.singularity import DEFAULT_TOLERANCE, classify_singularities
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_trajectory.sim.runner import RunLog, run_scenario

from .cases import CaseSpec, _prepare, make_case
from .common import (
    _MAX_RECORDS,
    BOUND_SETS,
    COVERAGE_KEYS,
    DT,
    SEW_NEAR_UNDEFINED,
    STEP_KINDS,
    _model,
)
from .monitor import SafetyMonitor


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
    return f"python -m mgaxos_campaigns.library --seed {seed} --replay {index}"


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

