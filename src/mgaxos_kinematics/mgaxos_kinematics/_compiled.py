"""Optional compiled kernels of the control step (numba; numba 0.56 on Debian to current).

The control step is 8x8 linear algebra: its cost is numpy's fixed cost per call (about a
microsecond) times a few hundred small operations, not arithmetic. When numba is installed
these scalar-loop kernels do the same work in a few microseconds: forward kinematics and
Jacobians (ExoskeletonModel.evaluate), the Jacobian derivative, the Gram factorization with
its rank check and every projected manipulability with its gradient (factor_with_indices:
manipulability.factorize + projected_manipulabilities), and the guarded recursion of eq. (9)
(resolve_factored: TpikSolver._resolve_factored with StackedTasks.constraints and _guard),
and the force sensors' poses, Jacobians, joint torque and port powers (sensor_frames,
sensor_torques, sensor_port_power, sensor_stage: sensors.py, about 2-4 us against 150 us of
numpy, so that the wearer stage stays a small fraction of a TPIK step).
Without numba (or with MGAXOS_NO_NUMBA=1) the numpy code runs; it is the reference these
kernels are tested against (tests/test_model.py, tests/test_compiled.py), and each kernel
mirrors it operation for operation; see there for the formulas.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

try:  # pragma: no cover - depends on the environment
    if os.environ.get("MGAXOS_NO_NUMBA", "") not in ("", "0"):
        raise ImportError("disabled by MGAXOS_NO_NUMBA")
    import numba

    AVAILABLE = True
    UNAVAILABLE_REASON = ""
except Exception as exc:  # pragma: no cover - a missing or broken numba: the numpy path
    AVAILABLE = False
    UNAVAILABLE_REASON = str(exc)

#: Where the compiled kernels are cached: "" until the first kernel is defined, then
#: "numba" (numba's own choice: the package's __pycache__, NUMBA_CACHE_DIR or the user's cache
#: directory), a per-user directory under the system's temporary directory when numba found
#: none of those writable, or "none" (compiled again at every start).
CACHE = ""


def _fallback_cache_dir() -> str:
    """A per-user cache directory under the temporary directory (for a read-only install)."""
    uid = os.getuid() if hasattr(os, "getuid") else os.getpid()
    return os.path.join(tempfile.gettempdir(), f"mgaxos-numba-cache-{uid}")


def njit(f):
    """numba.njit(cache=True, nogil=True), never failing for want of a writable cache.

    numba refuses to define a cached function (RuntimeError: no locator available) when
    neither the package's __pycache__ (a root-owned install), NUMBA_CACHE_DIR nor the user's
    cache directory is writable, which would make the whole package fail to import. Then a
    per-user directory under the temporary directory is tried, and last no cache at all.
    """
    global CACHE
    if not AVAILABLE:
        return f
    if CACHE in ("", "numba"):
        try:
            jitted = numba.njit(cache=True, nogil=True)(f)
            CACHE = "numba"
            return jitted
        except (RuntimeError, OSError):
            pass
    if CACHE != "none":
        saved = numba.config.CACHE_DIR
        try:
            numba.config.CACHE_DIR = _fallback_cache_dir()  # read when the cache is made
            jitted = numba.njit(cache=True, nogil=True)(f)
            CACHE = numba.config.CACHE_DIR
            return jitted
        except (RuntimeError, OSError):
            CACHE = "none"
        finally:
            numba.config.CACHE_DIR = saved
    return numba.njit(nogil=True)(f)


#: Central-difference step of the SEW gradient along joint motions, relative to the SEW
#: conditioning length min(|p|, |w| |l|) [m]: balances round-off (~eps/h) against truncation
#: (~h^2/|p|^4) as the arm straightens.
SEW_FD_RELATIVE_STEP = 2e-5


def sew_fd_step(ew, bend: float, clearance: float) -> float:
    """Step [rad of joint motion] for the SEW gradient's central difference."""
    e, w = ew[:3], ew[3:]
    en = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    wn = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    return SEW_FD_RELATIVE_STEP * max(min(bend * en, clearance * wn), 1e-9)


sew_fd_step = njit(sew_fd_step)


@njit
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit
def sew_gradient(e, w, v, tol, out):
    """phi, |p|/|e|, |l| and [dphi/de, dphi/dw] into ``out`` (6,) for 3-vectors e, w, v."""
    ce0, ce1, ce2 = _cross(w[0], w[1], w[2], e[0], e[1], e[2])
    cv0, cv1, cv2 = _cross(w[0], w[1], w[2], v[0], v[1], v[2])
    ce2n = ce0 * ce0 + ce1 * ce1 + ce2 * ce2
    cv2n = cv0 * cv0 + cv1 * cv1 + cv2 * cv2
    wn2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    wn = math.sqrt(wn2)
    we = w[0] * e[0] + w[1] * e[1] + w[2] * e[2]
    wv = w[0] * v[0] + w[1] * v[1] + w[2] * v[2]
    ev = e[0] * v[0] + e[1] * v[1] + e[2] * v[2]
    en = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    bend = math.sqrt(ce2n) / (wn * en)
    clearance = math.sqrt(cv2n) / wn
    if not (bend > tol and clearance > tol):
        for i in range(6):
            out[i] = 0.0
        return math.nan, bend, clearance
    y = -wn * (ce0 * v[0] + ce1 * v[1] + ce2 * v[2])
    x = wn2 * ev - wv * we
    ie, iv = 1.0 / ce2n, 1.0 / cv2n
    out[0], out[1], out[2] = wn * ie * ce0, wn * ie * ce1, wn * ie * ce2
    out[3] = (wv * iv * cv0 - we * ie * ce0) / wn
    out[4] = (wv * iv * cv1 - we * ie * ce1) / wn
    out[5] = (wv * iv * cv2 - we * ie * ce2) / wn
    return math.atan2(y, x), bend, clearance


@njit
def kinematics(q, ca, sa, a, d, hand, v, tol, F, P, JP, J, A, grad, ew):
    """Fill F (9,4,4), P (4,3), JP (4,8,3), J (8,8), A (8,6), grad (6,), ew (6,).

    Returns (phi, arm_bend, reference_clearance).
    """
    for r in range(4):
        for c in range(4):
            F[0, r, c] = 1.0 if r == c else 0.0
    for i in range(8):
        ct, st = math.cos(q[i]), math.sin(q[i])
        # T = [[ct, -st, 0, a], [st ca, ct ca, -sa, -sa d], [st sa, ct sa, ca, ca d]]
        t00, t01, t03 = ct, -st, a[i]
        t10, t11, t12, t13 = st * ca[i], ct * ca[i], -sa[i], -sa[i] * d[i]
        t20, t21, t22, t23 = st * sa[i], ct * sa[i], ca[i], ca[i] * d[i]
        for r in range(3):
            f0, f1, f2 = F[i, r, 0], F[i, r, 1], F[i, r, 2]
            F[i + 1, r, 0] = f0 * t00 + f1 * t10 + f2 * t20
            F[i + 1, r, 1] = f0 * t01 + f1 * t11 + f2 * t21
            F[i + 1, r, 2] = f1 * t12 + f2 * t22
            F[i + 1, r, 3] = f0 * t03 + f1 * t13 + f2 * t23 + F[i, r, 3]
        F[i + 1, 3, 0], F[i + 1, 3, 1], F[i + 1, 3, 2], F[i + 1, 3, 3] = 0.0, 0.0, 0.0, 1.0
    for r in range(3):
        P[0, r] = F[8, r, 3] + hand * F[8, r, 0]
        P[1, r] = F[2, r, 3]
        P[2, r] = F[5, r, 3]
        P[3, r] = F[6, r, 3]
    frames = (8, 2, 5, 6)
    for m in range(4):
        for j in range(8):
            if j + 1 <= frames[m]:
                z0, z1, z2 = F[j + 1, 0, 2], F[j + 1, 1, 2], F[j + 1, 2, 2]
                d0 = P[m, 0] - F[j + 1, 0, 3]
                d1 = P[m, 1] - F[j + 1, 1, 3]
                d2 = P[m, 2] - F[j + 1, 2, 3]
                JP[m, j, 0], JP[m, j, 1], JP[m, j, 2] = _cross(z0, z1, z2, d0, d1, d2)
            else:
                JP[m, j, 0], JP[m, j, 1], JP[m, j, 2] = 0.0, 0.0, 0.0
    e = np.empty(3)
    w = np.empty(3)
    for r in range(3):
        e[r] = P[2, r] - P[1, r]
        w[r] = P[3, r] - P[1, r]
        ew[r], ew[3 + r] = e[r], w[r]
    phi, bend, clearance = sew_gradient(e, w, v, tol, grad)
    for j in range(8):
        for r in range(8):
            J[r, j] = 0.0
        J[0, 0] = 1.0
        s = 0.0
        for r in range(3):
            A[j, r] = JP[2, j, r] - JP[1, j, r]
            A[j, 3 + r] = JP[3, j, r] - JP[1, j, r]
            J[1 + r, j] = JP[0, j, r]
            J[4 + r, j] = F[j + 1, r, 2]
        for c in range(6):
            s += A[j, c] * grad[c]
        J[7, j] = s
    return phi, bend, clearance


@njit
def jacobian_derivative(F, JP, A, grad, ew, v, tol, bend, clearance, dJ):
    """Fill dJ (8, 8, 8) [k, row, j] = dJ[row, j]/dq_k (see ExoskeletonModel); the SEW step
    is sew_fd_step(ew, bend, clearance)."""
    h = sew_fd_step(ew, bend, clearance)
    H = np.zeros((4, 8, 8, 3))  # point Hessians [point, k, j]
    for k in range(8):
        zk0, zk1, zk2 = F[k + 1, 0, 2], F[k + 1, 1, 2], F[k + 1, 2, 2]
        for j in range(8):
            zj0, zj1, zj2 = F[j + 1, 0, 2], F[j + 1, 1, 2], F[j + 1, 2, 2]
            for m in range(4):
                if k <= j:
                    x0, x1, x2 = _cross(zk0, zk1, zk2, JP[m, j, 0], JP[m, j, 1], JP[m, j, 2])
                else:
                    x0, x1, x2 = _cross(zj0, zj1, zj2, JP[m, k, 0], JP[m, k, 1], JP[m, k, 2])
                H[m, k, j, 0], H[m, k, j, 1], H[m, k, j, 2] = x0, x1, x2
            dJ[k, 0, j] = 0.0
            for r in range(3):
                dJ[k, 1 + r, j] = H[0, k, j, r]
            if k < j:
                r0, r1, r2 = _cross(zk0, zk1, zk2, zj0, zj1, zj2)
                dJ[k, 4, j], dJ[k, 5, j], dJ[k, 6, j] = r0, r1, r2
            else:
                dJ[k, 4, j], dJ[k, 5, j], dJ[k, 6, j] = 0.0, 0.0, 0.0
            dJ[k, 7, j] = 0.0
    has_grad = False
    for c in range(6):
        if grad[c] != 0.0:
            has_grad = True
    if not has_grad:
        return
    e = np.empty(3)
    w = np.empty(3)
    gp = np.empty(6)
    gm = np.empty(6)
    for k in range(8):
        for r in range(3):
            e[r] = ew[r] + h * A[k, r]
            w[r] = ew[3 + r] + h * A[k, 3 + r]
        sew_gradient(e, w, v, tol, gp)
        for r in range(3):
            e[r] = ew[r] - h * A[k, r]
            w[r] = ew[3 + r] - h * A[k, 3 + r]
        sew_gradient(e, w, v, tol, gm)
        for j in range(8):
            s = 0.0
            for c in range(6):
                s += (gp[c] - gm[c]) / (2.0 * h) * A[j, c]
            for r in range(3):
                s += grad[r] * (H[2, k, j, r] - H[1, k, j, r])
                s += grad[3 + r] * (H[3, k, j, r] - H[1, k, j, r])
            dJ[k, 7, j] = s


@njit
def cholesky_factor(J, L, Linv, Q):
    """Fill L, Linv (r, r) and Q (n, r) with J J^T = L L^T, Q = J^T L^-T; False if not SPD."""
    r, n = J.shape
    for i in range(r):
        for j in range(i + 1):
            s = 0.0
            for c in range(n):
                s += J[i, c] * J[j, c]
            for c in range(j):
                s -= L[i, c] * L[j, c]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, r):
            L[i, j] = 0.0
    for col in range(r):
        for i in range(r):
            if i < col:
                Linv[i, col] = 0.0
                continue
            s = 1.0 if i == col else 0.0
            for c in range(col, i):
                s -= L[i, c] * Linv[c, col]
            Linv[i, col] = s / L[i, i]
    for a in range(n):
        for i in range(r):
            s = 0.0
            for c in range(i + 1):
                s += J[c, a] * Linv[i, c]
            Q[a, i] = s
    return True


@njit
def log_diagonal_derivative(Linv, dJ, Q, out):
    """out[k, i] = d log L_ii / dq_k = sum_ab Linv[i, b] dJ[k, b, a] Q[a, i]."""
    n, r = Q.shape
    for k in range(dJ.shape[0]):
        for i in range(r):
            s = 0.0
            for b in range(i + 1):
                lb = Linv[i, b]
                if lb != 0.0:
                    for a in range(n):
                        s += lb * dJ[k, b, a] * Q[a, i]
            out[k, i] = s


#: A Cholesky pivot L_ii^2 below this fraction of its row's G_ii = |J_i|^2 is round-off:
#: forming G squares the conditioning, so a rank-deficient row keeps a pivot of about
#: sqrt(eps G_ii) (1e-6 for a SEW row of norm 30, at the singular-value cut-off) that the
#: determinant bound alone would take for a singular value. Such a stack takes the SVD path.
RELATIVE_PIVOT = 1e-8


@njit
def blocks_full_rank(L, J, starts, stops, cutoff):
    """True if every diagonal block L_bb provably has all singular values above ``cutoff``.

    For a k x k block, sigma_min >= |det L_bb| / ||L_bb||_F^(k-1); and no pivot of the block
    may be round-off (L_ii^2 <= RELATIVE_PIVOT |J_i|^2).
    """
    for t in range(starts.shape[0]):
        det, fro2 = 1.0, 0.0
        for i in range(starts[t], stops[t]):
            det *= abs(L[i, i])
            for j in range(starts[t], i + 1):
                fro2 += L[i, j] * L[i, j]
            g = 0.0
            for c in range(J.shape[1]):
                g += J[i, c] * J[i, c]
            if not L[i, i] * L[i, i] > RELATIVE_PIVOT * g:
                return False
        k = stops[t] - starts[t]
        if k > 1:
            det /= fro2 ** (0.5 * (k - 1))
        if not det > cutoff:
            return False
    return True


@njit
def factor_with_indices(J, dJ, starts, stops, cutoff, gradients, L, Linv, Q, m, grads):
    """Factor J (r, n) and fill every projected index m (t,) and, if ``gradients``, grads (t, n).

    manipulability.factorize + projected_manipulabilities in one call: m_t is the product of
    |L_ii| over task t's rows, dm_t/dq_k = m_t sum_i d log L_ii / dq_k with dJ (n, r, n).
    Returns 0 if J J^T is not positive definite (then only L may have been written), 1 if it
    is but some task block is not provably above ``cutoff`` (the SVD path), 2 otherwise.
    """
    if not cholesky_factor(J, L, Linv, Q):
        return 0
    full = blocks_full_rank(L, J, starts, stops, cutoff)
    n, r = Q.shape
    for t in range(starts.shape[0]):
        p = 1.0
        for i in range(starts[t], stops[t]):
            p *= abs(L[i, i])
        m[t] = p
    if gradients:
        dlog = np.empty((dJ.shape[0], r))
        log_diagonal_derivative(Linv, dJ, Q, dlog)
        for t in range(starts.shape[0]):
            for k in range(n):
                s = 0.0
                for i in range(starts[t], stops[t]):
                    s += dlog[k, i]
                grads[t, k] = m[t] * s
    else:
        for t in range(starts.shape[0]):
            for k in range(n):
                grads[t, k] = 0.0
    return 2 if full else 1


#: A guarded index whose sensitivity c to a task's change has c . c at or below this does not
#: depend on that change: c is round-off (1e-15, e.g. the rotation index and the scapula task;
#: exactly 0 or not depending on the arithmetic), and projecting along it would move the task
#: by |d| / |c|, 1e13 times too far. Not guarded, in reconstruction.guard as here.
NEGLIGIBLE_SENSITIVITY2 = 1e-18
#: How far [index units] a hard guard may end below where not moving leaves it before
#: reconstruction.undo_overshoot scales the change back: round-off of the projections (1e-20 near a
#: floor) must not decide the step.
OVERSHOOT_TOLERANCE = 1e-12


@njit
def _change(res, weight, c, d):
    """d + weight c . res: the predicted change of a guarded index."""
    a = 0.0
    for j in range(res.shape[0]):
        a += c[j] * res[j]
    return d + weight * a


@njit
def _guard_one(res, weight, lam, c, change):
    """One constraint of reconstruction.guard on res in place, ``change`` = _change(res, weight,
    c, d) (computed by the caller, who may need it too): True if it removed part of res."""
    if not change < 0.0:
        return False
    cc = 0.0
    for j in range(res.shape[0]):
        cc += c[j] * c[j]
    if not cc > NEGLIGIBLE_SENSITIVITY2:
        return False
    f = lam * change / (weight * cc)
    for j in range(res.shape[0]):
        res[j] -= f * c[j]
    return True


@njit
def _overshoot_limit(res, weight, c, d, floor, t):
    """One guard of reconstruction.undo_overshoot: the largest scale <= t of res it allows."""
    a = 0.0
    for j in range(res.shape[0]):
        a += c[j] * res[j]
    a *= weight
    if a < 0.0 and d + a < floor - OVERSHOOT_TOLERANCE:
        return min(t, max(d - floor, 0.0) / -a)
    return t


@njit
def resolve_factored(L, Linv, Q, values, grads, dq, rec):
    """Eq. (9) from the factorization with the reconstruction guard; fills dq (n,), rec (t,).

    TpikSolver._resolve_factored with StackedTasks.constraints and _guard, in the same order.
    Inputs are StackedTasks' (StackedTasks.kernel_inputs): grads (t, n) dm_i/dq and, in one
    array (one construction per step), values (6 t + r,) = [first row of each task, its
    past-the-last row, dx (the tasks' changes stacked), lam, slack (NaN for an unbounded
    task), recovery, weight].
    """
    n, r = Q.shape
    nt = grads.shape[0]
    starts = np.empty(nt, dtype=np.int64)
    stops = np.empty(nt, dtype=np.int64)
    for t in range(nt):
        starts[t], stops[t] = int(values[t]), int(values[nt + t])
    o = 2 * nt
    dx = values[o:o + r]
    lam, slack = values[o + r:o + r + nt], values[o + r + nt:o + r + 2 * nt]
    recovery, weights = values[o + r + 2 * nt:o + r + 3 * nt], values[o + r + 3 * nt:]
    guarded = False
    for t in range(nt):
        if lam[t] != 0.0 or not math.isnan(slack[t]):
            guarded = True
    GQ = np.zeros((nt, r))  # dm_i/dq . Q
    if guarded:
        for t in range(nt):
            for c in range(r):
                s = 0.0
                for a in range(n):
                    s += grads[t, a] * Q[a, c]
                GQ[t, c] = s
    z = np.zeros(r)
    higher = np.empty(nt)
    for k in range(nt):
        a0, a1 = starts[k], stops[k]
        nb = a1 - a0
        res = np.empty(nb)
        for i in range(nb):
            s = 0.0
            for c in range(a0):
                s += L[a0 + i, c] * z[c]
            res[i] = dx[a0 + i] - s
        w = weights[k]
        rec[k] = False
        if guarded:
            sens = np.empty((nt, nb))  # dm_i/dq . pinv(J^_k) = GQ_k L_kk^-1
            for t in range(nt):
                for j in range(nb):
                    s = 0.0
                    for i in range(nb):
                        s += GQ[t, a0 + i] * Linv[a0 + i, a0 + j]
                    sens[t, j] = s
                s = 0.0
                for c in range(a0):
                    s += GQ[t, c] * z[c]
                higher[t] = s
            projected = False
            nkept = 0  # guards with lam > 0, as reconstruction.guard collects them
            own_floor = 0.0
            if lam[k] > 0.0:
                d = higher[k] - recovery[k]
                change = _change(res, w, sens[k], d)
                own_floor = min(d, 0.0) + (1.0 - lam[k]) * min(change, 0.0)  # overshoot_floor
                rec[k] = _guard_one(res, w, lam[k], sens[k], change)
                projected = rec[k]
                nkept += 1
            for t in range(nt):
                if t != k and not math.isnan(slack[t]):
                    nkept += 1
                    d = slack[t] + higher[t]
                    if _guard_one(res, w, 1.0, sens[t], _change(res, w, sens[t], d)):
                        projected = True
            if projected and nkept > 1:  # reconstruction.undo_overshoot
                f = 1.0
                if lam[k] > 0.0:
                    f = _overshoot_limit(res, w, sens[k], higher[k] - recovery[k], own_floor, f)
                for t in range(nt):
                    if t != k and not math.isnan(slack[t]):
                        d = slack[t] + higher[t]
                        f = _overshoot_limit(res, w, sens[t], d, min(d, 0.0), f)
                if f < 1.0:
                    for i in range(nb):
                        res[i] *= f
        for i in range(nb):
            s = 0.0
            for j in range(nb):
                s += Linv[a0 + i, a0 + j] * res[j]
            z[a0 + i] = w * s
    for a in range(n):
        s = 0.0
        for c in range(r):
            s += Q[a, c] * z[c]
        dq[a] = s


@njit
def passes_a_stop(q, dq, lower, upper):
    """True if some joint would end beyond [lower, upper] (or not move back toward it):
    dq > max(upper - q, 0) or dq < min(lower - q, 0), as DifferentialIkSolver checks."""
    for j in range(q.shape[0]):
        if dq[j] > max(upper[j] - q[j], 0.0) or dq[j] < min(lower[j] - q[j], 0.0):
            return True
    return False


# ---------------------------------------------------------------- force sensors (sensors.py)
