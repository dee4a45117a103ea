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
import timeit

import numpy as np
import pytest
from conftest import paper_model, random_configurations

from mgaxos_kinematics import _compiled
from mgaxos_kinematics.dh import READY_POSE, SENSOR_NAMES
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
