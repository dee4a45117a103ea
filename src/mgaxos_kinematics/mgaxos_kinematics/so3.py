"""SO(3) helpers: log/exp maps, quaternions (x, y, z, w as in ROS), slerp, validation.

The log and exp maps are written in scalar math on purpose: they run once per control step,
and numpy's fixed per-call cost on 3-vectors dominates at this size.
"""

from __future__ import annotations

import math

import numpy as np

#: Tolerance on ||R^T R - I|| and |det R - 1| for a matrix to count as a rotation.
ROTATION_TOLERANCE = 1e-6
#: Tolerance on | ||q|| - 1 | for a quaternion to count as a unit quaternion.
QUATERNION_TOLERANCE = 1e-3


def is_rotation(R, tol: float = ROTATION_TOLERANCE) -> bool:
    """True if ``R`` is a finite 3x3 proper orthonormal matrix."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        return False
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not abs(det - 1.0) <= tol:  # also False for NaN
        return False
    # max |R^T R - I| <= tol, in scalar math (a quarter of numpy's cost at 3x3)
    cols = ((a, d, g), (b, e, h), (c, f, i))
    for j in range(3):
        x0, x1, x2 = cols[j]
        for k in range(j, 3):
            y0, y1, y2 = cols[k]
            if not abs(x0 * y0 + x1 * y1 + x2 * y2 - (1.0 if j == k else 0.0)) <= tol:
                return False
    return True


def exp(omega) -> np.ndarray:
    """Rotation matrix of the rotation vector ``omega`` (axis times angle [rad])."""
    x, y, z = (float(v) for v in omega)
    th2 = x * x + y * y + z * z
    th = math.sqrt(th2)
    if th < 1e-8:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def log(R) -> np.ndarray:
    """Rotation vector (axis times angle, angle in [0, pi]) of a rotation matrix.

    Accurate near 0 and near pi (where the axis is read from the symmetric part).
    """
    R = R.tolist() if isinstance(R, np.ndarray) else [[float(x) for x in row] for row in R]
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    cos_th = max(-1.0, min(1.0, 0.5 * (r00 + r11 + r22 - 1.0)))
    sin2 = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)  # = sin(theta)
    th = math.atan2(sin2, cos_th)
    if th < 1e-6:
        k = 0.5 + th * th / 12.0
        return np.array([k * vx, k * vy, k * vz])
    if math.pi - th > 1e-4:
        k = th / (2.0 * math.sin(th))
        return np.array([k * vx, k * vy, k * vz])
    # Near pi: R ~ 2 a a^T - I, take the axis from the largest diagonal entry.
    diag = (r00, r11, r22)
    i = max(range(3), key=lambda j: diag[j])
    col = [R[0][i] + (1.0 if i == 0 else 0.0),
           R[1][i] + (1.0 if i == 1 else 0.0),
           R[2][i] + (1.0 if i == 2 else 0.0)]
    n = math.sqrt(col[0] ** 2 + col[1] ** 2 + col[2] ** 2)
    ax = [c / n for c in col]
    # Fix the sign with the (small) antisymmetric part.
    if ax[0] * vx + ax[1] * vy + ax[2] * vz < 0.0:
        ax = [-c for c in ax]
    return np.array([th * ax[0], th * ax[1], th * ax[2]])


def rotation_error(R_desired, R_actual) -> np.ndarray:
    """Orientation error log(R_d R^T) in the base frame [rad], so that R_d = exp(e) R."""
    return log(np.asarray(R_desired) @ np.asarray(R_actual).T)


def quaternion_to_matrix(q_xyzw, tol: float = QUATERNION_TOLERANCE) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w).

    Raises:
        ValueError: if the quaternion is not finite or its norm differs from 1 by more than
            ``tol`` (a zero-length or badly scaled quaternion is a malformed command, not
            something to normalize silently).
    """
    q = np.asarray(q_xyzw, dtype=float).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quaternion must be 4 finite numbers (x, y, z, w), got {q_xyzw!r}")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > tol:
        raise ValueError(f"quaternion norm {n:.6g} differs from 1 by more than {tol}")
    x, y, z, w = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(R) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def slerp(R0, R1, s: float) -> np.ndarray:
    """Geodesic interpolation R0 -> R1 at fraction ``s`` in [0, 1]."""
    return exp(s * log(np.asarray(R1) @ np.asarray(R0).T)) @ np.asarray(R0)


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    a = math.remainder(float(angle), 2.0 * math.pi)
    return math.pi if a == -math.pi else a
