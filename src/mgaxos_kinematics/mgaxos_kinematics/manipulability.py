"""Manipulability indices (eq. 10) of task Jacobians, and their gradients.

m(J) = sqrt(det(J J^T)) is the product of the singular values of J [30].

For the task-priority scheme the index of task i is taken from its projected Jacobian
J^_i = J_i N_{i-1} (so algorithmic singularities are seen). With the higher-priority rows A
(stacked tasks 1..i-1) of full rank, N_{i-1} is the orthogonal projector onto null(A) and

    det(J^_i J^_i^T) = det(G([A; J_i])) / det(G(A)),    G(X) = X X^T

(a Schur complement). With L the Cholesky factor of G of all stacked rows in priority order,
m_i is therefore the product of L's diagonal over task i's rows, and, with R = L^T, Q = J^T R^-1
(the QR factorization J^T = Q R), d log R_kk / dq = (R^-1)[:, k]^T (dJ/dq) Q[:, k]. This gives
every projected index and its exact gradient from one 8x8 factorization and the Jacobian
derivative dJ/dq.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from . import _compiled

#: Ridge added to a singular Gram matrix so that its factorization exists [same units as G].
GRAM_RIDGE = 1e-12


def manipulability(J) -> float:
    """m = sqrt(det(J J^T)) of an (m, n) Jacobian, m <= n (eq. 10)."""
    J = np.atleast_2d(np.asarray(J, dtype=float))
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


class Factorization(NamedTuple):
    """Cholesky factor of the stacked Gram matrix, J J^T = L L^T, with J^T = Q L^T."""

    L: np.ndarray  #: (r, r) lower triangular
    Linv: np.ndarray  #: (r, r) L^-1 (lower triangular; its diagonal blocks are L_ii^-1)
    Q: np.ndarray  #: (n, r) orthonormal columns
    full_rank: bool  #: every task block is well above the singular-value cut-off


def factorize(
    J: np.ndarray, blocks: list[slice], cutoff: float, compiled: bool = _compiled.AVAILABLE
) -> Factorization:
    """Factor the stacked Jacobian ``J`` (rows in priority order).

    ``full_rank`` is True when every diagonal block L_ii (the projected Jacobian of task i in
    the basis Q_i) provably has all singular values above ``cutoff``: for a k x k block,
    sigma_min >= |det L_ii| / ||L_ii||_F^(k-1), and no pivot is round-off
    (_compiled.RELATIVE_PIVOT).
    """
    r, n = J.shape
    if compiled:  # a rank-deficient stack goes the numpy way, as without the kernels
        L, Linv, Q = np.empty((r, r)), np.empty((r, r)), np.empty((n, r))
        if _compiled.cholesky_factor(J, L, Linv, Q) and _full_rank(L, J, blocks, cutoff):
            return Factorization(L, Linv, Q, True)
    G = J @ J.T
    try:
        L = np.linalg.cholesky(G)
        ok = True
    except np.linalg.LinAlgError:
        L = np.linalg.cholesky(G + GRAM_RIDGE * np.eye(r))
        ok = False
    Linv = np.linalg.inv(L)
    return Factorization(L, Linv, J.T @ Linv.T, ok and _full_rank(L, J, blocks, cutoff))


def _full_rank(L: np.ndarray, J: np.ndarray, blocks: list[slice], cutoff: float) -> bool:
    starts, stops = _block_bounds(_key(blocks))
    return bool(_compiled.blocks_full_rank(L, J, starts, stops, cutoff))


def _key(blocks: list[slice]) -> tuple[tuple[int, int], ...]:
    return tuple((b.start, b.stop) for b in blocks)  # slices are unhashable before 3.12


@functools.lru_cache(maxsize=64)
def _block_bounds(key: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([a for a, _ in key], dtype=np.int64),
            np.array([b for _, b in key], dtype=np.int64))


@functools.lru_cache(maxsize=64)
def _block_membership(key: tuple[tuple[int, int], ...]) -> np.ndarray:
    """(rows, tasks) 0/1 matrix: row r belongs to task t."""
    M = np.zeros((key[-1][1], len(key)))
    for t, (a, b) in enumerate(key):
        M[a:b, t] = 1.0
    return M


def projected_manipulabilities(
    fac: Factorization,
    dJ: np.ndarray | None,
    blocks: list[slice],
    compiled: bool = _compiled.AVAILABLE,
) -> tuple[np.ndarray, np.ndarray]:
    """Indices and gradients of the projected task Jacobians J^_i = J_i N_{i-1}.

    Args:
        fac: factorization of the stacked Jacobian (rows in priority order).
        dJ: (n, r, n) its derivative, dJ[k] = dJ/dq_k; None skips the gradients (zeros).
        blocks: row slice of each task, in priority order.

    Returns:
        m (len(blocks),) and grad (len(blocks), n) = dm_i/dq.
    """
    diag = np.abs(np.diagonal(fac.L)).tolist()
    n = fac.Q.shape[0]
    m = np.array([math.prod(diag[b]) for b in blocks])
    grad = np.zeros((len(blocks), n))
    if dJ is not None:
        # d log L_ii / dq_k = (L^-T)[:, i]^T dJ_k Q[:, i]
        if compiled:
            dlog = np.empty((dJ.shape[0], fac.Q.shape[1]))
            _compiled.log_diagonal_derivative(fac.Linv, np.ascontiguousarray(dJ), fac.Q, dlog)
        else:
            dlog = np.einsum("ib,kba,ai->ki", fac.Linv, dJ, fac.Q)
        grad = m[:, None] * (dlog @ _block_membership(_key(blocks))).T
    return m, grad


_NO_DERIVATIVE = np.zeros((0, 0, 0))


def factor_with_indices(
    J: np.ndarray,
    dJ: np.ndarray | None,
    blocks: list[slice],
    cutoff: float,
    compiled: bool = _compiled.AVAILABLE,
) -> tuple[Factorization, np.ndarray, np.ndarray]:
    """factorize + projected_manipulabilities: (factorization, m, grad) of the stacked ``J``.

    With the compiled kernels, one call does the factorization, its rank check and every
    index with its gradient. The numpy code, the reference the kernel is tested against, goes
    through the two functions; so does a stack that is not of full rank (the SVD path), with
    or without the kernels: the indices of a singular block are round-off of the Gram matrix
    (or of its ridge), which only the same arithmetic reproduces.
    """
    if compiled:
        r, n = J.shape
        L, Linv, Q = np.empty((r, r)), np.empty((r, r)), np.empty((n, r))
        m, grad = np.empty(len(blocks)), np.empty((len(blocks), n))
        starts, stops = _block_bounds(_key(blocks))
        status = _compiled.factor_with_indices(
            J, _NO_DERIVATIVE if dJ is None else dJ, starts, stops, cutoff, dJ is not None,
            L, Linv, Q, m, grad,
        )
        if status == 2:
            return Factorization(L, Linv, Q, True), m, grad
    fac = factorize(J, blocks, cutoff, compiled=False)
    m, grad = projected_manipulabilities(fac, dJ, blocks, compiled)
    return fac, m, grad


def projected_indices(
    J: np.ndarray, blocks: list[slice], cutoff: float, compiled: bool = _compiled.AVAILABLE
) -> np.ndarray:
    """The indices m_i of factor_with_indices alone (no gradients)."""
    return factor_with_indices(J, None, blocks, cutoff, compiled)[1]


def task_manipulabilities(
    J: np.ndarray, dJ: np.ndarray | None, blocks: list[slice]
) -> tuple[np.ndarray, np.ndarray]:
    """Indices and gradients of each task's own (unprojected) Jacobian J_i.

    d m / dq_k = m tr(G^-1 J_i (dJ_i/dq_k)^T), G = J_i J_i^T.
    """
    m = np.empty(len(blocks))
    grad = np.zeros((len(blocks), J.shape[1]))
    for t, rows in enumerate(blocks):
        Ji = J[rows]
        G = Ji @ Ji.T
        m[t] = math.sqrt(max(float(np.linalg.det(G)), 0.0))
        if dJ is not None:
            P = np.linalg.solve(G + GRAM_RIDGE * np.eye(G.shape[0]), Ji)
            grad[t] = m[t] * np.einsum("ab,kab->k", P, dJ[:, rows])
    return m, grad
