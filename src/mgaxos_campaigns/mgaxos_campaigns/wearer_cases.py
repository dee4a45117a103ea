"""Case generation of the wearer campaign (issue 23): the person inside the arm drives it.

Case ``i`` of seed ``K`` is drawn from its own generator ``numpy.random.default_rng([K, i])``
(:func:`make_wearer_case`), so any one can be replayed alone (``mgaxos-campaign --seed K
--wearer-replay i``). A case is a simulated wearer (:class:`mgaxos_servo_sim.wearer.
SimulatedWearer`) with a random intention, fitting error, cuff stiffness and sensor effects,
strapped into the arm in wearer mode (:class:`mgaxos_kinematics.wearer.WearerController`)
driving a lagging servo (:class:`mgaxos_servo_sim.servo.ServoSimulator`); it is run by
:mod:`.wearer_trajectories`. Families (the intention):

* ``reach``: from a random start configuration (as the trajectory campaign draws them, 3 deg
  inside the safe range), one to three minimum-jerk reaches to random reachable hand targets
  (the hand of a configuration part of the way to another random one, in half of them with
  that configuration's orientation and SEW angle, else holding them), each followed by a
  hold; in a fifth of the cases hand-to-mouth or an overhead reach instead, and in some a
  wall across the first reach's path (the wearer pushes through where the arm may not go);
* ``boundary``: from a fairly straight arm (elbow 6-45 deg, as the trajectory campaign's
  boundary family), ``boundary_reach`` along a direction near the shoulder-hand line to an
  elbow flexion of 3-15 deg: past the arm's manipulability bound (m2 = 0.02 at about
  12.5 deg), within the wearer's reach; held, in half the cases then back;
* ``past_reach``: the same with the wearer's upper arm and forearm 3-8 mm longer than the
  exoskeleton's and an elbow of 3-5 deg: the hand target lies at least 2 mm beyond what the
  exoskeleton reaches with the hand orientation held (redrawn otherwise), so the wearer keeps
  pulling at a straight arm;
* ``fig4_type2`` / ``fig4_wrist``: reaches ending at, passing through, or leaving and coming
  back to the handle position of the Fig. 4 near-singular poses (common.FIG4_POSES_DEG) with
  the pose's orientation and SEW angle, from the trajectory campaign's starts around each
  pose (the pose itself, or the handle 8 or 16 cm away, by IK; cases._fig4_starts);
* ``wall``: ``wall_push`` in a random direction through a plane 3-12 cm from the start hand
  to 1-10 cm past it, held (a sustained push), the same plane a wall fixture of the
  controller; in half the cases the wearer then pulls back.

Every case draws its cuff stiffness per cuff (log-uniform 1-10 kN/m, damping 5-15 ms of
it), a fitting error of each passive length (+/-5 mm), sensor effects on 40 % (white noise up
to 1 N / 0.05 N m, in half of those a constant bias, in half a 2-20 ms lag), the servo lag
(0 in a fifth, else 2-20 ms; the solver is told it, TpikConfig.servo_time_constant) with
position noise on a tenth, bound set A or B, the default priority or (a fifth) position and
rotation swapped, and the scapula in admittance or held. Units SI, angles rad, base frame 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_servo_sim.wearer import DEFAULT_COUPLINGS, LENGTH_NAMES, human_arm_model
from mgaxos_servo_sim.wearer_cases import boundary_reach, hand_to_mouth, overhead_reach, wall_push
from mgaxos_servo_sim.wearer_intention import Intention, IntentionError, Segment

from .cases import _fig4_starts
from .common import (
    BOUND_SETS,
    DT,
    FIG4_POSES_DEG,
    PRIORITY_SWAPPED,
    _loguniform,
    _model,
    _random_configuration,
    _unit,
)

__all__ = ["WEARER_FAMILIES", "WearerCase", "make_wearer_case"]

WEARER_FAMILIES = ("reach", "boundary", "past_reach", "fig4_type2", "fig4_wrist", "wall")
_WEARER_FAMILY_P = (0.3, 0.15, 0.1, 0.15, 0.1, 0.2)
#: Cuff stiffness range [N/m] (soft tissue, issue 23 section 4) and damping ratio d/k [s].
STIFFNESS_RANGE = (1000.0, 10000.0)
DAMPING_RATIO_RANGE = (0.005, 0.015)
#: Fitting error of each passive length [m] (uniform within +/-).
FITTING_ERROR = 0.005
#: Longest servo lag drawn [s].
MAX_SERVO_LAG = 0.02
#: Simulated time after the intention's end [s], and the run's bounds [steps].
TAIL_S = 0.5
MIN_STEPS, MAX_STEPS = 150, 500
_DRAW_TRIES = 8


@dataclass
class WearerCase:
    """One case of the wearer campaign: what to build and how it was drawn.

    Attributes:
        index, seed: identity (the case is a function of both).
        family, variant: see the module docstring (variant: the family's sub-kind).
        steps: control steps at DT; q0: (8,) start configuration [rad] of arm and wearer.
        intention: the wearer's Intention (built on the wearer's own arm).
        length_error: (4,) fitting error [m] (LENGTH_NAMES order).
        couplings: sensor name -> {"stiffness" [N/m], "damping" [N s/m]} (the other fields
            of mgaxos_servo_sim.wearer.DEFAULT_COUPLINGS).
        effects: SensorEffects fields, or None (ideal sensors).
        servo: ServoConfig fields; servo_lag: its time constant [s] (the solver is told it).
        bound_set, bounds: "A" / "B" and the m_bar_i (TASK_NAMES order).
        priority: the solver's task order; priority_kind "default" or "swapped".
        scapula_mode: AdmittanceConfig.scapula_mode ("admittance" or "hold").
        fixtures: fixtures_from_dict entries (walls), possibly empty.
        notes: drawn values for the report.
    """

    index: int
    seed: int
    family: str
    variant: str
    steps: int
    q0: np.ndarray
    intention: Intention
    length_error: tuple[float, ...]
    couplings: dict[str, dict[str, float]]
    effects: dict[str, Any] | None
    servo: dict[str, Any]
    servo_lag: float
    bound_set: str
    bounds: tuple[float, ...]
    priority: tuple[str, ...]
    priority_kind: str
    scapula_mode: str
    fixtures: list[dict] = field(default_factory=list)
    notes: dict = field(default_factory=dict)

    def coupling_objects(self) -> dict:
        """The CuffCoupling of each sensor (the defaults with the drawn stiffness, damping)."""
        return {n: replace(DEFAULT_COUPLINGS[n], **c) for n, c in self.couplings.items()}

    def describe(self) -> dict:
        """A JSON-ready description (for --wearer-replay and the report)."""
        return {
            "family": self.family, "variant": self.variant, "steps": self.steps,
            "q0_deg": np.round(np.degrees(self.q0), 4).tolist(),
            "intention": self.intention.to_dict(),
            "length_error_mm": [round(1e3 * e, 3) for e in self.length_error],
            "couplings": self.couplings, "effects": self.effects, "servo": self.servo,
            "bound_set": self.bound_set, "priority": list(self.priority),
            "scapula_mode": self.scapula_mode, "fixtures": self.fixtures, "notes": self.notes,
        }


def _hand(model: ExoskeletonModel, q: np.ndarray):
    """Handle position [m], rotation, SEW angle [rad] (None where undefined), shoulder S."""
    kin = model.evaluate(q[None])
    phi = float(kin.sew_angle[0])
    return (kin.handle_position[0].copy(), kin.handle_rotation[0].copy(),
            phi if math.isfinite(phi) else None, kin.frames[0, 2, :3, 3].copy())


def _duration(rng, distance: float) -> float:
    """A reach's duration [s] for a hand ``distance`` [m]: a mean speed of 0.15-0.5 m/s,
    within [0.6, 2.5] s."""
    return float(min(2.5, max(0.6, distance / rng.uniform(0.15, 0.5))))


def _reach_targets(rng, model, q0: np.ndarray, notes: dict) -> tuple[list[Segment], list]:
    """One to three reaches to random reachable hand targets, each with a hold; the hand
    positions passed through (start first)."""
    segments: list[Segment] = []
    q, total = q0, 0.0
    points = [_hand(model, q0)[0]]
    for _ in range(int(rng.integers(1, 4))):
        q_to = q + rng.uniform(0.2, 1.0) * (_random_configuration(rng, model) - q)
        p, R, phi, _ = _hand(model, q_to)
        dur = _duration(rng, float(np.linalg.norm(p - points[-1])))
        hold = float(rng.uniform(0.2, 1.0))
        if rng.random() < 0.5:
            seg = Segment.reach(dur, to=tuple(p), rotation=R, sew_angle=phi)
        else:
            seg = Segment.reach(dur, to=tuple(p))
        segments += [seg, Segment.hold(hold)]
        points.append(p)
        q, total = q_to, total + dur + hold
        if total > 3.0:
            break
    notes["reaches"] = len(points) - 1
    return segments, points


def _wall_across(rng, a: np.ndarray, b: np.ndarray) -> dict | None:
    """A wall fixture across the segment a -> b [m] (None if it is too short): a plane part
    of the way along it, tilted up to about 30 deg, its free side toward a."""
    d = b - a
    n = float(np.linalg.norm(d))
    if n < 0.05:
        return None
    u = d / n + 0.5 * rng.normal(size=3) / math.sqrt(3.0)
    u /= np.linalg.norm(u)
    if float(u @ d) <= 0.0:
        u = d / n
    point = a + rng.uniform(0.3, 0.7) * d
    return {"type": "wall", "point": point.tolist(), "normal": (-u).tolist()}


def _draw_reach(rng, model, human, q0, notes):
    """The reach family: (intention, variant, fixtures)."""
    r = rng.random()
    if r < 0.2:
        name = "hand_to_mouth" if r < 0.1 else "overhead_reach"
        build = hand_to_mouth if name == "hand_to_mouth" else overhead_reach
        intention = build(human, q0, duration=float(rng.uniform(1.2, 2.5)),
                          hold=float(rng.uniform(0.3, 1.0)),
                          return_to_start=bool(rng.random() < 0.5))
        return intention, name, []
    segments, points = _reach_targets(rng, model, q0, notes)
    fixtures = []
    if rng.random() < 0.25:
        wall = _wall_across(rng, points[0], points[1])
        if wall is not None:
            fixtures.append(wall)
    variant = "targets+wall" if fixtures else "targets"
    return Intention(tuple(segments), "random_reaches"), variant, fixtures


def _outward(rng, model, q0: np.ndarray, spread: float = 0.3) -> np.ndarray:
    """A unit direction near the shoulder -> hand line of q0."""
    p, _, _, S = _hand(model, q0)
    d = (p - S) / np.linalg.norm(p - S) + spread * rng.normal(size=3) / math.sqrt(3.0)
    return d / np.linalg.norm(d)


def _beyond_reach(model, q0: np.ndarray, target: np.ndarray) -> float:
    """How far [m] the hand ``target`` lies beyond what the arm reaches with the hand
    orientation of q0 held: |target - h - S| - (Lu + Lf), h = H - W the hand offset of q0
    (as boundary_reach places its target). > 0: out of the arm's reach."""
    kin = model.evaluate(q0[None])
    F = kin.frames[0]
    h = kin.handle_position[0] - F[6, :3, 3]
    reach = model.lengths.upper_arm + model.lengths.forearm
    return float(np.linalg.norm(target - h - F[2, :3, 3])) - reach


#: A past_reach target lies at least this far beyond the arm's reach [m].
MIN_BEYOND = 0.002


def _draw_boundary(rng, model, human, q0, family, notes):
    elbow = float(rng.uniform(3.0, 15.0) if family == "boundary" else rng.uniform(3.0, 5.0))
    direction = _outward(rng, model, q0)
    back = bool(rng.random() < 0.5)
    intention = boundary_reach(human, q0, direction=tuple(direction), elbow_deg=elbow,
                               duration=float(rng.uniform(1.0, 2.5)),
                               hold=float(rng.uniform(0.5, 1.5)), return_to_start=back)
    notes["elbow_deg"] = elbow
    beyond = _beyond_reach(model, q0, np.array(intention.segments[0].to))
    notes["beyond_reach_m"] = beyond
    if family == "past_reach" and beyond < MIN_BEYOND:
        raise IntentionError(f"past_reach: the target is {beyond:.4f} m beyond the arm's "
                             "reach, not past it")
    return intention, "back" if back else "held", []


def _draw_fig4(rng, model, family, notes):
    """(q0, intention, variant) of a Fig. 4 family."""
    starts = _fig4_starts(model, family)
    q4 = np.radians(FIG4_POSES_DEG[family])
    p4, R4, phi4, _ = _hand(model, q4)
    r = rng.random()
    if r < 0.25 or len(starts) < 2:
        q0, off = starts[0]
        away = 0.05 + 0.1 * rng.random()
        p1 = p4 + away * _unit(rng)
        d1 = _duration(rng, away)
        segs = [Segment.reach(d1, to=tuple(p1), rotation=R4, sew_angle=phi4),
                Segment.hold(float(rng.uniform(0.1, 0.5))),
                Segment.reach(d1, to=tuple(p4), rotation=R4, sew_angle=phi4),
                Segment.hold(float(rng.uniform(0.5, 1.5)))]
        variant = "from_pose_and_back"
    else:
        q0, off = starts[int(rng.integers(1, len(starts)))]
        p0 = _hand(model, q0)[0]
        if r < 0.6:
            end, variant = p4, "ending_at"
        else:
            end, variant = p4 + rng.uniform(0.3, 1.0) * (p4 - p0), "through"
        segs = [Segment.reach(_duration(rng, float(np.linalg.norm(end - p0))), to=tuple(end),
                              rotation=R4, sew_angle=phi4),
                Segment.hold(float(rng.uniform(0.5, 1.5)))]
    notes["start_offset_m"] = np.asarray(off).tolist()
    return np.asarray(q0, dtype=float).copy(), Intention(tuple(segs), family), variant


def _draw_wall(rng, model, human, q0, notes):
    p0 = _hand(model, q0)[0]
    d = _unit(rng)
    gap, depth = float(rng.uniform(0.03, 0.12)), float(rng.uniform(0.01, 0.1))
    point = p0 + gap * d
    back = bool(rng.random() < 0.5)
    intention = wall_push(human, q0, point=tuple(point), normal=tuple(-d), depth=depth,
                          duration=float(rng.uniform(0.8, 2.0)),
                          hold=float(rng.uniform(1.0, 2.0)), return_to_start=back)
    notes.update(wall_gap_m=gap, push_depth_m=depth)
    fixtures = [{"type": "wall", "point": point.tolist(), "normal": (-d).tolist()}]
    return intention, "push_and_back" if back else "push", fixtures


def _draw_person(rng, family: str) -> tuple[tuple[float, ...], dict, dict | None]:
    """Fitting error (4,) [m], couplings and sensor effects of the wearer."""
    err = rng.uniform(-FITTING_ERROR, FITTING_ERROR, size=len(LENGTH_NAMES))
    if family == "past_reach":  # a longer arm than the exoskeleton's
        i_u, i_f = LENGTH_NAMES.index("upper_arm"), LENGTH_NAMES.index("forearm")
        err[i_u], err[i_f] = rng.uniform(0.003, 0.008, size=2)
    couplings = {}
    for name in DEFAULT_COUPLINGS:
        k = _loguniform(rng, *STIFFNESS_RANGE)
        couplings[name] = {"stiffness": k, "damping": k * float(rng.uniform(*DAMPING_RATIO_RANGE))}
    effects = None
    if rng.random() < 0.4:
        effects = {"force_noise_std": float(rng.uniform(0.0, 1.0)),
                   "torque_noise_std": float(rng.uniform(0.0, 0.05)),
                   "seed": int(rng.integers(2**31))}
        if rng.random() < 0.5:
            bias = rng.normal(size=(3, 6)) * np.array([1.0] * 3 + [0.05] * 3)
            effects["bias"] = bias.tolist()
        if rng.random() < 0.5:
            effects["time_constant"] = float(rng.uniform(0.002, 0.02))
    return tuple(float(e) for e in err), couplings, effects


def _draw_control(rng, index: int) -> dict[str, Any]:
    """Servo, solver and admittance settings of a case."""
    lag = 0.0 if rng.random() < 0.2 else float(rng.uniform(0.002, MAX_SERVO_LAG))
    servo: dict[str, Any] = {"rate_hz": 1000.0, "time_constant": lag, "seed": int(index),
                             "command_timeout": 0.1}
    if rng.random() < 0.1:
        servo.update(noise_std=1e-5, velocity_noise_std=1e-4)
    bound_set = "A" if rng.random() < 0.5 else "B"
    swapped = rng.random() < 0.2
    return {
        "servo": servo, "servo_lag": lag, "bound_set": bound_set,
        "bounds": tuple(BOUND_SETS[bound_set]),
        "priority": tuple(PRIORITY_SWAPPED) if swapped else tuple(TASK_NAMES),
        "priority_kind": "swapped" if swapped else "default",
        "scapula_mode": "hold" if rng.random() < 0.25 else "admittance",
    }


def _draw_intention(rng, model, human, family: str, notes: dict):
    """(q0, intention, variant, fixtures) of a family; IntentionError if the draw is not
    one the wearer can plan (the caller draws again)."""
    if family.startswith("fig4"):
        q0, intention, variant = _draw_fig4(rng, model, family, notes)
        fixtures: list = []
    else:
        q0 = _random_configuration(rng, model, (6.0, 45.0) if family in ("boundary",
                                                                          "past_reach")
                                   else (10.0, 130.0))
        if family == "reach":
            intention, variant, fixtures = _draw_reach(rng, model, human, q0, notes)
        elif family == "wall":
            intention, variant, fixtures = _draw_wall(rng, model, human, q0, notes)
        else:
            intention, variant, fixtures = _draw_boundary(rng, model, human, q0, family, notes)
    intention.plan(human, q0)  # the reach and range checks of the wearer's own arm
    return q0, intention, variant, fixtures


def make_wearer_case(seed: int, index: int, model: ExoskeletonModel | None = None) -> WearerCase:
    """Draw case ``index`` of the wearer campaign with ``seed`` (a pure function of both).

    The draws come in a fixed order from one generator (family, the person, control
    settings, the intention, redrawn up to 8 times when the wearer's arm cannot plan it, then
    a hold): reordering them changes every case.
    """
    model = _model() if model is None else model
    rng = np.random.default_rng([int(seed), int(index)])
    family = WEARER_FAMILIES[int(rng.choice(len(WEARER_FAMILIES), p=_WEARER_FAMILY_P))]
    length_error, couplings, effects = _draw_person(rng, family)
    control = _draw_control(rng, index)
    human = human_arm_model(model, length_error)
    redrawn: list[str] = []
    for _ in range(_DRAW_TRIES):
        notes: dict[str, Any] = {}
        try:
            q0, intention, variant, fixtures = _draw_intention(rng, model, human, family,
                                                               notes)
            break
        except ValueError as exc:  # IntentionError, or the IK of a named case
            redrawn.append(f"{type(exc).__name__}: {str(exc)[:120]}")
    else:  # keeps the case a function of (seed, index) all the same
        q0 = _random_configuration(rng, model)
        intention, variant, fixtures = Intention((Segment.hold(2.0),), "hold"), "hold", []
    if redrawn:
        notes["redrawn"] = redrawn
    steps = int(min(MAX_STEPS, max(MIN_STEPS, math.ceil((intention.duration + TAIL_S) / DT))))
    return WearerCase(index=int(index), seed=int(seed), family=family, variant=variant,
                      steps=steps, q0=np.asarray(q0, dtype=float), intention=intention,
                      length_error=length_error, couplings=couplings, effects=effects,
                      fixtures=fixtures, notes=notes, **control)
