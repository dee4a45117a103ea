"""In-process wearer runner: a simulated person moves the arm, through either controller.

The counterpart of :func:`mgaxos_trajectory.sim.runner.run_scenario` for the wearer mode
(issue 23, sections 4-5). One control step k (period dt) at t_k = k dt:

1. read the servo's state: the measured (q_m, qd_m) the controller gets, the true (q, qd) the
   cuffs are strapped to;
2. the wearer's wrenches: ``SimulatedWearer.wrenches(q, qd)`` (the spring-dampers between the
   person's arm at t_k and the arm; the measured ones with the sensor effects);
3. the controller: ``WearerController.step(q_m, qd_m, wrenches)`` (this project's) or
   ``HandleAdmittanceBaseline.step(q_m, qd_m, wrenches)`` (the baseline: its handle wrench
   only), giving qd_cmd [rad/s];
4. the servo executes qd_cmd for dt (its lag and limits); the wearer moves on along its
   intention to t_k + dt (``SimulatedWearer.advance``; the person is not pushed back).

Everything is logged into preallocated arrays (one row per step); task-space quantities of
the arm (handle position, sensor axes, wall distance) come after the loop from one batched
forward-kinematics call, and so does the baseline's manipulability (the indices the TPIK
solver computes, at the logged poses). :func:`summarize_wearer` turns a log into the figures
of :data:`WEARER_METRIC_FIELDS`. Units: s, m, rad, N, N m, W, J; base frame 0.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from mgaxos_kinematics.dh import N_JOINTS, SENSOR_FRAMES, SENSOR_NAMES
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_servo_sim.servo import ServoSimulator

from ..wearer_scenario import WearerScenario

__all__ = [
    "CONTROLLERS",
    "ENERGY_TOLERANCE",
    "LAG_WINDOW",
    "OSCILLATION_WINDOW",
    "WEARER_METRIC_FIELDS",
    "WEARER_SUMMARY_FIELDS",
    "WearerRunLog",
    "manipulability_at",
    "run_wearer",
    "summarize_wearer",
    "wearer_summary",
]

#: The two controllers a wearer scenario runs: this project's wearer mode, the baseline.
CONTROLLERS = ("wearer", "baseline")
#: The observed port energy may dip this far below zero [J] (the closing note's tolerance;
#: tests/test_wearer.py ENERGY_TOLERANCE).
ENERGY_TOLERANCE = -0.15
#: Largest time shift [s] the lag's cross-correlation searches, either way.
LAG_WINDOW = 0.5
#: The oscillation measure looks at the last this many seconds [s].
OSCILLATION_WINDOW = 1.0
#: A push turns into a pull once the force the controller's handle input receives along the
#: wall normal exceeds this [N] (a pull the wearer feels); the handle then counts as moving
#: away once its distance from the wall grew by RELEASE_DISTANCE [m].
RELEASE_FORCE = 1.0
RELEASE_DISTANCE = 1e-6
#: The handle counts as inside a wall only deeper than this [m] (round-off of the barrier,
#: which keeps the handle on the plane, is not an entry).
WALL_TOLERANCE = 1e-9
#: A force counts as saturated at this fraction of the coupling's max_force.
SATURATION = 0.999

_NT = len(TASK_NAMES)
_NS = len(SENSOR_NAMES)
_LINKS = [SENSOR_FRAMES[n] for n in SENSOR_NAMES]


@dataclass
class WearerRunLog:
    """Arrays of one wearer run, one row per control step (n steps). Per-task columns in
    TASK_NAMES order, per-sensor ones in SENSOR_NAMES order (upper_arm, forearm, handle).

    State at t_k (before the step's command takes effect): t (n,) [s]; q, q_meas (n, 8) true
    and measured joint positions [rad]; hand, intended (n, 3) the person's hand point and where
    the intention puts it [m]; true_wrench, meas_wrench (n, 3, 6) the coupling wrenches and
    the sensors' readings (sensor frames) [N, N m].
    The controller: qd_cmd (n, 8) [rad/s]; m (n, 4) manipulability (the baseline's computed
    after the loop); port_power, port_energy (n, 3) [W, J] (the controller's observer; the
    baseline's integrated here); joint_limited (n,) a joint locked at (or clipped to) its
    stop; held (n, 4) anti-windup re-anchored a task; damping (n,) the passivity factor;
    velocity_scale (n,); task_force (n, 8) (NaN for the baseline); ok (n,).
    Derived after the loop: handle (n, 3) handle position of q [m]; force_base (n, 3, 3) the
    true forces in the base frame [N]; past_limit (n,) q outside its hard stops; wall_distance
    (n,) signed distance to the nearest wall [m] (NaN without walls); input_force (n, 3) the
    force the controller's handle input receives, base frame [N] (this project's: the
    position task force; the baseline's: its handle sensor's reading).
    """

    scenario: WearerScenario
    controller: str
    model: ExoskeletonModel
    max_force: np.ndarray
    t: np.ndarray
    q: np.ndarray
    q_meas: np.ndarray
    hand: np.ndarray
    intended: np.ndarray
    true_wrench: np.ndarray
    meas_wrench: np.ndarray
    qd_cmd: np.ndarray
    m: np.ndarray
    port_power: np.ndarray
    port_energy: np.ndarray
    joint_limited: np.ndarray
    held: np.ndarray
    damping: np.ndarray
    velocity_scale: np.ndarray
    task_force: np.ndarray
    ok: np.ndarray
    wall_time_s: float = 0.0
    errors: list[str] = field(default_factory=list)
    handle: np.ndarray | None = None
    force_base: np.ndarray | None = None
    past_limit: np.ndarray | None = None
    wall_distance: np.ndarray | None = None
    input_force: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        return self.scenario.dt

    @property
    def bounds(self) -> np.ndarray:
        return np.array(self.scenario.base.solver.manipulability_bounds)

    @property
    def force(self) -> np.ndarray:
        """(n, 3) magnitude of each cuff's true force [N]."""
        return np.linalg.norm(self.true_wrench[:, :, :3], axis=2)


def _allocate(n: int) -> dict:
    z, nan = np.zeros, lambda *s: np.full(s, np.nan)
    return dict(
        t=np.arange(n, dtype=float), q=z((n, N_JOINTS)), q_meas=z((n, N_JOINTS)),
        hand=z((n, 3)), intended=z((n, 3)), true_wrench=z((n, _NS, 6)),
        meas_wrench=z((n, _NS, 6)), qd_cmd=z((n, N_JOINTS)), m=nan(n, _NT),
        port_power=z((n, _NS)), port_energy=z((n, _NS)), joint_limited=z(n, dtype=bool),
        held=z((n, _NT), dtype=bool), damping=np.ones(n), velocity_scale=np.ones(n),
        task_force=nan(n, 8), ok=z(n, dtype=bool))


def run_wearer(scenario: WearerScenario, controller: str = "wearer", *,
               model: ExoskeletonModel | None = None, steps: int | None = None) -> WearerRunLog:
    """Run one wearer scenario in closed loop through ``controller`` ("wearer": this
    project's wearer mode, or "baseline") and return its log.

    Args:
        scenario: a validated wearer scenario (a fresh wearer, controller and servo are
            built for the run).
        model: kinematic model (default ``scenario.build_model()``).
        steps: number of control steps (default ``scenario.steps``); fewer shortens the run.
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    model = scenario.build_model() if model is None else model
    ours = controller == "wearer"
    ctl = scenario.build_controller(model) if ours else scenario.build_baseline(model)
    wearer = scenario.build_wearer(model)
    servo = ServoSimulator(model.limits, scenario.base.servo, scenario.start.q)
    dt = scenario.dt
    n = scenario.steps if steps is None else int(steps)
    a = _allocate(n)
    a["t"] *= dt
    lim = model.limits
    lo, hi = lim.safe_lower + 1e-9, lim.safe_upper - 1e-9
    energy = np.zeros(_NS)
    errors: list[str] = []
    st = servo.state()
    t_start = time.perf_counter()
    for k in range(n):
        tk = float(a["t"][k])
        qm, vm = st.position, st.velocity
        meas = wearer.wrenches(st.true_position, st.true_velocity)
        a["q"][k], a["q_meas"][k] = st.true_position, qm
        a["true_wrench"][k], a["meas_wrench"][k] = wearer.last_true_wrenches, meas
        a["hand"][k] = wearer.human_hand_position
        a["intended"][k] = wearer.intended_hand_position(tk)
        if ours:
            r = ctl.step(qm, vm, meas, dt)
            res = r.tpik
            a["m"][k] = res.manipulability
            a["port_energy"][k] = r.port_energy
            a["joint_limited"][k] = bool(res.joint_limited.any())
            a["held"][k] = r.held
            a["damping"][k] = r.damping_factor
            a["velocity_scale"][k] = res.velocity_scale
            a["task_force"][k] = r.task_force
        else:
            r = ctl.step(qm, vm, meas)
            energy += r.port_power * dt
            a["port_energy"][k] = energy
            a["joint_limited"][k] = bool(((qm <= lo) | (qm >= hi)).any())
        qd = r.joint_velocities
        a["port_power"][k] = r.port_power
        a["qd_cmd"][k] = qd
        a["ok"][k] = r.ok
        if not r.ok and len(errors) < 20:
            errors.append(f"t={tk:.2f} s: {r.error}")
        servo.command(qd, tk)
        st = servo.advance(dt)
        wearer.advance(tk, dt)
    wall = time.perf_counter() - t_start
    max_force = np.array([wearer.couplings[s].max_force for s in SENSOR_NAMES])
    log = WearerRunLog(scenario=scenario, controller=controller, model=model,
                       max_force=max_force, wall_time_s=wall, errors=errors, **a)
    _derive(log, ours)
    return log


def _derive(log: WearerRunLog, ours: bool) -> None:
    """Batched forward kinematics of the logged poses; the baseline's indices."""
    model = log.model
    kin = model.evaluate(log.q)
    log.handle = kin.handle_position.copy()
    kin_m = model.evaluate(log.q_meas)  # the wrenches' frames: the sensors' poses at q
    R = kin.frames[:, _LINKS, :3, :3]
    log.force_base = np.einsum("nsij,nsj->nsi", R, log.true_wrench[:, :, :3])
    lim = model.limits
    log.past_limit = ((log.q < lim.lower - 1e-9) | (log.q > lim.upper + 1e-9)).any(axis=1)
    walls = log.scenario.fixtures.walls
    if walls:
        d = np.stack([(log.handle - w.point) @ w.normal for w in walls])
        log.wall_distance = d.min(axis=0)
    else:
        log.wall_distance = np.full(log.n, np.nan)
    if ours:
        log.input_force = log.task_force[:, 1:4].copy()
    else:
        R_m = kin_m.frames[:, _LINKS[-1], :3, :3]
        log.input_force = np.einsum("nij,nj->ni", R_m, log.meas_wrench[:, -1, :3])
        log.m = manipulability_at(model, log.scenario, log.q_meas, kin_m)


def manipulability_at(model: ExoskeletonModel, scenario: WearerScenario, Q: np.ndarray,
                      kin=None) -> np.ndarray:
    """(n, 4) the indices m_i the TPIK solver of ``scenario`` computes at the poses ``Q``
    (n, 8) [rad]: one solver step holding every task where it is (the indices depend on the
    pose alone; no servo model, so nothing is carried from one pose to the next)."""
    kin = model.evaluate(Q) if kin is None else kin
    solver = TpikSolver(model, replace(scenario.base.solver, servo_time_constant=0.0,
                                       servo_max_acceleration=None))
    out = np.full((Q.shape[0], _NT), np.nan)
    for k in range(Q.shape[0]):
        phi = float(kin.sew_angle[k])
        targets = TaskTargets(scapula=float(Q[k, 0]), handle_position=kin.handle_position[k],
                              handle_rotation=kin.handle_rotation[k],
                              sew_angle=phi if math.isfinite(phi) else None)
        out[k] = solver.step(Q[k], targets).manipulability
    return out


# --------------------------------------------------------------------------- metrics
#: Every field of one controller's metrics in a wearer ``summary.json`` (its ``wearer`` and
#: ``baseline`` entries): name -> (unit, meaning). "3 values" are per sensor (upper_arm,
#: forearm, handle), "4 values" per task (scapula, position, rotation, sew); null: not
#: applicable (no wall, no motion, the baseline has no such thing).
WEARER_METRIC_FIELDS: dict[str, tuple[str, str]] = {
    "controller": ("-", "'wearer' (this project's wearer mode) or 'baseline' (one handle "
                   "sensor, 6-D admittance, one damped pseudo-inverse)"),
    "wall_time_s": ("s", "wall time of the closed loop (wearer, controller, servo)"),
    "wall_time_per_step_us": ("us", "wall_time_s / steps"),
    "rms_force": ("N", "RMS over the run of each cuff's true interaction force |f|, 3 values"),
    "peak_force": ("N", "largest |f| per cuff, 3 values"),
    "rms_force_sum": ("N", "the three RMS forces added"),
    "peak_force_sum": ("N", "the three peak forces added"),
    "saturated_steps": ("-", "steps at which a cuff's force was at its coupling's "
                        "max_force (the person pushes no harder: the figures above are "
                        "capped there), 3 values"),
    "lag_s": ("s", "wearer-to-exoskeleton lag: the time shift that maximizes the "
              "cross-correlation of the person's hand velocity and the arm's handle velocity "
              "(within +-0.5 s, refined between samples by a parabola); > 0: the arm "
              "follows late; null if the hand never moves"),
    "path_error_rms": ("m", "RMS of |handle - hand|: the arm's handle point against the "
                       "person's hand point (a fitting error adds its offset)"),
    "path_error_max": ("m", "largest |handle - hand|"),
    "human_tracking_error_max": ("m", "largest |hand - intended|: how far the simulated "
                                 "person's hand strayed from its own plan (the person is "
                                 "not pushed back by the arm, so about 0)"),
    "port_energy_min": ("J", "lowest energy the wearer has put in at each sensor port since "
                        "the start (integral of w . v; < 0: the arm gave energy back), 3 "
                        "values; the tolerance is ENERGY_TOLERANCE = -0.15 J"),
    "port_energy_final": ("J", "the same at the end of the run, 3 values"),
    "damping_factor_max": ("-", "largest damping factor of the passivity controller (1 = it "
                           "never acted; null for the baseline)"),
    "min_manipulability_ratio": ("-", "min over the run of m_i / m_bar_i, 4 values (the "
                                 "baseline's from the solver's indices at its poses); null: "
                                 "no bound"),
    "steps_past_joint_limit": ("-", "steps with a joint outside its hard stops (must be 0)"),
    "joint_limited_steps": ("-", "steps with a joint locked at (baseline: clipped to) its "
                            "stop less the margin"),
    "velocity_limited_steps": ("-", "steps whose command reached a joint velocity limit"),
    "held_steps": ("-", "steps at which anti-windup re-anchored each task, 4 values (null "
                   "for the baseline)"),
    "wall_penetration_max": ("m", "deepest the handle went into a wall (0 if never; null "
                             "without walls)"),
    "wall_entered": ("-", "true if the handle was ever inside a wall by more than 1 nm "
                     "(round-off on the plane is no entry; null without walls)"),
    "wall_push_force_mean": ("N", "mean of the wearer's total true force into the wall (along "
                             "minus its normal) over the steps with the handle within 1 mm "
                             "of it or inside: the push the penetration is measured under; "
                             "null without walls or contact"),
    "wall_release_delay_s": ("s", "anti-windup at the wall: from the first step (after "
                             "contact, the handle within 1 mm of a wall) at which the force "
                             "on the controller's handle input along the wall normal is a "
                             "pull of more than 1 N (this project's: the position task "
                             "force; the baseline's: its handle sensor's reading) to the "
                             "first step at which the handle is 1 um farther from the wall "
                             "than then; null if no contact or no pull"),
    "last_second_force_ptp": ("N", "oscillation: the largest peak-to-peak, over the base "
                              "frame's x, y, z, of each cuff's true force in the last "
                              "second, 3 values"),
    "rejected_steps": ("-", "steps whose input the controller refused (zero velocity)"),
    "all_finite": ("-", "every command, pose and force finite"),
    "errors": ("-", "the controller's first 20 refusal messages"),
}


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _lag(log: WearerRunLog) -> float | None:
    """The cross-correlation lag of handle behind hand (see WEARER_METRIC_FIELDS)."""
    dt = log.dt
    vh = np.gradient(log.hand, dt, axis=0)
    ve = np.gradient(log.handle, dt, axis=0)
    if log.n < 5 or float(np.abs(vh).max()) < 1e-3:
        return None
    smax = min(round(LAG_WINDOW / dt), log.n - 2)
    shifts = np.arange(-smax, smax + 1)
    n = log.n
    # c(s) = sum_k vh[k] . ve[k + s]: the handle's motion s steps after the hand's
    c = np.array([float(np.sum(vh[:n - s] * ve[s:])) if s >= 0
                  else float(np.sum(vh[-s:] * ve[:n + s])) for s in shifts.tolist()])
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < len(c) - 1:
        den = c[i - 1] - 2.0 * c[i] + c[i + 1]
        if den < 0.0:
            frac = 0.5 * (c[i - 1] - c[i + 1]) / den
    return float((shifts[i] + frac) * dt)


def _release_delay(log: WearerRunLog) -> float | None:
    walls = log.scenario.fixtures.walls
    if not walls:
        return None
    d = log.wall_distance
    contact = np.flatnonzero(d < 1e-3)
    if not contact.size:
        return None
    # the wall nearest the handle at first contact: its normal
    k0 = int(contact[0])
    w = min(walls, key=lambda w: abs(w.distance(log.handle[k0])))
    fn = log.input_force @ w.normal
    pull = np.flatnonzero(fn[k0:] > RELEASE_FORCE)
    if not pull.size:
        return None
    kr = k0 + int(pull[0])
    away = np.flatnonzero(d[kr + 1:] > d[kr] + RELEASE_DISTANCE)
    return None if not away.size else float((away[0] + 1) * log.dt)


def _push_force(log: WearerRunLog) -> float | None:
    walls = log.scenario.fixtures.walls
    if not walls:
        return None
    contact = log.wall_distance < 1e-3
    if not contact.any():
        return None
    k0 = int(np.flatnonzero(contact)[0])
    w = min(walls, key=lambda w: abs(w.distance(log.handle[k0])))
    return float(np.mean(-(log.force_base.sum(axis=1) @ w.normal)[contact]))


def summarize_wearer(log: WearerRunLog) -> dict:
    """One controller's metrics (:data:`WEARER_METRIC_FIELDS`) of a wearer run."""
    F = log.force
    rms = np.sqrt(np.mean(F * F, axis=0))
    peak = F.max(axis=0)
    err = np.linalg.norm(log.handle - log.hand, axis=1)
    tail = log.t >= log.t[-1] + log.dt - OSCILLATION_WINDOW - 1e-9
    ptp = np.ptp(log.force_base[tail], axis=0).max(axis=1)
    bounds = log.bounds
    ratio = [None if b <= 0.0 or not np.isfinite(log.m[:, i]).any()
             else _f(np.nanmin(log.m[:, i]) / b) for i, b in enumerate(bounds)]
    ours = log.controller == "wearer"
    vmax = log.model.limits.max_velocity
    walls = bool(log.scenario.fixtures.walls)
    dmin = float(np.nanmin(log.wall_distance)) if walls else math.nan
    finite = bool(np.isfinite(log.qd_cmd).all() and np.isfinite(log.q).all()
                  and np.isfinite(log.true_wrench).all())
    return {
        "controller": log.controller,
        "wall_time_s": log.wall_time_s,
        "wall_time_per_step_us": 1e6 * log.wall_time_s / max(log.n, 1),
        "rms_force": rms.tolist(),
        "peak_force": peak.tolist(),
        "rms_force_sum": float(rms.sum()),
        "peak_force_sum": float(peak.sum()),
        "saturated_steps": (F >= SATURATION * log.max_force).sum(axis=0).tolist(),
        "lag_s": _lag(log),
        "path_error_rms": float(np.sqrt(np.mean(err * err))),
        "path_error_max": float(err.max()),
        "human_tracking_error_max": float(np.linalg.norm(log.hand - log.intended,
                                                         axis=1).max()),
        "port_energy_min": log.port_energy.min(axis=0).tolist(),
        "port_energy_final": log.port_energy[-1].tolist(),
        "damping_factor_max": float(log.damping.max()) if ours else None,
        "min_manipulability_ratio": ratio,
        "steps_past_joint_limit": int(np.count_nonzero(log.past_limit)),
        "joint_limited_steps": int(np.count_nonzero(log.joint_limited)),
        "velocity_limited_steps": int(np.count_nonzero(
            (np.abs(log.qd_cmd) / vmax).max(axis=1) >= 0.999)),
        "held_steps": log.held.sum(axis=0).tolist() if ours else None,
        "wall_penetration_max": max(0.0, -dmin) if walls else None,
        "wall_entered": bool(dmin < -WALL_TOLERANCE) if walls else None,
        "wall_push_force_mean": _push_force(log),
        "wall_release_delay_s": _release_delay(log),
        "last_second_force_ptp": ptp.tolist(),
        "rejected_steps": int(np.count_nonzero(~log.ok)),
        "all_finite": finite,
        "errors": list(log.errors),
    }


# --------------------------------------------------------------------------- summary.json
#: The top-level fields of a wearer ``summary.json`` (the metrics of each controller are in
#: WEARER_METRIC_FIELDS): name -> (unit, meaning).
WEARER_SUMMARY_FIELDS: dict[str, tuple[str, str]] = {
    "scenario": ("-", "scenario name (the results folder)"),
    "kind": ("-", "'wearer': a wearer scenario (config/wearer_*.yaml)"),
    "description": ("-", "scenario description (from the YAML file)"),
    "steps": ("-", "number of control steps"),
    "dt": ("s", "control period"),
    "duration_s": ("s", "simulated time, steps x dt"),
    "intention": ("-", "the wearer's intention (a named case or 'intention')"),
    "intention_duration_s": ("s", "duration of the intention's segments (holds included)"),
    "coupling_stiffness": ("N/m", "translational stiffness of each cuff's coupling, 3 values"),
    "length_error": ("m", "fitting error of the passive lengths (scapula, upper_arm, forearm, "
                     "hand): the person's minus the arm's, 4 values"),
    "sensor_noise_std": ("N, N m", "white noise std per force and per torque component"),
    "sensor_bias_max": ("N, N m", "largest |bias| of a force and of a torque component"),
    "sensor_time_constant": ("s", "first-order lag of the sensors (0: none)"),
    "servo_time_constant": ("s", "the simulated servo's first-order lag"),
    "solver_servo_time_constant": ("s", "the lag the solver is told (solver.servo_time_"
                                   "constant)"),
    "fixtures": ("-", "names of the virtual fixtures"),
    "controllers": ("-", "the controllers run: 'wearer' and, with baseline: true, 'baseline'"),
    "wearer": ("-", "this project's wearer mode: the metrics below"),
    "baseline": ("-", "the baseline with the same wearer: the metrics below (null if not run)"),
    "rms_force_ratio": ("-", "this project's RMS force over the baseline's, per cuff (3 "
                        "values) and summed (4th); < 1: this project is lighter to wear "
                        "(null without a baseline)"),
    "output_time_s": ("s", "wall time spent writing the CSV logs and figures"),
}


def wearer_summary(scenario: WearerScenario, logs: dict[str, WearerRunLog]) -> dict:
    """The ``summary.json`` of a wearer scenario from its logs by controller name (the
    fields of WEARER_SUMMARY_FIELDS; ``output_time_s`` is added by the writer)."""
    main = logs.get("wearer") or next(iter(logs.values()))
    wearer = scenario.build_wearer(main.model)
    fx = wearer.effects
    bias = np.zeros((_NS, 6)) if fx.bias is None else np.abs(fx.bias)
    metrics = {name: summarize_wearer(log) for name, log in logs.items()}
    ratio = None
    if "wearer" in metrics and "baseline" in metrics:
        a, b = metrics["wearer"], metrics["baseline"]
        ratio = [_f(x / y) if y > 0 else None for x, y in
                 zip([*a["rms_force"], a["rms_force_sum"]],
                     [*b["rms_force"], b["rms_force_sum"]], strict=True)]
    return {
        "scenario": scenario.name,
        "kind": "wearer",
        "description": scenario.description,
        "steps": main.n,
        "dt": scenario.dt,
        "duration_s": main.n * scenario.dt,
        "intention": wearer.intention.name,
        "intention_duration_s": wearer.intention.duration,
        "coupling_stiffness": [wearer.couplings[s].stiffness for s in SENSOR_NAMES],
        "length_error": list(wearer.length_error),
        "sensor_noise_std": [fx.force_noise_std, fx.torque_noise_std],
        "sensor_bias_max": [float(bias[:, :3].max()), float(bias[:, 3:].max())],
        "sensor_time_constant": fx.time_constant,
        "servo_time_constant": scenario.base.servo.time_constant,
        "solver_servo_time_constant": scenario.base.solver.servo_time_constant,
        "fixtures": list(scenario.fixtures.names),
        "controllers": list(logs),
        "wearer": metrics.get("wearer"),
        "baseline": metrics.get("baseline"),
        "rms_force_ratio": ratio,
    }
