"""The reconstruction guard's backtracking on the true indices (reconstruction.backtrack and
its use in tpik.py): the first-order guards are checked where the step leads."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_configurations

from mgaxos_kinematics import so3
from mgaxos_kinematics.reconstruction import BACKTRACK_FRACTIONS, backtrack
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import FLOOR_FRACTION, TpikConfig, TpikSolver

ORDERS = (TASK_NAMES, ("position", "sew", "scapula", "rotation"),
          ("scapula", "position", "rotation", "sew"), ("position", "rotation"))


def test_backtrack_takes_the_largest_fraction_that_keeps_the_floors():
    calls = []

    def margin(alpha):
        calls.append(alpha)
        return 0.3 - alpha  # the step takes the index through its floor past alpha = 0.3

    assert backtrack(margin) == 0.25
    assert calls == [1.0, 0.5, 0.25]  # the whole step first, and no more than needed
    assert backtrack(lambda a: 1.0 - a) == 1.0


def test_backtrack_without_a_safe_fraction_leaves_the_indices_best_off():
    # the servo carries the arm down: every fraction short, the hold the least
    assert backtrack(lambda a: -0.1 - a) == 0.0
    # the step recovers: the whole step is the least short
    assert backtrack(lambda a: -0.1 + 0.05 * a) == 1.0
    # a step that does not change the indices (round-off apart) is taken whole
    assert backtrack(lambda a: -0.1 + 1e-13 * (1.0 - a)) == 1.0
    assert BACKTRACK_FRACTIONS[0] == 1.0 and BACKTRACK_FRACTIONS[-1] == 0.0


def test_backtrack_skips_margins_that_cannot_be_evaluated():
    nan = float("nan")
    assert backtrack(lambda a: nan if a > 0.3 else -0.2 + a) == 0.25
    assert backtrack(lambda a: nan) == 1.0  # no information: the step as the guards planned


def _near_bounds(model, q, rng, order):
    """Bounds a hair around the indices at q: the tasks start in their transition regions or
    just above their floors, where the guards work and a step's curvature matters."""
    probe = TpikSolver(model, TpikConfig(reconstruction=False, priority=order))
    m = probe.step(q, _targets(model, q, rng, 0.0)).manipulability
    m = np.where(np.isfinite(m), m, 0.02)
    bounds = m * rng.uniform(0.99, 1.01, size=4)
    bounds[0] = 0.02  # the scapula's index is 1 everywhere
    return TpikConfig(priority=order, manipulability_bounds=tuple(map(float, bounds)),
                      transition_bounds=tuple(map(float, bounds * 0.05)))


def _targets(model, q, rng, scale):
    """Targets about ``scale`` steps of the velocity limits away (0: hold at q)."""
    fk, geo = model.forward(q), model.sew(q)
    return TaskTargets(
        scapula=q[0] + rng.normal() * 0.2 * scale,
        handle_position=fk.handle_position + rng.normal(size=3) * 0.15 * scale,
        handle_rotation=so3.exp(rng.normal(size=3) * scale) @ fk.handle_rotation,
        sew_angle=(geo.angle if geo.defined else 0.0) + rng.normal() * scale,
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_a_guarded_index_never_ends_a_step_below_its_floor(model, seed):
    """Ideal servo, one step: a bounded index in its transition region (guard at work) and at
    or above its floor is at or above its floor at the configuration the step reaches, on the
    true index (not the guards' first-order prediction of it)."""
    rng = np.random.default_rng(seed)
    checked = 0
    for k, q in enumerate(random_configurations(model, rng, 300, margin_deg=0.0)):
        cfg = _near_bounds(model, q, rng, ORDERS[k % len(ORDERS)])
        targets = _targets(model, q, rng, 1.0)
        res = TpikSolver(model, cfg).step(q, targets)
        assert res.ok, res.error
        q2 = q + res.joint_velocities * cfg.dt
        after = TpikSolver(model, cfg).step(q2, targets)
        bounds = np.array(cfg.manipulability_bounds)
        widths = np.array(cfg.transition_bounds)
        for i in range(len(TASK_NAMES)):
            b, m, m2 = bounds[i], res.manipulability[i], after.manipulability[i]
            if not (np.isfinite(m) and np.isfinite(m2)) or b <= 0.0 or i == 0:
                continue
            if res.task_weights[i] < 1.0 or after.task_weights[i] < 1.0:
                continue  # a fading SEW task's bound is not enforced
            if FLOOR_FRACTION * b <= m <= b + widths[i]:
                checked += 1
                assert m2 >= FLOOR_FRACTION * b - 1e-12 * b, (k, TASK_NAMES[i], m / b, m2 / b)
    assert checked > 100
