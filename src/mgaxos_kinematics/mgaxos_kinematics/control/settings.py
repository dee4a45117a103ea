"""The TPIK node's parameters and the settings built from them, validated as one unit.

* :func:`tpik_param_specs`: every parameter of the ``tpik`` node as a
  :class:`~mgaxos_kinematics.node_params.ParamSpec`, defaults taken from ``dh.py``,
  ``limits.py`` and :class:`~mgaxos_kinematics.tpik.TpikConfig` (never restated); deployment
  choices live in config/tpik.yaml.
* :func:`build_tpik_settings` validates a WHOLE parameter set and builds the new
  :class:`TpikSettings` (config, limits, model, solver) or raises
  :class:`~mgaxos_kinematics.node_params.ParameterError`; the node swaps settings in one
  assignment, so a change applies all-or-nothing.

Units: SI (m, rad, s) unless a name says otherwise; vectors in the base frame 0.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dh import JOINT_NAMES, LENGTH_RANGES, LinkLengthError, LinkLengths
from ..limits import JointLimits
from ..model import SEW_REFERENCE, ExoskeletonModel
from ..node_params import ParameterError, ParamSpec, merge_parameters
from ..tasks import TASK_NAMES
from ..tpik import TpikConfig, TpikSolver
from .commands import MAX_STAMP_LEAD, STATUS_TASK_NAMES

__all__ = ["MAX_JOINT_SPEED_CAP", "TpikSettings", "build_tpik_settings", "tpik_param_specs"]

_TASK_ALIASES = {**{n: n for n in TASK_NAMES}, **{v: k for k, v in STATUS_TASK_NAMES.items()}}

#: Upper bound a joint velocity limit parameter may be set to [rad/s] (a person is inside).
MAX_JOINT_SPEED_CAP = 3.0

def _joint_param(joint: str, what: str) -> str:
    return f"joints.{joint}.{what}"


def tpik_param_specs() -> list[ParamSpec]:
    """The TPIK node's parameters; defaults from dh.py, limits.py and TpikConfig."""
    cfg = TpikConfig()
    lengths = LinkLengths()
    lim = JointLimits()
    specs = [
        ParamSpec("rate_hz", 1.0 / cfg.dt, "control rate [Hz]; the solver's dt = 1 / rate_hz",
                  1.0, 1000.0),
        ParamSpec("command_timeout", 0.2,
                  "hold (zero velocity) when the last valid task command is older than this [s]",
                  0.005, 10.0),
        ParamSpec("joint_state_timeout", 0.1,
                  "hold (zero velocity) when the last joint state is older than this [s]",
                  0.005, 10.0),
        ParamSpec("stamp_skew_tolerance", MAX_STAMP_LEAD,
                  "largest difference between a task command's stamp (the sender's clock) and "
                  "this node's clock, either way [s]: beyond it commands are refused as clock "
                  "skew (hold, status message 'clock skew: ...'); from half of it they are "
                  "tracked with that message", 0.001, 3600.0),
        ParamSpec("gain", cfg.gain, "task error feedback gain K [1/s] (paper: 10)", 0.0, 1000.0),
        ParamSpec("priority", list(cfg.priority),
                  "task names, highest priority first (scapula, position|handle_position, "
                  "rotation|handle_rotation, sew); tasks left out are disabled"),
        ParamSpec("reconstruction", cfg.reconstruction,
                  "enable task reconstruction at the manipulability bounds (Section VI)"),
        ParamSpec("manipulability_source", cfg.manipulability_source,
                  "'projected' (m of J_i N_{i-1}) or 'task' (m of J_i)"),
        ParamSpec("singular_value_cutoff", cfg.singular_value_cutoff,
                  "absolute singular-value cut-off of the pseudo-inverses", 1e-12, 0.1),
        ParamSpec("sew_fade_low", cfg.sew_fade[0],
                  "SEW conditioning below which the SEW task is off [1]", 0.0, 1.0),
        ParamSpec("sew_fade_high", cfg.sew_fade[1],
                  "SEW conditioning above which the SEW task is fully on [1]", 0.0, 1.0),
        ParamSpec("sew_reference", list(SEW_REFERENCE),
                  "SEW reference vector v, base frame [1] (normalised; default -z0, gravity)"),
        ParamSpec("allow_out_of_range", False,
                  "accept link lengths outside their adjustment ranges (the paper's Lu, Lf)"),
        ParamSpec("joint_limit_margin", float(lim.margin),
                  "the solver never commands a joint closer than this to a hard stop [rad]",
                  0.0, 0.5),
        ParamSpec("servo_time_constant", cfg.servo_time_constant,
                  "time constant of the joint velocity servo [s] (its datasheet; 0 = it "
                  "follows at once): the reconstruction guards the index the arm comes to "
                  "rest at, with the motion the servo still carries", 0.0, 1.0),
        ParamSpec("servo_max_acceleration", 0.0,
                  "acceleration limit of the joint velocity servo [rad/s^2] (0 = unlimited)",
                  0.0, 1e5),
    ]
    for i, task in enumerate(TASK_NAMES):
        specs.append(ParamSpec(
            f"manipulability_bound.{task}", float(cfg.manipulability_bounds[i]),
            f"manipulability bound m_bar of the {task} task (0 = unbounded) "
            f"[{'m^3' if task == 'position' else '1'}]", 0.0, 10.0))
        specs.append(ParamSpec(
            f"transition_bound.{task}", float(cfg.transition_bounds[i]),
            f"width of the transition region above the {task} task's bound (same unit)",
            0.0, 10.0))
    for name, rng in LENGTH_RANGES.items():
        specs.append(ParamSpec(
            f"link_lengths.{name}", float(getattr(lengths, name)),
            f"passive {name} length [m] (adjustment range {rng.low}-{rng.high} m)", 0.01, 1.0))
    for i, joint in enumerate(JOINT_NAMES):
        specs.append(ParamSpec(_joint_param(joint, "lower"), float(lim.lower[i]),
                               f"lower hard stop of {joint} [rad]", -2 * math.pi, 2 * math.pi))
        specs.append(ParamSpec(_joint_param(joint, "upper"), float(lim.upper[i]),
                               f"upper hard stop of {joint} [rad]", -2 * math.pi, 2 * math.pi))
        specs.append(ParamSpec(_joint_param(joint, "max_velocity"), float(lim.max_velocity[i]),
                               f"velocity limit of {joint} [rad/s]", 1e-3, MAX_JOINT_SPEED_CAP))
    return specs


@dataclass(frozen=True)
class TpikSettings:
    """Everything the TPIK node runs with, built and validated as one unit.

    Attributes:
        values: the parameter values it was built from (name -> value).
        rate_hz: control rate [Hz]; command_timeout, joint_state_timeout,
            stamp_skew_tolerance: [s].
        config: solver settings (dt = 1 / rate_hz); limits: joint limits; model: kinematics.
        solver: a TpikSolver on ``model`` with ``config``.
        warnings: tolerated problems (lengths outside their ranges) to log.
    """

    values: dict[str, Any]
    rate_hz: float
    command_timeout: float
    joint_state_timeout: float
    config: TpikConfig
    limits: JointLimits
    model: ExoskeletonModel
    solver: TpikSolver
    warnings: tuple[str, ...] = ()
    stamp_skew_tolerance: float = MAX_STAMP_LEAD


def build_tpik_settings(values: Mapping[str, Any]) -> TpikSettings:
    """Validate a whole TPIK parameter set and build its settings (nothing is applied here).

    ``values`` maps every name of :func:`tpik_param_specs` to a value (missing names take the
    default).

    Raises:
        ParameterError: naming the parameter(s) at fault.
    """
    specs = tpik_param_specs()
    v = merge_parameters(specs, {}, values)
    prio = []
    for name in v["priority"]:
        if name not in _TASK_ALIASES:
            raise ParameterError(
                f"priority: unknown task {name!r} (allowed: {sorted(_TASK_ALIASES)})"
            )
        prio.append(_TASK_ALIASES[name])
    if len(set(prio)) != len(prio):
        raise ParameterError(f"priority: a task is listed twice: {v['priority']}")
    if v["manipulability_source"] not in ("projected", "task"):
        raise ParameterError(
            "manipulability_source: must be 'projected' or 'task', got "
            f"{v['manipulability_source']!r}"
        )
    if not v["sew_fade_low"] < v["sew_fade_high"]:
        raise ParameterError(
            f"sew_fade_low ({v['sew_fade_low']}) must be < sew_fade_high ({v['sew_fade_high']})"
        )
    lower = [v[_joint_param(j, "lower")] for j in JOINT_NAMES]
    upper = [v[_joint_param(j, "upper")] for j in JOINT_NAMES]
    vmax = [v[_joint_param(j, "max_velocity")] for j in JOINT_NAMES]
    for j, lo, hi in zip(JOINT_NAMES, lower, upper, strict=True):
        if not lo < hi:
            raise ParameterError(
                f"joints.{j}.lower ({lo}) must be < joints.{j}.upper ({hi}) [rad]"
            )
    try:
        limits = JointLimits(lower=np.array(lower), upper=np.array(upper),
                             max_velocity=np.array(vmax), margin=v["joint_limit_margin"])
    except ValueError as exc:
        raise ParameterError(f"joints.* / joint_limit_margin: {exc}") from None
    try:
        config = TpikConfig(
            dt=1.0 / v["rate_hz"],
            gain=v["gain"],
            priority=tuple(prio),
            manipulability_bounds=tuple(v[f"manipulability_bound.{t}"] for t in TASK_NAMES),
            transition_bounds=tuple(v[f"transition_bound.{t}"] for t in TASK_NAMES),
            reconstruction=v["reconstruction"],
            manipulability_source=v["manipulability_source"],
            singular_value_cutoff=v["singular_value_cutoff"],
            sew_fade=(v["sew_fade_low"], v["sew_fade_high"]),
            servo_time_constant=v["servo_time_constant"],
            servo_max_acceleration=v["servo_max_acceleration"] or None,
            joint_limits=True,
            velocity_limits=True,
        )
    except ValueError as exc:
        raise ParameterError(f"solver parameters: {exc}") from None
    lengths = LinkLengths(**{n: v[f"link_lengths.{n}"] for n in LENGTH_RANGES})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = ExoskeletonModel(
                lengths, allow_out_of_range=v["allow_out_of_range"],
                sew_reference=v["sew_reference"], limits=limits,
            )
        except LinkLengthError as exc:
            raise ParameterError(f"link_lengths.*: {exc}") from None
        except ValueError as exc:
            raise ParameterError(f"sew_reference: {exc}") from None
    return TpikSettings(
        values=v,
        rate_hz=v["rate_hz"],
        command_timeout=v["command_timeout"],
        joint_state_timeout=v["joint_state_timeout"],
        config=config,
        limits=limits,
        model=model,
        solver=TpikSolver(model, config),
        warnings=tuple(str(w.message) for w in caught),
        stamp_skew_tolerance=v["stamp_skew_tolerance"],
    )
