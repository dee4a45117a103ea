"""The four operational-space tasks of Table II and their commanded targets."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import so3

#: Task names in the paper's default priority order (Table II).
TASK_NAMES: tuple[str, ...] = ("scapula", "position", "rotation", "sew")
#: Rows of each task in the stacked 8x8 augmented Jacobian.
TASK_DIMS: dict[str, int] = {"scapula": 1, "position": 3, "rotation": 3, "sew": 1}


class InvalidTargets(ValueError):
    """A task command is malformed; the message names the offending field."""


def _vector(value, size: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidTargets(f"{name} must be {size} numbers, got {value!r}") from exc
    if arr.shape != (size,):
        raise InvalidTargets(f"{name} must have {size} entries, got {arr.size}")
    values = arr.tolist()
    if not all(map(math.isfinite, values)):  # numpy's isfinite().all() costs 10 times more
        raise InvalidTargets(f"{name} is not finite: {values}")
    return arr


def _scalar(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidTargets(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(x):
        raise InvalidTargets(f"{name} is not finite: {x}")
    return x


@dataclass
class TaskTargets:
    """Desired task values and feed-forward task rates, base frame 0.

    A task whose target is None is inactive for this command (it is not controlled and its
    degrees of freedom are left to lower-priority tasks).

    Attributes:
        scapula: scapula elevation xi = theta_1 [rad].
        handle_position: p_h [m], (3,).
        handle_rotation: R_h = R_08, (3, 3) rotation matrix.
        sew_angle: SEW (swivel) angle phi [rad].
        scapula_rate: d(xi)/dt [rad/s].
        handle_linear_velocity: d(p_h)/dt [m/s], (3,).
        handle_angular_velocity: angular velocity of the handle [rad/s], (3,), base frame.
        sew_rate: d(phi)/dt [rad/s].
    """

    scapula: float | None = None
    handle_position: np.ndarray | None = None
    handle_rotation: np.ndarray | None = None
    sew_angle: float | None = None
    scapula_rate: float = 0.0
    handle_linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    handle_angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sew_rate: float = 0.0

    def validated(self) -> TaskTargets:
        """A copy with every field checked and converted to float arrays.

        Raises:
            InvalidTargets: naming the field (non-finite values, wrong sizes, a handle
                rotation that is not a proper orthonormal matrix).
        """
        rot = None
        if self.handle_rotation is not None:
            try:
                rot = np.asarray(self.handle_rotation, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InvalidTargets("handle_rotation must be a 3x3 matrix") from exc
            if rot.shape != (3, 3):
                raise InvalidTargets(f"handle_rotation must be 3x3, got shape {rot.shape}")
            if not so3.is_rotation(rot):
                raise InvalidTargets("handle_rotation is not a finite proper rotation matrix")
        return TaskTargets(
            scapula=None if self.scapula is None else _scalar(self.scapula, "scapula"),
            handle_position=None
            if self.handle_position is None
            else _vector(self.handle_position, 3, "handle_position"),
            handle_rotation=rot,
            sew_angle=None if self.sew_angle is None else _scalar(self.sew_angle, "sew_angle"),
            scapula_rate=_scalar(self.scapula_rate, "scapula_rate"),
            handle_linear_velocity=_vector(
                self.handle_linear_velocity, 3, "handle_linear_velocity"
            ),
            handle_angular_velocity=_vector(
                self.handle_angular_velocity, 3, "handle_angular_velocity"
            ),
            sew_rate=_scalar(self.sew_rate, "sew_rate"),
        )

    def active(self) -> dict[str, bool]:
        """Which tasks this command controls."""
        return {
            "scapula": self.scapula is not None,
            "position": self.handle_position is not None,
            "rotation": self.handle_rotation is not None,
            "sew": self.sew_angle is not None,
        }
