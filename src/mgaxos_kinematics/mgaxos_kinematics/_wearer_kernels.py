"""Compiled kernels of the wearer stage (numba; the numpy reference is in sensors.py and
wearer.py): the force sensors' poses, Jacobians, joint torques and port powers, and the task
admittance's update (see _compiled.py for the kernels' conventions and their cache).
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import _cross, blocks_full_rank, cholesky_factor, njit


@njit
def sensor_frames(F, frames, origins, positions, rotations, jacobians):
    """Fill positions (s, 3), rotations (s, 3, 3) and jacobians (s, 6, 8) of the sensors fixed
    to D-H frames ``frames`` (s,) at ``origins`` (s, 3) (link frames), from F (9, 4, 4):
    sensors._sensor_kinematics_numpy, c = o_k + R_0k p, J[:3, j] = z_j x (c - o_j),
    J[3:, j] = z_j for joints j < k (0-based), 0 otherwise."""
    for s in range(frames.shape[0]):
        k = frames[s]
        p0, p1, p2 = origins[s, 0], origins[s, 1], origins[s, 2]
        for r in range(3):
            r0, r1, r2 = F[k, r, 0], F[k, r, 1], F[k, r, 2]
            rotations[s, r, 0], rotations[s, r, 1], rotations[s, r, 2] = r0, r1, r2
            positions[s, r] = F[k, r, 3] + (r0 * p0 + r1 * p1 + r2 * p2)
        c0, c1, c2 = positions[s, 0], positions[s, 1], positions[s, 2]
        for j in range(8):
            if j < k:
                z0, z1, z2 = F[j + 1, 0, 2], F[j + 1, 1, 2], F[j + 1, 2, 2]
                v0, v1, v2 = _cross(z0, z1, z2, c0 - F[j + 1, 0, 3], c1 - F[j + 1, 1, 3],
                                    c2 - F[j + 1, 2, 3])
                jacobians[s, 0, j], jacobians[s, 1, j], jacobians[s, 2, j] = v0, v1, v2
                jacobians[s, 3, j], jacobians[s, 4, j], jacobians[s, 5, j] = z0, z1, z2
            else:
                for r in range(6):
                    jacobians[s, r, j] = 0.0


@njit
def _base_wrench(rotations, wrenches, s, wb):
    """wb (6,) = [R_s f_s; R_s m_s]: sensor ``s``'s wrench in the base frame."""
    for r in range(3):
        f = 0.0
        m = 0.0
        for c in range(3):
            f += rotations[s, r, c] * wrenches[s, c]
            m += rotations[s, r, c] * wrenches[s, 3 + c]
        wb[r], wb[3 + r] = f, m


@njit
def sensor_torques(rotations, jacobians, wrenches, tau):
    """tau (n,) = sum_s J_s^T [R_s f_s; R_s m_s] for sensor-frame wrenches (s, 6)."""
    n = jacobians.shape[2]
    for j in range(n):
        tau[j] = 0.0
    wb = np.empty(6)
    for s in range(jacobians.shape[0]):
        _base_wrench(rotations, wrenches, s, wb)
        for j in range(n):
            a = 0.0
            for i in range(6):
                a += jacobians[s, i, j] * wb[i]
            tau[j] += a


@njit
def sensor_port_power(rotations, jacobians, wrenches, qd, power):
    """power (s,) = [R_s f_s; R_s m_s] . (J_s qd): the power of each sensor's wrench."""
    n = jacobians.shape[2]
    wb = np.empty(6)
    for s in range(jacobians.shape[0]):
        _base_wrench(rotations, wrenches, s, wb)
        p = 0.0
        for i in range(6):
            v = 0.0
            for j in range(n):
                v += jacobians[s, i, j] * qd[j]
            p += wb[i] * v
        power[s] = p


@njit
def sensor_stage(F, frames, origins, wrenches, qd, with_power, positions, rotations, jacobians,
                 tau, power):
    """sensor_frames, then sensor_torques and, if ``with_power``, sensor_port_power: the
    wearer stage of one control step in one call."""
    sensor_frames(F, frames, origins, positions, rotations, jacobians)
    sensor_torques(rotations, jacobians, wrenches, tau)
    if with_power:
        sensor_port_power(rotations, jacobians, wrenches, qd, power)


# ============================================================================ wearer stage
# The admittance update of wearer.WearerController (its numpy method _admit_numpy is the
# reference): task state vectors are 14 numbers [xi, p (3), R (9, row-major), phi].

@njit
def _exp_into(w0, w1, w2, R):
    """R = exp([w]x) (so3.exp)."""
    th2 = w0 * w0 + w1 * w1 + w2 * w2
    th = math.sqrt(th2)
    if th < 1e-8:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    R[0, 0] = 1.0 - b * (w1 * w1 + w2 * w2)
    R[0, 1] = b * w0 * w1 - a * w2
    R[0, 2] = b * w0 * w2 + a * w1
    R[1, 0] = b * w0 * w1 + a * w2
    R[1, 1] = 1.0 - b * (w0 * w0 + w2 * w2)
    R[1, 2] = b * w1 * w2 - a * w0
    R[2, 0] = b * w0 * w2 - a * w1
    R[2, 1] = b * w1 * w2 + a * w0
    R[2, 2] = 1.0 - b * (w0 * w0 + w1 * w1)


@njit
def _log_error(A, B, out):
    """out = log(A B^T) (so3.rotation_error) for angles below pi - 1e-4; False beyond."""
    r = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]
    vx, vy, vz = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    c = max(-1.0, min(1.0, 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)))
    s = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)
    th = math.atan2(s, c)
    if th < 1e-6:
        k = 0.5 + th * th / 12.0
    elif math.pi - th > 1e-4:
        k = th / (2.0 * math.sin(th))
    else:
        return False
    out[0], out[1], out[2] = k * vx, k * vy, k * vz
    return True


@njit
def _premultiply(E, R):
    """R = E @ R in place (3x3; numba's @ would need scipy's BLAS)."""
    t = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            t[i, j] = E[i, 0] * R[0, j] + E[i, 1] * R[1, j] + E[i, 2] * R[2, j]
    R[:, :] = t


@njit
def _wrap(a):
    """so3.wrap_angle (math.remainder, which numba lacks: the nearest multiple, ties even)."""
    a = a - 2.0 * math.pi * round(a / (2.0 * math.pi))
    return math.pi if a == -math.pi else a


@njit
def _cap_rows(v, lo, hi, cap):
    n = 0.0
    for k in range(lo, hi):
        n += v[k] * v[k]
    n = math.sqrt(n)
    if n > cap:
        for k in range(lo, hi):
            v[k] *= cap / n


#: Layout of the parameter vector of admittance_update (wearer.py fills it).
P_M, P_D, P_K, P_CAPS, P_LEADS = 0, 8, 16, 24, 28
P_XI_LO, P_XI_HI, P_FACTOR, P_DT, P_MODE, P_XI_GIVEN, P_RATE_GIVEN, P_SPRINGS = range(32, 40)
N_PARAMS = 40


@njit
def admittance_update(Linv, Q, tau, params, sew_on, x, rest, meas, v, force, target):
    """One period of the task admittance for the four tasks in TASK_NAMES order, all active
    (8 stacked rows, factorization (Linv, Q) of full rank).

    Fills ``force`` (8,) (f = L^-T Q^T tau), updates the rates ``v`` (8,) and the state ``x``
    (14,) in place, writes this period's targets into ``target`` (14,). ``params`` (N_PARAMS,)
    holds M, D, K (8 each), caps and leads (4 each), the scapula range, the passivity factor,
    dt, the scapula mode (0 by admittance, 1 given: xi_given and rate_given, the rhythm; 2
    held at rest) and whether any spring is on. Returns False (nothing usable written) where
    the numpy method must run instead (a rotation error near pi).
    """
    M, D, K = params[P_M:P_M + 8], params[P_D:P_D + 8], params[P_K:P_K + 8]
    caps, leads = params[P_CAPS:P_CAPS + 4], params[P_LEADS:P_LEADS + 4]
    xi_lo, xi_hi, factor, dt = (params[P_XI_LO], params[P_XI_HI], params[P_FACTOR],
                                params[P_DT])
    mode = int(params[P_MODE])
    xi_given, rate_given = params[P_XI_GIVEN], params[P_RATE_GIVEN]
    springs = params[P_SPRINGS] != 0.0
    R = x[4:13].reshape((3, 3))
    Rm = meas[4:13].reshape((3, 3))
    lead_error = np.empty(3)  # checked before anything is written
    if not _log_error(R, Rm, lead_error):
        return False
    y = np.zeros(8)
    for k in range(8):
        s = 0.0
        for j in range(8):
            s += Q[j, k] * tau[j]
        y[k] = s
    for k in range(8):
        s = 0.0
        for j in range(k, 8):
            s += Linv[j, k] * y[j]
        force[k] = s
    e = np.zeros(8)
    if springs:
        e[0] = x[0] - rest[0]
        for k in range(3):
            e[1 + k] = x[1 + k] - rest[1 + k]
        er = np.empty(3)
        if not _log_error(R, rest[4:13].reshape((3, 3)), er):
            return False
        e[4], e[5], e[6] = er[0], er[1], er[2]
        if sew_on and math.isfinite(rest[13]):
            e[7] = _wrap(x[13] - rest[13])
    for k in range(8):
        f = force[k] if (k > 0 or mode == 0) else 0.0
        v[k] = (M[k] * v[k] + dt * (f - K[k] * e[k])) / (M[k] + dt * factor * D[k])
    if not sew_on:
        v[7] = 0.0
    _cap_rows(v, 0, 1, caps[0])
    _cap_rows(v, 1, 4, caps[1])
    _cap_rows(v, 4, 7, caps[2])
    _cap_rows(v, 7, 8, caps[3])
    if mode == 1:
        x[0], v[0] = xi_given, rate_given
    elif mode == 2:
        x[0], v[0] = rest[0], 0.0
    x[0] = min(max(x[0], xi_lo), xi_hi)
    # leads
    d = x[0] - meas[0]
    if abs(d) > leads[0]:
        x[0] = meas[0] + math.copysign(leads[0], d)
    n = 0.0
    for k in range(1, 4):
        n += (x[k] - meas[k]) ** 2
    n = math.sqrt(n)
    if n > leads[1]:
        for k in range(1, 4):
            x[k] = meas[k] + (x[k] - meas[k]) * (leads[1] / n)
    er = lead_error
    n = math.sqrt(er[0] * er[0] + er[1] * er[1] + er[2] * er[2])
    if n > leads[2]:
        E = np.empty((3, 3))
        _exp_into(er[0] * leads[2] / n, er[1] * leads[2] / n, er[2] * leads[2] / n, E)
        R[:, :] = Rm
        _premultiply(E, R)
    if sew_on and math.isfinite(x[13]):
        d = _wrap(x[13] - meas[13])
        if abs(d) > leads[3]:
            x[13] = _wrap(meas[13] + math.copysign(leads[3], d))
    for k in range(14):
        target[k] = x[k]
    # the next period's state
    for k in range(1, 4):
        x[k] += v[k] * dt
    E = np.empty((3, 3))
    _exp_into(v[4] * dt, v[5] * dt, v[6] * dt, E)
    _premultiply(E, R)
    if sew_on:
        x[13] = _wrap(x[13] + v[7] * dt)
    if mode == 0:
        x[0] += v[0] * dt
    return True


@njit
def wearer_stage(F, frames, origins, wrenches, qd, with_power, J, hand_position, phi,
                 starts, stops, cutoff, params, x, rest, meas, v, positions, rotations,
                 jacobians, tau, power, force, target, L, Linv, Q):
    """sensor_stage, the factorization of the 8x8 stacked Jacobian ``J`` with its rank check,
    and admittance_update, in one call: the wearer stage of one control step. ``meas`` (14,)
    is filled from the frames (scapula theta_1 is the caller's meas[0]), the handle position
    and ``phi``. Returns False where the numpy method must run instead (a stack short of
    full rank, a rotation error near pi); the sensor buffers are filled either way."""
    sensor_stage(F, frames, origins, wrenches, qd, with_power, positions, rotations,
                 jacobians, tau, power)
    for k in range(3):
        meas[1 + k] = hand_position[k]
        for j in range(3):
            meas[4 + 3 * k + j] = F[8, k, j]
    meas[13] = phi
    if not cholesky_factor(J, L, Linv, Q):
        return False
    if not blocks_full_rank(L, J, starts, stops, cutoff):
        return False
    return admittance_update(Linv, Q, tau, params, True, x, rest, meas, v, force, target)


@njit
def reanchor(J, qd, held, meas, x, v, dt, mode):
    """The anti-windup of wearer.WearerController._anti_windup (its numpy reference): for each
    task k held (TASK_NAMES order), its rates become the executed J_k qd and its next target
    the measured value moved by that (the scapula's only when it runs by admittance)."""
    a = np.zeros(8)
    for r in range(8):
        s = 0.0
        for j in range(8):
            s += J[r, j] * qd[j]
        a[r] = s
    if held[0]:
        v[0] = a[0]
        if mode == 0:
            x[0] = meas[0] + a[0] * dt
    if held[1]:
        for k in range(1, 4):
            v[k] = a[k]
            x[k] = meas[k] + a[k] * dt
    if held[2]:
        for k in range(4, 7):
            v[k] = a[k]
        E = np.empty((3, 3))
        _exp_into(a[4] * dt, a[5] * dt, a[6] * dt, E)
        R = x[4:13].reshape((3, 3))
        R[:, :] = meas[4:13].reshape((3, 3))
        _premultiply(E, R)
    if held[3]:
        v[7] = a[7]
        if math.isfinite(meas[13]):
            x[13] = _wrap(meas[13] + a[7] * dt)


# ---------------------------------------------------------------------------- one call
#: Layout of the workspace of wearer_step: name -> (offset, shape); wearer.py views it.
WORKSPACE = {}
_offset = 0
for _name, _shape in (("positions", (3, 3)), ("rotations", (3, 3, 3)),
                      ("jacobians", (3, 6, 8)), ("tau", (8,)), ("power", (3,)),
                      ("force", (8,)), ("target", (14,)), ("x", (14,)), ("rest", (14,)),
                      ("meas", (14,)), ("v", (8,)), ("L", (8, 8)), ("Linv", (8, 8)),
                      ("Q", (8, 8))):
    WORKSPACE[_name] = (_offset, _shape)
    _offset += int(np.prod(np.array(_shape)))
WORKSPACE_SIZE = _offset
# the offsets as module constants, which the kernel reads at compile time: the layout above is
# the only place it is written
_POS, _ROT, _JAC, _TAU, _POW, _FORCE, _TARGET, _X, _REST, _MEAS, _V, _L, _LINV, _Q = (
    WORKSPACE[n][0] for n in ("positions", "rotations", "jacobians", "tau", "power", "force",
                              "target", "x", "rest", "meas", "v", "L", "Linv", "Q"))
#: The integer constants of wearer_step: the sensors' D-H frames, then the task blocks'
#: starts and stops (TASK_NAMES order).
INT_FRAMES, INT_STARTS, INT_STOPS = 0, 3, 7
#: Codes wearer_step returns.
STAGE_OK, STAGE_NUMPY, STAGE_BAD_WRENCH = 0, 1, 2


@njit
def wearer_step(F, J, hand_position, phi, q0, wrenches, qd, origins, ints, cutoff,
                max_force, max_torque, params, ws):
    """The wearer stage in one call, its arrays in the workspace ``ws`` (WORKSPACE layout):
    the readings' check (finite, within max_force / max_torque), wearer_stage. Returns
    STAGE_OK, STAGE_BAD_WRENCH (nothing written: the caller names the field with
    sensors.validate_wrenches) or STAGE_NUMPY (the numpy method must run; sensor buffers
    filled)."""
    f2, m2 = max_force * max_force, max_torque * max_torque
    for s in range(3):
        ff, mm = 0.0, 0.0
        for k in range(3):
            a, b = wrenches[s, k], wrenches[s, 3 + k]
            if not (math.isfinite(a) and math.isfinite(b)):
                return STAGE_BAD_WRENCH
            ff += a * a
            mm += b * b
        if ff > f2 or mm > m2:
            return STAGE_BAD_WRENCH
    positions = ws[_POS:_POS + 9].reshape((3, 3))
    rotations = ws[_ROT:_ROT + 27].reshape((3, 3, 3))
    jacobians = ws[_JAC:_JAC + 144].reshape((3, 6, 8))
    tau, power, force = ws[_TAU:_TAU + 8], ws[_POW:_POW + 3], ws[_FORCE:_FORCE + 8]
    target, x, rest = ws[_TARGET:_TARGET + 14], ws[_X:_X + 14], ws[_REST:_REST + 14]
    meas, v = ws[_MEAS:_MEAS + 14], ws[_V:_V + 8]
    L = ws[_L:_L + 64].reshape((8, 8))
    Linv = ws[_LINV:_LINV + 64].reshape((8, 8))
    Q = ws[_Q:_Q + 64].reshape((8, 8))
    meas[0] = q0
    ok = wearer_stage(F, ints[INT_FRAMES:INT_FRAMES + 3], origins, wrenches, qd, True, J,
                      hand_position, phi, ints[INT_STARTS:INT_STARTS + 4],
                      ints[INT_STOPS:INT_STOPS + 4], cutoff, params, x, rest, meas, v,
                      positions, rotations, jacobians, tau, power, force, target, L, Linv, Q)
    return STAGE_OK if ok else STAGE_NUMPY


@njit
def reanchor_held(J, qd, reconstructing, joint_limited, velocity_scale, blocked, n_active,
                  meas, x, v, dt, mode, held):
    """Which tasks anti-windup holds (all of them at a joint stop or the velocity limit; a
    reconstructing task; the handle at a wall; only the first ``n_active``), into ``held``
    (4,), then reanchor. Returns whether any is held."""
    every = velocity_scale < 1.0
    for j in range(8):
        every = every or joint_limited[j]
    anyheld = False
    for k in range(4):
        held[k] = k < n_active and (every or reconstructing[k] or (k == 1 and blocked))
        anyheld = anyheld or held[k]
    if anyheld:
        reanchor(J, qd, held, meas, x, v, dt, mode)
    return anyheld
