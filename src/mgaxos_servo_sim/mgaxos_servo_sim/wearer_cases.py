"""Named intentions of the simulated wearer (issue 23, section 4).

Each builder takes an arm model and the start joint angles [rad] (the exoskeleton's, or the
wearer's arm from :func:`.wearer.human_arm_model` to place targets by the wearer's own reach)
and returns an :class:`~.wearer_intention.Intention` with absolute targets, base frame 0 (z0
up, -y0 forward, the right arm at x < 0; the shoulder S is about 0.2 m lateral of the origin):

================  ===========================================================================
free_reaching     reaches between hand targets (default FREE_REACH_OFFSETS from the start
                  hand), each followed by a hold, and back to the start
hand_to_mouth     the hand to the mouth (default MOUTH_OFFSET from the shoulder), a hold, back
overhead_reach    the hand above the head (default OVERHEAD_OFFSET from the shoulder), a hold,
                  back
boundary_reach    the arm all but straight along ``direction`` from the shoulder (elbow flexed
                  ``elbow_deg``, default 8 deg), past the exoskeleton's manipulability bound
                  but within the wearer's reach; held there. Forward at shoulder height
                  from the ready pose (the defaults), the arm's m2 falls to its bound 0.02
                  at about 12.5 deg of elbow flexion and to 0.015 at 8 deg
wall_push         a reach through a plane (default 10 cm medial of the start hand, facing it)
                  to ``depth`` (default 5 cm) past it, held there: a sustained push
================  ===========================================================================

Hand-to-mouth and overhead reaches also turn the hand and swing the elbow to a posture that
reaches the target within the joint limits (the joint configuration nearest the start pose
from :func:`mgaxos_kinematics.ik.solve_ik`, scapula held): holding the start orientation there
would need a wrist past its stops. The other cases hold the hand orientation and SEW angle.

For scenario files, :func:`intention_from_dict` reads ``{case: hand_to_mouth, <options>}``
(the builder's keyword arguments) or an explicit ``{segments: [...]}``
(:meth:`Intention.from_dict`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from mgaxos_kinematics.ik import DEFAULT_SEEDS_DEG, IkFailed, solve_ik
from mgaxos_kinematics.model import ExoskeletonModel, as_configuration
from mgaxos_kinematics.tasks import TaskTargets

from .wearer_intention import Intention, IntentionError, Segment, _vec3

__all__ = [
    "FREE_REACH_OFFSETS",
    "INTENTIONS",
    "MOUTH_OFFSET",
    "OVERHEAD_OFFSET",
    "WALL_DISTANCE",
    "boundary_reach",
    "free_reaching",
    "hand_to_mouth",
    "intention_from_dict",
    "overhead_reach",
    "wall_push",
]

#: Default free-reaching targets, from the start hand [m]: up and in, forward and out, in and
#: down; from the ready pose (dh.READY_POSE, hand 0.60 m from the shoulder) they lie 0.47 to
#: 0.62 m from it, clear of the workspace boundary.
FREE_REACH_OFFSETS = ((0.12, 0.05, 0.15), (-0.05, -0.05, 0.10), (0.08, 0.10, -0.05))
#: The hand point at the mouth, from the shoulder S [m]: 15 cm medial (+x), 22 cm forward
#: (-y), 20 cm up; within the elbow's 135 deg stop for the paper's lengths (~128 deg there).
MOUTH_OFFSET = (0.15, -0.22, 0.20)
#: The hand above the head, from the shoulder [m]: 55 cm up, 15 cm forward, 5 cm medial.
OVERHEAD_OFFSET = (0.05, -0.15, 0.55)
#: Default distance of the wall in front of the start hand [m].
WALL_DISTANCE = 0.10


def _start(model: ExoskeletonModel, start_q):
    if not isinstance(model, ExoskeletonModel):
        raise IntentionError(f"model must be an ExoskeletonModel, got {type(model).__name__}")
    try:
        q = as_configuration(start_q, "start_q")
    except ValueError as exc:
        raise IntentionError(str(exc)) from None
    kin = model.evaluate(q[None])
    phi = float(kin.sew_angle[0])
    return (q, kin.handle_position[0].copy(), kin.handle_rotation[0].copy(),
            phi if math.isfinite(phi) else None, kin.frames[0, 2, :3, 3].copy())


def _back(p0, R0, phi0, duration: float) -> Segment:
    """The reach back to the start pose."""
    return Segment.reach(duration, to=tuple(p0), rotation=R0, sew_angle=phi0)


def _unit(value, name: str) -> np.ndarray:
    v = np.array(_vec3(value, name))
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise IntentionError(f"{name} must not be zero")
    return v / n


def free_reaching(model, start_q, targets=None, *, duration: float = 1.2, hold: float = 0.5,
                  return_to_start: bool = True) -> Intention:
    """Reaches from target to target (absolute hand positions [m]; default the start hand
    plus FREE_REACH_OFFSETS), ``duration`` [s] each, each followed by a ``hold`` [s]."""
    _q, p0, R0, phi0, _ = _start(model, start_q)
    if targets is None:
        targets = [tuple(p0 + np.array(o)) for o in FREE_REACH_OFFSETS]
    if isinstance(targets, (str, bytes, Mapping)) or not hasattr(targets, "__len__") \
            or len(targets) == 0:
        raise IntentionError("targets must be a non-empty list of hand positions")
    segments = []
    for i, p in enumerate(targets):
        segments += [Segment.reach(duration, to=_vec3(p, f"targets[{i}]")), Segment.hold(hold)]
    if return_to_start:
        segments.append(_back(p0, R0, phi0, duration))
    return Intention(tuple(segments), "free_reaching")


def _posture(model, q, target: np.ndarray, name: str):
    """Hand orientation and SEW angle [rad] of the configuration nearest ``q`` that puts the
    hand at ``target``, scapula held."""
    seeds = [q, *(np.deg2rad(s) for s in DEFAULT_SEEDS_DEG)]
    try:
        res = solve_ik(model, TaskTargets(scapula=float(q[0]), handle_position=target),
                       seeds=seeds)
    except IkFailed:
        raise IntentionError(f"{name}: no joint configuration within the joint limits puts "
                             f"the hand at {np.round(target, 3).tolist()}") from None
    kin = model.evaluate(res.q[None])
    phi = float(kin.sew_angle[0])
    return kin.handle_rotation[0].copy(), phi if math.isfinite(phi) else None


def _there_and_back(name, model, start_q, target, offset, option, duration, hold,
                    return_to_start) -> Intention:
    q, p0, R0, phi0, shoulder = _start(model, start_q)
    target = shoulder + np.array(offset) if target is None else np.array(_vec3(target, option))
    R1, phi1 = _posture(model, q, target, option)
    segments = [Segment.reach(duration, to=tuple(target), rotation=R1, sew_angle=phi1),
                Segment.hold(hold)]
    if return_to_start:
        segments.append(_back(p0, R0, phi0, duration))
    return Intention(tuple(segments), name)


def hand_to_mouth(model, start_q, *, mouth=None, duration: float = 1.5, hold: float = 1.0,
                  return_to_start: bool = True) -> Intention:
    """The hand to the mouth (``mouth`` [m]; default the shoulder plus MOUTH_OFFSET) in
    ``duration`` [s], turning to a posture that reaches it; ``hold`` [s] there; back."""
    return _there_and_back("hand_to_mouth", model, start_q, mouth, MOUTH_OFFSET, "mouth",
                           duration, hold, return_to_start)


def overhead_reach(model, start_q, *, target=None, duration: float = 2.0, hold: float = 1.0,
                   return_to_start: bool = True) -> Intention:
    """The hand above the head (``target`` [m]; default the shoulder plus OVERHEAD_OFFSET)."""
    return _there_and_back("overhead_reach", model, start_q, target, OVERHEAD_OFFSET,
                           "target", duration, hold, return_to_start)


def boundary_reach(model, start_q, *, direction=(0.0, -1.0, 0.0), elbow_deg: float = 8.0,
                   duration: float = 2.5, hold: float = 2.0,
                   return_to_start: bool = False) -> Intention:
    """A reach along ``direction`` from the shoulder S to where the arm of ``model`` is
    straight but for ``elbow_deg`` (in [3, 90]; the elbow's stop is at 0 deg, the solvers'
    margin 2 deg) of elbow flexion, the hand orientation and SEW angle held; a ``hold`` [s]
    there (then back, if asked).

    The target S + d u (u the unit direction) is where the wrist W is at the distance
    L = |W - S|, L^2 = Lu^2 + Lf^2 + 2 Lu Lf cos(elbow), with the hand offset h = H - W of
    the start pose (the orientation is held): |d u - h| = L, d = u.h + sqrt((u.h)^2 - |h|^2
    + L^2).
    """
    q, p0, R0, phi0, shoulder = _start(model, start_q)
    u = _unit(direction, "direction")
    if isinstance(elbow_deg, bool) or not isinstance(elbow_deg, (int, float)) \
            or not 3.0 <= elbow_deg <= 90.0:
        raise IntentionError(f"elbow_deg must be a number in [3, 90], got {elbow_deg!r}")
    lu, lf = model.lengths.upper_arm, model.lengths.forearm
    L2 = lu * lu + lf * lf + 2.0 * lu * lf * math.cos(math.radians(elbow_deg))
    h = p0 - model.evaluate(q[None]).frames[0, 6, :3, 3]
    uh = float(u @ h)
    dist = uh + math.sqrt(uh * uh - float(h @ h) + L2)
    segments = [Segment.reach(duration, to=tuple(shoulder + dist * u)), Segment.hold(hold)]
    if return_to_start:
        segments.append(_back(p0, R0, phi0, duration))
    return Intention(tuple(segments), "boundary_reach")


def wall_push(model, start_q, *, point=None, normal=(-1.0, 0.0, 0.0), depth: float = 0.05,
              duration: float = 1.5, hold: float = 2.0,
              return_to_start: bool = False) -> Intention:
    """A push through the plane through ``point`` [m] with ``normal`` (pointing out of the
    wall, toward the hand; default -x0: a wall on the medial side, as a box's side, where a
    push keeps the arm clear of its reach from the ready pose) to ``depth`` [m] (in
    (0, 0.2]) past it, straight from the start hand along -normal, then a ``hold`` [s]
    pushing. The default point is WALL_DISTANCE from the start hand along -normal."""
    _q, p0, R0, phi0, _ = _start(model, start_q)
    n = _unit(normal, "normal")
    c = p0 - WALL_DISTANCE * n if point is None else np.array(_vec3(point, "point"))
    if isinstance(depth, bool) or not isinstance(depth, (int, float)) \
            or not 0.0 < depth <= 0.2:
        raise IntentionError(f"depth must be a number in (0, 0.2] m, got {depth!r}")
    gap = float(n @ (p0 - c))
    if gap <= 0.0:
        raise IntentionError(f"point: the start hand is {-gap:.3f} m inside the wall "
                             "(normal points out of it, toward the wearer)")
    segments = [Segment.reach(duration, to=tuple(p0 - (gap + depth) * n)), Segment.hold(hold)]
    if return_to_start:
        segments.append(_back(p0, R0, phi0, duration))
    return Intention(tuple(segments), "wall_push")


INTENTIONS = {
    "free_reaching": free_reaching,
    "hand_to_mouth": hand_to_mouth,
    "overhead_reach": overhead_reach,
    "boundary_reach": boundary_reach,
    "wall_push": wall_push,
}


def intention_from_dict(data, model: ExoskeletonModel | None = None, start_q=None) -> Intention:
    """An intention from a scenario file: ``{case: <name in INTENTIONS>, <its options>}``
    (needs ``model`` and ``start_q``) or ``{segments: [...]}`` (Intention.from_dict)."""
    if not isinstance(data, Mapping) or "case" not in data:
        return Intention.from_dict(data)
    case = data["case"]
    if case not in INTENTIONS:
        raise IntentionError(f"case must be one of {', '.join(INTENTIONS)}, got {case!r}")
    if model is None or start_q is None:
        raise IntentionError(f"case {case}: needs the arm model and the start joint angles")
    options = {k: v for k, v in data.items() if k != "case"}
    try:
        return INTENTIONS[case](model, start_q, **options)
    except TypeError as exc:  # an unknown option
        raise IntentionError(f"case {case}: {exc}") from None
