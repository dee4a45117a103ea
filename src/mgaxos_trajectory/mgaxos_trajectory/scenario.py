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
      servo_time_constant: 0.0      # s: the servo's lag as the solver is told it (its
      servo_max_acceleration: null  # rad/s^2   datasheet; the servo section simulates it)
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
from mgaxos_kinematics.dh import LinkLengthError, LinkLengths
from mgaxos_kinematics.ik import DEFAULT_SEEDS_DEG, IkFailed, IkResult, solve_ik
from mgaxos_kinematics.model import ExoskeletonModel, SewAngleUndefined
from mgaxos_kinematics.tasks import TaskTargets
from mgaxos_kinematics.tpik import TpikConfig
from mgaxos_servo_sim.servo import ServoConfig

from . import primitives as prim
from .primitives import TrajectoryError
from .rhythm import ScapulohumeralRhythm, through_poses
from .scenario_schema import (
    _TASK_START,
    MAX_STEPS,
    ScenarioError,
    _Ctx,
    _merge_overrides,
    _parse_header,
    _parse_lengths,
    _parse_paper,
    _parse_poses,
    _parse_servo,
    _parse_solver,
    _parse_start,
    _parse_tasks,
    _parse_top,
    _parse_variants,
)

__all__ = [
    "Scenario",
    "ScenarioError",
    "StartState",
    "available_scenarios",
    "load_scenario",
    "parse_scenario",
    "scenario_path",
]

#: Iterations of the start-configuration fixed point when the start scapula follows the rhythm.
_RHYTHM_START_ITERATIONS = 50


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
def parse_scenario(raw, source: str = "<scenario>") -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) and build a :class:`Scenario`.

    The sections are checked in file order (:mod:`.scenario_schema`), then the scenario is
    built once to check what needs the model: lengths, start targets, trajectory, variants.

    Raises:
        ScenarioError: naming ``source`` and the offending field.
    """
    ctx = _Ctx(source)
    data = _parse_top(ctx, raw)
    name, description, duration = _parse_header(ctx, data)
    lengths, allow = _parse_lengths(ctx, data.get("lengths"))
    solver = _parse_solver(ctx, data.get("solver"), duration)
    servo = _parse_servo(ctx, data.get("servo"))
    poses = _parse_poses(ctx, data.get("reference_poses"))
    start = _parse_start(ctx, data["start"], poses)
    tasks = _parse_tasks(ctx, data["tasks"], poses, start)
    variants, variant_names = _parse_variants(ctx, data.get("variants"))
    paper = (_parse_paper(ctx, data["paper"], variant_names)
             if data.get("paper") is not None else None)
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
        variants=variants,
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
