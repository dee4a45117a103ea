"""The wearer campaign: each case in closed loop (simulated wearer -> wearer mode -> servo),
checked by the :class:`~.monitor.SafetyMonitor` like the commanded trajectories, its passivity
figures and coverage recorded, the results of every case aggregated (in worker processes or
not: the results do not depend on it).

One control step k (period DT) at t_k = k DT, the order of the wearer runner:

1. the servo's state: the measured (q_m, qd_m) the controller gets, the true (q, qd) the
   cuffs are strapped to;
2. ``SimulatedWearer.wrenches(q, qd)``: the three readings (the coupling's spring-dampers,
   with the case's sensor effects);
3. ``WearerController.step(q_m, qd_m, wrenches, DT)`` gives qd_cmd;
4. the servo executes qd_cmd for DT; the wearer moves on along its intention.

Checks per step: the monitor's definitions (mgaxos_campaigns.monitor: non-finite or
over-limit velocity, a command past a safe stop, a position past a hard stop, an armed
index below 0.98 of its bound, a valid reading refused, an exception) on (q, q_m, qd_cmd) and
the solver's m_i and weights, plus ``hard_stop_contact``: the servo reports a joint resting
on a hard stop (its true position is clipped there, so a step past one would not show as a
position past it). Recorded, not violations: the lowest observed port energy [J] and the
largest passivity damping factor, the wall penetration of the handle, the largest cuff force,
and the regions visited (coverage).
"""

from __future__ import annotations

import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from mgaxos_kinematics.admittance import AdmittanceConfig
from mgaxos_kinematics.fixtures import fixtures_from_dict
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.singularity import DEFAULT_TOLERANCE, classify_singularities
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_kinematics.wearer import WearerController
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator
from mgaxos_servo_sim.wearer import SimulatedWearer, cuff_states

from .common import _MAX_RECORDS, DT, STEP_KINDS, _model
from .monitor import SafetyMonitor
from .trajectories import _mp_context, _tally
from .wearer_cases import WEARER_FAMILIES, WearerCase, make_wearer_case

__all__ = ["WEARER_KINDS", "build_loop", "run_wearer_campaign", "run_wearer_case"]

WEARER_KINDS = (*STEP_KINDS, "hard_stop_contact")
WEARER_COVERAGE = ("transition", "at_bound", "reconstructing", "held", "joint_limited",
                   "velocity_saturated", "wall_blocked", "sew_faded", "passivity_acting",
                   "force_saturated", "near_type2", "near_type4")
#: The observed port energy may dip this far below zero [J] (issue 23's closing note;
#: tests/test_wearer.py ENERGY_TOLERANCE): a figure here, not a violation.
ENERGY_TOLERANCE = -0.15
#: A cuff force counts as saturated at this fraction of the coupling's max_force.
SATURATION = 0.999


def replay_command(seed: int, index: int) -> str:
    return f"python -m mgaxos_campaigns.library --seed {seed} --wearer-replay {index}"


def build_loop(spec: WearerCase, model: ExoskeletonModel):
    """The (wearer, controller, servo) of a case, at its start."""
    cfg = TpikConfig(dt=DT, priority=spec.priority, manipulability_bounds=spec.bounds,
                     transition_bounds=spec.bounds, servo_time_constant=spec.servo_lag)
    fixtures = fixtures_from_dict(spec.fixtures) if spec.fixtures else None
    ctl = WearerController(model, TpikSolver(model, cfg),
                           AdmittanceConfig(scapula_mode=spec.scapula_mode), fixtures)
    wearer = SimulatedWearer(model, spec.intention, spec.q0, length_error=spec.length_error,
                             couplings=spec.coupling_objects(), effects=spec.effects, dt=DT)
    servo = ServoSimulator(model.limits, ServoConfig(**spec.servo), spec.q0)
    return wearer, ctl, servo


def _allocate(n: int) -> dict[str, np.ndarray]:
    z, nt = np.zeros, len(TASK_NAMES)
    return dict(q=z((n, 8)), q_meas=z((n, 8)), qd_cmd=z((n, 8)), ok=z(n, dtype=bool),
                m=np.full((n, nt), np.nan), weights=z((n, nt)), recon=z((n, nt), dtype=bool),
                held=z((n, nt), dtype=bool), joint_limited=z(n, dtype=bool),
                vscale=np.ones(n), wall_blocked=z(n, dtype=bool), energy=z((n, 3)),
                damping=np.ones(n), contact=z(n, dtype=bool), force=z((n, 3)),
                human_q=z((n, 8)))


def _loop(spec: WearerCase, model: ExoskeletonModel, wrap_controller=None):
    """Run the case's closed loop; returns (log arrays, error messages, steps run)."""
    wearer, ctl, servo = build_loop(spec, model)
    if wrap_controller is not None:
        ctl = wrap_controller(ctl)
    n = spec.steps
    a = _allocate(n)
    errors: list[str] = []
    st = servo.state()
    for k in range(n):
        t = k * DT
        w = wearer.wrenches(st.true_position, st.true_velocity)
        a["q"][k], a["q_meas"][k] = st.true_position, st.position
        a["contact"][k] = bool(np.any(st.at_hard_stop))
        r = ctl.step(st.position, st.velocity, w, DT)
        res = r.tpik
        a["qd_cmd"][k], a["ok"][k] = r.joint_velocities, r.ok
        a["m"][k], a["weights"][k] = res.manipulability, res.task_weights
        a["recon"][k], a["held"][k] = res.reconstructing, r.held
        a["joint_limited"][k] = bool(np.any(res.joint_limited))
        a["vscale"][k], a["wall_blocked"][k] = res.velocity_scale, r.wall_blocked
        a["energy"][k], a["damping"][k] = r.port_energy, r.damping_factor
        a["force"][k] = np.linalg.norm(wearer.last_true_wrenches[:, :3], axis=1)
        a["human_q"][k] = wearer.human_q
        if not r.ok and len(errors) < 5:
            errors.append(f"step {k}: {r.error}")
        servo.command(r.joint_velocities, t)
        st = servo.advance(DT)
        wearer.advance(t, DT)
    max_force = np.array([c.max_force for c in wearer.couplings.values()])
    return a, errors, max_force, wearer.human_model


#: Cuff separations are evaluated every this many steps.
_SEPARATION_STRIDE = 5


def _separation(a: dict, model: ExoskeletonModel, human: ExoskeletonModel) -> float:
    """Largest distance [m] between a cuff of the arm and the same cuff of the wearer (every
    _SEPARATION_STRIDE steps): how far the arm moved away from the person. The simulated
    coupling force saturates at max_force; this does not."""
    zero = np.zeros(8)
    worst = 0.0
    for k in range(0, a["q"].shape[0], _SEPARATION_STRIDE):
        pe = cuff_states(model, model.evaluate(a["q"][k][None]), zero)[0]
        ph = cuff_states(human, human.evaluate(a["human_q"][k][None]), zero)[0]
        worst = max(worst, float(np.max(np.linalg.norm(ph - pe, axis=1))))
    return worst


def _coverage(a: dict, spec: WearerCase, model: ExoskeletonModel, max_force,
              human: ExoskeletonModel) -> tuple[dict, dict]:
    """Regions visited and the recorded figures of one run."""
    b = np.asarray(spec.bounds)
    m, w = a["m"], a["weights"]
    with np.errstate(invalid="ignore"):
        bounded = (b > 0.0) & a["ok"][:, None] & (w >= 1.0)
        trans = bool(np.any(bounded & (m <= 2.0 * b)))  # transition width = the bound
        at = bool(np.any(bounded & (m <= 1.02 * b)))
    d2 = d4 = 1.0
    for q in a["q"][:: max(1, spec.steps // 30)]:
        for p in classify_singularities(model, q):
            if p.type == 2:
                d2 = min(d2, p.distance)
            elif p.type == 4:
                d4 = min(d4, p.distance)
    cov = {
        "transition": trans, "at_bound": at, "reconstructing": bool(a["recon"].any()),
        "held": bool(a["held"].any()), "joint_limited": bool(a["joint_limited"].any()),
        "velocity_saturated": bool(np.any(a["vscale"] < 1.0)),
        "wall_blocked": bool(a["wall_blocked"].any()),
        "sew_faded": bool(np.any(a["ok"] & (w[:, 3] < 1.0))),
        "passivity_acting": bool(np.any(a["damping"] > 1.0)),
        "force_saturated": bool(np.any(a["force"] >= SATURATION * max_force)),
        "near_type2": d2 < DEFAULT_TOLERANCE, "near_type4": d4 < DEFAULT_TOLERANCE,
    }
    penetration = None
    if spec.fixtures:
        hand = model.evaluate(a["q"]).handle_position
        dist = min(float(np.min((hand - np.asarray(f["point"])) @ np.asarray(f["normal"])))
                   for f in spec.fixtures)
        penetration = max(0.0, -dist)
    with np.errstate(invalid="ignore"):
        start = np.where(bounded[0], m[0] / np.where(b > 0.0, b, 1.0), np.inf)
    figures = {
        "min_port_energy": float(a["energy"].min()),
        "max_damping_factor": float(a["damping"].max()),
        "damping_at_max_fraction": float(np.mean(a["damping"] >= 0.999 * float(
            AdmittanceConfig().passivity_max_factor))),
        "max_cuff_force": float(a["force"].max()),
        "force_saturated_fraction": float(np.mean(np.any(
            a["force"] >= SATURATION * max_force, axis=1))),
        "max_cuff_separation": _separation(a, model, human),
        "start_ratio": float(np.min(start)) if np.isfinite(start).any() else None,
        "wall_penetration": penetration,
        "type2_distance": d2, "type4_distance": d4,
    }
    return cov, figures


def _result_head(spec: WearerCase) -> dict[str, Any]:
    return {"index": spec.index, "family": spec.family, "variant": spec.variant,
            "steps": spec.steps, "bound_set": spec.bound_set, "priority": spec.priority_kind,
            "servo_lag": spec.servo_lag, "sensor_effects": spec.effects is not None,
            "wall": bool(spec.fixtures), "scapula_mode": spec.scapula_mode,
            "min_stiffness": min(c["stiffness"] for c in spec.couplings.values()),
            "max_stiffness": max(c["stiffness"] for c in spec.couplings.values()),
            "error": None}


def run_wearer_case(spec: WearerCase, model: ExoskeletonModel | None = None,
                    keep_log: bool = False, wrap_controller=None) -> dict:
    """Run one case and check it; returns a JSON-ready result dict (``log`` holds the
    arrays when ``keep_log``).

    Args:
        wrap_controller: callable(controller) -> an object with the same ``step``; the tests
            plant faults with it (a campaign that could not fail would prove nothing).
    """
    model = _model() if model is None else model
    t0 = time.perf_counter()
    out = _result_head(spec)
    mon = SafetyMonitor(model.limits, DT, float(spec.servo.get("noise_std", 0.0)))
    mon.counts["hard_stop_contact"] = 0
    try:
        a, errors, max_force, human = _loop(spec, model, wrap_controller)
    except Exception as exc:  # the point of the campaign: nothing may escape
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        mon.record("exception", 0, f"{type(exc).__name__}: {exc} | {''.join(tb[-3:])}")
        out.update(mon.summary())
        out.update(error=f"{type(exc).__name__}: {exc}", coverage=dict.fromkeys(
            WEARER_COVERAGE, False), figures={}, wall_s=time.perf_counter() - t0)
        return out
    ranks = [spec.priority.index(t) for t in TASK_NAMES]
    mon.feed(a["q"], a["q_meas"], a["qd_cmd"], a["ok"], a["m"], a["weights"], spec.bounds,
             ranks=ranks, errors=errors, joint_limited=a["joint_limited"])
    contact = np.flatnonzero(a["contact"])
    if contact.size:
        k = int(contact[0])
        mon.counts["hard_stop_contact"] = int(contact.size)
        mon.first["hard_stop_contact"] = {
            "step": k, "t": round(k * DT, 9),
            "detail": f"servo at a hard stop, q [deg] = "
                      f"{np.round(np.degrees(a['q'][k]), 3).tolist()}"}
    out.update(mon.summary())
    out["coverage"], out["figures"] = _coverage(a, spec, model, max_force, human)
    out["wall_s"] = time.perf_counter() - t0
    if keep_log:
        out["log"] = a
    return out


def _run_chunk(args) -> list[dict]:
    seed, start, stop = args
    model = _model()
    return [run_wearer_case(make_wearer_case(seed, i, model), model)
            for i in range(start, stop)]


def run_wearer_campaign(n: int = 1000, seed: int = 0, jobs: int = 1, progress=None,
                        chunk: int = 25) -> dict:
    """Run ``n`` wearer cases (see wearer_cases) and aggregate the results.

    Args:
        jobs: worker processes (1: in this process). Results do not depend on it.
        progress: callable(str) for progress lines, or None.
    """
    t0 = time.perf_counter()
    chunks = [(seed, a, min(n, a + chunk)) for a in range(0, n, chunk)]
    results: list[dict] = []
    if jobs <= 1 or len(chunks) <= 1:
        for c in chunks:
            results.extend(_run_chunk(c))
            if progress:
                progress(_progress_line(results, n, t0))
    else:
        _model()  # build (and compile) before forking
        with ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context()) as ex:
            for part in ex.map(_run_chunk, chunks):
                results.extend(part)
                if progress and (len(results) % (chunk * 8) == 0 or len(results) == n):
                    progress(_progress_line(results, n, t0))
    results.sort(key=lambda r: r["index"])
    return aggregate(results, seed, n, jobs, time.perf_counter() - t0)


def _progress_line(results, n, t0) -> str:
    bad = sum(1 for r in results if any(r["violations"].values()))
    return (f"[wearer] {len(results)}/{n} cases, {bad} with violations, "
            f"{time.perf_counter() - t0:.0f} s")


def _extreme(cur: dict | None, value, r: dict, seed: int, larger: bool = False):
    """The entry of the lowest (``larger``: highest) value so far, with its case."""
    if value is None or (cur is not None and (value <= cur["value"] if larger
                                              else value >= cur["value"])):
        return cur
    return {"value": value, "index": r["index"], "family": r["family"],
            "variant": r["variant"], "replay": replay_command(seed, r["index"])}


def _family_entry() -> dict:
    return {"cases": 0, "steps": 0, "violations": 0,
            "coverage": dict.fromkeys(WEARER_COVERAGE, 0),
            "worst_ratio": [None] * len(TASK_NAMES), "min_port_energy": None,
            "max_damping_factor": None, "max_wall_penetration": None,
            "max_cuff_separation": None, "started_below_a_bound": 0,
            "below_energy_tolerance": 0}


def _fold_family(fam: dict, r: dict) -> None:
    fam["cases"] += 1
    fam["steps"] += r["steps"]
    fam["violations"] += sum(r["violations"].values())
    for k in WEARER_COVERAGE:
        fam["coverage"][k] += int(bool(r["coverage"].get(k)))
    for i, v in enumerate(r["worst_ratio"]):
        if v is not None:
            fw = fam["worst_ratio"]
            fw[i] = v if fw[i] is None else min(fw[i], v)
    f = r.get("figures") or {}
    for key, src, pick in (("min_port_energy", "min_port_energy", min),
                           ("max_damping_factor", "max_damping_factor", max),
                           ("max_wall_penetration", "wall_penetration", max),
                           ("max_cuff_separation", "max_cuff_separation", max)):
        v = f.get(src)
        if v is not None:
            fam[key] = v if fam[key] is None else pick(fam[key], v)
    fam["started_below_a_bound"] += int(_started_below(r))
    fam["below_energy_tolerance"] += int(f.get("min_port_energy", 0.0) < ENERGY_TOLERANCE)


def _extreme_of(results: list[dict], key: str, seed: int, larger: bool = False,
                where=None) -> dict | None:
    """The case with the lowest (``larger``: highest) figure ``key`` (among ``where``)."""
    best = None
    for r in results:
        if where is None or where(r):
            best = _extreme(best, (r.get("figures") or {}).get(key), r, seed, larger)
    return best


def _started_below(r: dict) -> bool:
    """The case started with a bounded index below its bound (the solver's bound recovery
    then moves the arm, whatever the wearer does)."""
    v = (r.get("figures") or {}).get("start_ratio")
    return v is not None and v < 1.0


def _passivity(results: list[dict], seed: int) -> dict:
    """The passivity figures: lowest observed port energy, largest damping factor, cases
    below the energy tolerance, split by a start below a bound."""
    figs = [(r, r.get("figures") or {}) for r in results]
    top = AdmittanceConfig().passivity_max_factor
    below = [r for r, f in figs if f.get("min_port_energy", 0.0) < ENERGY_TOLERANCE]
    return {
        "min_port_energy": _extreme_of(results, "min_port_energy", seed),
        "max_damping_factor": _extreme_of(results, "max_damping_factor", seed, larger=True),
        "cases_damping_at_max": sum(1 for _, f in figs
                                    if f.get("max_damping_factor", 1.0) >= 0.999 * top),
        "energy_tolerance": ENERGY_TOLERANCE,
        "cases_below_energy_tolerance": len(below),
        "cases_below_energy_tolerance_started_below_a_bound": sum(
            1 for r in below if _started_below(r)),
        "below_energy_tolerance": [r["index"] for r in below][:50],
        "cases_started_below_a_bound": sum(1 for r in results if _started_below(r)),
    }


def _started_above(results: list[dict], seed: int) -> dict:
    """The recorded figures of the cases that started with every bounded index at or above
    its bound (where the solver's bound recovery has nothing to do)."""
    above = [r for r in results if not _started_below(r)]
    return {
        "cases": len(above),
        "min_port_energy": _extreme_of(above, "min_port_energy", seed),
        "cases_below_energy_tolerance": sum(
            1 for r in above
            if (r.get("figures") or {}).get("min_port_energy", 0.0) < ENERGY_TOLERANCE),
        "max_wall_penetration": _extreme_of(above, "wall_penetration", seed, larger=True),
        "max_cuff_separation": _extreme_of(above, "max_cuff_separation", seed, larger=True),
    }


def aggregate(results: list[dict], seed: int, n: int, jobs: int, wall: float) -> dict:
    """The campaign's figures from the per-case results (index order)."""
    counts = dict.fromkeys(WEARER_KINDS, 0)
    with_kind = dict.fromkeys(WEARER_KINDS, 0)
    worst: list[dict | None] = [None] * len(TASK_NAMES)
    records: list[dict] = []
    families = {name: _family_entry() for name in WEARER_FAMILIES}
    for r in results:
        for k, c in r["violations"].items():
            counts[k] = counts.get(k, 0) + c
            if c:
                with_kind[k] = with_kind.get(k, 0) + 1
                if len(records) < _MAX_RECORDS:
                    records.append({"kind": k, "index": r["index"], "steps_violating": c,
                                    **r["first"][k], "family": r["family"],
                                    "variant": r["variant"], "bound_set": r["bound_set"],
                                    "servo_lag": r["servo_lag"],
                                    "replay": replay_command(seed, r["index"])})
        for i, v in enumerate(r["worst_ratio"]):
            if v is not None and (worst[i] is None or v < worst[i]["ratio"]):
                worst[i] = {"ratio": v, "index": r["index"], "step": r["worst_ratio_step"][i],
                            "family": r["family"], "variant": r["variant"],
                            "bound_set": r["bound_set"],
                            "replay": replay_command(seed, r["index"])}
        _fold_family(families[r["family"]], r)
    steps = sum(r["steps"] for r in results)
    figures = [r.get("figures") or {} for r in results]
    return {
        "cases": n, "seed": seed, "jobs": jobs, "steps": steps,
        "violations": counts, "cases_with_violations": with_kind,
        "violation_records": records, "worst_ratio": worst,
        "min_active_ratio": [min((r["min_active_ratio"][i] for r in results
                                  if r.get("min_active_ratio") and
                                  r["min_active_ratio"][i] is not None), default=None)
                             for i in range(len(TASK_NAMES))],
        "families": families,
        "coverage": {k: sum(int(bool(r["coverage"].get(k))) for r in results)
                     for k in WEARER_COVERAGE},
        "passivity": _passivity(results, seed),
        "max_wall_penetration": _extreme_of(results, "wall_penetration", seed, larger=True),
        "max_cuff_force": max((f.get("max_cuff_force", 0.0) for f in figures), default=0.0),
        "max_cuff_separation": _extreme_of(results, "max_cuff_separation", seed,
                                           larger=True),
        "started_above_bounds": _started_above(results, seed),
        "drawn": {
            "bound_sets": _tally(r["bound_set"] for r in results),
            "priorities": _tally(r["priority"] for r in results),
            "scapula_modes": _tally(r["scapula_mode"] for r in results),
            "variants": _tally(f"{r['family']}/{r['variant']}" for r in results),
            "servo_lag": {"0": sum(1 for r in results if r["servo_lag"] == 0.0),
                          "up_to_10ms": sum(1 for r in results if 0.0 < r["servo_lag"] <= 0.01),
                          "10_to_20ms": sum(1 for r in results if r["servo_lag"] > 0.01)},
            "sensor_effects": sum(1 for r in results if r["sensor_effects"]),
            "walls": sum(1 for r in results if r["wall"]),
            "stiffness_n_per_m": [min((r["min_stiffness"] for r in results), default=None),
                                  max((r["max_stiffness"] for r in results), default=None)],
        },
        "wall_time_s": wall,
        "wall_us_per_step": 1e6 * sum(r.get("wall_s", 0.0) for r in results) / max(steps, 1),
        "exceptions": [r["error"] for r in results if r["error"]][:20],
    }

