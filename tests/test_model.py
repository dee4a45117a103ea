"""Kinematic model: frame facts of Table I, Jacobians against finite differences, bad input."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import COMFORT_DEG, paper_model, random_configurations

from mgaxos_kinematics import _compiled, so3
from mgaxos_kinematics.dh import (
    HOME_POSE,
    L1,
    L2,
    LENGTH_RANGES,
    LinkLengthError,
    LinkLengths,
    dh_table,
    link_transform,
    scapula_offsets,
)
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.manipulability import manipulability
from mgaxos_kinematics.model import ExoskeletonModel, SewAngleUndefined

FIG4_TYPE2_DEG = (-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0)


def fd_jacobian(model: ExoskeletonModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the four task functions (rotation through the SO(3) log)."""
    J = np.zeros((8, 8))
    for j in range(8):
        dq = np.zeros(8)
        dq[j] = h
        a, b = model.forward(q + dq), model.forward(q - dq)
        J[0, j] = ((q + dq)[0] - (q - dq)[0]) / (2 * h)
        J[1:4, j] = (a.handle_position - b.handle_position) / (2 * h)
        J[4:7, j] = so3.log(a.handle_rotation @ b.handle_rotation.T) / (2 * h)
        J[7, j] = so3.wrap_angle(model.sew_angle(q + dq) - model.sew_angle(q - dq)) / (2 * h)
    return J


# ---------------------------------------------------------------- frames (ERRATA, Table I)
def test_home_pose_hangs_straight_down(model):
    fk = model.forward(HOME_POSE)
    Ls, Lu, Lf = model.lengths.scapula, model.lengths.upper_arm, model.lengths.forearm
    np.testing.assert_allclose(fk.shoulder, [-Ls, 0.0, L1 - L2], atol=1e-12)
    np.testing.assert_allclose(fk.elbow, fk.shoulder - [0, 0, Lu], atol=1e-12)
    np.testing.assert_allclose(fk.wrist, fk.elbow - [0, 0, Lf], atol=1e-12)
    # Hand in line with the forearm: x8 points down, beyond the wrist.
    np.testing.assert_allclose(fk.handle_rotation[:, 0], [0, 0, -1], atol=1e-12)
    assert fk.handle_position[2] < fk.wrist[2]
    assert fk.shoulder[0] < 0.0  # a right arm
    np.testing.assert_allclose(fk.frames[0], np.eye(4))
    np.testing.assert_allclose(fk.frames[1][:3, 2], [0, 1, 0], atol=1e-12)  # z1 along +y0


def test_elbow_flexion_moves_the_hand_forward_and_up(model):
    q = HOME_POSE.copy()
    q[4] = math.radians(90.0)
    fk = model.forward(q)
    # forward is -y0, and the forearm is horizontal with 90 deg of flexion
    assert fk.wrist[1] < -0.9 * model.lengths.forearm
    assert abs(fk.wrist[2] - fk.elbow[2]) < 1e-9


def test_upper_arm_length_and_elbow_angle_everywhere(model, rng):
    for q in random_configurations(model, rng, 200, margin_deg=0.0):
        fk = model.forward(q)
        u, f = fk.elbow - fk.shoulder, fk.wrist - fk.elbow
        assert np.linalg.norm(u) == pytest.approx(model.lengths.upper_arm, abs=1e-12)
        assert np.linalg.norm(f) == pytest.approx(model.lengths.forearm, abs=1e-12)
        # theta_5 is the elbow flexion angle (0 = fully extended)
        cos5 = u @ f / (np.linalg.norm(u) * np.linalg.norm(f))
        assert math.acos(np.clip(cos5, -1, 1)) == pytest.approx(abs(q[4]), abs=1e-9)
        # the upper arm is perpendicular to the elbow axis z5
        assert abs(u @ fk.frames[5][:3, 2]) < 1e-12
        # the handle offset Lh is along x8
        np.testing.assert_allclose(
            fk.handle_position - fk.frames[8][:3, 3],
            model.lengths.hand * fk.frames[8][:3, 0], atol=1e-12,
        )


def test_shoulder_axes_meet_at_the_shoulder(model, rng):
    for q in random_configurations(model, rng, 20):
        F = model.forward(q).frames
        S = F[2][:3, 3]
        for k in (2, 3, 4):  # axes 2, 3, 4 pass through S
            z, o = F[k][:3, 2], F[k][:3, 3]
            assert np.linalg.norm(np.cross(z, S - o)) < 1e-12


def test_frames_match_the_dh_table_product(model, rng):
    q = random_configurations(model, rng, 1)[0]
    T = np.eye(4)
    for i, row in enumerate(model.dh):
        T = T @ link_transform(row, q[i])
        np.testing.assert_allclose(model.forward(q).frames[i + 1], T, atol=1e-12)


def test_scapula_row_follows_the_table_footnote():
    Ls = 0.2
    lsg = math.hypot(Ls, L1 - L2)
    beta = math.acos(Ls / lsg)
    a1, d2 = scapula_offsets(Ls)
    assert a1 == pytest.approx(-lsg * math.cos(math.radians(30) + beta))
    assert d2 == pytest.approx(lsg * math.sin(math.radians(30) + beta))
    rows = dh_table(LinkLengths())
    assert rows[3].d == pytest.approx(0.30 / math.cos(math.radians(45)))
    assert rows[4].d == pytest.approx(-0.30)
    assert rows[7].a == pytest.approx(0.005)


# ---------------------------------------------------------------- Jacobians
def test_task_jacobians_match_finite_differences(any_model, rng):
    worst = np.zeros(4)
    for q in random_configurations(any_model, rng, 150):
        if not any_model.sew(q).arm_bend > 0.05:
            continue  # keep the SEW finite difference well defined
        J = any_model.task_jacobians(q).stacked()
        err = np.abs(J - fd_jacobian(any_model, q))
        worst = np.maximum(worst, [err[0].max(), err[1:4].max(), err[4:7].max(), err[7].max()])
    assert np.all(worst < 1e-6), worst


def test_sew_jacobian_sees_the_scapula(model):
    # S moves with theta_1, so J_phi[0] is generally non-zero; the last three entries are zero
    q = np.deg2rad(COMFORT_DEG)
    Jphi = model.task_jacobians(q).sew[0]
    assert abs(Jphi[0]) > 1e-3
    np.testing.assert_array_equal(Jphi[5:], 0.0)


def test_jacobian_derivative_matches_finite_differences(any_model, rng):
    h = 1e-6
    for q in random_configurations(any_model, rng, 30):
        if not any_model.sew(q).arm_bend > 0.05:
            continue
        dJ = any_model.jacobian_derivative(any_model.evaluate(q[None]))
        for k in range(8):
            dq = np.zeros(8)
            dq[k] = h
            fd = (any_model.task_jacobians(q + dq).stacked()
                  - any_model.task_jacobians(q - dq).stacked()) / (2 * h)
            scale = max(1.0, float(np.abs(fd).max()))
            assert np.abs(dJ[k] - fd).max() < 1e-5 * scale


@pytest.mark.skipif(not _compiled.AVAILABLE, reason="numba not installed")
def test_compiled_kernels_equal_the_numpy_reference(model, numpy_model, rng):
    fields = ("frames", "handle_position", "handle_rotation", "jacobian", "sew_angle",
              "arm_bend", "reference_clearance", "point_jacobians", "sew_gradient",
              "sew_point_jacobian", "sew_vectors")
    for q in random_configurations(model, rng, 100, margin_deg=0.0):
        a, b = model.evaluate(q[None]), numpy_model.evaluate(q[None])
        for f in fields:
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-12, rtol=1e-10)
        if a.arm_bend[0] < 0.03:
            # Below the solver's SEW fade-out the SEW row's second derivative is round-off
            # dominated (w x e cancels) in both implementations alike, and unused.
            continue
        np.testing.assert_allclose(model.jacobian_derivative(a),
                                   numpy_model.jacobian_derivative(b), atol=1e-6, rtol=1e-6)


def test_augmented_jacobian_alone_equals_the_evaluated_one(model, numpy_model, rng):
    for q in random_configurations(model, rng, 50, margin_deg=0.0):
        for m in (model, numpy_model):
            np.testing.assert_array_equal(m.augmented_jacobian(q), m.evaluate(q[None]).jacobian[0])
    # the SEW row where phi is undefined: zeros, as in the batch
    np.testing.assert_array_equal(model.augmented_jacobian(HOME_POSE)[7], np.zeros(8))


def test_batched_evaluation_equals_single(numpy_model, rng):
    Q = random_configurations(numpy_model, rng, 7)
    batch = numpy_model.evaluate(Q)
    for i, q in enumerate(Q):
        np.testing.assert_allclose(batch.jacobian[i], numpy_model.task_jacobians(q).stacked(),
                                   atol=1e-14)


# ---------------------------------------------------------------- SEW angle
def test_sew_angle_of_the_fig4_type2_pose(model):
    # ERRATA: with v = -z0 the Type 2 pose of Fig. 4 has phi = -92.1 deg
    phi = model.sew_angle(np.deg2rad(FIG4_TYPE2_DEG))
    assert math.degrees(phi) == pytest.approx(-92.07, abs=0.01)


def test_sew_angle_is_zero_with_the_elbow_down_in_the_vertical_plane(model):
    q = HOME_POSE.copy()
    q[4] = math.radians(60.0)  # flexed forward in the sagittal plane: elbow below S-W line
    assert model.sew_angle(q) == pytest.approx(0.0, abs=1e-12)


def test_sew_angle_undefined_when_straight_or_parallel(model):
    with pytest.raises(SewAngleUndefined):
        model.sew_angle(HOME_POSE)  # straight arm
    geo = model.sew(HOME_POSE)
    assert not geo.defined and math.isnan(geo.angle) and geo.arm_bend < 1e-9
    jac = model.task_jacobians(HOME_POSE)
    assert not jac.sew_defined and np.all(jac.sew == 0.0)
    # w parallel to v: reference along the shoulder-wrist line of a bent arm
    q = np.deg2rad(COMFORT_DEG)
    fk = model.forward(q)
    w = fk.wrist - fk.shoulder
    parallel = paper_model(sew_reference=w)
    assert not parallel.sew(q).defined


def test_sew_reference_is_configurable_and_validated(model):
    q = np.deg2rad(COMFORT_DEG)
    other = paper_model(sew_reference=(0.0, -1.0, 0.0))
    assert abs(so3.wrap_angle(other.sew_angle(q) - model.sew_angle(q))) > 1e-3
    for bad in ((0, 0, 0), (np.nan, 0, 1), (1, 2), "up"):
        with pytest.raises(ValueError):
            paper_model(sew_reference=bad)


# ---------------------------------------------------------------- manipulability (eq. 10)
def test_manipulability_is_the_product_of_singular_values(rng):
    for _ in range(20):
        J = rng.normal(size=(3, 8))
        assert manipulability(J) == pytest.approx(np.prod(np.linalg.svd(J)[1]), rel=1e-10)
    assert manipulability(np.zeros((1, 8))) == 0.0


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "q, message",
    [
        (np.zeros(7), "shape"),
        (np.zeros((8, 1)), "shape"),
        ([0, 0, 0, np.nan, 0, 0, 0, 0], "joints [4]"),
        ([0, 0, 0, 0, 0, 0, 0, np.inf], "joints [8]"),
        (["a"] * 8, "numbers"),
        (None, "shape"),
    ],
)
def test_bad_configurations_are_refused_by_name(model, q, message):
    for call in (model.forward, model.task_jacobians, model.sew_angle, model.sew):
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
            call(q)


@pytest.mark.parametrize("name", ["scapula", "upper_arm", "forearm", "hand"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), 0.0, -0.1, "x", 1.5, 1e308])
def test_invalid_lengths_are_always_refused(name, value):
    lengths = LinkLengths(**{**LinkLengths.mid_range().as_dict(), name: value})
    with pytest.raises(LinkLengthError, match=name):
        ExoskeletonModel(lengths, allow_out_of_range=True)


def test_out_of_range_lengths_need_explicit_permission():
    with pytest.raises(LinkLengthError, match="upper_arm"):
        ExoskeletonModel(LinkLengths.paper_simulation())
    with pytest.warns(UserWarning) as record:
        m = ExoskeletonModel(LinkLengths.paper_simulation(), allow_out_of_range=True)
    messages = " ".join(str(w.message) for w in record)
    assert "upper_arm" in messages and "forearm" in messages and len(m.length_warnings) == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ExoskeletonModel(LinkLengths.mid_range())  # in range: no warning
    for name, rng_ in LENGTH_RANGES.items():
        ok = {**LinkLengths.mid_range().as_dict(), name: rng_.high}
        ExoskeletonModel(LinkLengths(**ok))
        too_long = {**ok, name: rng_.high + 1e-3}
        with pytest.raises(LinkLengthError, match=name):
            ExoskeletonModel(LinkLengths(**too_long))


def test_joint_limits_are_validated():
    JointLimits()  # defaults are consistent
    with pytest.raises(ValueError, match="8 entries"):
        JointLimits(lower=np.zeros(7))
    with pytest.raises(ValueError, match="empty"):
        JointLimits(lower=np.zeros(8), upper=np.zeros(8))
    with pytest.raises(ValueError, match="velocity"):
        JointLimits(max_velocity=np.zeros(8))
    lim = JointLimits()
    assert lim.contains(HOME_POSE)  # home is inside, elbow exactly at its hard stop
    assert not lim.contains(HOME_POSE, with_margin=True)
    np.testing.assert_allclose(lim.clip(HOME_POSE)[4], lim.margin)
