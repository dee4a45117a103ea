"""Kinematic model of the MGA Exoskeleton: forward kinematics, task functions and Jacobians.

All quantities are in the base frame 0 (z0 up, -y0 forward, right arm at x < 0), in metres and
radians. The four tasks of Table II are

    1. scapula elevation   xi  = theta_1                          Jacobian 1x8
    2. handle position     p_h = o_8 + Lh x_8                     Jacobian 3x8 (linear)
    3. handle rotation     R_h = R_08                             Jacobian 3x8 (angular, z_i)
    4. SEW (swivel) angle  phi = atan2(w^ . (l x p), l . p)       Jacobian 1x8

with shoulder S = o_2, elbow E = o_5, wrist W = o_6, w = W - S, e = E - S, p and l the
projections of e and of the reference unit vector v onto the plane normal to w.

SEW Jacobian (derived here; eq. (5) of the paper is garbled and ignores that S moves with
theta_1). With u = w/|w|, p^ = p/|p|, l^ = l/|l|:

    dphi/de = (u x p^)^T / |p|
    dphi/dw = [ (u . v) (u x l^) / |l|  -  (u . e) (u x p^) / |p| ]^T / |w|
    J_phi   = dphi/de (J_E - J_S) + dphi/dw (J_W - J_S)

phi is undefined when the arm is straight (|p| = 0) or w is parallel to v (|l| = 0).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from . import _compiled
from .dh import (
    DEFAULT_SENSORS,
    L1,
    L2,
    LW,
    N_JOINTS,
    LinkLengths,
    SensorPlacement,
    dh_table,
    sensor_origins,
    validate_lengths,
)
from .limits import JointLimits

#: Rows of the stacked (augmented) 8x8 task Jacobian, in the paper's priority order.
TASK_ROWS: dict[str, slice] = {
    "scapula": slice(0, 1),
    "position": slice(1, 4),
    "rotation": slice(4, 7),
    "sew": slice(7, 8),
}

#: Default SEW reference vector v, base frame: gravity, the paper's vertical reference plane.
SEW_REFERENCE = (0.0, 0.0, -1.0)

#: Below this normalized size (|p|/|e| or |l|) the SEW angle is reported undefined.
SEW_UNDEFINED_TOLERANCE = 1e-6

# Frame index (1..8) of each point whose Jacobian is needed: handle (8), S (2), E (5), W (6).
_POINT_FRAMES = (8, 2, 5, 6)
_POINT_ORIGINS = [k - 1 for k in _POINT_FRAMES[1:]]  # rows of the o_1..o_8 array
# Joint j moves the origin of frame k only if j <= k.
_POINT_MASK = np.array(
    [[[1.0] if j <= k else [0.0] for j in range(1, 9)] for k in _POINT_FRAMES]
)  # (4, 8, 1)
_K_LE_J = np.array([[k <= j for j in range(8)] for k in range(8)])[:, None, :, None]
_K_LT_J = np.array([[k < j for j in range(8)] for k in range(8)], dtype=float)[:, :, None]
_C1, _C2 = [1, 2, 0], [2, 0, 1]
_EYE4 = np.eye(4)


def sew_terms(e: np.ndarray, w: np.ndarray, v: np.ndarray):
    """SEW angle, conditioning and gradient for (B, 3) vectors e = E - S, w = W - S.

    Uses u x p = u x e and |p| = |u x e| (p is e without its component along u = w/|w|):

        phi     = atan2(-|w| v.(w x e), |w|^2 v.e - (w.v)(w.e))
        dphi/de = |w| (w x e) / |w x e|^2
        dphi/dw = [ (w.v)(w x v) / |w x v|^2 - (w.e)(w x e) / |w x e|^2 ] / |w|

    Returns:
        phi (B,) [rad], NaN where undefined; arm_bend |p|/|e| (B,); reference_clearance |l|
        (B,); gradient (B, 6) = [dphi/de, dphi/dw], zero where undefined.
    """
    wb = w[:, None, :]
    ev = np.empty_like(w, shape=(w.shape[0], 2, 3))
    ev[:, 0] = e
    ev[:, 1] = v
    cr = wb[..., _C1] * ev[..., _C2] - wb[..., _C2] * ev[..., _C1]  # w x e, w x v
    cn2 = (cr * cr).sum(axis=2)  # |w x e|^2, |w x v|^2
    wn2 = (w * w).sum(axis=1)
    wn = np.sqrt(wn2)
    we, wv = (ev @ w[:, :, None])[..., 0].T  # w.e, w.v
    en = np.sqrt((e * e).sum(axis=1))
    bend = np.sqrt(cn2[:, 0]) / (wn * en)
    clearance = np.sqrt(cn2[:, 1]) / wn
    defined = (bend > SEW_UNDEFINED_TOLERANCE) & (clearance > SEW_UNDEFINED_TOLERANCE)
    y = -wn * (cr[:, 0] @ v)
    x = wn2 * (e @ v) - wv * we
    phi = np.where(defined, np.arctan2(y, x), np.nan)
    inv = np.where(defined[:, None], 1.0 / np.where(defined[:, None], cn2, 1.0), 0.0)
    grad = np.empty((w.shape[0], 6))
    grad[:, :3] = (wn * inv[:, 0])[:, None] * cr[:, 0]
    grad[:, 3:] = ((wv * inv[:, 1])[:, None] * cr[:, 1] - (we * inv[:, 0])[:, None] * cr[:, 0])
    grad[:, 3:] /= wn[:, None]
    return phi, bend, clearance, grad


class SewAngleUndefined(ValueError):
    """The SEW angle is undefined: the arm is straight or w is parallel to the reference v."""


def as_configuration(q, name: str = "q") -> np.ndarray:
    """Validate a joint configuration: 8 finite angles [rad] -> float array (8,).

    Raises:
        ValueError: naming the problem (wrong size, non-numeric, NaN or inf).
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {N_JOINTS} numbers, got {q!r}") from exc
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name} must have shape ({N_JOINTS},), got {arr.shape}")
    if not all(map(math.isfinite, arr.tolist())):  # a tenth of np.isfinite(arr).all()
        bad = np.flatnonzero(~np.isfinite(arr)) + 1
        raise ValueError(f"{name} has non-finite joint angles at joints {bad.tolist()}")
    return arr


@dataclass(frozen=True)
class ForwardKinematics:
    """Frames and task-relevant points of one configuration (base frame 0, metres)."""

    frames: np.ndarray  #: (9, 4, 4) T_0i, frames[0] = identity
    shoulder: np.ndarray  #: (3,) S = origin of frame 2
    elbow: np.ndarray  #: (3,) E = origin of frame 5
    wrist: np.ndarray  #: (3,) W = origin of frame 6
    handle_position: np.ndarray  #: (3,) p_h = o_8 + Lh x_8
    handle_rotation: np.ndarray  #: (3, 3) R_h = R_08


@dataclass(frozen=True)
class TaskJacobians:
    """The four task Jacobians at one configuration, base frame 0."""

    scapula: np.ndarray  #: (1, 8) [rad/rad]
    position: np.ndarray  #: (3, 8) [m/rad]
    rotation: np.ndarray  #: (3, 8) angular velocity columns z_i [1]
    sew: np.ndarray  #: (1, 8) [rad/rad]; zeros where the SEW angle is undefined
    sew_defined: bool

    def stacked(self) -> np.ndarray:
        """The 8x8 augmented Jacobian, rows in priority order (see TASK_ROWS)."""
        return np.vstack([self.scapula, self.position, self.rotation, self.sew])


@dataclass(frozen=True)
class SewGeometry:
    """SEW angle and how well defined it is at one configuration."""

    angle: float  #: phi [rad] in (-pi, pi], NaN if undefined
    defined: bool
    arm_bend: float  #: |p| / |e|: sine of the angle between upper arm and S-W line
    reference_clearance: float  #: |l|: sine of the angle between w and the reference v


@dataclass
class KinematicsBatch:
    """Kinematics of B configurations at once (the solver's working representation).

    Attributes are stacked along a leading batch axis of size B.
    """

    frames: np.ndarray  #: (B, 9, 4, 4)
    handle_position: np.ndarray  #: (B, 3)
    handle_rotation: np.ndarray  #: (B, 3, 3)
    jacobian: np.ndarray  #: (B, 8, 8) augmented Jacobian, rows as TASK_ROWS
    sew_angle: np.ndarray  #: (B,) NaN where undefined
    arm_bend: np.ndarray  #: (B,) |p|/|e|
    reference_clearance: np.ndarray  #: (B,) |l|
    point_jacobians: np.ndarray  #: (B, 4, 8, 3) linear Jacobians of handle, S, E, W
    sew_vectors: np.ndarray  #: (B, 6) [e, w] = [E - S, W - S]
    sew_gradient: np.ndarray  #: (B, 6) [dphi/de, dphi/dw], zero where undefined
    sew_point_jacobian: np.ndarray  #: (B, 8, 6) [de/dq_j, dw/dq_j] per joint j


class ExoskeletonModel:
    """The MGAXOS kinematic model for given passive link lengths.

    Args:
        lengths: passive lengths Ls, Lu, Lf, Lh [m].
        allow_out_of_range: accept lengths outside the adjustment ranges (with a warning),
            e.g. the paper's simulation set.
        sew_reference: fixed unit reference vector v of the SEW angle, base frame. Default
            -z0 (gravity), the paper's vertical reference plane.
        l1, l2: fixed scapula geometry [m]; wrist_offset: Lw [m].
        limits: joint limits used by the solvers and simulators.
        sensors: force/torque sensor placements by name (dh.SENSOR_NAMES; default
            dh.DEFAULT_SENSORS); their origins in the link frames are ``sensor_origins``.
        compiled: use the numba kernels for single configurations (None: when installed).

    Raises:
        LinkLengthError: for invalid lengths; ValueError for a bad reference vector;
        SensorPlacementError for a bad sensor placement.
    """

    def __init__(
        self,
        lengths: LinkLengths | None = None,
        allow_out_of_range: bool = False,
        sew_reference=SEW_REFERENCE,
        l1: float = L1,
        l2: float = L2,
        wrist_offset: float = LW,
        limits: JointLimits | None = None,
        compiled: bool | None = None,
        sensors: dict[str, SensorPlacement] | None = None,
    ) -> None:
        self.lengths = lengths if lengths is not None else LinkLengths()
        self.length_warnings = validate_lengths(self.lengths, allow_out_of_range)
        for msg in self.length_warnings:
            warnings.warn(msg, stacklevel=2)
        for name, value in (("l1", l1), ("l2", l2), ("wrist_offset", wrist_offset)):
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0 m, got {value}")
        v = np.asarray(sew_reference, dtype=float).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-9:
            raise ValueError(f"sew_reference must be a finite non-zero 3-vector, got {v}")
        self.sew_reference = v / np.linalg.norm(v)
        self.l1, self.l2, self.wrist_offset = float(l1), float(l2), float(wrist_offset)
        self.limits = limits if limits is not None else JointLimits()
        self.dh = dh_table(self.lengths, self.l1, self.l2, self.wrist_offset)
        self.sensors = dict(DEFAULT_SENSORS if sensors is None else sensors)
        #: (3, 3) origin of each force sensor (dh.SENSOR_NAMES order) in its link frame [m]
        self.sensor_origins = sensor_origins(self.sensors, self.dh, self.lengths.hand)

        alpha = np.array([r.alpha for r in self.dh])
        self._ca, self._sa = np.cos(alpha), np.sin(alpha)
        self._ca[np.abs(self._ca) < 1e-15] = 0.0
        # Columns 2 and 3 and the last row of every T_{i-1,i} do not depend on theta_i.
        template = np.zeros((N_JOINTS, 4, 4))
        for i, r in enumerate(self.dh):
            template[i, 0, 3] = r.a
            template[i, 1, 2], template[i, 1, 3] = -self._sa[i], -self._sa[i] * r.d
            template[i, 2, 2], template[i, 2, 3] = self._ca[i], self._ca[i] * r.d
            template[i, 3, 3] = 1.0
        self._template = template
        self._a = np.array([r.a for r in self.dh])
        self._d = np.array([r.d for r in self.dh])
        self.compiled = _compiled.AVAILABLE if compiled is None else bool(compiled)
        if self.compiled and not _compiled.AVAILABLE:
            raise RuntimeError("compiled kernels requested but numba is not available")

    # ------------------------------------------------------------------ batched kernel
    def evaluate(self, Q: np.ndarray) -> KinematicsBatch:
        """Kinematics and the augmented Jacobian of a batch of configurations.

        Args:
            Q: (B, 8) joint angles [rad]; not validated here (the public single-configuration
               methods validate), so callers must pass finite values.
        """
        Q = np.asarray(Q, dtype=float)
        B = Q.shape[0]
        if B == 1 and self.compiled:
            return self._evaluate_compiled(Q[0])
        c, s = np.cos(Q), np.sin(Q)
        T = np.empty((B, N_JOINTS, 4, 4))
        T[:] = self._template
        T[:, :, 0, 0] = c
        T[:, :, 0, 1] = -s
        T[:, :, 1, 0] = s * self._ca
        T[:, :, 1, 1] = c * self._ca
        T[:, :, 2, 0] = s * self._sa
        T[:, :, 2, 1] = c * self._sa

        F = np.empty((B, N_JOINTS + 1, 4, 4))
        F[:, 0] = _EYE4
        for i in range(N_JOINTS):
            np.matmul(F[:, i], T[:, i], out=F[:, i + 1])

        Z = F[:, 1:, :3, 2]  # (B, 8, 3) joint axes z_1..z_8
        O = F[:, 1:, :3, 3]  # (B, 8, 3) frame origins o_1..o_8
        # Points handle, S, E, W and their linear Jacobians z_j x (P - o_j), j <= frame(P).
        P = np.empty((B, 4, 3))
        P[:, 0] = O[:, 7] + self.lengths.hand * F[:, 8, :3, 0]
        P[:, 1:] = O[:, _POINT_ORIGINS]
        D = P[:, :, None, :] - O[:, None, :, :]  # (B, 4, 8, 3)
        Zb = Z[:, None]
        JP = (Zb[..., _C1] * D[..., _C2] - Zb[..., _C2] * D[..., _C1]) * _POINT_MASK

        e, w = P[:, 2] - P[:, 1], P[:, 3] - P[:, 1]
        sew, bend, clearance, grad = sew_terms(e, w, self.sew_reference)
        A = np.concatenate((JP[:, 2] - JP[:, 1], JP[:, 3] - JP[:, 1]), axis=2)  # (B, 8, 6)

        J = np.zeros((B, 8, N_JOINTS))
        J[:, 0, 0] = 1.0
        J[:, 1:4] = JP[:, 0].transpose(0, 2, 1)
        J[:, 4:7] = Z.transpose(0, 2, 1)
        J[:, 7] = (A @ grad[:, :, None])[..., 0]
        return KinematicsBatch(
            frames=F,
            handle_position=P[:, 0],
            handle_rotation=F[:, 8, :3, :3],
            jacobian=J,
            sew_angle=sew,
            arm_bend=bend,
            reference_clearance=clearance,
            point_jacobians=JP,
            sew_vectors=np.concatenate((e, w), axis=1),
            sew_gradient=grad,
            sew_point_jacobian=A,
        )

    def augmented_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The (8, 8) augmented Jacobian at ``q`` [rad] alone (base frame 0, rows in TASK_ROWS
        order): evaluate(q[None]).jacobian[0] without building the rest of the batch, for
        the reconstruction guard's check of a step (tpik.py). Not validated, like evaluate."""
        if not self.compiled:
            return self.evaluate(q[None]).jacobian[0]
        return self._kernel(q)[3][0]

    def _kernel(self, q: np.ndarray) -> tuple:
        """_compiled.kinematics at ``q`` into fresh (1, ...) arrays: (F, P, JP, J, A, grad, ew,
        phi, bend, clearance)."""
        F = np.empty((1, N_JOINTS + 1, 4, 4))
        P = np.empty((1, 4, 3))
        JP = np.empty((1, 4, N_JOINTS, 3))
        J = np.empty((1, 8, N_JOINTS))
        A = np.empty((1, N_JOINTS, 6))
        grad = np.empty((1, 6))
        ew = np.empty((1, 6))
        phi, bend, clearance = _compiled.kinematics(
            q, self._ca, self._sa, self._a, self._d, self.lengths.hand, self.sew_reference,
            SEW_UNDEFINED_TOLERANCE, F[0], P[0], JP[0], J[0], A[0], grad[0], ew[0],
        )
        return F, P, JP, J, A, grad, ew, phi, bend, clearance

    def _evaluate_compiled(self, q: np.ndarray) -> KinematicsBatch:
        F, P, JP, J, A, grad, ew, phi, bend, clearance = self._kernel(q)
        return KinematicsBatch(
            frames=F,
            handle_position=P[:, 0],
            handle_rotation=F[:, 8, :3, :3],
            jacobian=J,
            sew_angle=np.array([phi]),
            arm_bend=np.array([bend]),
            reference_clearance=np.array([clearance]),
            point_jacobians=JP,
            sew_vectors=ew,
            sew_gradient=grad,
            sew_point_jacobian=A,
        )

    @staticmethod
    def _sew_step(kin: KinematicsBatch, index: int) -> float:
        return _compiled.sew_fd_step(
            kin.sew_vectors[index], float(kin.arm_bend[index]),
            float(kin.reference_clearance[index]),
        )

    def jacobian_derivative(self, kin: KinematicsBatch, index: int = 0) -> np.ndarray:
        """dJ/dq_k of the augmented Jacobian at one configuration of ``kin``: (8, 8, 8) [k, row, j].

        Exact for the handle rows (the geometric Hessian: a column rotates with every joint
        before it, dJ_j/dq_k = z_k x J_j for k <= j, z_j x J_k otherwise; dz_j/dq_k = z_k x z_j
        for k < j). The SEW row combines the same point Hessians of S, E, W with the directional
        derivative of dphi/d(e, w) along each joint's (de, dw), by a central difference that is
        O(h^2) accurate, its step scaled with the SEW conditioning (see _compiled).
        """
        if self.compiled:
            dJ = np.empty((N_JOINTS, 8, N_JOINTS))
            _compiled.jacobian_derivative(
                kin.frames[index], kin.point_jacobians[index], kin.sew_point_jacobian[index],
                kin.sew_gradient[index], kin.sew_vectors[index], self.sew_reference,
                SEW_UNDEFINED_TOLERANCE, float(kin.arm_bend[index]),
                float(kin.reference_clearance[index]), dJ,
            )
            return dJ
        Z = kin.frames[index, 1:, :3, 2]  # (8, 3)
        X = np.concatenate((kin.point_jacobians[index], Z[None]), axis=0)  # (5, 8, 3)
        Zk = Z[:, None, None, :]  # (8, 1, 1, 3)
        Xb = X[None]  # (1, 5, 8, 3)
        C = Zk[..., _C1] * Xb[..., _C2] - Zk[..., _C2] * Xb[..., _C1]  # C[k, m, j] = z_k x X[m, j]
        H = np.where(_K_LE_J, C, C.transpose(2, 1, 0, 3))  # point Hessians, (8, 5, 8, 3)

        dJ = np.zeros((N_JOINTS, 8, N_JOINTS))
        dJ[:, 1:4] = H[:, 0].transpose(0, 2, 1)
        dJ[:, 4:7] = (C[:, 4] * _K_LT_J).transpose(0, 2, 1)

        A = kin.sew_point_jacobian[index]  # (8, 6): [de/dq_j, dw/dq_j]
        grad = kin.sew_gradient[index]
        if np.any(grad):
            dA = np.concatenate((H[:, 2] - H[:, 1], H[:, 3] - H[:, 1]), axis=2)  # (8, 8, 6)
            h = self._sew_step(kin, index)
            ew = kin.sew_vectors[index] + h * np.concatenate((A, -A))  # (16, 6)
            g = sew_terms(ew[:, :3], ew[:, 3:], self.sew_reference)[3]
            dgrad = (g[:N_JOINTS] - g[N_JOINTS:]) / (2.0 * h)  # (8, 6): d grad / dq_k
            dJ[:, 7] = dgrad @ A.T + dA @ grad
        return dJ

    # ------------------------------------------------------------------ public API
    def forward(self, q) -> ForwardKinematics:
        """Forward kinematics of one configuration ``q`` (8 joint angles [rad])."""
        q = as_configuration(q)
        k = self.evaluate(q[None])
        F = k.frames[0]
        return ForwardKinematics(
            frames=F,
            shoulder=F[2, :3, 3].copy(),
            elbow=F[5, :3, 3].copy(),
            wrist=F[6, :3, 3].copy(),
            handle_position=k.handle_position[0].copy(),
            handle_rotation=k.handle_rotation[0].copy(),
        )

    def task_jacobians(self, q) -> TaskJacobians:
        """The four task Jacobians at ``q`` in the base frame (see module docstring)."""
        q = as_configuration(q)
        k = self.evaluate(q[None])
        J = k.jacobian[0]
        return TaskJacobians(
            scapula=J[0:1].copy(),
            position=J[1:4].copy(),
            rotation=J[4:7].copy(),
            sew=J[7:8].copy(),
            sew_defined=bool(np.isfinite(k.sew_angle[0])),
        )

    def sew(self, q) -> SewGeometry:
        """SEW angle at ``q`` with its conditioning; never raises for a valid ``q``."""
        q = as_configuration(q)
        k = self.evaluate(q[None])
        phi = float(k.sew_angle[0])
        return SewGeometry(phi, math.isfinite(phi), float(k.arm_bend[0]),
                           float(k.reference_clearance[0]))

    def sew_angle(self, q) -> float:
        """SEW (swivel) angle phi at ``q`` [rad], in (-pi, pi].

        Raises:
            SewAngleUndefined: when the arm is straight or w is parallel to the reference v.
        """
        geo = self.sew(q)
        if not geo.defined:
            raise SewAngleUndefined(
                f"SEW angle undefined: arm bend |p|/|e| = {geo.arm_bend:.2e}, "
                f"reference clearance |l| = {geo.reference_clearance:.2e}"
            )
        return geo.angle

    def scapula_elevation(self, q) -> float:
        """Scapula elevation xi = theta_1 [rad]."""
        return float(as_configuration(q)[0])
