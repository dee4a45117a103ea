"""Simulation scenarios as YAML data: loading, validation and construction.

A scenario file (``config/scenario_<NAME>.yaml``) describes one run of the paper's Section VII
simulations: link lengths, solver and servo settings, the start targets (from which the start
configuration is found by inverse kinematics, never typed in) and one primitive per task.
Angles in the files are in degrees (keys ending in ``_deg`` or ``deg``), lengths in metres,
times in seconds; vectors and rotations are in the base frame 0 (z0 up, forward = -y0, right
arm at x < 0). Every validation error is a :class:`ScenarioError` whose message names the file
and the offending field, e.g. ``scenario_A.yaml: solver.manipulability_bounds: ...``.

Schema (keys marked * are required)::

    name*: A                        # str
    description: ...                # str
    duration*: 45.0                 # s, > 0, at most a day and 1e8 control steps
    lengths:                        # passive lengths [m]; default the paper's simulation set
      scapula: 0.20                 # Ls
      upper_arm: 0.30               # Lu
      forearm: 0.35                 # Lf
      hand: 0.05                    # Lh
      allow_out_of_range: true      # accept lengths outside the adjustment ranges
    solver:                         # mgaxos_kinematics.tpik.TpikConfig fields
      dt: 0.01                      # s (the paper's 100 Hz)
      gain: 10.0                    # 1/s
      priority: [scapula, position, rotation, sew]
      manipulability_bounds: [m1, m2, m3, m4]      # TASK order (Table II); 0 = no bound
      transition_bounds: [w1, w2, w3, w4]
      manipulability_source: projected            # or: task
      reconstruction: true
    servo:                          # mgaxos_servo_sim.servo.ServoConfig fields
      rate_hz: 1000.0
      time_constant: 0.0            # s, 0 = ideal
      noise_std: 0.0                # rad
      velocity_noise_std: 0.0       # rad/s
      seed: 0
      command_timeout: 0.1          # s
      max_acceleration: null        # rad/s^2
    reference_poses:                # named joint configurations [deg]; "home" is built in
      fig4_type2: [-17, 0, -15, -58.8, 90, 90, 90, 0]
    start*:                         # absolute start targets; omitted = task free in the IK
      scapula: {deg: -30}           # or {reference: NAME} or {rhythm: true}
      handle_position: {value: [x, y, z]}             # m; or {reference: NAME, offset: [...]}
      handle_rotation: {matrix: [[..], [..], [..]]}   # or {reference: NAME},
                                                      # {quaternion: [x, y, z, w]}
      sew_angle: {deg: 0.0}         # or {reference: NAME, offset_deg: ...}
      ik_seeds_deg: [[...8 angles...]]                # optional, tried first
    tasks*:                         # one primitive per task; null or {type: off} = not commanded
      scapula: {type: hold}         # or ramp, or
               # {type: rhythm, gain: g, reference_deg: e0, offset_deg: x0,
               #  lower_deg: .., upper_deg: ..}  or {type: rhythm, through: [POSE_A, POSE_B]}
      position: {type: hold}        # or {type: line, velocity: [vx, vy, vz]}  (unbounded), or
               # {type: line, displacement: [dx, dy, dz], speed: v | duration: T,
               #  smooth: false, start_time: 0}
      rotation: {type: hold}        # or {type: slerp, to: ROTATION_SPEC, duration: T, ...}
      sew: {type: hold}             # or {type: ramp, to_deg | rate_deg_s, duration, smooth}
    variants:                       # optional alternative readings, run and plotted alongside
      - name: task-manipulability
        description: ...
        overrides: {solver: {manipulability_source: task}}   # see _merge_overrides
    paper:                          # optional: what the paper reports, for the comparison
      section: VII-B                # str
      bound_reached_time: [null, 3.5, 1.7, null]    # s or null, TASK order
      remarks: {max_rotation_error: "...", ...}     # text for quantities it gives no number for
      compare: [task-manipulability]                # variants shown beside the paper

A "hold" holds the task's start target. Moves start from the start target.

Everything that can be checked without the start IK is checked at load time: the fields
above, then the start targets are evaluated and the trajectory is built once, so that a
primitive parameter out of the bounds of :mod:`mgaxos_trajectory.primitives` (durations up to
a day, moves within 10 m, speeds up to 10 m/s, ramp angles within 10 turns and rates up to
10 rad/s; also checked per field here), an inconsistent rhythm (``lower_deg >= upper_deg``,
``through`` two poses of equal elevation) or a ``start.sew_angle`` reference pose where phi is
undefined (a straight arm, e.g. home) is a ScenarioError naming the field, not a failure when
the run starts.
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import HOME_POSE, LinkLengthError, LinkLengths
from mgaxos_kinematics.ik import DEFAULT_SEEDS_DEG, IkFailed, IkResult, solve_ik
from mgaxos_kinematics.model import ExoskeletonModel, SewAngleUndefined
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikConfig
from mgaxos_servo_sim.servo import ServoConfig

from . import primitives as prim
from .primitives import (
    MAX_ANGLE,
    MAX_DURATION,
    MAX_RATE,
    MAX_SPEED,
    MAX_START_TIME,
    TrajectoryError,
)
from .rhythm import MAX_GAIN, ScapulohumeralRhythm, through_poses

__all__ = [
    "Scenario",
    "ScenarioError",
    "StartState",
    "available_scenarios",
    "load_scenario",
    "parse_scenario",
    "scenario_path",
]

_TOP_KEYS = {
    "name", "description", "duration", "lengths", "solver", "servo", "reference_poses",
    "start", "tasks", "variants", "paper",
}
_PAPER_KEYS = {"section", "bound_reached_time", "remarks", "compare"}
_LENGTH_KEYS = {"scapula", "upper_arm", "forearm", "hand", "allow_out_of_range"}
_SOLVER_KEYS = {
    "dt", "gain", "priority", "manipulability_bounds", "transition_bounds",
    "manipulability_source", "reconstruction", "singular_value_cutoff", "sew_fade",
    "joint_limits", "velocity_limits",
}
_SERVO_KEYS = {
    "rate_hz", "time_constant", "noise_std", "velocity_noise_std", "seed", "command_timeout",
    "max_acceleration",
}
_START_KEYS = {"scapula", "handle_position", "handle_rotation", "sew_angle", "ik_seeds_deg"}
_TASK_KEYS = {"scapula", "position", "rotation", "sew"}
_TASK_START = {
    "scapula": "scapula",
    "position": "handle_position",
    "rotation": "handle_rotation",
    "sew": "sew_angle",
}
_PRIMITIVES = {
    "scapula": {"hold", "ramp", "rhythm", "off"},
    "position": {"hold", "line", "off"},
    "rotation": {"hold", "slerp", "off"},
    "sew": {"hold", "ramp", "off"},
}
#: Iterations of the start-configuration fixed point when the start scapula follows the rhythm.
_RHYTHM_START_ITERATIONS = 50
#: Largest number of control steps of a run (duration / solver.dt): a day at ~1 kHz.
MAX_STEPS = 10**8


class ScenarioError(ValueError):
    """An invalid scenario; the message names the file and the offending field."""


class _Ctx:
    """Error context: the file name prefix."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, path: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {path}: {msg}")


# --------------------------------------------------------------------------- value checks
def _mapping(ctx: _Ctx, value, path: str, allowed: set[str] | None = None) -> dict:
    if not isinstance(value, dict):
        raise ctx.error(path, f"expected a mapping, got {type(value).__name__} {value!r}")
    for key in value:
        if not isinstance(key, str):
            raise ctx.error(path, f"keys must be strings, got {key!r}")
    if allowed is not None:
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise ctx.error(
                f"{path}.{unknown[0]}" if path else unknown[0],
                f"unknown field (allowed: {', '.join(sorted(allowed))})",
            )
    return value


def _number(ctx: _Ctx, value, path: str, *, positive=False, nonnegative=False,
            magnitude: float | None = None) -> float:
    """A finite number (not a bool); ``magnitude``: the largest |value| allowed."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ctx.error(path, f"expected a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # a YAML integer beyond the float range
        raise ctx.error(path, f"must be finite, got {value!r}") from None
    if not math.isfinite(x):
        raise ctx.error(path, f"must be finite, got {x}")
    if positive and x <= 0.0:
        raise ctx.error(path, f"must be > 0, got {x}")
    if nonnegative and x < 0.0:
        raise ctx.error(path, f"must be >= 0, got {x}")
    if magnitude is not None and abs(x) > magnitude:
        bound = f"<= {magnitude:g}" if positive or nonnegative else f"within +-{magnitude:g}"
        raise ctx.error(path, f"must be {bound}, got {x:g}")
    return x


def _vector(ctx: _Ctx, value, path: str, size: int) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise ctx.error(path, f"expected a list of {size} numbers, got {value!r}")
    return np.array([_number(ctx, v, f"{path}[{i}]") for i, v in enumerate(value)])


def _bool(ctx: _Ctx, value, path: str) -> bool:
    if not isinstance(value, bool):
        raise ctx.error(path, f"expected true or false, got {value!r}")
    return value


#: Types of the scalar solver and servo fields, checked before the settings are built so that
#: an error names the field and the value (``solver.dt: expected a number, got 'fast'``).
#: "number+": > 0; "number0": >= 0; "int0": an integer >= 0; "bool"; "numbers2": 2 numbers;
#: "acceleration": null, a number > 0 or a list of 8 of them; a tuple: one of these strings.
_SOLVER_FIELD_TYPES = {
    "dt": "number+", "gain": "number0", "singular_value_cutoff": "number+",
    "reconstruction": "bool", "joint_limits": "bool", "velocity_limits": "bool",
    "manipulability_source": ("projected", "task"), "sew_fade": "numbers2",
}
_SERVO_FIELD_TYPES = {
    "rate_hz": "number+", "time_constant": "number0", "noise_std": "number0",
    "velocity_noise_std": "number0", "command_timeout": "number+", "seed": "int0",
    "max_acceleration": "acceleration",
}


def _check_fields(ctx: _Ctx, raw: dict, section: str, types: dict[str, Any]) -> None:
    """Check the type (and sign) of each field of ``raw`` listed in ``types``."""
    for key, kind in types.items():
        if key not in raw:
            continue
        value, path = raw[key], f"{section}.{key}"
        if kind == "number+":
            _number(ctx, value, path, positive=True)
        elif kind == "number0":
            _number(ctx, value, path, nonnegative=True)
        elif kind == "bool":
            _bool(ctx, value, path)
        elif isinstance(kind, tuple):
            if not isinstance(value, str) or value not in kind:
                raise ctx.error(path, f"expected one of {', '.join(kind)}, got {value!r}")
        elif kind == "numbers2":
            _vector(ctx, value, path, 2)
        elif kind == "int0":
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int) or value < 0
            ):
                raise ctx.error(path, f"expected an integer >= 0 (or null), got {value!r}")
        elif kind == "acceleration" and value is not None:
            if isinstance(value, list):
                if len(value) != 8:
                    raise ctx.error(path, f"expected one number or a list of 8, got {value!r}")
                for i, v in enumerate(value):
                    _number(ctx, v, f"{path}[{i}]", positive=True)
            else:
                _number(ctx, value, path, positive=True)


def _merge_overrides(base: dict, overrides: dict) -> dict:
    """Apply a variant's overrides: top-level mappings are merged one level deep, so
    ``{solver: {gain: 5}}`` changes one solver field and ``{tasks: {scapula: {...}}}`` or
    ``{start: {scapula: {...}}}`` replaces that whole entry; anything else is replaced."""
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key].update(copy.deepcopy(value))
        else:
            out[key] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------- the scenario
@dataclass
class StartState:
    """Start of a run: the IK configuration and the absolute start targets (base frame 0)."""

    q: np.ndarray  #: (8,) joint angles [rad]
    targets: TaskTargets  #: start targets (rates 0)
    ik: IkResult
    rhythm_iterations: int = 0


@dataclass
class Scenario:
    """A validated scenario (see the module docstring for the file format).

    Attributes:
        name, description: as in the file.
        duration: simulated time [s].
        lengths: passive link lengths [m]; allow_out_of_range: accept them outside the ranges.
        solver: TPIK settings; servo: servo simulator settings.
        reference_poses: named configurations [rad] (includes "home").
        start, tasks: the validated (raw) specs of the start targets and task primitives.
        variants: alternative readings (name, description, overrides).
        paper: what the paper reports for this scenario (section, bound_reached_time,
            remarks, compare: the variants shown beside it), or None.
        raw: the mapping the scenario was parsed from; source: file name for messages.
    """

    name: str
    description: str
    duration: float
    lengths: LinkLengths
    allow_out_of_range: bool
    solver: TpikConfig
    servo: ServoConfig
    reference_poses: dict[str, np.ndarray]
    start: dict[str, Any]
    tasks: dict[str, Any]
    variants: list[dict[str, Any]] = field(default_factory=list)
    paper: dict[str, Any] | None = None
    raw: dict[str, Any] = field(default_factory=dict)
    source: str = "<scenario>"
    variant_of: str | None = None

    @property
    def steps(self) -> int:
        """Number of control steps: round(duration / dt) (checked at load time to be at most
        MAX_STEPS)."""
        n = self.duration / self.solver.dt
        if not n <= MAX_STEPS:
            raise ScenarioError(
                f"{self.source}: duration: {self.duration:g} s at solver.dt = "
                f"{self.solver.dt:g} s is {n:g} control steps (at most {MAX_STEPS:g})"
            )
        return max(1, round(n))

    # -- construction ------------------------------------------------------------------
    def build_model(self) -> ExoskeletonModel:
        """The kinematic model (out-of-range length warnings are silenced when allowed)."""
        with warnings.catch_warnings():
            if self.allow_out_of_range:
                warnings.simplefilter("ignore")
            return ExoskeletonModel(self.lengths, allow_out_of_range=self.allow_out_of_range)

    def _rotation_spec(self, ctx, model, spec, path) -> np.ndarray:
        if "matrix" in spec:
            R = np.array(spec["matrix"], dtype=float)
        elif "quaternion" in spec:
            R = so3.quaternion_to_matrix(spec["quaternion"])
        else:
            R = model.forward(self.reference_poses[spec["reference"]]).handle_rotation
        return R

    def _rhythm(self, model: ExoskeletonModel) -> ScapulohumeralRhythm:
        """The scapulohumeral rhythm of ``tasks.scapula`` (ScenarioError naming the field)."""
        ctx = _Ctx(self.source)
        path = "tasks.scapula"
        spec = self.tasks["scapula"]
        lim = {}
        if "lower_deg" in spec:
            lim["lower"] = math.radians(spec["lower_deg"])
        if "upper_deg" in spec:
            lim["upper"] = math.radians(spec["upper_deg"])
        lower = lim.get("lower", float(model.limits.safe_lower[0]))
        upper = lim.get("upper", float(model.limits.safe_upper[0]))
        if not lower < upper:
            field = "lower_deg" if "lower_deg" in spec else "upper_deg"
            raise ctx.error(
                f"{path}.{field}",
                f"the clip range lower_deg {math.degrees(lower):g} to upper_deg "
                f"{math.degrees(upper):g} is empty (defaults: the joint-1 range less the "
                "solver's margin)",
            )
        if "through" in spec:
            a, b = spec["through"]
            try:
                return through_poses(
                    model, self.reference_poses[a], self.reference_poses[b], **lim
                )
            except TrajectoryError as exc:
                raise ctx.error(
                    f"{path}.through", f"no rhythm through {a!r} and {b!r}: {exc}"
                ) from exc
        kw = {}
        if "gain" in spec:
            kw["gain"] = spec["gain"]
        if "reference_deg" in spec:
            kw["reference"] = math.radians(spec["reference_deg"])
        if "offset_deg" in spec:
            kw["offset"] = math.radians(spec["offset_deg"])
        try:
            return ScapulohumeralRhythm(model, **kw, **lim)
        except TrajectoryError as exc:
            raise ctx.error(path, str(exc)) from exc

    def start_targets(self, model: ExoskeletonModel, q_guess=None) -> TaskTargets:
        """Absolute start targets; a rhythm scapula is evaluated at ``q_guess`` [rad]
        (default: the first IK seed)."""
        ctx = _Ctx(self.source)
        st = self.start
        targets = TaskTargets()
        if "scapula" in st:
            s = st["scapula"]
            if "deg" in s:
                targets.scapula = math.radians(s["deg"])
            elif "reference" in s:
                targets.scapula = float(self.reference_poses[s["reference"]][0])
            else:
                q = self.ik_seeds()[0] if q_guess is None else q_guess
                targets.scapula = self._rhythm(model).sample(0.0, q)[0]
        if "handle_position" in st:
            s = st["handle_position"]
            if "value" in s:
                p = np.array(s["value"], dtype=float)
            else:
                p = model.forward(self.reference_poses[s["reference"]]).handle_position
            targets.handle_position = p + np.array(s.get("offset", (0.0, 0.0, 0.0)), dtype=float)
        if "handle_rotation" in st:
            targets.handle_rotation = self._rotation_spec(
                ctx, model, st["handle_rotation"], "start.handle_rotation"
            )
        if "sew_angle" in st:
            s = st["sew_angle"]
            if "deg" in s:
                phi = math.radians(s["deg"])
            else:
                try:
                    phi = model.sew_angle(self.reference_poses[s["reference"]])
                except SewAngleUndefined as exc:
                    raise ctx.error(
                        "start.sew_angle.reference",
                        f"phi is undefined at pose {s['reference']!r} ({exc}); give deg instead",
                    ) from exc
            targets.sew_angle = so3.wrap_angle(phi + math.radians(s.get("offset_deg", 0.0)))
        return targets

    def ik_seeds(self) -> list[np.ndarray]:
        """Seeds for the start IK: the file's, then the reference poses, then the defaults."""
        seeds = [np.radians(s) for s in self.start.get("ik_seeds_deg", [])]
        seeds += [q for n, q in self.reference_poses.items() if n != "home"]
        seeds += [np.radians(s) for s in DEFAULT_SEEDS_DEG]
        return seeds

    def resolve_start(self, model: ExoskeletonModel) -> StartState:
        """Start configuration by IK from the start targets.

        With ``start.scapula: {rhythm: true}`` the start scapula angle is the rhythm's value
        at the start configuration itself: a fixed point, found by alternating IK and the map
        (it converges because d(xi)/d(theta_1) of the map is well below 1).

        Raises:
            ScenarioError: if the targets are unreachable within the joint limits.
        """
        seeds = self.ik_seeds()
        rhythm_start = "rhythm" in self.start.get("scapula", {})
        q_guess = seeds[0]  # the rhythm's first guess: the first seed (a reference pose)
        iterations = 0
        try:
            targets = self.start_targets(model, q_guess)
            res = solve_ik(model, targets, seeds=seeds)
            if rhythm_start:
                for iterations in range(1, _RHYTHM_START_ITERATIONS + 1):  # noqa: B007
                    new = self.start_targets(model, res.q)
                    if abs(new.scapula - targets.scapula) < 1e-10:
                        break
                    targets = new
                    res = solve_ik(model, targets, seeds=[res.q, *seeds])
                else:
                    raise ScenarioError(
                        f"{self.source}: start.scapula: the rhythm start did not converge"
                    )
        except IkFailed as exc:
            raise ScenarioError(
                f"{self.source}: start: the start targets are not reachable within the joint "
                f"limits ({exc})"
            ) from exc
        return StartState(res.q.copy(), targets, res, iterations)

    def build_trajectory(self, model: ExoskeletonModel, start: TaskTargets) -> prim.Trajectory:
        """The composite trajectory; moves and holds start from ``start`` (absolute targets)."""
        ctx = _Ctx(self.source)
        built: dict[str, Any] = {}
        for task, spec in self.tasks.items():
            if spec is None or spec["type"] == "off":
                built[task] = None
                continue
            kind = spec["type"]
            path = f"tasks.{task}"
            if kind == "rhythm":
                built[task] = self._rhythm(model)
                continue
            value = getattr(start, _TASK_START[task])
            if value is None:
                raise ctx.error(path, f"a '{kind}' needs start.{_TASK_START[task]}")
            t0 = spec.get("start_time", 0.0)
            smooth = spec.get("smooth", False)
            try:
                if kind == "hold":
                    built[task] = {
                        "scapula": prim.ScalarHold,
                        "sew": prim.ScalarHold,
                        "position": prim.PositionHold,
                        "rotation": prim.RotationHold,
                    }[task](value)
                elif kind == "ramp":
                    built[task] = prim.ScalarRamp(
                        value,
                        None if "to_deg" not in spec else math.radians(spec["to_deg"]),
                        rate=None if "rate_deg_s" not in spec else math.radians(spec["rate_deg_s"]),
                        duration=spec.get("duration"),
                        start_time=t0,
                        smooth=smooth,
                    )
                elif kind == "line":
                    built[task] = prim.LinearMove(
                        value,
                        spec.get("displacement"),
                        duration=spec.get("duration"),
                        speed=spec.get("speed"),
                        velocity=spec.get("velocity"),
                        start_time=t0,
                        smooth=smooth,
                    )
                elif kind == "slerp":
                    end = self._rotation_spec(ctx, model, spec["to"], f"{path}.to")
                    built[task] = prim.Slerp(
                        value, end, spec["duration"], start_time=t0, smooth=smooth
                    )
            except prim.TrajectoryError as exc:
                raise ctx.error(path, str(exc)) from exc
        return prim.Trajectory(**built)

    def variant(self, name: str) -> Scenario:
        """The scenario with the named variant's overrides applied (variants not inherited)."""
        for v in self.variants:
            if v["name"] == name:
                raw = _merge_overrides(self.raw, v.get("overrides", {}))
                raw.pop("variants", None)
                raw.pop("paper", None)
                raw["name"] = f"{self.name}:{name}"
                if "description" in v:
                    raw["description"] = v["description"]
                sc = parse_scenario(raw, source=f"{self.source} (variant {name})")
                sc.variant_of = self.name
                return sc
        names = [v["name"] for v in self.variants]
        raise ScenarioError(f"{self.source}: variants: no variant named {name!r} ({names})")


# --------------------------------------------------------------------------- parsing
def _parse_poses(ctx: _Ctx, raw) -> dict[str, np.ndarray]:
    poses = {"home": HOME_POSE.copy()}
    if raw is None:
        return poses
    for name, value in _mapping(ctx, raw, "reference_poses").items():
        poses[name] = np.radians(_vector(ctx, value, f"reference_poses.{name}", 8))
    return poses


def _check_reference(ctx, poses, spec, path):
    ref = spec.get("reference")
    if not isinstance(ref, str) or ref not in poses:
        raise ctx.error(f"{path}.reference", f"unknown reference pose {ref!r} ({sorted(poses)})")


def _check_rotation_spec(ctx, poses, spec, path):
    spec = _mapping(ctx, spec, path, {"matrix", "quaternion", "reference"})
    if len(spec) != 1:
        raise ctx.error(path, "give exactly one of matrix, quaternion, reference")
    if "matrix" in spec:
        m = spec["matrix"]
        if not isinstance(m, list) or len(m) != 3:
            raise ctx.error(f"{path}.matrix", f"expected 3 rows of 3 numbers, got {m!r}")
        R = np.array([_vector(ctx, row, f"{path}.matrix[{i}]", 3) for i, row in enumerate(m)])
        with np.errstate(over="ignore", invalid="ignore"):  # huge entries: not a rotation
            proper = so3.is_rotation(R, tol=1e-6)
        if not proper:
            raise ctx.error(f"{path}.matrix", "not a proper rotation matrix (R^T R = I, det 1)")
    elif "quaternion" in spec:
        qv = _vector(ctx, spec["quaternion"], f"{path}.quaternion", 4)
        try:
            so3.quaternion_to_matrix(qv)
        except ValueError as exc:
            raise ctx.error(f"{path}.quaternion", str(exc)) from exc
    else:
        _check_reference(ctx, poses, spec, path)


def _parse_start(ctx: _Ctx, raw, poses) -> dict:
    st = _mapping(ctx, raw, "start", _START_KEYS)
    out: dict[str, Any] = {}
    if "scapula" in st:
        s = _mapping(ctx, st["scapula"], "start.scapula", {"deg", "reference", "rhythm"})
        if len(s) != 1:
            raise ctx.error("start.scapula", "give exactly one of deg, reference, rhythm")
        if "deg" in s:
            _number(ctx, s["deg"], "start.scapula.deg")
        elif "reference" in s:
            _check_reference(ctx, poses, s, "start.scapula")
        elif s["rhythm"] is not True:
            raise ctx.error("start.scapula.rhythm", "must be true (or leave it out)")
        out["scapula"] = dict(s)
    if "handle_position" in st:
        path = "start.handle_position"
        s = _mapping(ctx, st["handle_position"], path, {"value", "reference", "offset"})
        if ("value" in s) == ("reference" in s):
            raise ctx.error(path, "give exactly one of value, reference")
        if "value" in s:
            _vector(ctx, s["value"], f"{path}.value", 3)
        else:
            _check_reference(ctx, poses, s, path)
        if "offset" in s:
            _vector(ctx, s["offset"], f"{path}.offset", 3)
        out["handle_position"] = dict(s)
    if "handle_rotation" in st:
        _check_rotation_spec(ctx, poses, st["handle_rotation"], "start.handle_rotation")
        out["handle_rotation"] = dict(st["handle_rotation"])
    if "sew_angle" in st:
        path = "start.sew_angle"
        s = _mapping(ctx, st["sew_angle"], path, {"deg", "reference", "offset_deg"})
        if ("deg" in s) == ("reference" in s):
            raise ctx.error(path, "give exactly one of deg, reference")
        if "deg" in s:
            _number(ctx, s["deg"], f"{path}.deg")
        else:
            _check_reference(ctx, poses, s, path)
        if "offset_deg" in s:
            _number(ctx, s["offset_deg"], f"{path}.offset_deg")
        out["sew_angle"] = dict(s)
    if "ik_seeds_deg" in st:
        seeds = st["ik_seeds_deg"]
        if not isinstance(seeds, list):
            raise ctx.error(
                "start.ik_seeds_deg", f"expected a list of 8-angle lists, got {seeds!r}"
            )
        out["ik_seeds_deg"] = [
            _vector(ctx, s, f"start.ik_seeds_deg[{i}]", 8).tolist() for i, s in enumerate(seeds)
        ]
    if not any(k in out for k in _TASK_START.values()):
        raise ctx.error("start", "at least one start target is needed")
    return out


_TASK_FIELDS = {
    "hold": {"type"},
    "off": {"type"},
    "rhythm": {"type", "gain", "reference_deg", "offset_deg", "lower_deg", "upper_deg", "through"},
    "ramp": {"type", "to_deg", "rate_deg_s", "duration", "start_time", "smooth"},
    "line": {"type", "displacement", "velocity", "speed", "duration", "start_time", "smooth"},
    "slerp": {"type", "to", "duration", "start_time", "smooth"},
}


#: Largest |value| of the numeric task fields: the bounds of mgaxos_trajectory.primitives
#: (and rhythm.MAX_GAIN) in the file's units. Derived quantities (e.g. a ramp's end, start +
#: rate * duration) are checked by the primitives when the trajectory is built at load time.
_FIELD_LIMITS = {
    "duration": MAX_DURATION, "speed": MAX_SPEED, "start_time": MAX_START_TIME,
    "gain": MAX_GAIN, "reference_deg": math.degrees(MAX_ANGLE),
    "offset_deg": math.degrees(MAX_ANGLE), "lower_deg": math.degrees(MAX_ANGLE),
    "upper_deg": math.degrees(MAX_ANGLE), "to_deg": math.degrees(MAX_ANGLE),
    "rate_deg_s": math.degrees(MAX_RATE),
}


def _parse_tasks(ctx: _Ctx, raw, poses, start) -> dict:
    tasks = _mapping(ctx, raw, "tasks", _TASK_KEYS)
    out: dict[str, Any] = {}
    for task in ("scapula", "position", "rotation", "sew"):
        path = f"tasks.{task}"
        spec = tasks.get(task)
        if spec is None:
            out[task] = None
            continue
        spec = _mapping(ctx, spec, path)
        kind = spec.get("type")
        if not isinstance(kind, str) or kind not in _PRIMITIVES[task]:
            raise ctx.error(
                f"{path}.type", f"expected one of {sorted(_PRIMITIVES[task])}, got {kind!r}"
            )
        _mapping(ctx, spec, path, _TASK_FIELDS[kind])
        for key in ("duration", "speed"):
            if key in spec:
                _number(ctx, spec[key], f"{path}.{key}", positive=True,
                        magnitude=_FIELD_LIMITS[key])
        for key in ("start_time", "gain", "reference_deg", "offset_deg", "lower_deg",
                    "upper_deg", "to_deg", "rate_deg_s"):
            if key in spec:
                _number(ctx, spec[key], f"{path}.{key}", magnitude=_FIELD_LIMITS[key])
        if "start_time" in spec:
            _number(ctx, spec["start_time"], f"{path}.start_time", nonnegative=True)
        if "smooth" in spec:
            _bool(ctx, spec["smooth"], f"{path}.smooth")
        for key in ("displacement", "velocity"):
            if key in spec:
                _vector(ctx, spec[key], f"{path}.{key}", 3)
        if kind == "line":
            has_v = "velocity" in spec
            if has_v == ("displacement" in spec):
                raise ctx.error(path, "give exactly one of displacement, velocity")
            if not has_v and ("speed" in spec) == ("duration" in spec):
                raise ctx.error(path, "with a displacement give exactly one of speed, duration")
            if has_v and "speed" in spec:
                raise ctx.error(f"{path}.speed", "not allowed with a velocity")
        if kind == "ramp" and sum(k in spec for k in ("to_deg", "rate_deg_s", "duration")) not in (
            1, 2
        ):
            raise ctx.error(path, "give two of to_deg, rate_deg_s, duration (or rate_deg_s)")
        if kind == "slerp":
            if "to" not in spec or "duration" not in spec:
                raise ctx.error(path, "a slerp needs 'to' and 'duration'")
            _check_rotation_spec(ctx, poses, spec["to"], f"{path}.to")
        if kind == "rhythm" and "through" in spec:
            thr = spec["through"]
            if not isinstance(thr, list) or len(thr) != 2:
                raise ctx.error(f"{path}.through", f"expected two pose names, got {thr!r}")
            for i, n in enumerate(thr):
                if not isinstance(n, str) or n not in poses:
                    raise ctx.error(f"{path}.through[{i}]", f"unknown reference pose {n!r}")
            for key in ("gain", "reference_deg", "offset_deg"):
                if key in spec:
                    raise ctx.error(f"{path}.{key}", "not allowed together with 'through'")
        if kind in ("hold", "ramp", "line", "slerp") and _TASK_START[task] not in start:
            raise ctx.error(path, f"a '{kind}' needs start.{_TASK_START[task]}")
        out[task] = dict(spec)
    if "rhythm" in start.get("scapula", {}) and (out["scapula"] or {}).get("type") != "rhythm":
        raise ctx.error("start.scapula.rhythm", "needs tasks.scapula of type rhythm")
    return out


def _parse_paper(ctx: _Ctx, raw, variant_names: set[str]) -> dict:
    """The ``paper`` section: what the paper reports, for the comparison table."""
    p = _mapping(ctx, raw, "paper", _PAPER_KEYS)
    out: dict[str, Any] = {}
    if "section" in p:
        if not isinstance(p["section"], str):
            raise ctx.error("paper.section", f"expected a string, got {p['section']!r}")
        out["section"] = p["section"]
    times = p.get("bound_reached_time")
    if times is not None:
        if not isinstance(times, list) or len(times) != len(TASK_NAMES):
            raise ctx.error(
                "paper.bound_reached_time",
                f"expected {len(TASK_NAMES)} values (s or null) in task order "
                f"{list(TASK_NAMES)}, got {times!r}",
            )
        out["bound_reached_time"] = [
            None if t is None else _number(ctx, t, f"paper.bound_reached_time[{i}]",
                                           nonnegative=True, magnitude=MAX_DURATION)
            for i, t in enumerate(times)
        ]
    remarks = _mapping(ctx, p.get("remarks") or {}, "paper.remarks")
    for key, text in remarks.items():
        if not isinstance(text, str):
            raise ctx.error(f"paper.remarks.{key}", f"expected a string, got {text!r}")
    out["remarks"] = dict(remarks)
    compare = p.get("compare") or []
    if not isinstance(compare, list):
        raise ctx.error("paper.compare", f"expected a list of variant names, got {compare!r}")
    for i, n in enumerate(compare):
        if not isinstance(n, str) or n not in variant_names:
            raise ctx.error(f"paper.compare[{i}]",
                            f"no variant named {n!r} ({sorted(variant_names)})")
    out["compare"] = list(compare)
    return out


def parse_scenario(raw, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) and build a :class:`Scenario`.

    Raises:
        ScenarioError: naming ``source`` and the offending field.
    """
    ctx = _Ctx(source)
    data = _mapping(ctx, raw, "", _TOP_KEYS) if isinstance(raw, dict) else None
    if data is None:
        raise ScenarioError(f"{source}: expected a mapping at the top level, got {raw!r}")
    for key in ("name", "duration", "start", "tasks"):
        if key not in data:
            raise ctx.error(key, "required field missing")
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ctx.error("name", f"expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("description", f"expected a string, got {description!r}")
    duration = _number(ctx, data["duration"], "duration", positive=True, magnitude=MAX_DURATION)

    lraw = _mapping(ctx, data.get("lengths") or {}, "lengths", _LENGTH_KEYS)
    defaults = LinkLengths()
    lengths = LinkLengths(
        **{
            k: _number(ctx, lraw.get(k, getattr(defaults, k)), f"lengths.{k}", positive=True)
            for k in ("scapula", "upper_arm", "forearm", "hand")
        }
    )
    allow = _bool(ctx, lraw.get("allow_out_of_range", False), "lengths.allow_out_of_range")

    sraw = dict(_mapping(ctx, data.get("solver") or {}, "solver", _SOLVER_KEYS))
    _check_fields(ctx, sraw, "solver", _SOLVER_FIELD_TYPES)
    for key in ("priority", "manipulability_bounds", "transition_bounds", "sew_fade"):
        if key in sraw:
            if not isinstance(sraw[key], list):
                raise ctx.error(f"solver.{key}", f"expected a list, got {sraw[key]!r}")
            sraw[key] = tuple(sraw[key])
    for key in ("manipulability_bounds", "transition_bounds"):
        if key in sraw:
            vals = sraw[key]
            if len(vals) != len(TASK_NAMES):
                raise ctx.error(
                    f"solver.{key}",
                    f"expected {len(TASK_NAMES)} values in task order {list(TASK_NAMES)}, "
                    f"got {list(vals)!r}",
                )
            for i, v in enumerate(vals):
                _number(ctx, v, f"solver.{key}[{i}]", nonnegative=True)
    if "priority" in sraw:
        for i, v in enumerate(sraw["priority"]):
            if v not in TASK_NAMES:
                raise ctx.error(f"solver.priority[{i}]", f"unknown task {v!r} ({list(TASK_NAMES)})")
    try:
        solver = TpikConfig(**sraw)
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise ctx.error("solver", str(exc)) from exc
    n_steps = duration / solver.dt
    if not n_steps <= MAX_STEPS:
        raise ctx.error(
            "duration",
            f"{duration:g} s at solver.dt = {solver.dt:g} s is {n_steps:g} control steps "
            f"(at most {MAX_STEPS:g})",
        )

    vraw = dict(_mapping(ctx, data.get("servo") or {}, "servo", _SERVO_KEYS))
    _check_fields(ctx, vraw, "servo", _SERVO_FIELD_TYPES)
    if isinstance(vraw.get("max_acceleration"), list):
        vraw["max_acceleration"] = tuple(vraw["max_acceleration"])
    try:
        servo = ServoConfig(**vraw)
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise ctx.error("servo", str(exc)) from exc

    poses = _parse_poses(ctx, data.get("reference_poses"))
    start = _parse_start(ctx, data["start"], poses)
    tasks = _parse_tasks(ctx, data["tasks"], poses, start)

    variants = data.get("variants") or []
    if not isinstance(variants, list):
        raise ctx.error("variants", f"expected a list, got {variants!r}")
    seen = set()
    for i, v in enumerate(variants):
        path = f"variants[{i}]"
        v = _mapping(ctx, v, path, {"name", "description", "overrides"})
        vname = v.get("name")
        if not isinstance(vname, str) or not vname or vname in seen:
            raise ctx.error(f"{path}.name", f"expected a new non-empty name, got {vname!r}")
        seen.add(vname)
        if "overrides" in v:
            ov = _mapping(ctx, v["overrides"], f"{path}.overrides",
                          _TOP_KEYS - {"variants", "paper"})
            if "name" in ov:
                raise ctx.error(f"{path}.overrides.name", "a variant cannot rename the scenario")
    paper = _parse_paper(ctx, data["paper"], seen) if data.get("paper") is not None else None
    sc = Scenario(
        name=name.strip(),
        description=description.strip(),
        duration=duration,
        lengths=lengths,
        allow_out_of_range=allow,
        solver=solver,
        servo=servo,
        reference_poses=poses,
        start=start,
        tasks=tasks,
        variants=[dict(v) for v in variants],
        paper=paper,
        raw=copy.deepcopy(data),
        source=source,
    )
    try:
        model = sc.build_model()
    except LinkLengthError as exc:
        raise ctx.error("lengths", str(exc)) from exc
    # Evaluate the start targets and build the trajectory once, so that a reference pose where
    # phi is undefined, an inconsistent rhythm or a primitive parameter out of bounds is
    # reported at load time, naming the field (the start IK is left to resolve_start).
    sc.build_trajectory(model, sc.start_targets(model))
    # Validate the variants now, so a broken one is reported at load time.
    for v in sc.variants:
        sc.variant(v["name"])
    return sc


# --------------------------------------------------------------------------- files
def scenario_path(name: str, config_dir: Path | str) -> Path:
    """``config_dir/scenario_<name>.yaml``."""
    return Path(config_dir) / f"scenario_{name}.yaml"


def available_scenarios(config_dir: Path | str) -> list[str]:
    """Names of the scenario files in ``config_dir`` (sorted)."""
    d = Path(config_dir)
    return sorted(p.stem[len("scenario_"):] for p in d.glob("scenario_*.yaml"))


def load_scenario(name_or_path: str | Path, config_dir: Path | str | None = None) -> Scenario:
    """Load and validate a scenario by name (``scenario_<name>.yaml`` in ``config_dir``) or
    by file path.

    Raises:
        ScenarioError: for a missing file, invalid YAML or an invalid scenario.
    """
    p = Path(name_or_path)
    if not (p.suffix in (".yaml", ".yml") and p.exists()):
        if config_dir is None:
            raise ScenarioError(f"scenario {name_or_path!r}: no such file and no config dir")
        p = scenario_path(str(name_or_path), config_dir)
        if not p.exists():
            names = available_scenarios(config_dir)
            raise ScenarioError(
                f"scenario {str(name_or_path)!r}: {p} not found (available: {names})"
            )
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p.name}: not UTF-8 text: {exc}") from exc
    except OSError as exc:
        raise ScenarioError(f"{p.name}: cannot be read: {exc}") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{p.name}: invalid YAML: {exc}") from exc
    except (ValueError, ArithmeticError, RecursionError) as exc:
        # e.g. a date the YAML timestamp rule matches but datetime refuses (2001-13-01)
        raise ScenarioError(f"{p.name}: invalid YAML value: {exc}") from exc
    return parse_scenario(raw, source=p.name)
