"""The reconstruction guard of eqs. (11)-(13): the active tasks of one step stacked with
their manipulability indices, and the projection that keeps each protected index from falling.

A task k's change r (in its own task space, metres or radians per step) is reconstructed so
that no protected index m_i decreases past what it may (its own bound's transition region,
every other bounded index's floor). ``guard`` is the numpy reference; the compiled kernel
_compiled.resolve_factored evaluates the same guards in the same order
(tests/test_compiled.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _compiled
from .manipulability import Factorization

__all__ = ["BACKTRACK_FRACTIONS", "StackedTasks", "backtrack", "guard", "overshoot_floor",
           "undo_overshoot"]

#: Fractions of a step tried, largest first, when the indices it reaches fall short of their
#: floors (:func:`backtrack`); 0 is the hold, the step that moves nothing more.
BACKTRACK_FRACTIONS = (1.0, 0.5, 0.25, 0.0)
#: By how much a smaller fraction's margin must be better to be preferred (round-off of an
#: index, in its own units).
BACKTRACK_TOLERANCE = 1e-9


@dataclass
class StackedTasks:
    """The active tasks of one step, stacked in priority order, with their indices."""

    tasks: list  # tpik._Task, in priority order
    jacobian: np.ndarray  # (r, 8) stacked rows of the active tasks
    blocks: list[slice]  # rows of each task in ``jacobian``
    factorization: Factorization
    manipulability: np.ndarray  # (n,) m_i
    gradients: np.ndarray  # (n, 8) dm_i/dq
    lam: list[float]  # reconstruction weight of each task (its own changes)
    slack: list[float | None]  # m_i - FLOOR_FRACTION m_bar_i, None for an unbounded task
    recovery: list[float]  # increase of each index required this step (below its bound)
    cutoff: float

    def kernel_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """What _compiled.resolve_factored reads: values = [first row of each task, its
        past-the-last row, dx (the tasks' changes stacked), lam, slack (NaN for an unbounded
        task), recovery, weight] as one array (a construction costs more than its contents
        here), and the gradients (t, 8). Built at each call, from the fields as they are.

        The kernel evaluates :meth:`constraints` and _guard from these, in the same order;
        tests/test_compiled.py checks that it gives the numpy recursion's dq and flags.
        """
        values = [b.start for b in self.blocks]
        values += [b.stop for b in self.blocks]
        for t in self.tasks:
            values += t.dx.tolist()
        values += self.lam
        values += [math.nan if x is None else x for x in self.slack]
        values += self.recovery
        values += [t.weight for t in self.tasks]
        return np.array(values, dtype=float), np.ascontiguousarray(self.gradients, dtype=float)

    def constraints(self, k: int, sensitivity: np.ndarray, higher_change: np.ndarray):
        """Guards on task k's change: (i, weight, c_i, d_i) for the indices it must respect.

        ``sensitivity[i]`` = dm_i/dq . pinv(J^_k), ``higher_change[i]`` = dm_i/dq . dq_{k-1}.

        Task k's own index in its transition region (weight lam_k, d_k = the change the tasks
        above k cause, less the recovery required below the bound); then every other bounded
        index as a hard floor (weight 1, d_i = its slack above FLOOR_FRACTION of its bound plus
        the change already caused): a task may lower another task's index, higher or lower in
        priority, but not through that floor. Above it tasks follow their commands, as in
        Section VII-B (phi stays constant). The floors come last, so they hold whatever the
        own-index projection did.
        """
        if self.lam[k] > 0.0:
            yield k, self.lam[k], sensitivity[k], float(higher_change[k]) - self.recovery[k]
        for i, slack in enumerate(self.slack):
            if i != k and slack is not None:
                yield i, 1.0, sensitivity[i], slack + float(higher_change[i])


def guard(r: np.ndarray, weight: float, constraints, own: int) -> tuple[np.ndarray, bool]:
    """Reconstruct task k's change r so that no protected index decreases (eqs. (12)-(13)).

    ``constraints`` (from StackedTasks.constraints) yields (i, lam_i, c_i, d_i):
    c_i = dm_i/dq . pinv(J^_k) is the change of m_i per unit of task k's change, d_i what the
    change may cost: for task k's own index the change the tasks above it already cause (less
    the recovery required below the bound), for any other index its slack above the floor
    plus the change already caused. The predicted d_i + weight c_i . r must not be negative;
    the part of r along c_i that makes it negative is removed, by the fraction lam_i (1 at the
    bound, and always 1 for a floor). For i = k and d_i = 0 this is the projection (13) onto
    the surface (12) with n_m = c/|c|; with d_i < 0 task k spends its own freedom holding its
    index against the tasks above it (Section VII-B: the rotation error grows once task 3 is
    at its bound). When two guards conflict, the projected r is scaled back
    (:func:`undo_overshoot`).
    """
    own_active = False
    kept = []  # (c, d, lam, change) of the guards with lam > 0 met so far (undo_overshoot)
    projected = False
    for i, lam, c, d in constraints:
        change = d + weight * float(c @ r)
        if lam > 0.0:
            kept.append((c, d, lam, change))
        if change < 0.0:
            cc = float(c @ c)  # only when needed: this loop runs on the hot path
            if cc > _compiled.NEGLIGIBLE_SENSITIVITY2:  # else c is round-off: m_i ignores r
                r = r - (lam * change / (weight * cc)) * c
                own_active = own_active or i == own
                projected = True
    if projected and len(kept) > 1:
        r = undo_overshoot(r, weight, kept)
    return r, own_active


def overshoot_floor(d: float, lam: float, change: float) -> float:
    """Where undo_overshoot lets a guard's index end: min(d, 0) for a hard guard (lam 1), and
    for a task's own index in its transition region (0 < lam < 1) also the part (1 - lam) of
    its decrease that its own projection leaves, ``change`` being the predicted change when
    the guard came (the floors come after it and may undo its projection)."""
    return min(d, 0.0) + (1.0 - lam) * min(change, 0.0)


def undo_overshoot(r: np.ndarray, weight: float, kept) -> np.ndarray:
    """Scale r back so that no guard ends below the floor its projection left it at.

    The projections of _guard are sequential: when two guards conflict (holding one index
    lowers the other, a joint locked, say), the later projection can undo the earlier one and
    take that index far past its floor. Task k then moves only as far as all of them allow:
    r t with the largest t in [0, 1] such that d_i + weight c_i . r t >= floor_i for every
    guard with lam_i > 0 in ``kept``, (c_i, d_i, lam_i, the change predicted when the guard
    came) (:func:`overshoot_floor`; floor_i <= d_i, so t = 0, no change of its
    own, always qualifies), up to _compiled.OVERSHOOT_TOLERANCE of round-off. A task's own
    index just inside its transition region (lam 0.9999) counts too: a later floor that
    undid its projection took the rotation index from its bound to 0.89 of it in one step
    (campaign trajectory 4352, seed 0).
    """
    t = 1.0
    for c, d, lam, change in kept:
        a = weight * float(c @ r)
        floor = overshoot_floor(d, lam, change)  # here only: the rare path, not every guard
        if a < 0.0 and d + a < floor - _compiled.OVERSHOOT_TOLERANCE:
            t = min(t, max(d - floor, 0.0) / -a)
    return r * t if t < 1.0 else r


def backtrack(margin: Callable[[float], float],
              fractions: tuple[float, ...] = BACKTRACK_FRACTIONS) -> float:
    """The fraction of a step to take, when its first-order guards may have been wrong.

    The guards predict each index to first order in the step. Where an index is strongly
    curved at the scale of one step (its gradient turning within 0.01 rad, near the bound of
    a projected index), the prediction misses, and a lagging servo turns the misses into a
    limit cycle through the bound (campaign trajectories 4452 and 4769, seed 0). So the step
    is checked on the true indices: ``margin(alpha)`` is the lowest true index less its floor
    over the configurations the step scaled by alpha leads to. Returns the largest alpha of
    ``fractions`` (tried in order, the first being 1) with margin >= 0; if none qualifies,
    the alpha with the largest margin (the step that leaves the indices best off: the hold if
    the servo carries the arm down, the full step if that recovers most), a smaller one only
    if it is better by more than BACKTRACK_TOLERANCE (a step that does not change the indices
    is taken whole, whatever their round-off). A NaN margin (an index that cannot be
    evaluated there) qualifies no fraction; with no margin at all the step is taken whole,
    as the guards planned it. Scaling a step keeps it within the joint and velocity limits it
    was clipped to.
    """
    best, best_margin = fractions[0], -math.inf
    for alpha in fractions:
        value = margin(alpha)
        if value >= 0.0:
            return alpha
        if value > best_margin + BACKTRACK_TOLERANCE:
            best, best_margin = alpha, value
    return best
