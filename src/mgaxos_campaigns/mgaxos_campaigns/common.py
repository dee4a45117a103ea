"""Shared definitions of the library campaign: control period, bound sets, families, violation
kinds, the campaign's model and the random draws every part uses (angles rad, lengths m,
base frame 0)."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from mgaxos_kinematics.dh import LinkLengths
from mgaxos_kinematics.model import ExoskeletonModel

DT = 0.01  #: control period [s] (the paper's 100 Hz)
#: Fig. 4 near-singular poses [deg] (Section IV).
FIG4_POSES_DEG: dict[str, tuple[float, ...]] = {
    "fig4_type2": (-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0),
    "fig4_wrist": (-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0),
}
#: Manipulability (and transition) bounds per task, TASK_NAMES order: scenario A's and B's.
BOUND_SETS: dict[str, tuple[float, ...]] = {
    "A": (0.02, 0.02, 0.02, 0.02),
    "B": (0.0, 0.02, 0.4, 0.02),
}
PRIORITY_SWAPPED = ("scapula", "rotation", "position", "sew")
#: An armed index may not fall below this fraction of its bound.
RATIO_LIMIT = 0.98
#: Tolerances of the violation checks [rad/s relative, rad].
SPEED_TOLERANCE = 1e-9
POSITION_TOLERANCE = 1e-9
#: Measured positions may lie this many noise standard deviations beyond a hard stop.
NOISE_SIGMAS = 6.0
#: Held-task error tolerances of the long run [rad, m, rad, rad] (TASK_NAMES order).
HOLD_TOLERANCE = (math.radians(0.1), 1e-3, math.radians(0.1), math.radians(0.1))
#: Time into a hold after which a reachable target must have been reached [s].
HOLD_SETTLE = 2.0

STEP_KINDS = (
    "non_finite_velocity",
    "speed_above_limit",
    "command_past_safe_stop",
    "position_past_hard_stop",
    "manipulability_below_bound",
    "refused_valid_input",
    "accepted_invalid_input",
    "exception",
)
LONG_KINDS = (*STEP_KINDS, "hold_drift")
FUZZ_KINDS = (
    "unexpected_exception",
    "error_without_field",
    "non_finite_sample",
    "invalid_sample",
    "sample_exception",
)
FAMILIES = ("random", "boundary", "fig4_type2", "fig4_wrist", "sew_undefined")
_FAMILY_P = (0.3, 0.2, 0.175, 0.125, 0.2)
COVERAGE_KEYS = (
    "transition", "at_bound", "reconstructing", "joint_limited", "velocity_saturated",
    "sew_faded", "sew_near_undefined", "near_type2", "near_type4",
)
#: "SEW near its undefined region": min(|p|/|e|, |l|) below this (phi is undefined at 0; the
#: solver fades the task out between 0.06 and 0.03).
SEW_NEAR_UNDEFINED = 0.01
_MAX_RECORDS = 300  # violation records kept in the JSON (counts are always complete)
_LENGTHS = {"scapula": 0.20, "upper_arm": 0.30, "forearm": 0.35, "hand": 0.05}


def campaign_model() -> ExoskeletonModel:
    """The model of the paper's simulations (Section VII lengths, out-of-range tolerated)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(LinkLengths(**_LENGTHS), allow_out_of_range=True)

_CACHE: dict[str, Any] = {}


def _model() -> ExoskeletonModel:
    if "model" not in _CACHE:
        _CACHE["model"] = campaign_model()
    return _CACHE["model"]

def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _perpendicular(rng, d: np.ndarray) -> np.ndarray:
    """A random unit vector perpendicular to the unit vector d."""
    v = _unit(rng)
    v = v - d * float(v @ d)
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else _perpendicular(rng, d)


def _loguniform(rng, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _random_configuration(rng, model, elbow_deg=(10.0, 130.0)) -> np.ndarray:
    lim = model.limits
    lo, hi = lim.safe_lower + math.radians(3.0), lim.safe_upper - math.radians(3.0)
    q = rng.uniform(lo, hi)
    q[4] = math.radians(rng.uniform(*elbow_deg))
    return q
