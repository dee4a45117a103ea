"""Wearer scenarios as YAML data: the person moves the arm (issue 23, sections 4-5).

A wearer scenario file (``config/wearer_<name>.yaml``) describes one in-process run of the
wearer mode: the exoskeleton (lengths, solver, servo, start pose: the sections of a scenario
file, :mod:`mgaxos_trajectory.scenario`, checked by the same code), a simulated wearer inside
it (:class:`mgaxos_servo_sim.wearer.SimulatedWearer`), the wearer-mode admittance
(:class:`mgaxos_kinematics.admittance.AdmittanceConfig`), the virtual fixtures
(:func:`mgaxos_kinematics.fixtures.fixtures_from_dict`) and whether the baseline controller
(:class:`mgaxos_kinematics.admittance_baseline.HandleAdmittanceBaseline`) runs beside it with
the same wearer. Units: m, s; angles in degrees where the key says so (``*_deg``, ``deg``);
base frame 0 (z0 up, -y0 forward, the right arm at x < 0).

Schema (keys marked * are required)::

    name*: wearer_free_reaching      # the results folder's name
    description: ...
    duration*: 7.0                   # s
    lengths, solver, servo, reference_poses: as in a scenario file
    start*:                          # as in a scenario file: the start pose by IK
      scapula: {reference: ready}
      handle_position: {reference: ready}
      ...
    wearer*:
      intention*: {case: free_reaching, duration: 1.5}   # or {segments: [...]}
      length_error: {upper_arm: 0.004, forearm: -0.003}  # m, or 4 numbers (fitting error)
      couplings:                     # per sensor (upper_arm, forearm, handle): CuffCoupling
        upper_arm: {stiffness: 3000, damping: 30}        # N/m, N s/m, ...
      effects: {force_noise_std: 0.3, torque_noise_std: 0.02, time_constant: 0.0,
                bias: [[6 numbers], [6], [6]], seed: 1}  # SensorEffects
      max_velocity: 3.0              # rad/s, the human joints
      gain: 20.0                     # 1/s, the human arm's tracking
    admittance:                      # AdmittanceConfig
      scapula_mode: admittance       # or rhythm (then rhythm: below) or hold
      tasks: {position: {damping: 40.0}}                 # per-task TaskAdmittance overrides
      passivity: true
      rhythm: {gain: 0.33, reference_deg: 30, offset_deg: -30}   # a scenario file's rhythm
    fixtures:                        # fixtures_from_dict's list
      - {type: wall, point: [x, y, z], normal: [nx, ny, nz]}
    baseline: true                   # also run the baseline with the same wearer

Everything is checked at load time, the start IK, the wearer's motor plan on its own arm and
the controllers included, so that a bad value is a :class:`WearerScenarioError` (a
ScenarioError) naming the file and the field, e.g. ``wearer_wall_push.yaml: fixtures[0].normal
must be 3 finite numbers, not all 0, got [0, 0, 0]`` or ``wearer_x.yaml:
wearer.couplings.handle.stiffness must be >= 0, got -1.0``, never a failure once it runs.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mgaxos_kinematics.admittance import (
    DEFAULT_ADMITTANCE,
    SCAPULA_MODES,
    AdmittanceConfig,
    TaskAdmittance,
)
from mgaxos_kinematics.admittance_baseline import HandleAdmittanceBaseline
from mgaxos_kinematics.fixtures import FixtureError, Fixtures, fixtures_from_dict
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_kinematics.wearer import WearerController
from mgaxos_servo_sim.wearer import SimulatedWearer

from .scenario import Scenario, StartState, parse_scenario
from .scenario_schema import _TASK_START, ScenarioError, _bool, _Ctx, _mapping, _number

__all__ = [
    "MAX_COUPLING_DAMPING",
    "MAX_COUPLING_STIFFNESS",
    "WearerScenario",
    "WearerScenarioError",
    "available_wearer_scenarios",
    "is_wearer_file",
    "load_wearer_scenario",
    "parse_wearer_scenario",
    "wearer_scenario_path",
]

#: Sections shared with scenario files (checked by :func:`~.scenario.parse_scenario`).
_COMMON_KEYS = {"name", "description", "duration", "lengths", "solver", "servo",
                "reference_poses", "start"}
_TOP_KEYS = _COMMON_KEYS | {"wearer", "admittance", "fixtures", "baseline"}
_WEARER_KEYS = {"intention", "length_error", "couplings", "effects", "max_velocity", "gain"}
_ADMITTANCE_KEYS = {f.name for f in dataclasses.fields(AdmittanceConfig)} | {"rhythm"}
_TASK_ADMITTANCE_KEYS = {f.name for f in dataclasses.fields(TaskAdmittance)}
_ADMITTANCE_BOOLS = ("anti_windup", "passivity")
#: Soft tissue is about 1-10 kN/m (issue 23); a cuff stiffer than this is a typing error.
MAX_COUPLING_STIFFNESS = 1e5  # N/m
MAX_COUPLING_DAMPING = 1e3  # N s/m
#: The file name prefix of a wearer scenario in a config directory.
PREFIX = "wearer_"


class WearerScenarioError(ScenarioError):
    """An invalid wearer scenario; the message names the file and the field."""


class _WCtx(_Ctx):
    def error(self, path: str, msg: str) -> WearerScenarioError:
        return WearerScenarioError(f"{self.source}: {path}: {msg}")


@dataclass
class WearerScenario:
    """A validated wearer scenario (see the module docstring for the file).

    Attributes:
        name, description, duration [s]: as in the file.
        base: the scenario of the common sections (tasks held at their start): the model,
            solver, servo and start pose come from it.
        start: the start state (IK of the start targets, resolved at load time).
        intention: the ``wearer.intention`` mapping; wearer_options: the other wearer
            keyword arguments (length_error, couplings, effects, max_velocity, gain).
        admittance: the wearer mode's settings; fixtures: its virtual fixtures.
        rhythm: the ``admittance.rhythm`` spec (scapula_mode rhythm) or None.
        baseline: run the baseline controller with the same wearer as well.
        raw: the mapping it was parsed from; source: file name for messages.
    """

    name: str
    description: str
    duration: float
    base: Scenario
    start: StartState
    intention: dict[str, Any]
    wearer_options: dict[str, Any]
    admittance: AdmittanceConfig
    fixtures: Fixtures
    rhythm: dict[str, Any] | None = None
    baseline: bool = False
    raw: dict[str, Any] = field(default_factory=dict)
    source: str = "<wearer scenario>"

    @property
    def dt(self) -> float:
        return self.base.solver.dt

    @property
    def steps(self) -> int:
        return self.base.steps

    def build_model(self) -> ExoskeletonModel:
        return self.base.build_model()

    def build_wearer(self, model: ExoskeletonModel) -> SimulatedWearer:
        """A fresh simulated wearer at the start pose (at t = 0, its sensors restarted)."""
        return SimulatedWearer(model, copy.deepcopy(self.intention), self.start.q,
                               dt=self.dt, **copy.deepcopy(self.wearer_options))

    def scapula_rule(self, model: ExoskeletonModel):
        """The rhythm as a WearerController scapula rule (scapula_mode rhythm), else None."""
        if self.rhythm is None:
            return None
        rhythm = self.base._rhythm(model)
        return lambda q, qd: rhythm.sample(0.0, q, qd)

    def build_controller(self, model: ExoskeletonModel) -> WearerController:
        """This project's wearer mode: a fresh solver, admittance and passivity observer."""
        return WearerController(model, TpikSolver(model, self.base.solver), self.admittance,
                                self.fixtures, self.scapula_rule(model))

    def build_baseline(self, model: ExoskeletonModel) -> HandleAdmittanceBaseline:
        """The generic handle admittance, with the same handle dynamics, gain and period."""
        tasks = self.admittance.tasks
        return HandleAdmittanceBaseline(model, self.dt, self.base.solver.gain,
                                        tasks["position"], tasks["rotation"])


# --------------------------------------------------------------------------- sections
def _base_raw(ctx: _Ctx, data: dict, rhythm: dict | None) -> dict:
    """The common sections as a scenario mapping, each task held at its start target."""
    raw = {k: copy.deepcopy(v) for k, v in data.items() if k in _COMMON_KEYS}
    start = data.get("start")
    tasks: dict[str, Any] = {}
    if isinstance(start, dict):
        for task, key in _TASK_START.items():
            tasks[task] = {"type": "hold"} if key in start else None
    if rhythm is not None:
        tasks["scapula"] = {"type": "rhythm", **rhythm}
    raw["tasks"] = tasks
    return raw


def _parse_wearer_section(ctx: _Ctx, raw) -> tuple[dict, dict]:
    """(intention mapping, SimulatedWearer keyword arguments), types checked; the values are
    checked when the wearer is built (:func:`_build`)."""
    w = _mapping(ctx, raw, "wearer", _WEARER_KEYS)
    if "intention" not in w:
        raise ctx.error("wearer.intention", "required field missing")
    intention = _mapping(ctx, w["intention"], "wearer.intention")
    options = {k: copy.deepcopy(v) for k, v in w.items() if k != "intention"}
    for key in ("max_velocity", "gain"):
        if key in options:
            options[key] = _number(ctx, options[key], f"wearer.{key}", positive=True)
    couplings = options.get("couplings")
    if isinstance(couplings, dict):
        for sensor, c in couplings.items():
            if not isinstance(c, dict):
                continue  # the wearer names it
            for key, top in (("stiffness", MAX_COUPLING_STIFFNESS),
                             ("damping", MAX_COUPLING_DAMPING)):
                if key in c:
                    _number(ctx, c[key], f"wearer.couplings.{sensor}.{key}", nonnegative=True,
                            magnitude=top)
    effects = options.get("effects")
    if isinstance(effects, dict) and isinstance(effects.get("bias"), list):
        effects["bias"] = _bias(ctx, effects["bias"])
    return dict(intention), options


def _bias(ctx: _Ctx, bias: list) -> np.ndarray:
    path = "wearer.effects.bias"
    if len(bias) != 3:
        raise ctx.error(path, f"expected 3 rows (upper_arm, forearm, handle) of 6 numbers "
                              f"[N, N m], got {bias!r}")
    rows = []
    for i, row in enumerate(bias):
        if not isinstance(row, list) or len(row) != 6:
            raise ctx.error(f"{path}[{i}]", f"expected 6 numbers [fx, fy, fz, mx, my, mz], "
                                            f"got {row!r}")
        rows.append([_number(ctx, v, f"{path}[{i}][{j}]") for j, v in enumerate(row)])
    return np.array(rows)


def _parse_admittance(ctx: _Ctx, raw) -> tuple[AdmittanceConfig, dict | None]:
    """The admittance settings (per-task overrides merged onto the defaults) and the rhythm
    spec (only with scapula_mode rhythm)."""
    a = dict(_mapping(ctx, raw or {}, "admittance", _ADMITTANCE_KEYS))
    tasks = dict(DEFAULT_ADMITTANCE)
    for name, over in _mapping(ctx, a.pop("tasks", None) or {}, "admittance.tasks",
                               set(TASK_NAMES)).items():
        over = _mapping(ctx, over, f"admittance.tasks.{name}", _TASK_ADMITTANCE_KEYS)
        for key, value in over.items():
            _number(ctx, value, f"admittance.tasks.{name}.{key}")
        try:
            tasks[name] = dataclasses.replace(DEFAULT_ADMITTANCE[name], **over)
        except ValueError as exc:
            raise WearerScenarioError(f"{ctx.source}: admittance.tasks.{name}.{exc}") from None
    mode = a.get("scapula_mode", "admittance")
    if mode not in SCAPULA_MODES:
        raise ctx.error("admittance.scapula_mode",
                        f"expected one of {', '.join(SCAPULA_MODES)}, got {mode!r}")
    rhythm = a.pop("rhythm", None)
    if (mode == "rhythm") != (rhythm is not None):
        raise ctx.error("admittance.rhythm", "give it exactly when scapula_mode is rhythm "
                                             "(the scapulohumeral rhythm's parameters)")
    if rhythm is not None:
        rhythm = dict(_mapping(ctx, rhythm, "admittance.rhythm"))
        rhythm.pop("type", None)
    for key in _ADMITTANCE_BOOLS:
        if key in a:
            _bool(ctx, a[key], f"admittance.{key}")
    for key, value in a.items():
        if key not in _ADMITTANCE_BOOLS and key != "scapula_mode":
            _number(ctx, value, f"admittance.{key}")
    try:
        return AdmittanceConfig(tasks=tasks, **a), rhythm
    except ValueError as exc:
        raise WearerScenarioError(f"{ctx.source}: admittance.{exc}") from None


def _parse_fixtures(ctx: _Ctx, raw) -> Fixtures:
    try:
        return fixtures_from_dict([] if raw is None else raw)
    except FixtureError as exc:
        raise WearerScenarioError(f"{ctx.source}: {exc}") from None


def _check_start_outside_walls(ctx: _Ctx, raw, fixtures: Fixtures, p: np.ndarray) -> None:
    walls = iter(fixtures.walls)
    for i, entry in enumerate(raw or []):
        if entry.get("type") != "wall":
            continue
        d = next(walls).distance(p)
        if d < 0.0:
            raise ctx.error(f"fixtures[{i}]", f"the start handle position "
                                              f"{np.round(p, 4).tolist()} m is {-d:.4f} m "
                                              "inside the wall (its normal points out)")


def _build(ctx: _Ctx, sc: WearerScenario, fixtures_raw) -> None:
    """Build the model, the wearer and both controllers once: every value checked."""
    model = sc.build_model()
    try:
        sc.build_wearer(model)
    except ValueError as exc:  # WearerError, IntentionError: the message names the field
        msg = str(exc)
        root = re.split(r"[ .\[:]", msg, maxsplit=1)[0]
        where = ("solver." if root == "dt" else "wearer." if root in _WEARER_KEYS
                 else "wearer.intention.")
        raise WearerScenarioError(f"{ctx.source}: {where}{msg}") from None
    try:
        sc.build_controller(model)
    except ValueError as exc:
        raise WearerScenarioError(f"{ctx.source}: admittance: {exc}") from None
    p0 = model.forward(sc.start.q).handle_position
    _check_start_outside_walls(ctx, fixtures_raw, sc.fixtures, p0)


def parse_wearer_scenario(raw, source: str = "<wearer scenario>") -> WearerScenario:
    """Validate a wearer scenario mapping (as loaded from YAML) and build it.

    Raises:
        ScenarioError (WearerScenarioError for the wearer's own sections): naming ``source``
            and the offending field.
    """
    ctx = _WCtx(source)
    if not isinstance(raw, dict):
        raise WearerScenarioError(f"{source}: expected a mapping at the top level, got "
                                  f"{raw!r}")
    data = _mapping(ctx, raw, "", _TOP_KEYS)
    for key in ("name", "duration", "start", "wearer"):
        if key not in data:
            raise ctx.error(key, "required field missing")
    admittance, rhythm = _parse_admittance(ctx, data.get("admittance"))
    try:
        base = parse_scenario(_base_raw(ctx, data, rhythm), source=source)
    except ScenarioError as exc:  # the rhythm is checked as the held scenario's scapula task
        msg = str(exc).replace(f"{source}: tasks.scapula", f"{source}: admittance.rhythm")
        raise WearerScenarioError(msg) from None
    intention, options = _parse_wearer_section(ctx, data["wearer"])
    fixtures = _parse_fixtures(ctx, data.get("fixtures"))
    baseline = _bool(ctx, data.get("baseline", False), "baseline")
    model = base.build_model()
    start = base.resolve_start(model)
    sc = WearerScenario(name=base.name, description=base.description,
                        duration=base.duration, base=base, start=start,
                        intention=intention, wearer_options=options, admittance=admittance,
                        fixtures=fixtures, rhythm=rhythm, baseline=baseline,
                        raw=copy.deepcopy(data), source=source)
    _build(ctx, sc, data.get("fixtures"))
    return sc


# --------------------------------------------------------------------------- files
def wearer_scenario_path(name: str, config_dir: Path | str) -> Path:
    """``config_dir/<name>.yaml`` for a name that starts with ``wearer_``, else
    ``config_dir/wearer_<name>.yaml``."""
    stem = name if name.startswith(PREFIX) else PREFIX + name
    return Path(config_dir) / f"{stem}.yaml"


def available_wearer_scenarios(config_dir: Path | str) -> list[str]:
    """Names (file stems, ``wearer_...``) of the wearer scenario files in ``config_dir``."""
    return sorted(p.stem for p in Path(config_dir).glob(f"{PREFIX}*.yaml"))


def _read_yaml(p: Path):
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise WearerScenarioError(f"{p.name}: not UTF-8 text: {exc}") from exc
    except OSError as exc:
        raise WearerScenarioError(f"{p.name}: cannot be read: {exc}") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise WearerScenarioError(f"{p.name}: invalid YAML: {exc}") from exc
    except (ValueError, ArithmeticError, RecursionError) as exc:
        raise WearerScenarioError(f"{p.name}: invalid YAML value: {exc}") from exc


def is_wearer_file(path: Path | str) -> bool:
    """Whether a YAML file is a wearer scenario (its top level has a ``wearer`` section)."""
    try:
        data = _read_yaml(Path(path))
    except ScenarioError:
        return Path(path).name.startswith(PREFIX)
    return isinstance(data, dict) and "wearer" in data


def load_wearer_scenario(name_or_path: str | Path,
                         config_dir: Path | str | None = None) -> WearerScenario:
    """Load and validate a wearer scenario by name (``wearer_<name>.yaml`` in
    ``config_dir``, the prefix optional) or by file path.

    Raises:
        ScenarioError: a missing file, invalid YAML or an invalid scenario, naming the file.
    """
    p = Path(name_or_path)
    if not (p.suffix in (".yaml", ".yml") and p.exists()):
        if config_dir is None:
            raise WearerScenarioError(f"wearer scenario {name_or_path!r}: no such file and "
                                      "no config dir")
        p = wearer_scenario_path(str(name_or_path), config_dir)
        if not p.exists():
            raise WearerScenarioError(
                f"wearer scenario {str(name_or_path)!r}: {p} not found (available: "
                f"{available_wearer_scenarios(config_dir)})")
    return parse_wearer_scenario(_read_yaml(p), source=p.name)

