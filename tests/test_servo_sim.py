"""Tests of the servo simulator library (mgaxos_servo_sim.servo): a person is inside the real
servo, so the safety properties (hard stops, saturation, watchdog, rejection of bad input) are
tested as hard as the dynamics."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mgaxos_kinematics.dh import HOME_POSE, JOINT_NAMES, N_JOINTS
from mgaxos_kinematics.limits import JointLimits
from mgaxos_servo_sim import JointState, ServoConfig, ServoSimulator
from mgaxos_servo_sim.servo import POSITION_TOLERANCE, _hard_stops, _n_substeps, _track

LIM = JointLimits()
LO, HI, VMAX = LIM.lower, LIM.upper, LIM.max_velocity
MID = 0.5 * (LO + HI)
# A command inside the velocity limits with a different value on every joint.
V_PATTERN = np.array([0.3, -0.2, 0.15, -0.45, 0.6, -0.05, 0.25, -0.35])


def make(tau=0.0, rate=1000.0, q0=MID, timeout=0.1, **kw) -> ServoSimulator:
    cfg = ServoConfig(rate_hz=rate, time_constant=tau, command_timeout=timeout, **kw)
    return ServoSimulator(LIM, cfg, q0)


def run(sim: ServoSimulator, v, total: float, step: float = 0.01) -> JointState:
    """Command ``v`` before every step of ``step`` seconds for ``total`` seconds."""
    st_ = sim.state()
    for _ in range(round(total / step)):
        assert sim.command(v)
        st_ = sim.advance(step)
    return st_


# ------------------------------------------------------------------------------------ dynamics
def test_ideal_servo_position_advances_exactly_by_v_dt():
    sim = make(tau=0.0)
    t = 0.0
    for dt in (0.01, 0.003, 0.0125, 0.0001, 0.02):
        assert sim.command(V_PATTERN)
        s = sim.advance(dt)
        t += dt
        np.testing.assert_allclose(s.true_position, MID + V_PATTERN * t, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(s.true_velocity, V_PATTERN)
        np.testing.assert_array_equal(s.velocity, V_PATTERN)  # no noise configured
    assert s.time == pytest.approx(t, abs=1e-15)


@pytest.mark.parametrize("tau", [0.005, 0.05, 0.3])
def test_first_order_step_response_is_exact(tau):
    sim = make(tau=tau)
    t = 0.0
    for dt in [0.003] * 50 + [0.0007, 0.04, 0.1]:
        assert sim.command(V_PATTERN)
        s = sim.advance(dt)
        t += dt
        frac = -math.expm1(-t / tau)  # 1 - exp(-t / tau)
        np.testing.assert_allclose(s.true_velocity, V_PATTERN * frac, rtol=0, atol=1e-9)
        q_exp = MID + V_PATTERN * (t - tau * frac)
        np.testing.assert_allclose(s.true_position, q_exp, rtol=0, atol=1e-9)


def _random_program(seed, n=60):
    """A command sequence that stays clear of the hard stops from MID."""
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-0.8, 0.8, N_JOINTS), float(rng.choice([0.01, 0.004, 0.0173])))
        for _ in range(n)
    ]


def _play(sim, program):
    for v, dt in program:
        assert sim.command(v)
        s = sim.advance(dt)
    return s


def test_substep_independence_ideal_servo():
    prog = _random_program(1)
    a = _play(make(tau=0.0, rate=1000.0), prog)
    b = _play(make(tau=0.0, rate=250.0), prog)
    np.testing.assert_allclose(a.true_position, b.true_position, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.true_velocity, b.true_velocity)


@pytest.mark.parametrize("acc", [None, 3.0])
def test_substep_independence_first_order(acc):
    # Between hard-stop contacts the exact per-substep solution composes exactly.
    prog = _random_program(2)
    a = _play(make(tau=0.03, rate=1000.0, max_acceleration=acc), prog)
    b = _play(make(tau=0.03, rate=250.0, max_acceleration=acc), prog)
    np.testing.assert_allclose(a.true_position, b.true_position, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.true_velocity, b.true_velocity, rtol=0, atol=1e-10)


def test_substep_rate_matters_only_around_contacts_and_only_a_little():
    # Into the upper stops, then away: contact is detected at substep resolution.
    results = []
    for rate in (1000.0, 250.0):
        sim = make(tau=0.03, rate=rate, q0=HI - 0.05)
        run(sim, np.full(N_JOINTS, 0.9), 0.3)
        results.append(run(sim, np.full(N_JOINTS, -0.7), 0.2))
    a, b = results
    np.testing.assert_allclose(a.true_position, b.true_position, rtol=0, atol=1e-3)
    np.testing.assert_allclose(a.true_velocity, b.true_velocity, rtol=0, atol=1e-2)


@pytest.mark.parametrize("tau", [0.0, 0.04])
def test_acceleration_limit(tau):
    acc = 2.0
    sim = make(tau=tau, max_acceleration=acc, q0=LO + 0.01)
    vc = np.full(N_JOINTS, 0.8)
    prev = sim.state()
    for _ in range(60):
        sim.command(vc)
        s = sim.advance(0.01)
        dv = np.abs(s.true_velocity - prev.true_velocity)
        assert np.all(dv <= acc * 0.01 + 1e-12)
        prev = s
    if tau == 0.0:  # ramp at acc until 0.4 s, then constant 0.8 rad/s
        np.testing.assert_allclose(s.true_velocity, vc, atol=1e-12)
        t = s.time
        np.testing.assert_allclose(
            s.true_position, LO + 0.01 + 0.5 * 0.8 * 0.4 + 0.8 * (t - 0.4), atol=1e-9
        )


def test_track_matches_numerical_integration_of_the_servo_ode():
    # dv/dt = clip((u - v) / tau, -a, a), dq/dt = v, by small explicit steps.
    v0 = np.array([0.0, 0.5, -0.7, 0.9, 0.0, -0.2, 0.3, 1.0])
    u = np.array([0.8, -0.5, 0.7, 0.9, -1.0, 0.6, 0.3, -1.0])
    for tau, acc in [(0.05, None), (0.05, np.full(8, 4.0)), (0.0, np.full(8, 4.0))]:
        T, n = 0.3, 30000
        dt = T / n
        v, q = v0.copy(), np.zeros(8)
        for _ in range(n):
            if tau > 0:
                a = (u - v) / tau
            else:
                a = np.sign(u - v) * np.minimum(np.abs(u - v) / dt, np.inf)
            if acc is not None:
                a = np.clip(a, -acc, acc)
            v_new = v + a * dt
            if tau == 0:  # do not overshoot the target in the ramp
                v_new = np.where(np.sign(u - v_new) != np.sign(u - v), u, v_new)
            q += 0.5 * (v + v_new) * dt
            v = v_new
        v_t, dq = _track(v0, u, T, tau, acc)
        np.testing.assert_allclose(v_t, v, atol=1e-4)
        np.testing.assert_allclose(dq, q, atol=1e-4)


# ---------------------------------------------------------------------------------- hard stops
@pytest.mark.parametrize("tau,acc", [(0.0, None), (0.05, None), (0.05, 5.0), (0.0, 5.0)])
def test_hard_stops_hold_and_release(tau, acc):
    q0 = MID.copy()
    sim = make(tau=tau, q0=q0, max_acceleration=acc)
    into = np.where(np.arange(N_JOINTS) % 2 == 0, 1.0, -1.0) * VMAX  # up on even, down on odd
    stop = np.where(into > 0, HI, LO)
    for _ in range(400):  # 4 s: every joint reaches its stop (ranges are < 3.2 rad)
        sim.command(into * 3.0)  # saturated as well
        s = sim.advance(0.01)
        assert np.all(s.true_position >= LO) and np.all(s.true_position <= HI)
        assert np.all(s.true_velocity * into <= VMAX * VMAX + 1e-12)
    np.testing.assert_array_equal(s.true_position, stop)
    np.testing.assert_array_equal(s.true_velocity, np.zeros(N_JOINTS))
    assert np.all(s.at_hard_stop)
    assert np.all(s.command_saturated)
    # Moving away works, from rest at the stop.
    away = -0.5 * np.sign(into)
    for _ in range(20):
        sim.command(away)
        s = sim.advance(0.01)
    assert not np.any(s.at_hard_stop)
    moved = (s.true_position - stop) * np.sign(away)
    assert np.all(moved > 0.0)
    if tau == 0.0 and acc is None:
        np.testing.assert_allclose(s.true_position, stop + away * 0.2, atol=1e-12)


def test_contact_inside_one_advance_is_exact_for_ideal_servo():
    sim = make(tau=0.0, q0=HI - 0.002, timeout=1.0)
    sim.command(np.full(N_JOINTS, 1.0))
    s = sim.advance(0.01)  # reaches the stops after 2 ms
    np.testing.assert_array_equal(s.true_position, HI)
    np.testing.assert_array_equal(s.true_velocity, np.zeros(N_JOINTS))
    sim.command(np.full(N_JOINTS, -1.0))
    s = sim.advance(0.01)
    np.testing.assert_allclose(s.true_position, HI - 0.01, atol=1e-12)


def test_home_pose_rests_on_the_elbow_stop():
    sim = ServoSimulator(LIM)
    s = sim.state()
    np.testing.assert_array_equal(s.true_position, HOME_POSE)
    assert s.at_hard_stop[JOINT_NAMES.index("elbow_flexion")]
    assert s.at_hard_stop.sum() == 1


# -------------------------------------------------------------------------------- saturation
def test_velocity_saturation_per_joint():
    sim = make(tau=0.0)
    v = np.array([5.0, -5.0, 0.5, 1e300, -1e300, 1.0, -1.0, 0.0])
    assert sim.command(v)
    np.testing.assert_array_equal(
        sim.last_command_saturated, [True, True, False, True, True, False, False, False]
    )
    s = sim.advance(0.05)
    expected_v = np.clip(v, -VMAX, VMAX)
    np.testing.assert_array_equal(s.true_velocity, expected_v)
    np.testing.assert_array_equal(s.target_velocity, expected_v)
    np.testing.assert_array_equal(s.command_saturated, sim.last_command_saturated)
    np.testing.assert_allclose(s.true_position, MID + expected_v * 0.05, atol=1e-12)
    assert sim.command(np.zeros(N_JOINTS))
    assert not np.any(sim.state().command_saturated)


# ---------------------------------------------------------------------------------- watchdog
def test_watchdog_ideal_servo_stops_exactly_at_the_timeout():
    sim = make(tau=0.0, timeout=0.1)
    s = sim.state()
    assert s.watchdog_tripped and s.command_age == math.inf  # no command yet
    assert sim.command(V_PATTERN)
    s = sim.state()
    assert not s.watchdog_tripped and s.command_age == 0.0
    s = sim.advance(0.25)  # one call spanning the expiry at 0.1 s
    np.testing.assert_allclose(s.true_position, MID + V_PATTERN * 0.1, atol=1e-12)
    np.testing.assert_array_equal(s.true_velocity, np.zeros(N_JOINTS))
    np.testing.assert_array_equal(s.target_velocity, np.zeros(N_JOINTS))
    assert s.watchdog_tripped
    assert s.command_age == pytest.approx(0.25)
    assert sim.command(V_PATTERN)  # a new command clears it
    s = sim.advance(0.01)
    assert not s.watchdog_tripped
    np.testing.assert_array_equal(s.true_velocity, V_PATTERN)


def test_watchdog_first_order_velocity_decays_to_zero():
    tau = 0.02
    sim = make(tau=tau, timeout=0.1)
    assert sim.command(V_PATTERN)
    s = sim.advance(0.1)
    assert not s.watchdog_tripped  # age == timeout is still in force
    v_trip = s.true_velocity.copy()
    for k in range(1, 21):
        s = sim.advance(0.01)
        assert s.watchdog_tripped
        np.testing.assert_allclose(
            s.true_velocity, v_trip * math.exp(-0.01 * k / tau), rtol=0, atol=1e-9
        )
    assert np.max(np.abs(s.true_velocity)) < 1e-4


def test_watchdog_expiry_is_rate_independent_and_not_extended_by_future_stamps():
    sim = make(tau=0.0, timeout=0.1)
    sim.advance(0.5)
    assert sim.command(V_PATTERN, time=1e9)  # a future stamp counts as "now"
    s = sim.advance(1.0)
    np.testing.assert_allclose(s.true_position, MID + V_PATTERN * 0.1, atol=1e-12)
    assert s.watchdog_tripped


def test_command_stamps_out_of_order_and_stale_are_rejected():
    sim = make(tau=0.0, timeout=0.1)
    sim.advance(1.0)
    assert sim.command(V_PATTERN, time=0.95)
    assert sim.state().command_age == pytest.approx(0.05)
    assert not sim.command(-V_PATTERN, time=0.94)  # older than the accepted one
    assert "out-of-order" in sim.last_rejection
    assert not sim.command(-V_PATTERN, time=0.5)
    s = sim.advance(0.01)
    np.testing.assert_array_equal(s.true_velocity, V_PATTERN)  # previous one still in force
    sim.advance(1.0)
    assert not sim.command(V_PATTERN, time=1.5)  # older than command_timeout on arrival
    assert "stale" in sim.last_rejection
    for bad_time in (math.nan, math.inf, "now", [1.0], True):
        assert not sim.command(V_PATTERN, time=bad_time)


# ------------------------------------------------------------------------------ bad commands
class _Explodes:
    def __array__(self, *args, **kwargs):
        raise RuntimeError("boom")

    def __len__(self):
        raise RuntimeError("boom")


BAD_COMMANDS = [
    None,
    "fast",
    "01234567",
    b"01234567",
    [1.0] * 7,
    [1.0] * 9,
    [],
    0.5,
    np.float64(0.5),
    np.zeros((8, 1)),
    np.zeros((1, 8)),
    np.zeros((2, 8)),
    [0.1] * 7 + [math.nan],
    [0.1] * 7 + [math.inf],
    [-math.inf] + [0.1] * 7,
    np.full(8, math.nan),
    [0.1] * 7 + [None],
    [0.1] * 7 + ["0.1"],
    [[0.1]] * 8,
    [0.1, [0.1, 0.2]] + [0.1] * 6,  # ragged
    np.full(8, 0.1 + 0.1j),
    np.ones(8, dtype=bool),
    {"a": 1},
    {i: 0.1 for i in range(8)},
    [10**400] * 8,  # Python ints beyond float range
    _Explodes(),
    np.array([0.1] * 8, dtype=object),
]


@pytest.mark.parametrize("bad", BAD_COMMANDS, ids=range(len(BAD_COMMANDS)))
@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_bad_commands_are_rejected_and_keep_the_previous_command(bad, tau):
    sim = make(tau=tau, timeout=1.0)
    assert sim.command(V_PATTERN)
    sim.advance(0.05)
    before = sim.state()
    assert sim.command(bad) is False
    assert sim.rejected_commands == 1 and sim.accepted_commands == 1
    assert isinstance(sim.last_rejection, str)
    s = sim.state()
    np.testing.assert_array_equal(s.true_position, before.true_position)
    np.testing.assert_array_equal(s.target_velocity, V_PATTERN)
    s = sim.advance(0.05)
    assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.velocity))
    ref = make(tau=tau, timeout=1.0)
    ref.command(V_PATTERN)
    ref.advance(0.05)
    r = ref.advance(0.05)
    np.testing.assert_allclose(s.true_position, r.true_position, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.true_velocity, r.true_velocity, rtol=0, atol=1e-15)


def test_accepted_command_types():
    sim = make()
    assert sim.command([1, 0, 0, 0, 0, 0, 0, -1])  # ints
    assert sim.command(np.zeros(8, dtype=np.float32))
    assert sim.command(tuple(V_PATTERN))
    arr = V_PATTERN.copy()
    assert sim.command(arr)
    arr[:] = 5.0  # the simulator keeps its own copy
    np.testing.assert_array_equal(sim.state().target_velocity, V_PATTERN)


@pytest.mark.parametrize(
    "bad",
    [
        -0.01,
        -1e-300,
        math.nan,
        math.inf,
        -math.inf,
        "0.01",
        None,
        True,
        [0.01],
        np.array([0.01]),
        1e7,
    ],
)
def test_bad_durations_raise_and_change_nothing(bad):
    sim = make(tau=0.02)
    sim.command(V_PATTERN)
    sim.advance(0.02)
    before = sim.state()
    with pytest.raises(ValueError):
        sim.advance(bad)
    after = sim.state()
    assert after.time == before.time
    np.testing.assert_array_equal(after.true_position, before.true_position)
    np.testing.assert_array_equal(after.position, before.position)


def test_zero_duration_returns_current_state():
    sim = make(tau=0.02, noise_std=0.01, seed=3)
    sim.command(V_PATTERN)
    a = sim.advance(0.02)
    b = sim.advance(0)
    assert b.time == a.time
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.true_velocity, b.true_velocity)


def test_returned_arrays_are_copies():
    sim = make(tau=0.0)
    sim.command(V_PATTERN)
    s = sim.advance(0.01)
    keep = s.true_position.copy()
    for arr in (s.position, s.velocity, s.true_position, s.true_velocity, s.target_velocity):
        arr[:] = np.nan
    s.at_hard_stop[:] = True
    t = sim.state()
    np.testing.assert_array_equal(t.true_position, keep)
    assert np.all(np.isfinite(t.velocity)) and not np.any(t.at_hard_stop)


# ------------------------------------------------------------------- configuration, set-up
@pytest.mark.parametrize(
    "kwargs",
    [
        {"rate_hz": 0.0},
        {"rate_hz": -1.0},
        {"rate_hz": math.nan},
        {"rate_hz": math.inf},
        {"rate_hz": 1e7},
        {"rate_hz": "1000"},
        {"rate_hz": True},
        {"time_constant": -0.01},
        {"time_constant": math.nan},
        {"time_constant": math.inf},
        {"noise_std": -1e-3},
        {"noise_std": math.nan},
        {"velocity_noise_std": -1.0},
        {"velocity_noise_std": math.inf},
        {"seed": -1},
        {"seed": 1.5},
        {"seed": "1"},
        {"seed": True},
        {"command_timeout": 0.0},
        {"command_timeout": -0.1},
        {"command_timeout": math.inf},
        {"command_timeout": math.nan},
        {"max_acceleration": 0.0},
        {"max_acceleration": -1.0},
        {"max_acceleration": math.inf},
        {"max_acceleration": [1.0] * 7},
        {"max_acceleration": [1.0] * 7 + [math.nan]},
        {"max_acceleration": "fast"},
        {"max_acceleration": object()},
    ],
)
def test_config_validation(kwargs):
    with pytest.raises(ValueError):
        ServoConfig(**kwargs)


def test_config_normalisation_and_defaults():
    c = ServoConfig()
    assert (c.rate_hz, c.time_constant, c.noise_std, c.velocity_noise_std) == (1000.0, 0, 0, 0)
    assert c.seed is None and c.command_timeout == 0.1 and c.max_acceleration is None
    assert c.substep == pytest.approx(1e-3)
    c = ServoConfig(rate_hz=500, seed=np.int64(4), max_acceleration=np.full(8, 2.0))
    assert isinstance(c.rate_hz, float) and c.seed == 4 and type(c.seed) is int
    assert c.max_acceleration == (2.0,) * 8
    assert hash(c) == hash(ServoConfig(rate_hz=500, seed=4, max_acceleration=[2.0] * 8))
    with pytest.raises(AttributeError):
        c.rate_hz = 1.0  # frozen


@pytest.mark.parametrize(
    "q0",
    [
        HI + 1e-6,
        LO - 0.1,
        np.where(np.arange(8) == 4, -0.01, MID),  # elbow hyper-extended
        np.full(8, math.nan),
        MID[:7],
        np.zeros((8, 1)),
        "home",
        [0.0] * 7 + [None],
    ],
    ids=range(8),
)
def test_initial_position_outside_or_invalid_is_refused(q0):
    with pytest.raises(ValueError):
        ServoSimulator(LIM, ServoConfig(), q0)
    sim = make()
    with pytest.raises(ValueError):
        sim.reset(q0)


def test_initial_position_rounding_is_clipped_onto_the_stop():
    q0 = HI + 0.5 * POSITION_TOLERANCE
    sim = ServoSimulator(LIM, ServoConfig(), q0)
    s = sim.state()
    np.testing.assert_array_equal(s.true_position, HI)
    assert np.all(s.at_hard_stop)


def test_bad_limits_or_config_type():
    with pytest.raises(ValueError):
        ServoSimulator("limits")
    with pytest.raises(ValueError):
        ServoSimulator(LIM, {"rate_hz": 100.0})


def test_reset_restarts_like_a_fresh_simulator():
    cfg = ServoConfig(time_constant=0.02, noise_std=1e-3, velocity_noise_std=1e-2, seed=7)
    sim = ServoSimulator(LIM, cfg, MID)
    first = [sim.state().position]
    for _ in range(5):
        sim.command(V_PATTERN)
        first.append(sim.advance(0.01).position)
    s = sim.reset()
    assert s.time == 0.0 and s.watchdog_tripped and sim.accepted_commands == 0
    np.testing.assert_array_equal(s.true_position, MID)
    np.testing.assert_array_equal(s.true_velocity, np.zeros(8))
    again = [s.position]
    for _ in range(5):
        sim.command(V_PATTERN)
        again.append(sim.advance(0.01).position)
    np.testing.assert_array_equal(np.array(first), np.array(again))
    s = sim.reset(HI)
    np.testing.assert_array_equal(s.true_position, HI)


# ---------------------------------------------------------------------------------- noise
def test_noise_is_seeded_and_reproducible():
    def trace(seed):
        cfg = ServoConfig(time_constant=0.01, noise_std=1e-3, velocity_noise_std=1e-2, seed=seed)
        sim = ServoSimulator(LIM, cfg, MID)
        out = []
        for _ in range(20):
            sim.command(V_PATTERN)
            s = sim.advance(0.01)
            out.append(np.concatenate([s.position, s.velocity]))
        return np.array(out)

    np.testing.assert_array_equal(trace(11), trace(11))
    assert not np.array_equal(trace(11), trace(12))


def test_noise_statistics_and_noise_free_truth():
    std, vstd = 2e-3, 5e-2
    noisy = make(tau=0.01, noise_std=std, velocity_noise_std=vstd, seed=5)
    clean = make(tau=0.01)
    pos_err, vel_err = [], []
    for k in range(2500):
        v = V_PATTERN * (1 if (k // 100) % 2 == 0 else -1)
        noisy.command(v)
        clean.command(v)
        a, b = noisy.advance(0.004), clean.advance(0.004)
        np.testing.assert_array_equal(a.true_position, b.true_position)  # truth noise-free
        np.testing.assert_array_equal(a.true_velocity, b.true_velocity)
        np.testing.assert_array_equal(b.position, b.true_position)  # no noise configured
        pos_err.append(a.position - a.true_position)
        vel_err.append(a.velocity - a.true_velocity)
        if k == 0:
            np.testing.assert_array_equal(noisy.state().position, a.position)  # repeatable
    pos_err, vel_err = np.array(pos_err), np.array(vel_err)  # 20,000 samples each
    assert np.std(pos_err) == pytest.approx(std, rel=0.03)
    assert np.std(vel_err) == pytest.approx(vstd, rel=0.03)
    assert abs(np.mean(pos_err)) < 4 * std / math.sqrt(pos_err.size)
    assert abs(np.mean(vel_err)) < 4 * vstd / math.sqrt(vel_err.size)
    for j in range(N_JOINTS):  # per joint as well
        assert np.std(pos_err[:, j]) == pytest.approx(std, rel=0.1)


# ----------------------------------------------------- reference substep loop and fuzzing
class ReferenceServo:
    """The plain substep loop of the model (no closed-form jumps): the specification."""

    def __init__(self, cfg: ServoConfig, q0):
        self.cfg = cfg
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros(N_JOINTS)
        self.u = np.zeros(N_JOINTS)
        self.t = 0.0
        self.t_cmd = -math.inf
        acc = cfg.max_acceleration
        self.acc = None if acc is None else np.broadcast_to(np.asarray(acc, float), (8,)).copy()

    def command(self, v):
        self.u = np.clip(np.asarray(v, dtype=float), -VMAX, VMAX)
        self.t_cmd = self.t

    def _segment(self, d, u):
        h = 1.0 / self.cfg.rate_hz
        n = int(_n_substeps(d / h))
        for i in range(n):
            step = h if i < n - 1 else d - (n - 1) * h
            v, dq = _track(self.v, u, step, self.cfg.time_constant, self.acc)
            self.q, self.v = _hard_stops(self.q + dq, v, LO, HI)
            self.v = np.clip(self.v, -VMAX, VMAX)

    def advance(self, d):
        if d == 0:
            return
        active = self.t_cmd + self.cfg.command_timeout - self.t
        if active >= d:
            self._segment(d, self.u)
        elif active > 0:
            self._segment(active, self.u)
            self._segment(d - active, np.zeros(8))
        else:
            self._segment(d, np.zeros(8))
        self.t += d


configs = st.builds(
    ServoConfig,
    rate_hz=st.sampled_from([60.0, 250.0, 1000.0, 2000.0]),
    time_constant=st.sampled_from([0.0, 0.002, 0.03, 0.2]),
    command_timeout=st.sampled_from([0.015, 0.1, 1.0]),
    max_acceleration=st.sampled_from([None, 0.5, 5.0, 80.0]),
    noise_std=st.sampled_from([0.0, 1e-3]),
    velocity_noise_std=st.sampled_from([0.0, 1e-2]),
    seed=st.one_of(st.none(), st.integers(0, 2**32)),
)
fractions = st.one_of(st.sampled_from([0.0, 1e-9, 1e-4, 0.5, 1 - 1e-4, 1.0]), st.floats(0, 1))
start_positions = st.lists(fractions, min_size=8, max_size=8).map(
    lambda f: LO + np.array(f) * (HI - LO)
)
good_velocities = st.lists(
    st.one_of(st.floats(-3, 3), st.sampled_from([0.0, 1.0, -1.0, 1e300])),
    min_size=8,
    max_size=8,
)
any_float = st.floats(allow_nan=True, allow_infinity=True)
garbage = st.one_of(
    st.none(),
    st.text(max_size=8),
    any_float,
    st.lists(any_float, max_size=10),
    st.lists(
        st.one_of(st.none(), st.text(max_size=2), any_float, st.integers()), min_size=8, max_size=8
    ),
    st.lists(st.floats(-1, 1), min_size=8, max_size=8).map(lambda x: np.array(x)[:, None]),
)
durations = st.one_of(st.floats(0.0, 0.3), st.sampled_from([0.0, 0.01, 0.001, 1e-9, 1.5]))
bad_durations = st.sampled_from([-0.01, math.nan, math.inf, None, "x"])
operations = st.lists(
    st.one_of(
        st.tuples(st.just("cmd"), good_velocities),
        st.tuples(st.just("cmd"), garbage),
        st.tuples(st.just("adv"), durations),
        st.tuples(st.just("bad"), bad_durations),
    ),
    max_size=25,
)


def check_invariants(s: JointState, cfg: ServoConfig) -> None:
    for arr in (s.position, s.velocity, s.true_position, s.true_velocity, s.target_velocity):
        assert arr.shape == (N_JOINTS,) and np.all(np.isfinite(arr))
    assert np.all(s.true_position >= LO) and np.all(s.true_position <= HI)
    assert np.all(np.abs(s.true_velocity) <= VMAX)
    assert np.all(np.abs(s.target_velocity) <= VMAX)
    assert not np.any((s.true_position <= LO) & (s.true_velocity < 0))  # never into a stop
    assert not np.any((s.true_position >= HI) & (s.true_velocity > 0))
    np.testing.assert_array_equal(s.at_hard_stop, (s.true_position <= LO) | (s.true_position >= HI))
    if cfg.noise_std == 0.0:
        np.testing.assert_array_equal(s.position, s.true_position)
    if s.watchdog_tripped:
        assert not np.any(s.target_velocity)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=configs, q0=start_positions, ops=operations)
def test_fuzz_never_unsafe_and_matches_the_reference_substep_loop(cfg, q0, ops):
    sim = ServoSimulator(LIM, cfg, q0)
    ref = ReferenceServo(cfg, sim.state().true_position)
    check_invariants(sim.state(), cfg)
    last_time = 0.0
    for kind, arg in ops:
        if kind == "cmd":
            if sim.command(arg):
                ref.command(arg)
        elif kind == "adv":
            sim.advance(arg)
            ref.advance(arg)
        else:
            with pytest.raises(ValueError):
                sim.advance(arg)
        s = sim.state()
        check_invariants(s, cfg)
        assert s.time >= last_time
        last_time = s.time
        np.testing.assert_allclose(s.true_position, ref.q, rtol=0, atol=1e-9)
        # Where rounding decides whether a joint ends exactly on a stop, the velocity may be
        # zeroed in one and not the other; elsewhere the velocities agree.
        near = np.minimum(ref.q - LO, HI - ref.q) < 1e-9
        np.testing.assert_allclose(
            np.where(near, 0.0, s.true_velocity), np.where(near, 0.0, ref.v), rtol=0, atol=1e-9
        )


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(
    cfg=configs,
    q0=start_positions,
    v=st.lists(st.floats(-1, 1), min_size=8, max_size=8),
    d=st.floats(0.0, 3.0),
)
def test_fuzz_single_long_advance_matches_reference(cfg, q0, v, d):
    cfg = ServoConfig(
        rate_hz=cfg.rate_hz,
        time_constant=cfg.time_constant,
        max_acceleration=cfg.max_acceleration,
        command_timeout=10.0,
    )
    sim = ServoSimulator(LIM, cfg, q0)
    ref = ReferenceServo(cfg, sim.state().true_position)
    sim.command(v)
    ref.command(v)
    s = sim.advance(d)
    ref.advance(d)
    check_invariants(s, cfg)
    np.testing.assert_allclose(s.true_position, ref.q, rtol=0, atol=1e-9)


def _approach_then_reverse(cfg, gap, w_in, t_in, w_out, t_out, upper):
    """Drive every joint towards a stop from ``gap`` rad away for ``t_in`` s, then command it
    away: a slow servo can overshoot into the stop within one advance and come back."""
    sign = 1.0 if upper else -1.0
    gap = np.minimum(gap, HI - LO)  # the scapula's range is only 1.05 rad
    q0 = (HI - gap) if upper else (LO + gap)
    sim = ServoSimulator(LIM, cfg, q0)
    ref = ReferenceServo(cfg, sim.state().true_position)
    for v, t in ((sign * w_in, t_in), (-sign * w_out, t_out)):
        v = np.full(N_JOINTS, v)
        assert sim.command(v)
        ref.command(v)
        s = sim.advance(t)
        ref.advance(t)
        check_invariants(s, cfg)
        np.testing.assert_allclose(s.true_position, ref.q, rtol=0, atol=1e-9)
        near = np.minimum(ref.q - LO, HI - ref.q) < 1e-9
        np.testing.assert_allclose(
            np.where(near, 0.0, s.true_velocity), np.where(near, 0.0, ref.v), rtol=0, atol=1e-9
        )
    return s


@pytest.mark.parametrize("upper", [False, True])
def test_overshoot_into_a_stop_within_one_advance_is_caught(upper):
    # tau = 0.2 s: approach the lower stop until 0.049 rad away at -0.997 rad/s, then command
    # +1 rad/s for 0.3 s. Without the stop the joint would dip 0.061 rad and end 0.039 rad
    # above the stop; the real joint hits the stop at ~0.1 s, loses its negative velocity
    # there and restarts from rest, ending ~0.09 rad above the stop.
    cfg = ServoConfig(time_constant=0.2, command_timeout=10.0)
    s = _approach_then_reverse(cfg, 1.0, 1.0, 1.15, 1.0, 0.3, upper=upper)
    tau, v_in = 0.2, -(1.0 - math.exp(-1.15 / 0.2))
    gap_in = 1.0 - (1.15 - tau * (1.0 - math.exp(-1.15 / tau)))
    free = gap_in + 0.3 - (1.0 - v_in) * tau * (1.0 - math.exp(-0.3 / tau))
    assert free > 0.03  # the contact-free closed form ends above the stop ...
    off_stop = (HI - s.true_position) if upper else (s.true_position - LO)
    assert np.all(off_stop > free + 0.04)  # ... but the stop changed the motion


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(
    cfg=configs,
    gap=st.one_of(st.just(0.0), st.floats(0.0, 1.2)),
    w_in=st.floats(0.0, 1.5),
    t_in=st.floats(0.0, 1.5),
    w_out=st.floats(0.0, 1.5),
    t_out=st.floats(0.0, 1.0),
    upper=st.booleans(),
)
def test_fuzz_approach_and_reverse_near_stops_matches_reference(
    cfg, gap, w_in, t_in, w_out, t_out, upper
):
    cfg = ServoConfig(
        rate_hz=cfg.rate_hz,
        time_constant=cfg.time_constant,
        max_acceleration=cfg.max_acceleration,
        command_timeout=10.0,
    )
    _approach_then_reverse(cfg, gap, w_in, t_in, w_out, t_out, upper)


# ------------------------------------------------------------------------------ packaging
def test_library_does_not_import_rclpy():
    code = "import sys, mgaxos_servo_sim; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd="/")
