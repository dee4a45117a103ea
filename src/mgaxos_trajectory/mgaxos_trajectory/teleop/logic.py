"""The teleoperation logic (no rclpy): fresh inputs integrated into task targets, anti-windup.

:class:`TeleopLogic` integrates the fresh input channels of :class:`~.inputs.TeleopInputs` at
every tick into the targets, freezes them without input or joint states (the package docstring
gives the whole picture) and keeps them from winding up.

**Anti-windup** (the integrated target must not run away from an arm that cannot follow).
Two mechanisms, per task, both switched off only by ``anti_windup = False`` (for comparison
runs, never on a person):

1. *Re-anchoring.* While a task is held back, the part of its target the arm did not execute
   is dropped: the target is put back on the measured value and this period's input is not
   integrated into it; it still goes to the solver as the feed-forward rate, which the TPIK
   reconstruction executes where it can (along the boundary) and removes where it cannot (into
   it). Integrating it on top of the re-anchored value instead would leave a lead of one
   period, v dt, and the solver's error term K v dt^2 would drive every unblocked direction
   (1 + K dt) = 1.1 times too fast. A task counts as held back
   when it is being moved (non-zero rate) and the TPIK status says it is being reconstructed
   (``TpikStatus.reconstructing``: at its manipulability boundary), or a joint limit is active
   (``joint_limit_active``, for every task: a locked joint blocks unknown task directions),
   or its lead |target - measured| exceeds ``error_bound`` (a backstop that needs no status:
   velocity saturation, a lagging servo, a lost status topic). Re-anchoring the whole lead,
   not only its component along the input, is deliberate: the arm's deficit builds up in the
   blocked direction, which the status does not give (the boundary normal is the solver's)
   and which for a diagonal push differs from the input direction; dropping only the input
   component would let the rest wind up. Because the target then sits on the measured pose,
   reversing the input moves the target, and with it the arm, back at once: the solver's
   reconstruction never blocks motion that raises the manipulability.
2. *Lead clamp.* Whatever the status says, no target may lead its measured value by more than
   ``max_lead`` (re-anchoring keeps it far below; the clamp bounds the worst case, e.g. a
   status that never comes, a task dragged away by a higher-priority one while not being
   moved, or a stall of this node).

Measured on scenario A (``tests/test_teleop.py``, ``docs/teleop.md``): pushing into the
workspace boundary for 10 s and reversing, the handle starts back 1 control period later with
anti-windup, hundreds of periods later without it.

Units and frames as in :mod:`mgaxos_trajectory.teleop` (SI; base frame 0 unless a name says
otherwise; times from one monotonic clock [s]).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.control import (
    BASE_FRAME_ID,
    MAX_TARGET_DISTANCE,
    STATUS_TASK_NAMES,
    ValidatedCommand,
    command_to_targets,
)
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets

from .. import rhythm as rhythm_module
from ..goal_logic import targets_to_command
from .inputs import InputRejected, TeleopInputs, _norm
from .settings import TeleopConfig, TeleopSettings

__all__ = [
    "ACTIVE",
    "FROZEN",
    "STALE_JOINT_STATES",
    "WAITING",
    "TeleopLogic",
    "TeleopOutput",
    "as_twist",
    "blank_command",
    "checked_command",
    "status_from_result",
]

_FROM_STATUS = {v: k for k, v in STATUS_TASK_NAMES.items()}
#: Targets stay this far inside MAX_TARGET_DISTANCE [m] (the TPIK node refuses beyond it).
_DISTANCE_MARGIN = 1e-3

# States of the output.
WAITING = "waiting"  #: no joint state yet: nothing is published
FROZEN = "frozen"  #: no fresh input: targets frozen at the measured pose, rates 0
ACTIVE = "active"  #: integrating the inputs
STALE_JOINT_STATES = "stale_joint_states"  #: joint states too old: targets frozen


# ============================================================================ outputs
@dataclass
class TeleopOutput:
    """What one tick produces.

    Attributes:
        targets: the targets and feed-forward rates to publish (None: publish nothing).
        state: WAITING, FROZEN, ACTIVE or STALE_JOINT_STATES.
        held: per library task name, True where anti-windup re-anchored the target this tick.
        lead: per library task name, |target - measured| after this tick [m or rad] (NaN
            where the task has no target or no measured value).
    """

    targets: TaskTargets | None
    state: str
    held: dict[str, bool] = field(default_factory=dict)
    lead: dict[str, float] = field(default_factory=dict)


@dataclass
class _Measured:
    """The measured task values at the latest joint state (phi NaN where undefined)."""

    xi: float
    p: np.ndarray
    R: np.ndarray
    phi: float


# ============================================================================ the logic
class TeleopLogic(TeleopInputs):
    """Teleoperation without ROS: channels in, anti-windup integration, targets out.

    Args:
        model: kinematic model of the arm (the TPIK node's lengths).
        config: settings; see :class:`~.settings.TeleopConfig`.

    Counters: ``rejected_inputs`` (refused messages), ``clamped_inputs`` (scaled to a speed
    limit); ``last_rejection`` is the message of the last refusal.
    """

    def __init__(self, model: ExoskeletonModel, config: TeleopConfig | None = None) -> None:
        super().__init__(config if config is not None else TeleopConfig())
        self.model = model
        self._rhythm = self._make_rhythm()
        self._q: np.ndarray | None = None
        self._q_time = -math.inf
        self._status: tuple[dict[str, bool], bool] | None = None
        self._status_time = -math.inf
        self._targets: TaskTargets | None = None  # absolute targets, rates 0
        self._anchor_pending = True
        self._last_tick: float | None = None
        self.state = WAITING

    def _make_rhythm(self) -> rhythm_module.ScapulohumeralRhythm:
        c = self.config
        return rhythm_module.ScapulohumeralRhythm(
            self.model, gain=c.rhythm_gain, reference=c.rhythm_reference,
            offset=c.rhythm_offset)

    def apply(self, settings: TeleopSettings) -> None:
        """Switch to new settings; a new model re-anchors the targets at the next tick."""
        if settings.model is not self.model:
            self.model = settings.model
            self._anchor_pending = True
        self.config = settings.config
        self._rhythm = self._make_rhythm()

    # -- the arm and the solver -----------------------------------------------------------
    def on_joint_state(self, q, now: float) -> None:
        """The measured joint angles [rad] (8, joint order; already validated)."""
        self._q = np.array(q, dtype=float)
        self._q_time = now

    def on_solver_status(self, reconstructing: Mapping[str, bool], joint_limit_active: bool,
                         now: float) -> None:
        """The TPIK solver's flags: reconstructing per library task name, joint limit."""
        self._status = ({t: bool(reconstructing.get(t, False)) for t in TASK_NAMES},
                        bool(joint_limit_active))
        self._status_time = now

    def on_status(self, msg, now: float) -> None:
        """A ``TpikStatus``-like message (task_names, reconstructing, joint_limit_active).

        Raises:
            InputRejected: arrays of different lengths or an unknown task name (ignored).
        """
        try:
            names, recon = list(msg.task_names), list(msg.reconstructing)
            limit = msg.joint_limit_active
        except (AttributeError, TypeError):
            raise InputRejected("task_names", "missing fields") from None
        if len(names) != len(recon):
            raise InputRejected("reconstructing",
                                f"{len(recon)} entries for {len(names)} task names")
        unknown = [n for n in names if n not in _FROM_STATUS]
        if unknown:
            raise InputRejected("task_names", f"unknown tasks {unknown}")
        self.on_solver_status({_FROM_STATUS[n]: bool(r) for n, r in zip(names, recon,
                                                                        strict=True)},
                              bool(limit), now)
    # -- helpers --------------------------------------------------------------------------
    def _measure(self, q: np.ndarray) -> _Measured:
        kin = self.model.evaluate(q[None])
        return _Measured(float(q[0]), kin.handle_position[0].copy(),
                         kin.handle_rotation[0].copy(), float(kin.sew_angle[0]))

    def _anchor(self, m: _Measured) -> None:
        """Freeze every target at the measured pose (the SEW target only where phi is
        defined)."""
        lim = self.model.limits
        self._targets = TaskTargets(
            scapula=min(max(m.xi, float(lim.safe_lower[0])), float(lim.safe_upper[0])),
            handle_position=_within_reach(m.p),
            handle_rotation=m.R.copy(),
            sew_angle=m.phi if math.isfinite(m.phi) else None,
        )
        self._anchor_pending = False
    def _status_flags(self, now: float) -> tuple[dict[str, bool], bool]:
        if self._status is None or now - self._status_time > self.config.status_timeout:
            return dict.fromkeys(TASK_NAMES, False), False
        return self._status

    def _leads(self, m: _Measured) -> dict[str, float]:
        t = self._targets
        out = dict.fromkeys(TASK_NAMES, math.nan)
        if t is None:
            return out
        out["scapula"] = abs(t.scapula - m.xi)
        out["position"] = _norm(t.handle_position - m.p)
        out["rotation"] = _norm(so3.rotation_error(t.handle_rotation, m.R))
        if t.sew_angle is not None and math.isfinite(m.phi):
            out["sew"] = abs(so3.wrap_angle(t.sew_angle - m.phi))
        return out

    def frozen_targets(self) -> TaskTargets | None:
        """Targets at the latest measured pose with zero rates (None before any joint state);
        what to send last, e.g. on shutdown, so that the arm stops where it is."""
        if self._q is None:
            return None
        self._anchor(self._measure(self._q))
        self.state = FROZEN
        return _copy(self._targets)

    # -- the tick -------------------------------------------------------------------------
    def tick(self, now: float) -> TeleopOutput:
        """Integrate the inputs over the time since the last tick (at most two periods)."""
        c = self.config
        last, self._last_tick = self._last_tick, now
        dt = c.period if last is None else min(max(now - last, 0.0), 2.0 * c.period)
        if self._q is None:
            self.state = WAITING
            return TeleopOutput(None, WAITING)
        if now - self._q_time > c.joint_state_timeout:
            self._anchor_pending = True
            self.state = STALE_JOINT_STATES
            return TeleopOutput(_copy(self._targets), STALE_JOINT_STATES)
        m = self._measure(self._q)
        fresh, v, w, sew_rate, xi_rate = self._inputs(now, m.R)
        if self._anchor_pending or self._targets is None or (not fresh and self.state == ACTIVE):
            self._anchor(m)  # first joint state, joint states back, or input timeout
        if not fresh:
            self.state = FROZEN
            return TeleopOutput(_copy(self._targets), FROZEN, dict.fromkeys(TASK_NAMES, False),
                                self._leads(m))
        self.state = ACTIVE
        t = self._targets
        if t.sew_angle is None and math.isfinite(m.phi):
            t.sew_angle = m.phi  # phi became defined again: start from where it is
        if c.scapula_mode == "rhythm":
            goal = self._rhythm.sample(0.0, self._q)[0]
            step = max(-c.max_scapula_rate * dt, min(c.max_scapula_rate * dt, goal - t.scapula))
            xi_rate = step / dt if dt > 0.0 else 0.0
        recon, joint_limit = self._status_flags(now)
        leads = self._leads(m)
        held = dict.fromkeys(TASK_NAMES, False)
        rates = {"scapula": xi_rate, "position": v, "rotation": w, "sew": sew_rate}
        for i, task in enumerate(TASK_NAMES):
            if task == "sew" and (t.sew_angle is None or not math.isfinite(m.phi)):
                rates["sew"] = 0.0  # phi undefined (straight arm): hold the SEW target
                continue
            moving = bool(np.any(rates[task]))
            held[task] = c.anti_windup and moving and (
                recon[task] or joint_limit or leads[task] > c.error_bound[i])
            if held[task]:  # re-anchor; this period's input goes as feed-forward only
                _set(t, task, _value(task, m))
            else:
                _set(t, task, _advance(task, _get(t, task), rates[task], dt))
            if c.anti_windup:
                _set(t, task, _clamp_lead(task, _get(t, task), _value(task, m), c.max_lead[i]))
        # the validity envelope of a TaskCommand
        lim = self.model.limits
        lo, hi = float(lim.safe_lower[0]), float(lim.safe_upper[0])
        if not lo <= t.scapula <= hi:
            t.scapula = min(max(t.scapula, lo), hi)
            rates["scapula"] = 0.0
        t.handle_position = _within_reach(t.handle_position)
        out = _copy(t)
        out.scapula_rate = float(rates["scapula"])
        out.handle_linear_velocity = np.array(rates["position"], dtype=float)
        out.handle_angular_velocity = np.array(rates["rotation"], dtype=float)
        out.sew_rate = float(rates["sew"])
        return TeleopOutput(out, ACTIVE, held, self._leads(m))


# ============================================================================ task algebra
def _value(task: str, m: _Measured):
    return {"scapula": m.xi, "position": m.p, "rotation": m.R, "sew": m.phi}[task]


_ATTR = {"scapula": "scapula", "position": "handle_position", "rotation": "handle_rotation",
         "sew": "sew_angle"}


def _get(t: TaskTargets, task: str):
    return getattr(t, _ATTR[task])


def _set(t: TaskTargets, task: str, value) -> None:
    setattr(t, _ATTR[task], value.copy() if isinstance(value, np.ndarray) else float(value))


def _advance(task: str, target, rate, dt: float):
    """The target moved by ``rate`` [m/s or rad/s] for ``dt`` [s] (rotation: base frame)."""
    if task == "position":
        return target + np.asarray(rate) * dt
    if task == "rotation":
        return so3.exp(np.asarray(rate) * dt) @ target
    if task == "sew":
        return so3.wrap_angle(target + rate * dt)
    return target + rate * dt


def _clamp_lead(task: str, target, measured, max_lead: float):
    """``target`` moved toward ``measured`` so that it leads it by at most ``max_lead``."""
    if task == "position":
        d = target - measured
        n = _norm(d)
        return target if n <= max_lead else measured + d * (max_lead / n)
    if task == "rotation":
        e = so3.rotation_error(target, measured)
        n = _norm(e)
        return target if n <= max_lead else so3.exp(e * (max_lead / n)) @ measured
    d = so3.wrap_angle(target - measured) if task == "sew" else target - measured
    if abs(d) <= max_lead:
        return target
    out = measured + math.copysign(max_lead, d)
    return so3.wrap_angle(out) if task == "sew" else out


def _within_reach(p: np.ndarray) -> np.ndarray:
    """``p`` [m] pulled inside the TaskCommand envelope |p| <= MAX_TARGET_DISTANCE."""
    n = _norm(p)
    r = MAX_TARGET_DISTANCE - _DISTANCE_MARGIN
    return p * (r / n) if n > r else p.copy()


def _copy(t: TaskTargets | None) -> TaskTargets | None:
    """Absolute targets of ``t`` with zero rates (independent arrays)."""
    if t is None:
        return None
    return TaskTargets(scapula=t.scapula, handle_position=t.handle_position.copy(),
                       handle_rotation=t.handle_rotation.copy(), sew_angle=t.sew_angle)


# ============================================================================ messages
def blank_command() -> SimpleNamespace:
    """A TaskCommand-like object with every field zero (the in-process runner and tests use
    it where the node uses ``mgaxos_msgs/msg/TaskCommand``)."""
    def vec(*keys):
        return SimpleNamespace(**dict.fromkeys(keys, 0.0))

    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id=""),
        scapula_elevation=0.0, handle_position=vec("x", "y", "z"),
        handle_orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0), sew_angle=0.0,
        scapula_rate=0.0, handle_linear_velocity=vec("x", "y", "z"),
        handle_angular_velocity=vec("x", "y", "z"), sew_rate=0.0,
        scapula_active=False, handle_position_active=False, handle_rotation_active=False,
        sew_active=False,
    )


def checked_command(targets: TaskTargets, msg, limits) -> ValidatedCommand:
    """Fill the TaskCommand-like ``msg`` in place (frame ``mgaxos_base``; the stamp is the
    caller's) from ``targets`` and check it with the TPIK node's own validation.

    Returns what the TPIK node will make of it; raises :class:`CommandRejected` (naming the
    field) if it would refuse it, so that such a message is never sent.
    """
    msg.header.frame_id = BASE_FRAME_ID
    targets_to_command(targets, msg)
    return command_to_targets(msg, limits)


def status_from_result(result) -> tuple[dict[str, bool], bool]:
    """The TPIK status flags (reconstructing per task, joint limit) of a TpikResult, as the
    node receives them in TpikStatus."""
    return ({t: bool(result.reconstructing[i]) for i, t in enumerate(TASK_NAMES)},
            bool(np.any(result.joint_limited)))


def as_twist(linear: Sequence[float] = (0.0, 0.0, 0.0),
             angular: Sequence[float] = (0.0, 0.0, 0.0),
             frame_id: str | None = BASE_FRAME_ID) -> SimpleNamespace:
    """A TwistStamped-like (``frame_id`` given) or Twist-like (``frame_id`` None) object, for
    plain callers (the in-process runner, tests)."""
    def vec(values):
        x, y, z = (float(c) for c in values)
        return SimpleNamespace(x=x, y=y, z=z)

    twist = SimpleNamespace(linear=vec(linear), angular=vec(angular))
    if frame_id is None:
        return twist
    return SimpleNamespace(header=SimpleNamespace(frame_id=frame_id), twist=twist)
