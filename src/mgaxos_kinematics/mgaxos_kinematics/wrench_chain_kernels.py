"""The compiled step of the wrench chain (numba; the numpy reference is the stages of
:mod:`.wrench_chain`, which this kernel mirrors operation for operation, and which runs
without numba). One call does stages 1-5 of a steady period (filter started, no tare under
way): about 3 us where the numpy stages take about 40 us, numpy's fixed cost per call times
some thirty small operations (tests/test_wrench_chain.py compares the two)."""

from __future__ import annotations

import math

from ._compiled import njit

#: A magnitude below this is zero for the deadband and the saturation (no 0 / 0).
TINY = 1e-300


@njit
def _norm3(w, s, b):
    return math.sqrt(w[s, b] * w[s, b] + w[s, b + 1] * w[s, b + 1] + w[s, b + 2] * w[s, b + 2])


@njit
def chain_step(raw, rotations, bias, A, state, levels, a, comp, comp_mags, out, mags):
    """One period of the chain, in place; returns -1, or the flat index (s * 6 + j) of the
    first non-finite compensated value (then only ``comp`` was written).

    Args:
        raw: (3, 6) readings; rotations: (3, 3, 3) R_0k; bias: (3, 6) Tare.bias;
        A: (3, 3, 6) GravityCompensation's weight matrices (weight = R[s, 2, :] A[s]);
        state: (3, 6) LowPass.state (started); levels: (4,) deadband force, torque,
        saturation force, torque; a: the low-pass gain of this interval (LowPass.gain).
        comp, comp_mags, out, mags: (3, 6), (3, 2), (3, 6), (3, 2) outputs: the compensated
        wrench and its magnitudes, the processed wrench and its magnitudes.
    """
    for s in range(3):
        r0, r1, r2 = rotations[s, 2, 0], rotations[s, 2, 1], rotations[s, 2, 2]
        for j in range(6):
            weight = r0 * A[s, 0, j] + r1 * A[s, 1, j] + r2 * A[s, 2, j]
            comp[s, j] = (raw[s, j] - bias[s, j]) - weight
    for s in range(3):
        for j in range(6):
            if not math.isfinite(comp[s, j]):
                return 6 * s + j
    for s in range(3):
        for j in range(6):
            if a == 1.0:
                state[s, j] = comp[s, j]
            else:
                state[s, j] = state[s, j] + (comp[s, j] - state[s, j]) * a
            out[s, j] = state[s, j]
        for h in range(2):
            b = 3 * h
            comp_mags[s, h] = _norm3(comp, s, b)
            n = _norm3(out, s, b)
            # deadband
            k = max(n - levels[h], 0.0)
            f = k / max(n, TINY)
            out[s, b], out[s, b + 1], out[s, b + 2] = out[s, b] * f, out[s, b + 1] * f, \
                out[s, b + 2] * f
            n = k
            # saturation
            f = min(levels[2 + h] / max(n, TINY), 1.0)
            out[s, b], out[s, b + 1], out[s, b + 2] = out[s, b] * f, out[s, b + 1] * f, \
                out[s, b + 2] * f
            mags[s, h] = min(n, levels[2 + h])
    return -1
