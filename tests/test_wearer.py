"""The wearer mode (wearer.py): holding, following, walls, anti-windup, passivity, refusals."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from mgaxos_kinematics import _compiled
from mgaxos_kinematics.admittance import AdmittanceConfig
from mgaxos_kinematics.dh import READY_POSE
from mgaxos_kinematics.fixtures import fixtures_from_dict
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.sensors import sensor_kinematics
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_kinematics.wearer import WearerController
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator

DT = 0.01
BOUND = 0.02


@pytest.fixture(scope="module")
def model() -> ExoskeletonModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(allow_out_of_range=True)


def handle_wrench(model, q, force, torque=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Three sensor-frame wrenches: ``force`` [N] and ``torque`` [N m] (base frame) at the
    handle, nothing at the cuffs."""
    R = sensor_kinematics(model, q=q).rotations[2]
    w = np.zeros((3, 6))
    w[2, :3], w[2, 3:] = R.T @ np.asarray(force), R.T @ np.asarray(torque)
    return w


def push(model, ctl, q, force_of_step, steps):
    """Ideal servo: q += qd dt. Returns the joint angles and results of every step."""
    qd = np.zeros(8)
    qs, results = [], []
    for k in range(steps):
        r = ctl.step(q, qd, handle_wrench(model, q, force_of_step(k, q)), DT)
        qd = r.joint_velocities
        q = q + qd * DT
        qs.append(q)
        results.append(r)
    return np.array(qs), results


def test_zero_wrench_holds_the_arm_still(model):
    ctl = WearerController(model)
    q = READY_POSE.copy()
    for _ in range(100):
        r = ctl.step(q, np.zeros(8), np.zeros((3, 6)), DT)
        assert r.ok
        assert np.abs(r.joint_velocities).max() < 1e-12
        q = q + r.joint_velocities * DT
    assert np.abs(q - READY_POSE).max() < 1e-12


def test_the_handle_follows_a_push_and_stops_when_released(model):
    ctl = WearerController(model)
    q0 = READY_POSE.copy()
    force = np.array([2.0, -4.0, 3.0])  # small enough to stay clear of every limit
    qs, res = push(model, ctl, q0, lambda k, q: force if k < 100 else np.zeros(3), 200)
    p = model.evaluate(np.vstack([q0, qs])).handle_position
    moved = p[100] - p[0]
    cos = moved @ force / (np.linalg.norm(moved) * np.linalg.norm(force))
    assert cos > 0.99999  # along the push: the handle task got exactly the handle force
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    # the admittance's steady speed |F| / D (40 N s/m), reached with its time constant M/D
    assert speed[90] == pytest.approx(np.linalg.norm(force) / 40.0, rel=0.02)
    assert speed[-1] < 1e-3  # released: it comes to rest (damped)
    assert all(r.ok for r in res)


def test_pushing_into_the_workspace_boundary_holds_m2_and_reversing_moves_at_once(model):
    """30 N along the shoulder-handle line straightens the arm: m2 stays at its bound (no
    step below 0.98 of it) while the wearer pushes; the push reversed moves the handle back
    in the next command (anti-windup), i.e. within 2 control periods of the reversal."""
    ctl = WearerController(model)
    q0 = READY_POSE.copy()
    fk = model.forward(q0)
    d = fk.handle_position - fk.shoulder
    d /= np.linalg.norm(d)
    rev = 800
    qs, res = push(model, ctl, q0, lambda k, q: 30.0 * d if k < rev else -30.0 * d, rev + 50)
    m = np.array([r.tpik.manipulability for r in res])
    assert np.nanmin(m[:, 1]) >= 0.98 * BOUND
    assert m[rev - 1, 1] < 1.05 * BOUND  # it did reach the bound
    assert any(r.held[1] for r in res[:rev])
    lim = model.limits
    assert all(lim.contains(q) for q in qs)
    out = model.evaluate(qs).handle_position @ d
    # qs[k] is the pose after step k's command: the reversal's command already goes back
    assert out[rev] < out[rev - 1] - 1e-4
    assert out[rev + 1] < out[rev] - 1e-4


def test_a_joint_stop_does_not_wind_up(model):
    """Pulling the handle toward the shoulder flexes the elbow into its 135 deg stop: the arm
    stays inside its joint limits while pulled, and a push back moves it at once."""
    ctl = WearerController(model)
    q0 = READY_POSE.copy()
    fk = model.forward(q0)
    d = fk.shoulder - fk.handle_position
    d /= np.linalg.norm(d)
    rev = 600
    qs, res = push(model, ctl, q0, lambda k, q: 30.0 * d if k < rev else -30.0 * d, rev + 20)
    assert any(r.tpik.joint_limited.any() for r in res[:rev])
    assert all(model.limits.contains(q) for q in qs)
    toward = model.evaluate(qs).handle_position @ d
    assert toward[rev] < toward[rev - 1] - 1e-4


@pytest.mark.parametrize("lag", [0.0, 0.02])
def test_a_wall_holds_a_sustained_push_and_releases_at_once(model, lag):
    """A wall 3 cm above the handle, a 30 N push up for 6 s then a pull: the handle never
    enters it beyond 0.1 mm (ideal servo) or 1 mm (20 ms servo lag), and the pull moves it
    away within 2 periods."""
    q0 = READY_POSE.copy()
    p0 = model.forward(q0).handle_position
    wall_z = p0[2] + 0.03
    fx = fixtures_from_dict([{"type": "wall", "point": [0.0, 0.0, wall_z],
                              "normal": [0.0, 0.0, -1.0]}])
    solver = TpikSolver(model, TpikConfig(dt=DT, servo_time_constant=lag))
    ctl = WearerController(model, solver, fixtures=fx)
    servo = ServoSimulator(model.limits, ServoConfig(time_constant=lag), q0)
    rev = 600
    z = []
    st = servo.state()
    for k in range(rev + 30):
        f = (0.0, 0.0, 30.0 if k < rev else -30.0)
        r = ctl.step(st.position, st.velocity, handle_wrench(model, st.position, f), DT)
        assert r.ok
        servo.command(r.joint_velocities, k * DT)
        st = servo.advance(DT)
        z.append(model.forward(st.position).handle_position[2])
        if k == rev - 1:
            assert r.wall_blocked
    z = np.array(z)
    penetration = z[:rev].max() - wall_z
    assert penetration < (1e-4 if lag == 0.0 else 1e-3)
    assert z[rev - 1] > wall_z - 2e-3  # the push did bring it to the wall
    assert z[rev + 1] < z[rev - 1] - 1e-5


def _coupled_run(model, passivity: bool, stiffness=1e4, lag=0.02, seconds=10.0):
    """The handle coupled by a stiff spring-damper (``stiffness`` [N/m], 20 N s/m, at most
    60 N) to a hand that reaches 5 cm up in 1 s and holds; servo lag ``lag`` [s]."""
    q0 = READY_POSE.copy()
    solver = TpikSolver(model, TpikConfig(dt=DT, servo_time_constant=lag))
    ctl = WearerController(model, solver, AdmittanceConfig(passivity=passivity))
    servo = ServoSimulator(model.limits, ServoConfig(time_constant=lag), q0)
    p0 = model.forward(q0).handle_position
    st = servo.state()
    forces, energy = [], []
    for k in range(int(seconds / DT)):
        s = min(k * DT, 1.0)
        hand = p0 + np.array([0.0, 0.0, 0.05]) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        sk = sensor_kinematics(model, q=st.position)
        f = stiffness * (hand - sk.positions[2]) - 20.0 * (sk.jacobians[2, :3] @ st.velocity)
        n = np.linalg.norm(f)
        f = f * min(1.0, 60.0 / n) if n > 0 else f
        w = np.zeros((3, 6))
        w[2, :3] = sk.rotations[2].T @ f
        r = ctl.step(st.position, st.velocity, w, DT)
        servo.command(r.joint_velocities, k * DT)
        st = servo.advance(DT)
        forces.append(f[2])
        energy.append(r.port_energy.copy())
    return np.array(forces), np.array(energy)


ENERGY_TOLERANCE = -0.15  # J: the closing note's tolerance of the observed port energy


def test_sensor_noise_does_not_stiffen_the_arm(model):
    """White noise of 0.5 N / 0.05 N m on every reading (several times a six-axis cuff
    sensor's) while the arm is pushed about: the observer's energy random-walks around zero
    at the start and at rest, and the margin and the new-low rule keep that from being taken
    for a loss (with a margin of 0 and any negative sample counted, the damping rose 7-fold
    here and the interaction forces tripled)."""
    rng = np.random.default_rng(3)
    ctl = WearerController(model)
    q, qd = READY_POSE.copy(), np.zeros(8)
    factors = []
    for k in range(400):
        f = 5.0 * np.array([math.sin(0.02 * k), 0.0, math.cos(0.015 * k)])
        w = handle_wrench(model, q, f)
        w += rng.normal(size=(3, 6)) * [0.5, 0.5, 0.5, 0.05, 0.05, 0.05]
        r = ctl.step(q, qd, w, DT)
        qd = r.joint_velocities
        q = q + qd * DT
        factors.append(r.damping_factor)
    assert max(factors) < 1.5


def test_a_stiff_coupling_through_a_lagging_servo_stays_passive(model):
    """10 kN/m at the handle, 20 ms servo lag, 100 Hz: the default handle damping is several
    times too low for that loop, and without the passivity controller the arm oscillates
    against the wearer for as long as they hold on (and gives them energy); with it, the
    oscillation dies out and every port's observed energy stays above the tolerance."""
    f_off, e_off = _coupled_run(model, passivity=False, seconds=5.0)
    assert np.ptp(f_off[-100:]) > 20.0  # the last second
    assert e_off.min() < -1.0
    f_on, e_on = _coupled_run(model, passivity=True)
    # no burst comes back once the damping was found (relaxing it to 1 did, at 3-5 s)
    assert max(np.ptp(f_on[k:k + 100]) for k in range(400, 1000, 100)) < 0.5
    assert e_on.min() >= ENERGY_TOLERANCE


def test_a_soft_coupling_needs_no_passivity_action(model):
    f, e = _coupled_run(model, passivity=True, stiffness=3000.0, lag=0.0, seconds=3.0)
    assert e.min() >= 0.0
    assert np.abs(f).max() < 10.0


@pytest.mark.parametrize("wrenches, field", [
    (lambda w: w.__setitem__((2, 2), math.nan), "handle.fz"),
    (lambda w: w.__setitem__((0, 4), math.inf), "upper_arm.my"),
    (lambda w: w.__setitem__((1, 0), 900.0), "forearm.force"),
    (lambda w: w.__setitem__((2, 5), 80.0), "handle.torque"),
])
def test_bad_wrenches_are_refused_naming_the_field(model, wrenches, field):
    ctl = WearerController(model)
    q = READY_POSE.copy()
    ctl.step(q, np.zeros(8), handle_wrench(model, q, (10.0, 0.0, 0.0)), DT)
    w = np.zeros((3, 6))
    wrenches(w)
    r = ctl.step(q, np.zeros(8), w, DT)
    assert not r.ok and field in r.error
    assert not r.joint_velocities.any()
    # the admittance restarts at rest: a zero wrench after it holds the arm still
    r = ctl.step(q, np.zeros(8), np.zeros((3, 6)), DT)
    assert r.ok and np.abs(r.joint_velocities).max() < 1e-12


@pytest.mark.parametrize("args, field", [
    ((np.zeros(7), np.zeros(8), np.zeros((3, 6))), "q"),
    ((READY_POSE, np.full(8, math.nan), np.zeros((3, 6))), "joint velocities"),
    ((READY_POSE, np.zeros(8), np.zeros((2, 6))), "shape"),
    ((READY_POSE, np.zeros(8), "heavy"), "wrenches"),
    ((READY_POSE, np.zeros(8), {"handle": [0] * 6}), "no wrench for sensors"),
])
def test_bad_states_and_shapes_are_refused(model, args, field):
    r = WearerController(model).step(*args)
    assert not r.ok and field in r.error and not r.joint_velocities.any()


def test_guidance_draws_the_handle_to_its_line_and_leaves_it_free_along_it(model):
    """A vertical guidance line through the start; a push 45 deg off the vertical moves the
    handle up the line, its distance to the line a few mm (the spring balances the push's
    sideways part), and further than the sideways push alone would without the line."""
    q0 = READY_POSE.copy()
    p0 = model.forward(q0).handle_position
    line = [p0.tolist(), (p0 + np.array([0.0, 0.0, 0.2])).tolist()]
    fx = fixtures_from_dict([{"type": "guidance", "points": line, "stiffness": 2000.0,
                              "damping": 40.0}])
    force = np.array([0.0, -5.0, 5.0])
    qs, _ = push(model, WearerController(model, fixtures=fx), q0, lambda k, q: force, 150)
    p = model.evaluate(qs).handle_position
    off_line = np.linalg.norm((p - p0)[:, :2], axis=1)
    assert p[-1, 2] - p0[2] > 0.04
    assert off_line.max() < 5.0 / 2000.0 * 1.2 + 1e-3
    qs_free, _ = push(model, WearerController(model), q0, lambda k, q: force, 150)
    free = model.evaluate(qs_free).handle_position
    assert np.linalg.norm((free - p0)[-1, :2]) > 10 * off_line[-1]


def test_a_slow_zone_caps_the_handle_speed(model):
    q0 = READY_POSE.copy()
    p0 = model.forward(q0).handle_position
    fx = fixtures_from_dict([{"type": "slow_zone", "center": p0.tolist(), "radius": 0.05,
                              "max_speed": 0.05}])
    qs, _ = push(model, WearerController(model, fixtures=fx), q0,
                   lambda k, q: (0.0, 0.0, 30.0), 150)
    p = model.evaluate(np.vstack([q0, qs])).handle_position
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    inside = np.linalg.norm(p[:-1] - p0, axis=1) < 0.05 - 0.002
    assert speed[inside].max() <= 0.05 * 1.01
    assert speed[~inside].max() > 0.3  # outside, the admittance's own cap (0.5 m/s)


def test_scapula_rhythm_mode_follows_the_rule(model):
    rule_calls = []

    def rule(q, qd):
        rule_calls.append(q.copy())
        return -0.4, 0.0

    ctl = WearerController(model, config=AdmittanceConfig(scapula_mode="rhythm"),
                           scapula_rule=rule)
    q = READY_POSE.copy()
    for _ in range(200):
        r = ctl.step(q, np.zeros(8), np.zeros((3, 6)), DT)
        q = q + r.joint_velocities * DT
    assert q[0] == pytest.approx(-0.4, abs=1e-4) and rule_calls
    with pytest.raises(ValueError, match="scapula_rule"):
        WearerController(model, config=AdmittanceConfig(scapula_mode="rhythm"))


@pytest.mark.skipif(not _compiled.AVAILABLE, reason="numba not installed: no compiled stage")
@pytest.mark.parametrize("config", [
    AdmittanceConfig(),
    AdmittanceConfig(passivity=False),  # reaches the speed caps
    AdmittanceConfig(scapula_mode="hold", tasks={
        "position": {"mass": 1.0, "damping": 30.0, "stiffness": 200.0},
        "rotation": {"mass": 0.01, "damping": 0.3, "stiffness": 2.0},
        "sew": {"mass": 0.05, "damping": 1.0, "stiffness": 1.0}}),
    AdmittanceConfig(scapula_mode="rhythm"),
])
def test_the_compiled_stage_equals_the_numpy_stage(config):
    """The same wrench sequence through a compiled and a numpy model: the same commands and
    targets to 1e-9 over 300 periods (passivity factor, leads, caps, springs, modes)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fast = ExoskeletonModel(allow_out_of_range=True, compiled=True)
        ref = ExoskeletonModel(allow_out_of_range=True, compiled=False)

    def rule(q, qd):
        return -0.5 + 0.1 * math.sin(q[2]), 0.05

    ctl_fast = WearerController(fast, config=config, scapula_rule=rule)
    ctl_ref = WearerController(ref, config=config, scapula_rule=rule)
    assert ctl_fast._fast and not ctl_ref._fast
    rng = np.random.default_rng(7)
    q, qd = READY_POSE.copy(), np.zeros(8)
    for k in range(300):
        w = rng.normal(size=(3, 6)) * [3.0, 3.0, 3.0, 0.2, 0.2, 0.2]
        w[2, :3] += 15.0 * math.sin(0.02 * k)
        if k % 100 < 15:  # pushes that reach the speed caps
            w[2, :3] += [0.0, -40.0, 20.0]
            w[2, 3:] += [2.0, 0.0, 1.0]
        a, b = ctl_fast.step(q, qd, w, DT), ctl_ref.step(q, qd, w, DT)
        assert a.ok and b.ok
        assert np.allclose(a.joint_velocities, b.joint_velocities, atol=1e-9, rtol=1e-9)
        assert np.allclose(a.task_force, b.task_force, atol=1e-9, rtol=1e-9)
        assert np.allclose(a.task_rate, b.task_rate, atol=1e-9, rtol=1e-9)
        assert np.allclose(ctl_fast._x, ctl_ref._x, atol=1e-9, equal_nan=True)
        assert a.damping_factor == pytest.approx(b.damping_factor, rel=1e-12)
        qd = a.joint_velocities
        q = q + qd * DT
