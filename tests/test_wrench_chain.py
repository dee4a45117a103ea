"""The wearer's wrench chain and its safety decisions, without ROS (wrench_chain*.py,
wrench_safety.py).

Every stage is checked against an independent computation: the cuff weight against a reading
built with numpy's cross product at poses of the kinematic model, the filter against the
continuous step response 1 - exp(-t / tau) and its -3 dB point, the deadband and saturation
against the magnitudes they must give; the chain against its stages composed by hand, and its
compiled kernel against the stages' numpy code (where numba is installed).
"""

from __future__ import annotations

import math
import re
import timeit
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import paper_model, random_configurations

from mgaxos_kinematics import _compiled
from mgaxos_kinematics.dh import READY_POSE, SENSOR_LINKS, SENSOR_NAMES
from mgaxos_kinematics.node_params import ParameterError
from mgaxos_kinematics.sensors import WrenchError, sensor_kinematics
from mgaxos_kinematics.wrench_chain import (
    GRAVITY,
    ChainConfig,
    CuffMass,
    Deadband,
    DeadbandConfig,
    GravityCompensation,
    GravityConfig,
    LowPass,
    LowPassConfig,
    Saturation,
    SaturationConfig,
    Tare,
    TareConfig,
    WrenchChain,
    WrenchConfigError,
)
from mgaxos_kinematics.wrench_chain_params import build_wrench_settings, wrench_param_specs
from mgaxos_kinematics.wrench_safety import (
    DEFAULT_STOP_FORCE,
    DEFAULT_STOP_TORQUE,
    MessageLimits,
    ProtectiveStop,
    ProtectiveStopConfig,
    SafetyConfig,
    WrenchFreshness,
    WrenchInputs,
    WrenchRejected,
    read_wrench_message,
)

needs_numba = pytest.mark.skipif(not _compiled.AVAILABLE, reason="numba not installed")
PATHS = [pytest.param(False, id="numpy"),
         pytest.param(True, id="compiled", marks=needs_numba)]

CUFFS = GravityConfig({
    "upper_arm": CuffMass(0.45, (0.01, 0.04, -0.02)),
    "forearm": CuffMass(0.30, (-0.03, 0.02, 0.05)),
    "handle": CuffMass(0.20, (0.06, -0.01, 0.0)),
})
#: Torques a tenth of the forces, as on a cuff (lever arms of about 0.1 m).
TORQUE_SCALE = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
#: No filter, no deadband: the chain's output is the compensated wrench.
PLAIN = dict(lowpass=LowPassConfig(cutoff_hz=0.0), deadband=DeadbandConfig(0.0, 0.0))


@pytest.fixture(scope="module")
def poses():
    """Sensor rotations (n, 3, 3, 3) at random configurations of the paper's model."""
    model = paper_model()
    qs = random_configurations(model, np.random.default_rng(7), 25)
    return np.array([sensor_kinematics(model, q=q).rotations for q in qs])


def reading_of(cuffs: GravityConfig, rotations, external=None, bias=None) -> np.ndarray:
    """What the sensors read: bias + the wearer's wrench + each cuff's weight, built from the
    physics (numpy's cross product), not from the code under test."""
    w = np.zeros((3, 6))
    for s, name in enumerate(SENSOR_NAMES):
        cuff = cuffs.cuffs[name]
        f = rotations[s].T @ (cuff.mass * np.array([0.0, 0.0, -GRAVITY]))
        w[s, :3], w[s, 3:] = f, np.cross(cuff.com, f)
    if external is not None:
        w += external
    if bias is not None:
        w += bias
    return w


def run_tare(chain: WrenchChain, sample_of, rotations, speed=0.0):
    """Start a tare and feed it until it ends; its result."""
    chain.start_tare()
    for k in range(chain.config.tare.samples + 1):
        chain.process(sample_of(k), rotations, 0.001, arm_speed=speed)
        result = chain.take_tare_result()
        if result is not None:
            return result
    raise AssertionError("the tare never ended")


# ============================================================================ 1. tare
@pytest.mark.parametrize("compiled", PATHS)
def test_tare_averages_the_samples_and_removes_the_bias_afterwards(compiled, rng):
    chain = WrenchChain(ChainConfig(tare=TareConfig(samples=50), **PLAIN), compiled=compiled)
    R = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    bias = rng.normal(0.0, 5.0, (3, 6)) * TORQUE_SCALE
    noise = rng.normal(0.0, 0.2, (50, 3, 6)) * TORQUE_SCALE
    result = run_tare(chain, lambda k: bias + noise[k], R)
    assert result.ok and result.samples == 50, result.reason
    np.testing.assert_allclose(chain.tare.bias, (bias + noise).mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(result.bias, chain.tare.bias)
    assert result.spread.shape == (3, 2) and (result.spread > 0).all()
    push = rng.normal(0.0, 20.0, (3, 6)) * TORQUE_SCALE
    out = chain.process(bias + push, R, 0.001)
    np.testing.assert_allclose(out, push - (noise.mean(axis=0)), atol=1e-9)
    assert chain.take_tare_result() is None  # told once


def _tared_chain(rng, **tare):
    """A chain with a good first tare at the identity pose (bias ~ N(0, 5))."""
    chain = WrenchChain(ChainConfig(tare=TareConfig(samples=40, **tare), **PLAIN))
    R = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    bias = rng.normal(0.0, 5.0, (3, 6)) * TORQUE_SCALE
    assert run_tare(chain, lambda k: bias, R).ok
    return chain, R, chain.tare.bias.copy()


@pytest.mark.parametrize("speed", [0.05, np.array([0.0, 0.0, 0.0, -0.03, 0, 0, 0, 0]),
                                   math.nan, None])
def test_tare_refuses_while_the_arm_moves_and_keeps_the_previous_bias(speed, rng):
    chain, R, previous = _tared_chain(rng)
    chain.start_tare()
    for _ in range(10):  # at rest at first
        chain.process(previous + 30.0, R, 0.001, arm_speed=0.001)
    assert chain.taring and chain.take_tare_result() is None
    chain.process(previous + 30.0, R, 0.001, arm_speed=speed)
    result = chain.take_tare_result()
    assert not result.ok and not chain.taring
    assert ("moved" in result.reason and "tare.max_joint_speed" in result.reason) or \
        (speed is None and "no joint speed" in result.reason), result.reason
    assert "previous bias is kept" in result.reason
    np.testing.assert_array_equal(chain.tare.bias, previous)
    np.testing.assert_array_equal(result.bias, previous)


def test_tare_refuses_a_push_during_it_and_a_steady_push(rng):
    chain, R, previous = _tared_chain(rng)
    push = np.zeros((3, 6))
    push[1, 2] = 8.0  # forearm fz, 8 N for 5 of the 40 samples: the wearer pushes

    result = run_tare(chain, lambda k: previous + (push if 10 <= k < 15 else 0.0), R)
    assert not result.ok and "forearm force varied by" in result.reason, result.reason
    assert "tare.max_spread_force" in result.reason
    np.testing.assert_array_equal(chain.tare.bias, previous)
    twist = np.zeros((3, 6))
    twist[2, 3] = 1.0  # handle mx
    result = run_tare(chain, lambda k: previous + (twist if k == 20 else 0.0), R)
    assert not result.ok and "handle torque varied" in result.reason, result.reason

    steady = np.zeros((3, 6))
    steady[0, 0] = 80.0  # a steady 80 N push on the upper arm: no spread, but no offset either
    result = run_tare(chain, lambda k: steady, R)
    assert not result.ok and "upper_arm force bias 80 N exceeds tare.max_bias_force" in \
        result.reason, result.reason
    np.testing.assert_array_equal(chain.tare.bias, previous)
    # and a good tare afterwards still works
    assert run_tare(chain, lambda k: steady * 0.1, R).ok
    np.testing.assert_allclose(chain.tare.bias, steady * 0.1)


def test_tare_stage_alone():
    tare = Tare(TareConfig(samples=3))
    with pytest.raises(RuntimeError, match="start"):
        tare.add(np.zeros((3, 6)), 0.0)
    tare.start()
    bad = np.zeros((3, 6))
    bad[2, 4] = math.inf
    result = tare.add(bad, 0.0)
    assert not result.ok and "handle.my is not finite" in result.reason
    tare.start()
    assert tare.add(np.ones((3, 6)), 0.0) is None and tare.count == 1
    assert tare.cancel("cancelled by a test").reason.startswith("cancelled by a test")
    assert not tare.collecting and tare.cancel("again") is None
    with pytest.raises(WrenchError):
        tare.set_bias(np.zeros((3, 5)))
    w = np.full((3, 6), 2.0)
    tare.set_bias(np.ones((3, 6)))
    np.testing.assert_array_equal(tare.apply(w), np.ones((3, 6)))


# ============================================================================ 2. gravity
@pytest.mark.parametrize("compiled", PATHS)
def test_gravity_compensation_zeroes_pure_gravity_at_random_poses(compiled, poses, rng):
    chain = WrenchChain(ChainConfig(gravity=CUFFS, **PLAIN), compiled=compiled)
    for R in poses:
        raw = reading_of(CUFFS, R)
        assert np.abs(raw).max() > 0.5  # the weights are there to remove
        out = chain.process(raw, R, 0.001)
        np.testing.assert_allclose(chain.compensated, 0.0, atol=1e-12)
        np.testing.assert_allclose(out, 0.0, atol=1e-12)
        ext = rng.normal(0.0, 20.0, (3, 6)) * TORQUE_SCALE
        out = chain.process(reading_of(CUFFS, R, ext), R, 0.001)
        np.testing.assert_allclose(out, ext, atol=1e-12)


def test_the_cuff_weight_has_the_sign_of_a_mass_hanging_on_the_sensor():
    """Sensor axes = base axes: a 1 kg cuff reads fz = -9.81 N (pulled down), and with its
    centre 0.1 m along x the torque about y is +0.981 N m (r x F = x x -z = +y)."""
    g = GravityCompensation(GravityConfig({"forearm": CuffMass(1.0, (0.1, 0.0, 0.0))}))
    w = g.weight(np.broadcast_to(np.eye(3), (3, 3, 3)).copy())
    np.testing.assert_allclose(w[1], [0, 0, -GRAVITY, 0, 0.1 * GRAVITY, 0], atol=1e-15)
    np.testing.assert_array_equal(w[[0, 2]], 0.0)


@pytest.mark.parametrize("compiled", PATHS)
def test_tare_at_one_pose_and_gravity_at_another(compiled, poses, rng):
    """The tare sees the weight at its pose; the bias must be the offset alone, so that the
    wearer's wrench comes out right at every other pose."""
    chain = WrenchChain(ChainConfig(gravity=CUFFS, tare=TareConfig(samples=20), **PLAIN),
                        compiled=compiled)
    bias = rng.normal(0.0, 4.0, (3, 6)) * TORQUE_SCALE
    A = poses[0]
    assert run_tare(chain, lambda k: reading_of(CUFFS, A, bias=bias), A).ok
    np.testing.assert_allclose(chain.tare.bias, bias, atol=1e-12)
    for B in poses[1:6]:
        ext = rng.normal(0.0, 20.0, (3, 6)) * TORQUE_SCALE
        out = chain.process(reading_of(CUFFS, B, ext, bias), B, 0.001)
        np.testing.assert_allclose(out, ext, atol=1e-11)


def test_cuff_masses_set_after_the_tare_re_express_the_bias(poses, rng):
    """Tared without masses (the bias then holds the weight at the tare pose), the masses set
    afterwards: the bias becomes the offset alone, without a new tare."""
    chain = WrenchChain(ChainConfig(tare=TareConfig(samples=10), **PLAIN))
    bias = rng.normal(0.0, 4.0, (3, 6)) * TORQUE_SCALE
    A = poses[3]
    assert run_tare(chain, lambda k: reading_of(CUFFS, A, bias=bias), A).ok
    B = poses[4]
    ext = rng.normal(0.0, 20.0, (3, 6)) * TORQUE_SCALE
    wrong = chain.process(reading_of(CUFFS, B, ext, bias), B, 0.001).copy()
    assert np.abs(wrong - ext).max() > 0.5  # the weight moved with the pose
    chain.reconfigure(ChainConfig(gravity=CUFFS, tare=TareConfig(samples=10), **PLAIN))
    np.testing.assert_allclose(chain.tare.bias, bias, atol=1e-12)
    out = chain.process(reading_of(CUFFS, B, ext, bias), B, 0.001)
    np.testing.assert_allclose(out, ext, atol=1e-11)
    # a bias set directly is taken as it is
    chain.set_bias(bias)
    chain.reconfigure(ChainConfig(tare=TareConfig(samples=10), **PLAIN))
    np.testing.assert_array_equal(chain.tare.bias, bias)


# ============================================================================ 3. low-pass
def test_low_pass_step_response_at_tau_with_fixed_and_variable_intervals(rng):
    fc = 5.0
    tau = 1.0 / (2.0 * math.pi * fc)
    for dts in (np.full(32, tau / 32), rng.uniform(0.1, 1.0, 40)):
        dts = dts * tau / dts.sum()  # they add up to tau
        lp = LowPass(LowPassConfig(cutoff_hz=fc, sample_period=0.001))
        lp.apply(np.zeros((3, 6)), 0.001)  # starts the state at 0
        t = 0.0
        for dt in dts:
            y = lp.apply(np.ones((3, 6)), float(dt)).copy()
            t += dt
            np.testing.assert_allclose(y, -math.expm1(-t / tau), rtol=1e-12)
        np.testing.assert_allclose(y, 1.0 - math.exp(-1.0), rtol=1e-12)


def test_low_pass_is_minus_3_db_at_its_cutoff():
    fc, T = 20.0, 0.001
    lp = LowPass(LowPassConfig(cutoff_hz=fc, sample_period=T))
    t = np.arange(0.0, 1.0, T)
    out = np.empty_like(t)
    lp.apply(np.zeros((3, 6)), T)
    for k, tk in enumerate(t):
        out[k] = lp.apply(np.full((3, 6), math.sin(2 * math.pi * fc * tk)), T)[1, 2]
    gain = np.abs(out[t > 0.5]).max()  # after the transient (tau = 8 ms)
    assert abs(gain - 1.0 / math.sqrt(2.0)) < 0.01, gain
    slow = LowPass(LowPassConfig(cutoff_hz=fc, sample_period=T))
    slow.apply(np.zeros((3, 6)), T)
    low = max(abs(slow.apply(np.full((3, 6), math.sin(2 * math.pi * 1.0 * tk)), T)[0, 0])
              for tk in t)
    assert low > 0.995  # 1 Hz (a voluntary push) passes


def test_low_pass_first_sample_zero_interval_and_cutoff_zero():
    lp = LowPass(LowPassConfig(cutoff_hz=10.0))
    x = np.full((3, 6), 7.0)
    np.testing.assert_array_equal(lp.apply(x.copy(), 0.001), x)  # starts at the first sample
    np.testing.assert_array_equal(lp.apply(np.zeros((3, 6)), 0.0), x)  # no time: no change
    for bad in (-0.001, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            lp.apply(np.zeros((3, 6)), bad)
    np.testing.assert_array_equal(lp.state, x)
    off = LowPass(LowPassConfig(cutoff_hz=0.0))
    off.apply(x.copy(), 0.001)
    np.testing.assert_array_equal(off.apply(np.ones((3, 6)), 0.001), 1.0)


# ============================================================================ 4-5. magnitudes
def _random_wrenches(rng, n, scale):
    return rng.normal(size=(n, 3, 6)) * rng.uniform(0.0, scale, (n, 3, 1))


def test_deadband_is_zero_below_and_shrinks_by_d_above(rng):
    d = Deadband(DeadbandConfig(force=2.0, torque=0.3))
    for w in _random_wrenches(rng, 300, 3.0):
        out = d.apply(w.copy())
        for s in range(3):
            for part, level in ((slice(0, 3), 2.0), (slice(3, 6), 0.3)):
                n = np.linalg.norm(w[s, part])
                m = np.linalg.norm(out[s, part])
                assert m == pytest.approx(max(n - level, 0.0), abs=1e-12)
                if m > 0:
                    np.testing.assert_allclose(out[s, part] / m, w[s, part] / n, atol=1e-12)


def test_deadband_is_continuous_at_its_edge():
    d = Deadband(DeadbandConfig(force=2.0, torque=0.3))
    u = np.array([0.6, 0.0, 0.8])
    for eps in (1e-3, 1e-6, 1e-9):
        for n, expected in ((2.0 - eps, 0.0), (2.0 + eps, eps)):
            w = np.zeros((3, 6))
            w[1, :3] = n * u
            assert np.linalg.norm(d.apply(w)[1, :3]) == pytest.approx(expected, abs=1e-12)
    assert not d.apply(np.zeros((3, 6))).any()  # no 0 / 0 at zero


def test_saturation_clips_the_magnitude_and_keeps_the_direction(rng):
    sat = Saturation(SaturationConfig(force=50.0, torque=4.0))
    for w in _random_wrenches(rng, 300, 60.0):
        out = sat.apply(w.copy())
        for s in range(3):
            for part, level in ((slice(0, 3), 50.0), (slice(3, 6), 4.0)):
                n = np.linalg.norm(w[s, part])
                if n <= level:
                    np.testing.assert_allclose(out[s, part], w[s, part], rtol=1e-15)
                else:
                    np.testing.assert_allclose(out[s, part], w[s, part] * level / n,
                                               rtol=1e-12)
    assert not sat.apply(np.zeros((3, 6))).any()


# ============================================================================ the chain
def _by_hand(config: ChainConfig, bias, readings, rotations, dts):
    """The stages composed one by one in the documented order."""
    lp, g = LowPass(config.lowpass), GravityCompensation(config.gravity)
    d, s = Deadband(config.deadband), Saturation(config.saturation)
    out = []
    for raw, R, dt in zip(readings, rotations, dts, strict=True):
        w = g.apply(raw - bias, R)
        out.append(s.apply(d.apply(lp.apply(w, dt))).copy())
    return np.array(out)


@pytest.mark.parametrize("compiled", PATHS)
def test_chain_is_tare_gravity_low_pass_deadband_saturation_in_that_order(compiled, poses, rng):
    cfg = ChainConfig(gravity=CUFFS, lowpass=LowPassConfig(cutoff_hz=15.0),
                      deadband=DeadbandConfig(3.0, 0.4), saturation=SaturationConfig(40.0, 3.0))
    bias = rng.normal(0.0, 3.0, (3, 6))
    n = len(poses)
    readings = np.array([reading_of(CUFFS, R, bias=bias) for R in poses]) \
        + _random_wrenches(rng, n, 40.0)
    dts = rng.uniform(0.0005, 0.003, n)
    chain = WrenchChain(cfg, compiled=compiled)
    chain.set_bias(bias)
    got = np.array([chain.process(w, R, dt).copy()
                    for w, R, dt in zip(readings, poses, dts, strict=True)])
    np.testing.assert_allclose(got, _by_hand(cfg, bias, readings, poses, dts), atol=1e-12)
    # the order matters for these inputs: saturation before the deadband, or the filter
    # after the deadband, would give other values
    assert np.abs(got).max() > 5.0
    sat_first = np.array([Deadband(cfg.deadband).apply(Saturation(cfg.saturation).apply(
        w.copy())) for w in got])
    assert np.abs(sat_first - got).max() > 0.1
    np.testing.assert_allclose(
        chain.magnitudes, np.linalg.norm(got[-1].reshape(3, 2, 3), axis=2), atol=1e-12)
    np.testing.assert_allclose(
        chain.compensated_magnitudes,
        np.linalg.norm(chain.compensated.reshape(3, 2, 3), axis=2), atol=1e-12)


@needs_numba
def test_the_compiled_step_is_the_numpy_stages(poses, rng):
    cfg = ChainConfig(gravity=CUFFS, lowpass=LowPassConfig(cutoff_hz=30.0),
                      deadband=DeadbandConfig(1.5, 0.2), saturation=SaturationConfig(60.0, 5.0))
    a, b = WrenchChain(cfg, compiled=True), WrenchChain(cfg, compiled=False)
    bias = rng.normal(0.0, 3.0, (3, 6))
    a.set_bias(bias)
    b.set_bias(bias)
    for k in range(400):
        R = poses[k % len(poses)]
        raw = reading_of(CUFFS, R, bias=bias) + rng.normal(size=(3, 6)) * rng.choice(
            [0.5, 2.0, 30.0, 100.0])
        if k % 50 == 7:
            raw[k % 3] = 0.0  # exact zeros: no 0 / 0
        dt = float(rng.choice([0.0, 0.001, 0.0013, 0.02]))
        np.testing.assert_allclose(a.process(raw, R, dt), b.process(raw, R, dt), atol=1e-12)
        for name in ("compensated", "compensated_magnitudes", "magnitudes"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12)
        np.testing.assert_allclose(a.lowpass.state, b.lowpass.state, atol=1e-12)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("compiled", PATHS)
def test_chain_refuses_non_finite_input_and_keeps_its_state(compiled, poses):
    chain = WrenchChain(ChainConfig(gravity=CUFFS), compiled=compiled)
    R = poses[0]
    chain.process(np.ones((3, 6)), R, 0.001)
    chain.process(2 * np.ones((3, 6)), R, 0.001)
    state = chain.lowpass.state.copy()
    bad = np.ones((3, 6))
    bad[1, 2] = math.nan
    with pytest.raises(WrenchError, match=r"forearm\.fz is not finite"):
        chain.process(bad, R, 0.001)
    bad_R = R.copy()
    bad_R[2, 2, 1] = math.inf
    with pytest.raises(WrenchError, match="handle sensor's rotation is not finite"):
        chain.process(np.ones((3, 6)), bad_R, 0.001)
    for dt in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            chain.process(np.ones((3, 6)), R, dt)
    with pytest.raises(WrenchError, match="expected"):
        chain.process(np.ones((3, 5)), R, 0.001)
    np.testing.assert_array_equal(chain.lowpass.state, state)


def test_reconfigure_is_whole_cancels_a_tare_and_keeps_the_filter(poses):
    chain = WrenchChain(ChainConfig(lowpass=LowPassConfig(cutoff_hz=5.0)))
    R = poses[0]
    chain.process(np.full((3, 6), 4.0), R, 0.001)
    chain.start_tare()
    chain.process(np.full((3, 6), 4.0), R, 0.001, arm_speed=0.0)
    before = chain.config
    with pytest.raises(WrenchConfigError, match="ChainConfig"):
        chain.reconfigure({"lowpass.cutoff_hz": 2.0})
    assert chain.config is before and chain.taring
    new = ChainConfig(lowpass=LowPassConfig(cutoff_hz=2.0))
    chain.reconfigure(new)
    assert chain.config is new and not chain.taring
    result = chain.take_tare_result()
    assert not result.ok and "reconfigured" in result.reason
    np.testing.assert_array_equal(chain.lowpass.state, 4.0)  # no jump from the filter
    chain.reset()  # the next reading starts the filter afresh
    chain.process(np.ones((3, 6)), R, 0.001)
    np.testing.assert_array_equal(chain.lowpass.state, 1.0)


@pytest.mark.parametrize("compiled", PATHS)
def test_warm_up_leaves_the_chain_as_it_was(compiled, poses):
    chain = WrenchChain(ChainConfig(gravity=CUFFS), compiled=compiled)
    chain.process(np.full((3, 6), 3.0), poses[0], 0.001)
    before = [a.copy() for a in (chain.lowpass.state, chain.output, chain.compensated,
                                 chain.magnitudes, chain.tare.bias)]
    assert chain.warm_up() >= 0.0
    after = (chain.lowpass.state, chain.output, chain.compensated, chain.magnitudes,
             chain.tare.bias)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


# ============================================================================ settings
@pytest.mark.parametrize(("make", "field"), [
    (lambda: GravityConfig({"forearm": CuffMass(-0.1)}), "gravity.forearm.mass"),
    (lambda: GravityConfig({"forearm": CuffMass("0.3")}), "gravity.forearm.mass"),
    (lambda: GravityConfig({"handle": CuffMass(0.2, (0.0, 0.1))}), "gravity.handle.com"),
    (lambda: GravityConfig({"handle": CuffMass(0.2, (0.0, 1.0, 0.0))}), "gravity.handle.com[1]"),
    (lambda: GravityConfig({"wrist": CuffMass(0.2)}), "gravity.wrist"),
    (lambda: LowPassConfig(cutoff_hz=600.0, sample_period=0.001), "lowpass.cutoff_hz"),
    (lambda: LowPassConfig(cutoff_hz=50.0, sample_period=0.01), "lowpass.cutoff_hz"),
    (lambda: LowPassConfig(cutoff_hz=-1.0), "lowpass.cutoff_hz"),
    (lambda: LowPassConfig(sample_period=0.0), "lowpass.sample_period"),
    (lambda: TareConfig(samples=0), "tare.samples"),
    (lambda: TareConfig(samples=True), "tare.samples"),
    (lambda: TareConfig(samples=2.5), "tare.samples"),
    (lambda: TareConfig(max_joint_speed=0.0), "tare.max_joint_speed"),
    (lambda: TareConfig(max_spread_force=math.nan), "tare.max_spread_force"),
    (lambda: DeadbandConfig(force=-1.0), "deadband.force"),
    (lambda: SaturationConfig(torque=0.0), "saturation.torque"),
    (lambda: SaturationConfig(force=600.0), "saturation.force"),
    (lambda: ChainConfig(deadband=DeadbandConfig(5.0), saturation=SaturationConfig(5.0)),
     "saturation.force"),
    (lambda: ChainConfig(tare={"samples": 10}), "tare"),
])
def test_settings_are_refused_naming_the_parameter(make, field):
    with pytest.raises(WrenchConfigError) as info:
        make()
    assert info.value.field == field and str(info.value).startswith(f"{field}: ")
    assert isinstance(info.value, ParameterError)  # what a node refuses a change with


def test_settings_defaults_are_valid_and_consistent():
    cfg = ChainConfig()
    assert cfg.saturation.force > cfg.deadband.force and cfg.lowpass.cutoff_hz == 20.0
    assert all(c.mass == 0.0 for c in cfg.gravity.cuffs.values())
    assert isinstance(TareConfig(samples=np.int64(5)).samples, int)


# ============================================================================ cost
def test_the_chain_costs_a_few_microseconds_per_period(capsys):
    """Figures for the report (printed), and a check that a steady period takes the compiled
    path where there is one (several times faster than the numpy stages)."""
    R = sensor_kinematics(paper_model(), q=READY_POSE).rotations
    raw = np.random.default_rng(1).normal(size=(3, 6)) * 10
    cost = {}
    for compiled in ([False, True] if _compiled.AVAILABLE else [False]):
        chain = WrenchChain(ChainConfig(gravity=CUFFS), compiled=compiled)
        chain.process(raw, R, 0.001)
        n = 2000 if compiled else 300
        cost[compiled] = min(timeit.repeat(lambda c=chain: c.process(raw, R, 0.001),
                                           number=n, repeat=5)) / n
    with capsys.disabled():
        print("\nwrench chain per 3-sensor period: " + ", ".join(
            f"{'compiled' if k else 'numpy'} {1e6 * v:.1f} us" for k, v in cost.items()))
    if True in cost:
        assert cost[True] < cost[False] / 3
        assert cost[True] < 100e-6


# ============================================================================ messages
def wrench_msg(sensor="upper_arm", force=(1.0, -2.0, 3.0), torque=(0.1, 0.2, -0.3),
               stamp=(100, 500_000_000), frame=None):
    """A WrenchStamped-like message (duck-typed, as rclpy's)."""
    vec = lambda v: SimpleNamespace(x=v[0], y=v[1], z=v[2])  # noqa: E731
    return SimpleNamespace(
        header=SimpleNamespace(frame_id=SENSOR_LINKS[sensor] if frame is None else frame,
                               stamp=SimpleNamespace(sec=stamp[0], nanosec=stamp[1])),
        wrench=SimpleNamespace(force=vec(force), torque=vec(torque)))


def test_a_good_message_is_read():
    stamp, values = read_wrench_message(wrench_msg("forearm"), "forearm", stamp_now=100.55)
    assert stamp == pytest.approx(100.5) and values == (1.0, -2.0, 3.0, 0.1, 0.2, -0.3)
    assert all(type(v) is float for v in values)
    # unstamped (ros2 topic pub): no clock checks
    assert read_wrench_message(wrench_msg(stamp=(0, 0)), "upper_arm", stamp_now=1e6)[0] == 0.0
    np_msg = wrench_msg(force=(np.float32(1.5), 2, np.int64(-3)))
    assert read_wrench_message(np_msg, "upper_arm")[1][:3] == (1.5, 2.0, -3.0)


@pytest.mark.parametrize(("change", "expected"), [
    (dict(frame="mgaxos_link4"),
     "upper_arm: header.frame_id 'mgaxos_link4' is not 'mgaxos_upper_arm_sensor'"),
    (dict(frame="mgaxos_handle_sensor"), "header.frame_id 'mgaxos_handle_sensor' is not"),
    (dict(force=(1.0, math.nan, 0.0)), "upper_arm: wrench.force.y is not finite (nan)"),
    (dict(torque=(0.0, 0.0, -math.inf)), "wrench.torque.z is not finite (-inf)"),
    (dict(force=("1.0", 0.0, 0.0)), "wrench.force.x is not a number: '1.0'"),
    (dict(torque=(True, 0.0, 0.0)), "wrench.torque.x is not a number: True"),
    (dict(force=(None, 0.0, 0.0)), "wrench.force.x is not a number: None"),
    (dict(force=(10**400, 0.0, 0.0)), "wrench.force.x is not finite"),
    (dict(force=(300.0, 300.0, 300.0)), "wrench.force |f| = 519.6 N exceeds sensors.max_force"),
    (dict(torque=(0.0, 51.0, 0.0)), "wrench.torque |m| = 51.0 N m exceeds sensors.max_torque"),
    (dict(stamp=(102, 600_000_000)), "header.stamp is 2.050 s ahead of this node's clock"),
    (dict(stamp=(99, 500_000_000)), "header.stamp is 1.050 s old (sensors.max_stamp_age"),
    (dict(stamp=(100, 10**9)), "header.stamp is not a valid time"),
    (dict(stamp=(-1, 0)), "header.stamp is not a valid time"),
    (dict(stamp=(100.5, 0)), "header.stamp is not a valid time"),
])
def test_bad_messages_are_refused_naming_the_field(change, expected):
    with pytest.raises(WrenchRejected) as info:
        read_wrench_message(wrench_msg(**change), "upper_arm", stamp_now=100.55)
    assert expected in str(info.value), str(info.value)
    assert info.value.sensor == "upper_arm" and str(info.value).startswith(
        f"upper_arm: {info.value.field} ")
    assert info.value.out_of_range == ("exceeds" in expected)


def test_missing_fields_and_order_and_limits():
    msg = wrench_msg()
    del msg.wrench.torque
    with pytest.raises(WrenchRejected, match=r"wrench\.torque is missing"):
        read_wrench_message(msg, "upper_arm")
    with pytest.raises(WrenchRejected, match=r"header\.stamp is older than the previous"):
        read_wrench_message(wrench_msg(), "upper_arm", previous_stamp=100.6)
    assert read_wrench_message(wrench_msg(), "upper_arm", previous_stamp=100.5)  # equal: fine
    tight = MessageLimits(max_force=3.0, max_stamp_age=0.0)
    with pytest.raises(WrenchRejected, match=r"exceeds sensors\.max_force 3 N"):
        read_wrench_message(wrench_msg(), "upper_arm", tight)
    assert read_wrench_message(wrench_msg(force=(0, 0, 0)), "upper_arm", tight,
                               stamp_now=1e6)  # age not checked
    with pytest.raises(ValueError, match="unknown sensor"):
        read_wrench_message(wrench_msg(), "elbow")


# ============================================================================ freshness
def test_freshness_names_the_stale_sensor():
    f = WrenchFreshness(0.05)
    assert not f.fresh(0.0)
    assert f.stale(0.0) == ("no upper_arm wrench received yet; no forearm wrench received "
                            "yet; no handle wrench received yet (sensors.timeout 0.05 s)")
    for name in SENSOR_NAMES:
        f.accept(name, 10.0)
    f.accept("upper_arm", 10.04)
    f.accept("forearm", 10.04)
    assert f.fresh(10.049) and f.stale(10.049) is None
    assert not f.fresh(10.06)
    assert f.stale(10.06) == "the handle wrench is 0.060 s old (sensors.timeout 0.05 s)"
    f.accept("handle", 10.06)
    assert f.fresh(10.06)
    f.reset()
    assert "no upper_arm wrench" in f.stale(10.06)


# ============================================================================ protective stop
def _mags(**over):
    """(3, 2) magnitudes, 1 N / 0.1 N m everywhere but ``sensor_force=..`` values."""
    m = np.array([[1.0, 0.1]] * 3)
    for key, value in over.items():
        name, what = key.rsplit("_", 1)
        m[SENSOR_NAMES.index(name), ("force", "torque").index(what)] = value
    return m


def test_protective_stop_latches_names_the_reason_and_resumes_only_below():
    stop = ProtectiveStop()
    assert not stop.check(_mags(forearm_force=159.9)) and stop.resume() is None
    assert stop.check(_mags(forearm_force=183.24))
    assert stop.latched and stop.trips == 1
    assert stop.reason == ("forearm force 183.2 N above its protective threshold 160 N "
                           "(protective_stop.forearm.force)")
    assert stop.check(_mags(handle_torque=20.0))  # a second cause: the first is kept
    assert "forearm force" in stop.reason
    refused = stop.resume()
    assert refused == ("resume refused: handle torque 20.0 N m above its protective "
                       "threshold 14 N m (protective_stop.handle.torque), still")
    assert stop.latched
    assert stop.check(_mags())  # below now, but latched until resumed
    assert stop.resume() is None and not stop.latched and stop.reason is None
    assert not stop.check(_mags())
    assert stop.check(_mags(upper_arm_force=math.nan))  # not a number: latched too
    assert "upper_arm force nan N" in stop.reason and stop.trips == 2
    with pytest.raises(ValueError, match=r"\(3, 2\)"):
        stop.check(np.zeros(5))


def test_protective_stop_checks_the_wearer_s_force_not_the_cuff_weight_nor_the_output():
    """A reading whose raw force is over the threshold only because of the bias and the cuff's
    weight does not stop; a wearer's force over it stops although the chain's output is
    saturated at 100 N (the stop looks before the saturation)."""
    cuffs = GravityConfig({"forearm": CuffMass(1.0)})  # 9.81 N
    chain = WrenchChain(ChainConfig(gravity=cuffs))
    inputs = WrenchInputs()
    R = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    bias = np.zeros((3, 6))
    bias[1, 2] = -5.0
    chain.set_bias(bias)
    for fz, latched in ((-165.0, False), (-175.5, True)):  # the weight and bias: -14.81 N
        raw = np.zeros((3, 6))
        raw[1, 2] = fz
        out = chain.process(raw, R, 0.001)
        assert np.linalg.norm(out[1, :3]) <= 100.0 + 1e-9
        assert inputs.check(chain.compensated_magnitudes) is latched
    assert "forearm force 160.7 N" in inputs.stop.reason


# ============================================================================ the inputs
def test_inputs_gate_hold_on_stale_and_refused_readings(rng):
    inputs = WrenchInputs(SafetyConfig(timeout=0.05))
    assert "no upper_arm wrench received yet" in inputs.gate(0.0)
    for name in SENSOR_NAMES:
        inputs.on_message(name, wrench_msg(name), 1.0, stamp_now=100.55)
    assert inputs.gate(1.01) is None
    np.testing.assert_array_equal(inputs.raw[2], [1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    with pytest.raises(WrenchRejected, match=r"wrench\.force\.z is not finite"):
        inputs.on_message("handle", wrench_msg("handle", force=(0, 0, math.nan),
                                               stamp=(100, 600_000_000)), 1.02)
    assert inputs.rejected == [0, 0, 1] and "handle: wrench.force.z" in inputs.last_rejection
    np.testing.assert_array_equal(inputs.raw[2], [1.0, -2.0, 3.0, 0.1, 0.2, -0.3])  # kept
    with pytest.raises(WrenchRejected, match="older than the previous"):
        inputs.on_message("handle", wrench_msg("handle", stamp=(100, 400_000_000)), 1.03)
    assert inputs.gate(1.049) is None
    for name in ("upper_arm", "forearm"):
        inputs.on_message(name, wrench_msg(name, stamp=(100, 600_000_000)), 1.04)
    assert inputs.gate(1.06) == "the handle wrench is 0.060 s old (sensors.timeout 0.05 s)"
    inputs.on_message("handle", wrench_msg("handle", stamp=(100, 700_000_000)), 1.06)
    assert inputs.gate(1.06) is None and not inputs.stop.latched  # a hold, not a stop


def test_an_absurd_reading_latches_the_stop_until_a_good_one_and_resume():
    inputs = WrenchInputs()
    for name in SENSOR_NAMES:
        inputs.on_message(name, wrench_msg(name, stamp=(0, 0)), 1.0)
    inputs.check(_mags())
    with pytest.raises(WrenchRejected) as info:
        inputs.on_message("forearm", wrench_msg("forearm", force=(0, 0, -700.0),
                                                stamp=(0, 0)), 1.001)
    assert info.value.out_of_range and inputs.stop.latched
    assert inputs.gate(1.002).startswith("protective stop: forearm: wrench.force |f| = 700.0")
    assert inputs.resume(1.002) == ("resume refused: the last forearm reading was beyond the "
                                    "sensors' range")
    inputs.on_message("forearm", wrench_msg("forearm", stamp=(0, 0)), 1.003)
    assert inputs.resume(1.2).startswith("resume refused: the upper_arm wrench is")  # stale
    for name in SENSOR_NAMES:
        inputs.on_message(name, wrench_msg(name, stamp=(0, 0)), 1.2)
    inputs.check(_mags(forearm_force=170.0))
    assert "forearm force 170.0 N" in inputs.resume(1.2)
    inputs.check(_mags())
    assert inputs.resume(1.2) is None and inputs.gate(1.2) is None
    # new thresholds keep a latched stop and its reason
    inputs.check(_mags(handle_force=150.0))
    reason = inputs.stop.reason
    inputs.reconfigure(SafetyConfig(protective_stop=ProtectiveStopConfig(
        force={"upper_arm": 200.0, "forearm": 200.0, "handle": 200.0})))
    assert inputs.stop.latched and inputs.stop.reason == reason
    assert inputs.resume(1.2) is None  # 150 N is below the new 200 N
    with pytest.raises(WrenchConfigError):
        inputs.reconfigure(ChainConfig())


# ============================================================================ parameters
def test_the_parameters_default_to_the_settings_defaults():
    specs = wrench_param_specs()
    names = [s.name for s in specs]
    assert len(names) == len(set(names))
    assert {"tare.samples", "gravity.forearm.com", "lowpass.cutoff_hz",
            "protective_stop.handle.torque", "sensors.timeout"} <= set(names)
    settings = build_wrench_settings({}, 0.001)
    assert settings.chain == ChainConfig()
    assert settings.safety == SafetyConfig()
    assert all(s.description and ("[" in s.description or s.name == "tare.samples")
               for s in specs)


@pytest.mark.parametrize(("change", "field"), [
    ({"gravity.forearm.mass": -0.5}, "gravity.forearm.mass"),
    ({"gravity.forearm.com": [0.1, 0.0]}, "gravity.forearm.com"),
    ({"lowpass.cutoff_hz": 60.0}, "lowpass.cutoff_hz"),  # rate 100 Hz: Nyquist 50 Hz
    ({"saturation.force": 0.5}, "saturation.force"),
    ({"protective_stop.handle.force": 500.0}, "protective_stop.handle.force"),
    ({"sensors.max_force": 100.0}, "protective_stop.upper_arm.force"),
    ({"sensors.timeout": 0.0}, "sensors.timeout"),
    ({"tare.samples": 2.5}, "tare.samples"),
    ({"tare.max_joint_speed": "fast"}, "tare.max_joint_speed"),
    ({"deadband.torque": math.inf}, "deadband.torque"),
])
def test_a_bad_parameter_set_is_refused_whole_naming_the_parameter(change, field):
    good = {"lowpass.cutoff_hz": 10.0, "gravity.handle.mass": 0.2}
    with pytest.raises(ParameterError) as info:
        build_wrench_settings({**good, **change}, 0.01)
    assert str(info.value).startswith(f"{field}:"), str(info.value)
    settings = build_wrench_settings(good, 0.01)
    assert settings.chain.gravity.cuffs["handle"].mass == 0.2


@pytest.mark.parametrize(("make", "field"), [
    (lambda: ProtectiveStopConfig(force={"upper_arm": 150.0, "forearm": 160.0}),
     "protective_stop.handle.force"),
    (lambda: ProtectiveStopConfig(torque={**DEFAULT_STOP_TORQUE, "wrist": 1.0}),
     "protective_stop.wrist.torque"),
    (lambda: ProtectiveStopConfig(force={**DEFAULT_STOP_FORCE, "forearm": -1.0}),
     "protective_stop.forearm.force"),
    (lambda: MessageLimits(max_stamp_lead=-1.0), "sensors.max_stamp_lead"),
    (lambda: SafetyConfig(messages=MessageLimits(max_torque=10.0)),
     "protective_stop.upper_arm.torque"),
    (lambda: SafetyConfig(timeout=math.nan), "sensors.timeout"),
])
def test_safety_settings_are_refused_naming_the_parameter(make, field):
    with pytest.raises(WrenchConfigError) as info:
        make()
    assert info.value.field == field, str(info.value)


# ============================================================================ end to end
def test_messages_through_the_chain_into_the_wearer_controller():
    """Three sensor messages (bias + cuff weights + a 10 N push on the handle, up in the base
    frame) -> WrenchInputs -> WrenchChain -> WearerController: the controller receives the
    push alone, less the deadband, and its joint torque is that push's."""
    from mgaxos_kinematics.sensors import joint_torques
    from mgaxos_kinematics.wearer import WearerController

    model = paper_model()
    q = READY_POSE.copy()
    sk = sensor_kinematics(model, q=q)
    R = sk.rotations
    bias = np.full((3, 6), 0.5) * TORQUE_SCALE
    push = np.zeros((3, 6))
    push[2, :3] = R[2].T @ np.array([0.0, 0.0, 10.0])  # in the handle sensor's frame
    raw = reading_of(CUFFS, R, push, bias)
    inputs, chain = WrenchInputs(), WrenchChain(ChainConfig(gravity=CUFFS))
    chain.set_bias(bias)
    for s, name in enumerate(SENSOR_NAMES):
        inputs.on_message(name, wrench_msg(name, force=tuple(raw[s, :3]),
                                           torque=tuple(raw[s, 3:]), stamp=(0, 0)), 5.0)
    assert inputs.gate(5.001) is None
    out = chain.process(inputs.raw, R, 0.001)
    assert not inputs.check(chain.compensated_magnitudes)
    expected = push * (9.0 / 10.0)  # the 1 N deadband
    np.testing.assert_allclose(out, expected, atol=1e-12)
    result = WearerController(model).step(q, np.zeros(8), out, 0.01)
    assert result.ok
    np.testing.assert_allclose(result.joint_torque, joint_torques(sk, expected), atol=1e-12)


def test_docs_list_every_parameter_with_its_default():
    """docs/wearer.md's table: a row per parameter (per-sensor ones as ``<sensor>``) whose
    default is the code's."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "wearer.md").read_text()
    text = text.split("\n## Parameters\n")[1].split("\n## ")[0]
    rows = dict(re.findall(r"^\| `([\w.<>]+)` \| ([^|]+) \|", text, re.MULTILINE))
    specs = {s.name: s.default for s in wrench_param_specs()}
    fmt = lambda v: f"[{', '.join(f'{x:g}' for x in v)}]" if isinstance(v, list) else f"{v:g}"  # noqa: E731
    seen = set()
    for name, default in specs.items():
        parts = name.split(".")
        if len(parts) == 3 and parts[1] in SENSOR_NAMES:
            key = f"{parts[0]}.<sensor>.{parts[2]}"
            values = [specs[f"{parts[0]}.{s}.{parts[2]}"] for s in SENSOR_NAMES]
            expected = fmt(default) if isinstance(default, list) else \
                " / ".join(fmt(v) for v in values)
        else:
            key, expected = name, fmt(default)
        assert key in rows, f"docs/wearer.md has no row for {key}"
        assert rows[key].strip().startswith(expected), (key, rows[key], expected)
        seen.add(key)
    assert seen == set(rows), set(rows) - seen
