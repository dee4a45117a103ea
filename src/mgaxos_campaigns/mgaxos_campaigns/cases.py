"""Case generation of the trajectory campaign: trajectory ``i`` of seed ``K`` is drawn from its own
generator ``numpy.random.default_rng([K, i])`` (:func:`make_case`), so any one can be replayed
alone; :func:`prepare` turns it into the runner's scenario and start state."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.ik import IkResult, solve_ik
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_trajectory import primitives as prim
from mgaxos_trajectory.scenario import StartState, parse_scenario

from .circle import CircularMove
from .common import (
    _CACHE,
    _FAMILY_P,
    _LENGTHS,
    BOUND_SETS,
    DT,
    FAMILIES,
    FIG4_POSES_DEG,
    PRIORITY_SWAPPED,
    _loguniform,
    _model,
    _perpendicular,
    _random_configuration,
    _unit,
)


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



def _draw_start(rng, model: ExoskeletonModel, family: str, notes: dict):
    """The start configuration q0 [rad] and the targets the family holds (Fig. 4 families:
    the pose's handle position p4 [m], rotation R, SEW angle phi and scapula xi [rad])."""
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
    return np.asarray(q0, dtype=float), hold_targets


def _step_errors(rng, p0, R0, phi0: float, xi0: float, notes: dict):
    """The start targets: the start pose's task values, in a fifth of the cases off it (a step
    error at the start) [m, rad]."""
    p_s, R_s, phi_s, xi_s = p0.copy(), R0.copy(), phi0, xi0
    if rng.random() < 0.2:
        p_s = p_s + rng.normal(scale=0.015, size=3)
        R_s = so3.exp(rng.normal(scale=math.radians(5.0), size=3)) @ R_s
        phi_s = so3.wrap_angle(phi_s + math.radians(rng.normal(scale=20.0)))
        xi_s = xi_s + math.radians(rng.normal(scale=3.0))
        notes["step_errors"] = True
    return p_s, R_s, phi_s, xi_s


def _path_geometry(rng, model: ExoskeletonModel, family: str, p0, p_s, S, W, hold_targets,
                   notes: dict) -> tuple[np.ndarray, float, float]:
    """Direction d (unit), line length and circle radius [m] of the handle path of a family
    (S, W: shoulder and wrist positions at the start, base frame 0)."""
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
    return d, length, radius


def _draw_path(rng, family: str, shape: str, steps: int, d, length: float, radius: float,
               p_s, speed: float, notes: dict) -> tuple[dict[str, Any], dict | None]:
    """The position task (a line, or a hold replaced by the circle) and the CircularMove
    arguments (None for a line); speed [m/s], lengths [m]."""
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
        return position, None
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
    return {"type": "hold"}, circle


def _draw_other_tasks(rng, fig4: bool, R_s, tasks: dict[str, Any]) -> None:
    """The scapula, rotation and SEW tasks (off, held, ramped, the rhythm, a slerp) into
    ``tasks``; the Fig. 4 families mostly hold the pose's."""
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


def _draw_solver_servo(rng, index: int):
    """Bound set, priority order and servo of a case: (bound_set, bounds, priority, priority
    kind, servo mapping, servo kind)."""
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
    return bound_set, bounds, priority, pkind, servo, skind


def _servo_lag(servo: dict) -> dict:
    """The servo's lag as the solver is told it (from the servo's datasheet, as a user would
    configure it): its time constant [s] and acceleration limit [rad/s^2]."""
    lag: dict[str, Any] = {}
    if servo.get("time_constant"):
        lag["servo_time_constant"] = servo["time_constant"]
    if servo.get("max_acceleration") is not None:
        lag["servo_max_acceleration"] = servo["max_acceleration"]
    return lag


def make_case(seed: int, index: int, model: ExoskeletonModel | None = None) -> CaseSpec:
    """Draw trajectory ``index`` of the campaign with ``seed`` (pure function of both).

    The draws come in a fixed order from one generator (family, shape, steps, start, step
    errors, speed, path, other tasks, solver, servo): reordering them changes every case.
    """
    model = _model() if model is None else model
    rng = np.random.default_rng([int(seed), int(index)])
    family = FAMILIES[int(rng.choice(len(FAMILIES), p=_FAMILY_P))]
    shape = "line" if rng.random() < 0.5 else "circle"
    steps = int(rng.integers(100, 301))
    notes: dict[str, Any] = {}

    # -- start configuration and the targets held by the family
    q0, hold_targets = _draw_start(rng, model, family, notes)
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
    p_s, R_s, phi_s, xi_s = _step_errors(rng, p0, R0, phi0, xi0, notes)

    # -- the handle path
    speed = _loguniform(rng, 0.005, 0.5)
    notes["speed_m_s"] = speed
    d, length, radius = _path_geometry(rng, model, family, p0, p_s, S, W, hold_targets, notes)
    position, circle = _draw_path(rng, family, shape, steps, d, length, radius, p_s, speed,
                                  notes)

    # -- the other tasks, solver and servo
    tasks: dict[str, Any] = {"position": position}
    _draw_other_tasks(rng, family.startswith("fig4"), R_s, tasks)
    bound_set, bounds, priority, pkind, servo, skind = _draw_solver_servo(rng, index)

    raw = {
        "name": f"campaign_{seed}_{index}",
        "description": f"campaign seed {seed} trajectory {index}: {family} {shape}",
        "duration": steps * DT,
        "lengths": {**_LENGTHS, "allow_out_of_range": True},
        "solver": {"dt": DT, "gain": 10.0, "priority": priority,
                   "manipulability_bounds": bounds, "transition_bounds": list(bounds),
                   **_servo_lag(servo)},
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
