"""Validation of a scenario file's sections (the schema: :mod:`mgaxos_trajectory.scenario`).

Each ``_parse_<section>`` checks one section of the mapping loaded from YAML and returns its
validated value; every error is a :class:`ScenarioError` naming the file and the field
(``scenario_A.yaml: solver.manipulability_bounds: ...``). Checking the whole scenario (start
targets, trajectory, variants) needs the :class:`~mgaxos_trajectory.scenario.Scenario` and is
done by :func:`mgaxos_trajectory.scenario.parse_scenario`. Units: degrees in the files (keys
ending in ``_deg`` or ``deg``), metres, seconds; base frame 0.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import HOME_POSE, LinkLengths
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TpikConfig
from mgaxos_servo_sim.servo import ServoConfig

from .primitives import (
    MAX_ANGLE,
    MAX_DURATION,
    MAX_RATE,
    MAX_SPEED,
    MAX_START_TIME,
)
from .rhythm import MAX_GAIN

__all__ = ["MAX_STEPS", "ScenarioError"]

_TOP_KEYS = {
    "name", "description", "duration", "lengths", "solver", "servo", "reference_poses",
    "start", "tasks", "variants", "paper",
}
_PAPER_KEYS = {"section", "bound_reached_time", "remarks", "compare"}
_LENGTH_KEYS = {"scapula", "upper_arm", "forearm", "hand", "allow_out_of_range"}
_SOLVER_KEYS = {
    "dt", "gain", "priority", "manipulability_bounds", "transition_bounds",
    "manipulability_source", "reconstruction", "singular_value_cutoff", "sew_fade",
    "joint_limits", "velocity_limits", "servo_time_constant", "servo_max_acceleration",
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
    "servo_time_constant": "number0", "servo_max_acceleration": "acceleration",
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


# --------------------------------------------------------------------------- sections
def _parse_top(ctx: _Ctx, raw) -> dict:
    """The top-level mapping, with its required fields."""
    data = _mapping(ctx, raw, "", _TOP_KEYS) if isinstance(raw, dict) else None
    if data is None:
        raise ScenarioError(f"{ctx.source}: expected a mapping at the top level, got {raw!r}")
    for key in ("name", "duration", "start", "tasks"):
        if key not in data:
            raise ctx.error(key, "required field missing")
    return data


def _parse_header(ctx: _Ctx, data: dict) -> tuple[str, str, float]:
    """``name``, ``description`` and ``duration`` [s]."""
    name = data["name"]
    if not isinstance(name, str) or not name.strip():
        raise ctx.error("name", f"expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("description", f"expected a string, got {description!r}")
    duration = _number(ctx, data["duration"], "duration", positive=True, magnitude=MAX_DURATION)
    return name, description, duration


def _parse_lengths(ctx: _Ctx, raw) -> tuple[LinkLengths, bool]:
    """The passive link lengths [m] (default the paper's set) and ``allow_out_of_range``."""
    lraw = _mapping(ctx, raw or {}, "lengths", _LENGTH_KEYS)
    defaults = LinkLengths()
    lengths = LinkLengths(
        **{
            k: _number(ctx, lraw.get(k, getattr(defaults, k)), f"lengths.{k}", positive=True)
            for k in ("scapula", "upper_arm", "forearm", "hand")
        }
    )
    allow = _bool(ctx, lraw.get("allow_out_of_range", False), "lengths.allow_out_of_range")
    return lengths, allow


def _parse_solver(ctx: _Ctx, raw, duration: float) -> TpikConfig:
    """The TPIK settings; ``duration`` [s] at their ``dt`` must be at most MAX_STEPS steps."""
    sraw = dict(_mapping(ctx, raw or {}, "solver", _SOLVER_KEYS))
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
    return solver


def _parse_servo(ctx: _Ctx, raw) -> ServoConfig:
    """The servo simulator settings."""
    vraw = dict(_mapping(ctx, raw or {}, "servo", _SERVO_KEYS))
    _check_fields(ctx, vraw, "servo", _SERVO_FIELD_TYPES)
    if isinstance(vraw.get("max_acceleration"), list):
        vraw["max_acceleration"] = tuple(vraw["max_acceleration"])
    try:
        return ServoConfig(**vraw)
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise ctx.error("servo", str(exc)) from exc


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


def _parse_variants(ctx: _Ctx, raw) -> tuple[list[dict[str, Any]], set[str]]:
    """The variants (name, description, overrides; each checked whole by
    :meth:`~mgaxos_trajectory.scenario.Scenario.variant`) and the set of their names."""
    variants = raw or []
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
    return [dict(v) for v in variants], seen
