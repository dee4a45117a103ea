"""The solver's model of a lagging servo (mgaxos_kinematics.servo_model, issue 12 part 2).

The guard protects the index the arm comes to rest at, m + dm/dq . carried(v); these tests
check that the model behind it is the servo simulator's (velocities step by step, the carried
motion, the identity "command dq then zero moves dq + carried" the guard relies on), that bad
settings are refused by name, and that a 20 ms servo pushed into the workspace boundary keeps
the index above 0.98 of its bound in closed loop.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import COMFORT_DEG, paper_model

from mgaxos_kinematics.reconstruction import guard as _guard
from mgaxos_kinematics.reconstruction import overshoot_floor
from mgaxos_kinematics.servo_model import ServoLag, ServoLagEstimator
from mgaxos_kinematics.tasks import TaskTargets
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_servo_sim.servo import ServoConfig, ServoSimulator

MODEL = paper_model()
LIM = MODEL.limits
DT = 0.01
# (time constant [s], acceleration limit [rad/s^2]): the campaign's lagging servos and more
SERVOS = [(0.005, None), (0.02, None), (0.005, 50.0), (0.0, 20.0), (0.02, (5.0,) * 4 + (80.0,) * 4)]
MID = 0.5 * (LIM.lower + LIM.upper)


def _simulator(tau, acc, rate_hz=1000.0):
    return ServoSimulator(LIM, ServoConfig(rate_hz=rate_hz, time_constant=tau,
                                           max_acceleration=acc), MID)


@pytest.mark.parametrize("tau, acc", SERVOS)
def test_predicted_velocity_and_motion_match_the_servo_simulator(tau, acc):
    """Random commands: each period, the model's next velocity and displacement are the
    simulator's (clear of the hard stops), at any internal rate of the simulator."""
    rng = np.random.default_rng(3)
    lag = ServoLag(tau, acc)
    for rate in (500.0, 2000.0):
        sim = _simulator(tau, acc, rate)
        v = np.zeros(8)
        for _ in range(40):
            u = rng.uniform(-0.3, 0.3, 8) * LIM.max_velocity
            before = sim.state()
            sim.command(u)
            after = sim.advance(DT)
            v, dq = lag.response(v, u, DT)
            np.testing.assert_allclose(v, after.true_velocity, atol=1e-9)
            np.testing.assert_allclose(dq, after.true_position - before.true_position, atol=1e-9)


@pytest.mark.parametrize("tau, acc", SERVOS)
def test_carried_motion_is_where_the_servo_comes_to_rest(tau, acc):
    rng = np.random.default_rng(4)
    lag = ServoLag(tau, acc)
    sim = _simulator(tau, acc)
    sim.command(rng.uniform(-0.5, 0.5, 8) * LIM.max_velocity)
    moving = sim.advance(0.03)
    sim.command(np.zeros(8))
    rest = sim.advance(2.0)
    assert np.abs(rest.true_velocity).max() < 1e-12
    np.testing.assert_allclose(lag.carried(moving.true_velocity),
                               rest.true_position - moving.true_position, atol=1e-9)


@pytest.mark.parametrize("tau", [0.005, 0.02])
def test_a_first_order_servo_moves_exactly_dq_plus_what_it_carries(tau):
    """The identity behind the rest index: commanding dq over one period and zero afterwards
    moves the joints by dq + carried(v), whatever dq (so the rest index changes by exactly
    dm/dq . dq per step, and a step that locks every joint keeps it)."""
    rng = np.random.default_rng(5)
    lag = ServoLag(tau)
    for _ in range(5):
        sim = _simulator(tau, None)
        sim.command(rng.uniform(-0.5, 0.5, 8) * LIM.max_velocity)
        start = sim.advance(0.05)
        u = rng.uniform(-0.5, 0.5, 8) * LIM.max_velocity
        sim.command(u)
        sim.advance(DT)
        sim.command(np.zeros(8))
        rest = sim.advance(3.0)
        np.testing.assert_allclose(rest.true_position - start.true_position,
                                   u * DT + lag.carried(start.true_velocity), atol=1e-9)


def test_an_ideal_servo_carries_nothing():
    lag = ServoLag()
    assert not lag.lags
    v = np.linspace(-1.0, 1.0, 8)
    np.testing.assert_array_equal(lag.carried(v), 0.0)
    solver = TpikSolver(MODEL)
    np.testing.assert_array_equal(solver.predicted_servo_velocity, 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"servo_time_constant": -0.01}, "servo_time_constant"),
        ({"servo_time_constant": math.nan}, "servo_time_constant"),
        ({"servo_time_constant": math.inf}, "servo_time_constant"),
        ({"servo_time_constant": 2.0}, "servo_time_constant"),
        ({"servo_time_constant": "fast"}, "servo_time_constant"),
        ({"servo_max_acceleration": 0.0}, "servo_max_acceleration"),
        ({"servo_max_acceleration": -50.0}, "servo_max_acceleration"),
        ({"servo_max_acceleration": math.nan}, "servo_max_acceleration"),
        ({"servo_max_acceleration": (50.0, 50.0)}, "servo_max_acceleration"),
        ({"servo_max_acceleration": "a lot"}, "servo_max_acceleration"),
    ],
)
def test_bad_servo_settings_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TpikConfig(**kwargs)


def test_servo_settings_are_normalised():
    cfg = TpikConfig(servo_time_constant=0.02, servo_max_acceleration=[50] * 8)
    assert cfg.servo_max_acceleration == (50.0,) * 8
    assert TpikConfig(servo_max_acceleration=np.float64(30.0)).servo_max_acceleration == 30.0
    hash(cfg)  # still a frozen, hashable config


def _push(solver, sim, speed, direction, steps):
    """Closed loop: the handle commanded into the workspace boundary, the solver fed the
    servo's measured positions; returns the worst m2 / m_bar2 once armed and the largest
    difference between the solver's predicted and the servo's actual velocities."""
    q = sim.state().position
    fk = MODEL.forward(q)
    t0 = TaskTargets(scapula=q[0], handle_position=fk.handle_position,
                     handle_rotation=fk.handle_rotation, sew_angle=MODEL.sew_angle(q))
    v = speed * np.asarray(direction, float) / np.linalg.norm(direction)
    bound = solver.config.manipulability_bounds[1]
    worst, armed, mismatch = np.inf, False, 0.0
    for k in range(steps):
        st = sim.state()
        mismatch = max(mismatch, float(np.abs(solver.predicted_servo_velocity
                                              - st.true_velocity).max()))
        res = solver.step(st.position, replace(
            t0, handle_position=t0.handle_position + v * k * DT, handle_linear_velocity=v))
        assert res.ok, res.error
        ratio = res.manipulability[1] / bound
        armed = armed or ratio >= 1.0
        worst = min(worst, ratio) if armed else worst
        sim.command(res.joint_velocities, st.time)
        sim.advance(DT)
    return worst, mismatch


@pytest.mark.parametrize("speed, direction", [(0.2, (1, -1, 0)), (0.5, (0, -1, 0))])
def test_a_servo_lagging_20ms_through_a_boundary_push_keeps_the_bound(speed, direction):
    q = np.deg2rad(COMFORT_DEG)
    solver = TpikSolver(MODEL, TpikConfig(servo_time_constant=0.02))
    sim = ServoSimulator(LIM, ServoConfig(time_constant=0.02), q)
    worst, mismatch = _push(solver, sim, speed, direction, 400)
    assert worst >= 0.98, worst
    assert mismatch < 1e-9  # the solver knew what the servo was doing, every step


def test_a_hold_sent_outside_the_solver_is_noted():
    solver = TpikSolver(MODEL, TpikConfig(servo_time_constant=0.02))
    sim = ServoSimulator(LIM, ServoConfig(time_constant=0.02), np.deg2rad(COMFORT_DEG))
    _push(solver, sim, 0.1, (0, -1, 0), 5)
    assert np.abs(solver.predicted_servo_velocity).max() > 0.0
    for _ in range(3):  # a node holding: zero velocity published, the solver not called
        solver.note_command(np.zeros(8))
        sim.command(np.zeros(8))
        sim.advance(DT)
    np.testing.assert_allclose(solver.predicted_servo_velocity, sim.state().true_velocity,
                               atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        solver.note_command([math.nan] * 8)


@pytest.mark.parametrize("tau, acc", SERVOS)
def test_next_velocity_is_the_response_velocity(tau, acc):
    rng = np.random.default_rng(6)
    lag = ServoLag(tau, acc)
    for _ in range(20):
        v0, u = rng.uniform(-1.0, 1.0, (2, 8))
        t = float(rng.uniform(0.001, 0.02))
        np.testing.assert_allclose(lag.next_velocity(v0, u, t), lag.response(v0, u, t)[0],
                                   rtol=0, atol=1e-15)


# ------------------------------------------------------------------------ online identification
def _identify(tau, velocity_noise=0.0, steps=300, seed=7):
    rng = np.random.default_rng(seed)
    sim = ServoSimulator(LIM, ServoConfig(time_constant=tau, velocity_noise_std=velocity_noise,
                                          seed=seed), MID)
    est = ServoLagEstimator(DT)
    u = np.zeros(8)
    for k in range(steps):
        if k % 5 == 0:  # a new command every 50 ms
            u = rng.uniform(-0.2, 0.2, 8) * LIM.max_velocity
        est.update(sim.state().velocity, u)
        sim.command(u)
        sim.advance(DT)
    return est


@pytest.mark.parametrize("tau", [0.005, 0.01, 0.02, 0.05])
def test_the_time_constant_is_identified_from_velocities_against_commands(tau):
    assert _identify(tau).time_constant == pytest.approx(tau, rel=1e-6)
    assert _identify(tau, velocity_noise=1e-4).time_constant == pytest.approx(tau, rel=0.05)


def test_an_ideal_servo_is_identified_as_ideal_and_nothing_is_claimed_too_early():
    assert _identify(0.0).time_constant == 0.0
    est = ServoLagEstimator(DT)
    assert est.time_constant is None
    est.update(np.zeros(8), np.ones(8))
    est.update(np.ones(8), np.ones(8))
    assert est.time_constant is None  # 8 samples, 20 needed
    est.reset()
    assert est.decay is None


@pytest.mark.parametrize(
    "kwargs, match",
    [({"dt": 0.0}, "dt"), ({"dt": math.nan}, "dt"), ({"dt": DT, "forgetting": 0.0}, "forgetting"),
     ({"dt": DT, "min_gap": -1.0}, "min_gap")],
)
def test_estimator_settings_are_checked(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ServoLagEstimator(**kwargs)


def test_estimator_refuses_bad_samples_and_keeps_its_estimate():
    est = _identify(0.02)
    before = est.time_constant
    for v, u in (([math.nan] * 8, [0.0] * 8), ([0.0] * 7, [0.0] * 8)):
        with pytest.raises(ValueError):
            est.update(v, u)
    assert est.time_constant == before


# ------------------------------------------------------------------------ conflicting guards
def test_conflicting_guards_scale_the_change_back_instead_of_undoing_each_other():
    """Task k's own index (c1) and another's floor (c2) conflict: the floor's projection
    would undo the first one and take index 1 far down (trajectory 1002 of the campaign).
    The change is scaled back so that no hard guard ends worse than with no change."""
    own = (0, 1.0, np.array([1.0, 0.0]), 0.0)
    floor = (1, 1.0, np.array([-1.0, 1.0]), 0.001)
    r, active = _guard(np.array([-1.0, -1.0]), 1.0, iter([own, floor]), 0)
    assert active
    for _, _, c, d in (own, floor):
        assert d + float(c @ r) >= min(d, 0.0) - 1e-15
    # without a conflict the projection is the paper's, untouched
    r, _ = _guard(np.array([-1.0, 0.0]), 1.0, iter([own, floor]), 0)
    np.testing.assert_allclose(r, [0.0, 0.0], atol=1e-15)
    r, _ = _guard(np.array([-1.0, 0.5]), 1.0, iter([own, floor]), 0)
    np.testing.assert_allclose(r, [0.0, 0.5], atol=1e-15)


def test_a_floor_does_not_undo_the_own_guard_just_inside_its_transition_region():
    """The own index at lam 0.9999 (a hair inside its transition region, not "hard"): the
    floor's projection undid the own one and took the index from its bound to 0.89 of it in
    one step (trajectory 4352, seed 0, ideal servo). The change is scaled back to where the
    own projection left the index, (1 - lam) of its decrease, as for a hard guard."""
    lam = 0.9999
    own = (0, lam, np.array([1.0, 0.0]), 0.0)
    floor = (1, 1.0, np.array([-1.0, 1.0]), 0.001)
    r0 = np.array([-1.0, -1.0])
    r, active = _guard(r0, 1.0, iter([own, floor]), 0)
    assert active
    own_floor = overshoot_floor(0.0, lam, float(own[2] @ r0))
    assert own_floor == pytest.approx(-(1.0 - lam))
    assert float(own[2] @ r) >= own_floor - 1e-15  # unscaled: -0.9991
    assert floor[3] + float(floor[2] @ r) >= -1e-15
    # a hard guard's floor is min(d, 0), whatever the change that came
    assert overshoot_floor(0.002, 1.0, -5.0) == 0.0
    assert overshoot_floor(-0.002, 1.0, -5.0) == -0.002
