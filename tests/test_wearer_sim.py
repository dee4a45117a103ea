"""Tests of the simulated wearer (mgaxos_servo_sim.wearer, .wearer_intention, .wearer_cases):
the minimum-jerk intention, the human arm's tracking of it, the cuff spring-dampers checked
against hand computations from the D-H frames, the sensor effects, and bad input."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import paper_model

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import READY_POSE, SENSOR_NAMES, SensorPlacement
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.sensors import sensor_kinematics, validate_wrenches
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_servo_sim import (
    INTENTIONS,
    CuffCoupling,
    Intention,
    IntentionError,
    Segment,
    SensorEffects,
    SimulatedWearer,
    WearerError,
    boundary_reach,
    human_arm_model,
    intention_from_dict,
    min_jerk,
    wall_push,
)
from mgaxos_servo_sim.wearer import cuff_states
from mgaxos_servo_sim.wearer_intention import arm_reach

Q0 = READY_POSE.copy()
ZERO = np.zeros(8)
UPPER, FORE, HANDLE = range(3)
#: Couplings with only the translational spring (k = 3000 N/m).
SPRING = CuffCoupling(damping=0.0, torsional_stiffness=0.0, torsional_damping=0.0,
                      bending_stiffness=0.0, bending_damping=0.0, max_force=500.0)


def hold(seconds: float = 1.0) -> Intention:
    return Intention((Segment.hold(seconds),))


def wearer(model, intention=None, q=Q0, **kw) -> SimulatedWearer:
    return SimulatedWearer(model, hold() if intention is None else intention, q, **kw)


def frames(model, q):
    return model.forward(q).frames


# ------------------------------------------------------------------------ minimum jerk
def test_min_jerk_profile_ends_and_derivatives():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0)
    assert min_jerk(1.0) == (1.0, 0.0, 0.0)
    assert min_jerk(-0.5) == (0.0, 0.0, 0.0) and min_jerk(1.5) == (1.0, 0.0, 0.0)
    s, ds, dds = min_jerk(0.5)
    assert s == pytest.approx(0.5) and ds == pytest.approx(1.875) and dds == pytest.approx(0.0)
    h = 1e-6
    for x in np.linspace(0.05, 0.95, 19):
        s, ds, dds = min_jerk(x)
        assert s == pytest.approx(10 * x**3 - 15 * x**4 + 6 * x**5, abs=1e-14)
        assert ds == pytest.approx((min_jerk(x + h)[0] - min_jerk(x - h)[0]) / (2 * h), abs=1e-7)
        assert dds == pytest.approx((min_jerk(x + h)[1] - min_jerk(x - h)[1]) / (2 * h), abs=1e-6)
    # near the ends velocity and acceleration vanish (cubic / quadratic / linear orders)
    assert min_jerk(1e-3)[1] < 1e-4 and min_jerk(1 - 1e-3)[1] < 1e-4
    assert abs(min_jerk(1e-3)[2]) < 0.1 and abs(min_jerk(1 - 1e-3)[2]) < 0.1


def test_plan_follows_the_profile_with_zero_end_velocity(model):
    p0 = model.forward(Q0).handle_position
    target = p0 + np.array([0.05, -0.04, 0.1])
    it = Intention((Segment.hold(0.5), Segment.reach(2.0, to=tuple(target)), Segment.hold(1.0)))
    plan = it.plan(model, Q0)
    assert plan.duration == pytest.approx(3.5)
    np.testing.assert_allclose(plan.hand_position(-1.0), p0, atol=1e-15)
    np.testing.assert_allclose(plan.hand_position(0.5), p0, atol=1e-15)
    np.testing.assert_allclose(plan.hand_position(1.5), 0.5 * (p0 + target), atol=1e-15)
    np.testing.assert_allclose(plan.hand_position(1.0), p0 + min_jerk(0.25)[0] * (target - p0))
    np.testing.assert_allclose(plan.hand_position(2.5), target, atol=1e-15)
    np.testing.assert_allclose(plan.hand_position(99.0), target, atol=1e-15)
    for t in (0.5, 2.5 - 1e-3):  # feed-forward rates: zero at both ends of the reach
        assert np.linalg.norm(plan.targets(t, 1e-3).handle_linear_velocity) < 1e-4
    mid = plan.targets(1.5, 1e-4)  # peak speed 1.875 x the average at the middle
    assert np.linalg.norm(mid.handle_linear_velocity) == pytest.approx(
        1.875 * np.linalg.norm(target - p0) / 2.0, rel=1e-6)
    # orientation, SEW and scapula held by default
    kin = model.evaluate(Q0[None])
    np.testing.assert_allclose(plan.hand_rotation(1.7), kin.handle_rotation[0], atol=1e-15)
    assert plan.sew_angle(1.7) == pytest.approx(float(kin.sew_angle[0]))
    assert plan.scapula(1.7) == Q0[0]


def test_plan_rotation_sew_scapula_targets_and_relative_segments(model):
    kin = model.evaluate(Q0[None])
    R0, phi0 = kin.handle_rotation[0], float(kin.sew_angle[0])
    rv = np.array([0.0, 0.0, math.radians(40.0)])
    it = Intention.from_dict({"segments": [
        {"type": "reach", "by": [0.05, 0.0, 0.02], "duration": 1.0, "rotate_by_deg": [0, 0, 40],
         "sew_by_deg": 20.0, "scapula_by_deg": 5.0},
        {"type": "reach", "by": [0.05, 0.0, 0.0], "duration": 1.0,
         "sew_angle_deg": math.degrees(phi0) - 350.0},  # the short way: +10 deg
    ]})
    plan = it.plan(model, Q0)
    R1 = so3.exp(rv) @ R0
    np.testing.assert_allclose(plan.hand_rotation(1.0), R1, atol=1e-12)
    np.testing.assert_allclose(plan.hand_rotation(0.5), so3.exp(0.5 * rv) @ R0, atol=1e-12)
    np.testing.assert_allclose(plan.hand_position(2.0),
                               kin.handle_position[0] + [0.1, 0.0, 0.02], atol=1e-12)
    assert plan.sew_angle(1.0) == pytest.approx(phi0 + math.radians(20.0))
    assert plan.sew_angle(2.0) == pytest.approx(phi0 + math.radians(10.0))
    assert plan.scapula(2.0) == pytest.approx(Q0[0] + math.radians(5.0))
    w = plan.targets(0.5, 1e-3).handle_angular_velocity  # the slerp's rate about the axis
    assert w == pytest.approx(rv * (min_jerk(0.501)[0] - min_jerk(0.5)[0]) / 1e-3)
    back = Intention.from_dict(it.to_dict()).plan(model, Q0)
    for t in (0.3, 1.0, 1.6, 2.0):
        np.testing.assert_allclose(back.hand_position(t), plan.hand_position(t), atol=1e-12)
        np.testing.assert_allclose(back.hand_rotation(t), plan.hand_rotation(t), atol=1e-12)
        assert back.sew_angle(t) == pytest.approx(plan.sew_angle(t))


# ------------------------------------------------------------------------ the human arm
def test_human_arm_tracks_a_reach_within_a_fraction_of_a_millimetre(model):
    p0 = model.forward(Q0).handle_position
    target = p0 + np.array([0.12, 0.05, 0.15])
    it = Intention((Segment.reach(1.2, to=tuple(target)), Segment.hold(0.5)))
    w = wearer(model, it, length_error=(0.004, -0.006, 0.008, 0.003))
    worst = 0.0
    for k in range(170):
        w.advance(0.01 * k)
        assert w.time == pytest.approx(0.01 * (k + 1))
        worst = max(worst, float(np.linalg.norm(w.human_hand_position
                                                - w.intended_hand_position())))
    assert worst < 0.002  # "within a few mm": measured 0.07 mm
    np.testing.assert_allclose(w.human_hand_position, p0 + np.array([0.12, 0.05, 0.15]), atol=2e-4)
    np.testing.assert_allclose(w.human_qd, ZERO, atol=0.02)  # at rest at the end


def test_human_joint_speed_limited(model):
    p0 = model.forward(Q0).handle_position
    target = p0 + np.array([0.15, 0.1, 0.2])
    it = Intention((Segment.reach(0.25, to=tuple(target)), Segment.hold(1.0)))
    w = wearer(model, it, max_velocity=1.5)
    scaled = False
    for k in range(120):
        w.advance(0.01 * k)
        assert np.abs(w.human_qd).max() <= 1.5 + 1e-9
        scaled |= w.last_step.velocity_scale < 1.0
    assert scaled  # the limit was met, not merely respected
    np.testing.assert_allclose(w.human_hand_position, p0 + np.array([0.15, 0.1, 0.2]), atol=1e-3)


@pytest.mark.parametrize("case", sorted(INTENTIONS))
def test_named_intentions_are_tracked_within_the_joint_limits(model, case):
    it = INTENTIONS[case](model, Q0)
    w = wearer(model, it)
    lim = model.limits
    worst = 0.0
    for k in range(round(it.duration / 0.01)):
        w.advance(0.01 * k)
        assert lim.contains(w.human_q)
        worst = max(worst, float(np.linalg.norm(w.human_hand_position
                                                - w.intended_hand_position())))
    assert worst < 0.003, case
    assert np.linalg.norm(w.human_hand_position - it.plan(model, Q0).hand_position(1e9)) < 1e-3


def test_boundary_reach_goes_past_the_exoskeletons_bound_within_the_wearers_reach(model):
    human = human_arm_model(model, (0.0, 0.004, 0.004, 0.0))
    it = boundary_reach(human, Q0)
    target = np.array(it.segments[0].to)
    shoulder = model.forward(Q0).shoulder
    assert np.linalg.norm(target - shoulder) < arm_reach(human)
    w = wearer(model, it, length_error=(0.0, 0.004, 0.004, 0.0))
    for k in range(round(it.duration / 0.01)):
        w.advance(0.01 * k)
    assert math.degrees(w.human_q[4]) == pytest.approx(8.0, abs=0.5)  # elbow_deg
    m2 = TpikSolver(model).step(w.human_q, w.plan.targets(9.0, 0.01)).manipulability[1]
    assert m2 < 0.9 * 0.02  # the exoskeleton could not follow it there


def test_wall_push_target_is_depth_past_the_plane(model):
    c, n = np.array([-0.25, -0.45, -0.3]), np.array([-1.0, 0.0, 0.0])
    it = wall_push(model, Q0, point=c, normal=n, depth=0.04)
    assert n @ (np.array(it.segments[0].to) - c) == pytest.approx(-0.04)
    with pytest.raises(IntentionError, match="inside the wall"):
        wall_push(model, Q0, point=c, normal=-n)


# ------------------------------------------------------------------------ coupling
OFFSET_SENSORS = {"upper_arm": SensorPlacement(0.3, (0.03, -0.02, 0.01)),
                  "forearm": SensorPlacement(0.8, (-0.02, 0.04, 0.0)),
                  "handle": SensorPlacement(0.5, (0.0, 0.01, -0.03))}


@pytest.mark.parametrize("sensors", [None, OFFSET_SENSORS])
def test_cuff_twists_equal_the_sensor_jacobians(sensors):
    model = paper_model(sensors=sensors)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = Q0 + rng.uniform(-0.3, 0.3, 8)
        qd = rng.uniform(-1, 1, 8)
        kin = model.evaluate(q[None])
        c, R, twist = cuff_states(model, kin, qd)
        sk = sensor_kinematics(model, kin)
        np.testing.assert_allclose(c, sk.positions, atol=1e-14)
        np.testing.assert_allclose(R, sk.rotations, atol=1e-14)
        np.testing.assert_allclose(twist, sk.twists(qd), atol=1e-13)


def test_coinciding_arms_at_rest_give_zero_wrenches(model):
    w = wearer(model)
    np.testing.assert_allclose(w.wrenches(Q0, ZERO), 0.0, atol=1e-9)
    w.advance(0.0)  # a hold: the human stays put
    np.testing.assert_allclose(w.wrenches(Q0, ZERO), 0.0, atol=1e-9)
    np.testing.assert_allclose(w.true_wrenches(Q0, ZERO), 0.0, atol=1e-9)


def test_an_exoskeleton_moving_with_the_wearer_feels_nothing(model):
    """The exoskeleton exactly where the moving wearer is, at its joint rates: zero wrench at
    every step, while a stale human state (the one before the step) is felt."""
    p0 = model.forward(Q0).handle_position
    w = wearer(model, Intention((Segment.reach(1.0, to=tuple(p0 + np.array([0.1, 0, 0.1]))),)))
    for k in range(60):
        before = w.human_q
        w.advance(0.01 * k)
        np.testing.assert_allclose(w.wrenches(w.human_q, w.human_qd), 0.0, atol=1e-8)
    assert np.abs(w.true_wrenches(before, w.human_qd)).max() > 1.0


@pytest.mark.parametrize("error", [0.01, -0.007])
def test_forearm_fitting_error_pulls_along_the_forearm_with_k_d(model, error):
    """A forearm longer by e puts the human forearm cuff 0.6 e and the hand e further along
    the forearm axis z_6: the wearer pulls the exoskeleton that way with k d."""
    w = wearer(model, length_error=(0.0, 0.0, error, 0.0), couplings=SPRING)
    F = frames(model, Q0)
    z6 = F[6, :3, 2]
    f = w.wrenches(Q0, ZERO)
    np.testing.assert_allclose(f[UPPER], 0.0, atol=1e-9)
    np.testing.assert_allclose(f[FORE], [0, 0, 3000.0 * 0.6 * error, 0, 0, 0], atol=1e-9)
    expected = F[8, :3, :3].T @ (3000.0 * error * z6)
    np.testing.assert_allclose(f[HANDLE, :3], expected, atol=1e-9)
    np.testing.assert_allclose(f[:, 3:], 0.0, atol=1e-12)  # same joint angles: same axes


def test_upper_arm_fitting_error_moves_every_cuff_along_the_upper_arm(model):
    e = 0.008
    w = wearer(model, length_error=(0.0, e, 0.0, 0.0), couplings=SPRING)
    F = frames(model, Q0)
    u4 = np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0)  # S -> E in frame 4 (dh.segment_points)
    f = w.wrenches(Q0, ZERO)
    np.testing.assert_allclose(f[UPPER, :3], 3000.0 * 0.5 * e * u4, atol=1e-9)
    along = F[4, :3, :3] @ u4
    for i, k in ((FORE, 6), (HANDLE, 8)):
        np.testing.assert_allclose(f[i, :3], F[k, :3, :3].T @ (3000.0 * e * along), atol=1e-9)


def test_damping_opposes_the_exoskeletons_motion(model):
    damper = CuffCoupling(stiffness=0.0, damping=30.0, torsional_stiffness=0.0,
                          torsional_damping=0.05, bending_stiffness=0.0, bending_damping=0.05,
                          max_force=500.0)
    w = wearer(model, couplings=damper)
    qd = np.array([0.0, 0.3, -0.2, 0.4, 0.5, -0.3, 0.2, 0.1])
    h = 1e-6
    ahead = sensor_kinematics(model, q=Q0 + h * qd).positions
    behind = sensor_kinematics(model, q=Q0 - h * qd).positions
    v = (ahead - behind) / (2 * h)  # the exo cuffs' velocities, by finite differences
    R = sensor_kinematics(model, q=Q0).rotations
    f = w.wrenches(Q0, qd)
    for i in range(3):
        np.testing.assert_allclose(f[i, :3], R[i].T @ (-30.0 * v[i]), rtol=1e-6, atol=1e-6)
    omega = sensor_kinematics(model, q=Q0).twists(qd)[:, 3:]
    for i in range(3):
        np.testing.assert_allclose(f[i, 3:], -0.05 * (R[i].T @ omega[i]), atol=1e-12)


def test_torsion_about_the_forearm_axis(model):
    """The exoskeleton's forearm pronated delta ahead of the wearer's: the cuff (on the axis
    z_6) does not move, it twists, and the wearer's torque turns it back by k_tors delta."""
    delta = math.radians(3.0)
    w = wearer(model)
    q = Q0.copy()
    q[5] += delta
    f = w.wrenches(q, ZERO)
    np.testing.assert_allclose(f[UPPER], 0.0, atol=1e-9)
    np.testing.assert_allclose(f[FORE, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(f[FORE, 3:], [0.0, 0.0, -5.0 * delta], atol=1e-12)


def test_upper_arm_cuff_is_stiff_in_torsion_only(model):
    """Humeral rotation (z_4, 45 deg off the upper arm's axis u) by delta: the torque is
    k_tors (u . e) u + k_bend (e - (u . e) u) with e = (0, 0, -delta) in frame 4."""
    delta = math.radians(2.0)
    w = wearer(model)
    q = Q0.copy()
    q[3] += delta
    m = w.wrenches(q, ZERO)[UPPER, 3:]
    u = np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0)
    e = np.array([0.0, 0.0, -delta])
    np.testing.assert_allclose(m, 5.0 * (u @ e) * u + 0.5 * (e - (u @ e) * u), atol=1e-12)


def test_force_and_torque_saturate_in_magnitude(model):
    stiff = {"forearm": CuffCoupling(stiffness=10000.0, damping=0.0, max_force=60.0)}
    w = wearer(model, length_error=(0.0, 0.0, 0.02, 0.0), couplings=stiff)
    f = w.wrenches(Q0, ZERO)
    assert np.linalg.norm(f[FORE, :3]) == pytest.approx(60.0)  # 10 kN/m x 12 mm = 120 N
    np.testing.assert_allclose(f[FORE, :3] / 60.0, [0.0, 0.0, 1.0], atol=1e-12)
    q = Q0.copy()
    q[5] += 1.5  # 86 deg of twist: 5 N m/rad x 1.5 rad = 7.5 N m > 5 N m
    m = w.wrenches(q, ZERO)[FORE, 3:]
    assert np.linalg.norm(m) == pytest.approx(5.0)
    assert m[2] < 0.0
    validate_wrenches(w.wrenches(q, ZERO))  # a saturated reading is a plausible reading


# ------------------------------------------------------------------------ sensor effects
def test_bias_is_added_to_the_true_wrench(model):
    bias = np.arange(18.0).reshape(3, 6) / 10.0
    w = wearer(model, length_error=(0.0, 0.0, 0.01, 0.0), effects=SensorEffects(bias=bias))
    measured = w.wrenches(Q0, ZERO)
    np.testing.assert_allclose(measured - w.last_true_wrenches, bias, atol=1e-12)
    np.testing.assert_allclose(w.true_wrenches(Q0, ZERO), w.last_true_wrenches, atol=1e-12)


def test_noise_is_seeded_and_of_the_stated_size(model):
    fx = SensorEffects(force_noise_std=0.5, torque_noise_std=0.02, seed=7)
    a, b = wearer(model, effects=fx), wearer(model, effects=fx)
    other = wearer(model, effects=SensorEffects(force_noise_std=0.5, torque_noise_std=0.02,
                                                seed=8))
    sa = np.array([a.wrenches(Q0, ZERO) for _ in range(2000)])
    sb = np.array([b.wrenches(Q0, ZERO) for _ in range(2000)])
    np.testing.assert_array_equal(sa, sb)
    assert not np.array_equal(sa[0], other.wrenches(Q0, ZERO))
    assert sa[..., :3].std() == pytest.approx(0.5, rel=0.05)
    assert sa[..., 3:].std() == pytest.approx(0.02, rel=0.05)
    assert abs(sa.mean()) < 0.02
    a.reset()  # the generator restarts with its seed
    np.testing.assert_array_equal(a.wrenches(Q0, ZERO), sa[0])


def test_lag_step_response_reaches_63_percent_at_tau(model):
    tau, dt = 0.05, 0.001
    w = wearer(model, dt=dt, effects=SensorEffects(time_constant=tau))
    np.testing.assert_allclose(w.wrenches(Q0, ZERO), 0.0, atol=1e-9)  # settled at zero
    q = Q0.copy()
    q[3] += math.radians(1.0)  # a step of the true wrench
    first = w.wrenches(q, ZERO)
    true = w.last_true_wrenches
    assert np.abs(true).max() > 1.0
    np.testing.assert_allclose(first, (1.0 - math.exp(-dt / tau)) * true, atol=1e-12)
    for _ in range(round(tau / dt) - 1):
        reading = w.wrenches(q, ZERO)
    np.testing.assert_allclose(reading, (1.0 - math.exp(-1.0)) * true, atol=1e-9)
    for _ in range(round(10 * tau / dt)):
        reading = w.wrenches(q, ZERO)
    np.testing.assert_allclose(reading, true, atol=1e-3)


# ------------------------------------------------------------------------ cost and layout
def test_one_evaluation_per_arm_per_step(model, monkeypatch):
    p0 = model.forward(Q0).handle_position
    w = wearer(model, Intention((Segment.reach(1.0, to=tuple(p0 + np.array([0.1, 0, 0.1]))),)))
    calls = []
    real = ExoskeletonModel.evaluate

    def counting(self, Q):
        calls.append(self)
        return real(self, Q)

    monkeypatch.setattr(ExoskeletonModel, "evaluate", counting)
    kin = model.evaluate(Q0[None])
    w.advance(0.0)  # off the start pose (which planning evaluated)
    calls.clear()
    for k in range(1, 6):
        w.wrenches(Q0, ZERO, kin)
        w.advance(0.01 * k)
    assert calls.count(w.human_model) == 5 and calls.count(model) == 0
    w.wrenches(Q0, ZERO)
    assert calls.count(model) == 1


def test_the_servo_module_does_not_import_the_wearer():
    code = ("import sys, mgaxos_servo_sim.servo; "
            "print('mgaxos_servo_sim.wearer' in sys.modules, 'mgaxos_kinematics.tpik' in "
            "sys.modules); import mgaxos_servo_sim as m; print(m.SimulatedWearer.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False", "SimulatedWearer"]


# ------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("segments, match", [
    ([{"type": "reach", "to": [0.0, float("nan"), 0.0], "duration": 1.0}],
     r"segments\[0\]\.to\[1\] must be finite"),
    ([{"type": "hold", "duration": 1.0}, {"type": "jump", "duration": 1.0}],
     r"segments\[1\]\.type must be one of reach, hold"),
    ([{"type": "reach", "to": [0.1, 0.2], "duration": 1.0}], r"segments\[0\]\.to must be 3"),
    ([{"type": "reach", "by": [0.0, 0.0, 0.1], "duration": 0.0}],
     r"segments\[0\]\.duration must be > 0"),
    ([{"type": "reach", "by": [0.0, 0.0, 0.1]}], r"segments\[0\]\.duration is missing"),
    ([{"type": "reach", "to": [0, 0, 0], "by": [0, 0, 0], "duration": 1}],
     r"segments\[0\]: give at most one of to, by"),
    ([{"type": "hold", "duration": 1.0, "to": [0, 0, 0]}], r"segments\[0\]\.to: a hold"),
    ([{"type": "reach", "too": [0, 0, 0], "duration": 1}], r"segments\[0\]: unknown keys"),
    ([{"type": "reach", "sew_angle_deg": "x", "duration": 1}],
     r"segments\[0\]\.sew_angle_deg must be a number"),
    ([{"type": "reach", "rotation_deg": [0, 0, float("inf")], "duration": 1}],
     r"segments\[0\]\.rotation_deg\[2\] must be finite"),
    ("reach", "segments must be a list"),
    ([], "segments must not be empty"),
])
def test_bad_intentions_are_refused_naming_the_field(segments, match):
    with pytest.raises(IntentionError, match=match):
        Intention.from_dict({"segments": segments})


def test_targets_out_of_reach_or_range_are_refused_at_planning(model):
    far = Intention.from_dict({"segments": [
        {"type": "hold", "duration": 1.0},
        {"type": "reach", "by": [0.0, -0.5, 0.0], "duration": 1.0}]})
    with pytest.raises(IntentionError, match=r"segments\[1\]\.by: .* beyond the arm's reach"):
        wearer(model, far)
    low = Intention((Segment.reach(1.0, scapula=math.radians(-80.0)),))
    with pytest.raises(IntentionError, match=r"segments\[0\]\.scapula: .* outside"):
        wearer(model, low)
    with pytest.raises(IntentionError, match="unknown keys"):
        Intention.from_dict({"segment": []})
    with pytest.raises(IntentionError, match="case must be one of"):
        intention_from_dict({"case": "juggling"}, model, Q0)
    with pytest.raises(IntentionError, match="unexpected keyword"):
        intention_from_dict({"case": "wall_push", "depht": 0.1}, model, Q0)
    assert intention_from_dict({"case": "hand_to_mouth", "hold": 0.5}, model, Q0).duration \
        == pytest.approx(3.5)


@pytest.mark.parametrize("kwargs, match", [
    ({"couplings": {"forearm": CuffCoupling}}, "couplings.forearm must be a CuffCoupling"),
    ({"couplings": {"forearm": {"stiffness": -1.0}}}, r"couplings\.forearm\.stiffness must be"),
    ({"couplings": {"elbow": CuffCoupling()}}, "couplings: unknown sensors"),
    ({"couplings": {"handle": {"max_force": 900.0}}}, "max_force must be > 0 and <= 500"),
    ({"effects": {"bias": np.zeros((3, 5))}}, r"bias must have shape \(3, 6\)"),
    ({"effects": {"noise": 1.0}}, "effects: unknown keys"),
    ({"effects": {"time_constant": -0.1}}, "time_constant must be >= 0"),
    ({"length_error": (0.0, 0.03, 0.0, 0.0)}, r"length_error\[1\] \(upper_arm\) must be within"),
    ({"length_error": (0.0, 0.0, 0.0)}, "length_error must be 4 numbers"),
    ({"length_error": {"hand": float("nan")}}, r"length_error\[3\] \(hand\) must be finite"),
    ({"dt": 0.0}, "dt must be > 0"),
    ({"max_velocity": -3.0}, "max_velocity must be > 0"),
    ({"gain": float("inf")}, "gain must be finite"),
    ({"gain": 200.0}, r"gain x dt must be <= 1"),
    ({"intention": {"case": "juggling"}}, "case must be one of"),
])
def test_bad_wearer_parameters_are_refused_naming_the_field(model, kwargs, match):
    with pytest.raises((WearerError, IntentionError), match=match):
        wearer(model, **kwargs)


def test_a_named_case_in_a_mapping_is_built_on_the_wearers_own_arm(model):
    error = (0.0, -0.01, -0.01, 0.0)  # a shorter arm than the exoskeleton's
    w = wearer(model, {"case": "boundary_reach", "hold": 0.5}, length_error=error)
    for k in range(round(w.intention.duration / 0.01)):
        w.advance(0.01 * k)
    assert math.degrees(w.human_q[4]) == pytest.approx(8.0, abs=0.5)
    with pytest.raises(IntentionError, match="beyond the arm's reach"):
        wearer(model, boundary_reach(model, Q0, elbow_deg=3.0), length_error=error)


def test_bad_coupling_and_effect_fields_and_states_are_refused(model):
    with pytest.raises(WearerError, match="stiffness must be >= 0"):
        CuffCoupling(stiffness=-3000.0)
    with pytest.raises(WearerError, match="bending_damping must be finite"):
        CuffCoupling(bending_damping=float("nan"))
    with pytest.raises(WearerError, match="seed must be an int"):
        SensorEffects(seed=-1)
    w = wearer(model)
    with pytest.raises(WearerError, match=r"q_exo must have shape \(8,\)"):
        w.wrenches(Q0[:7], ZERO)
    with pytest.raises(WearerError, match="qd_exo must be finite"):
        w.wrenches(Q0, np.full(8, np.nan))
    with pytest.raises(WearerError, match="start_q"):
        wearer(model, q=Q0[:6])
    with pytest.raises(WearerError, match="dt must be > 0"):
        w.advance(0.0, -0.01)
    with pytest.raises(WearerError, match="t must be finite"):
        w.advance(float("nan"))
    assert set(SENSOR_NAMES) == set(w.couplings)
