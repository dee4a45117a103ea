"""The three force/torque sensors (sensors.py, dh.py): where they sit, their Jacobians, the joint
torque of their wrenches, and the refusal of bad readings and placements.

Every kinematic quantity is checked against something computed another way: the Jacobians
against central finite differences of the sensor poses, the sensor points against the model's
shoulder, elbow, wrist and handle, the joint torques by virtual work and against the task
Jacobians, a torque against a frame chain built from dh.link_transform alone. Both code paths
(numpy and, where numba is installed, the compiled kernels) run every case.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import random_configurations

from mgaxos_kinematics import _compiled, so3
from mgaxos_kinematics.dh import (
    DEFAULT_SENSORS,
    MAX_SENSOR_FORCE,
    MAX_SENSOR_OFFSET,
    MAX_SENSOR_TORQUE,
    SENSOR_FRAMES,
    SENSOR_NAMES,
    LinkLengths,
    SensorPlacement,
    SensorPlacementError,
    link_transform,
    sensor_origins,
)
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.sensors import (
    N_SENSORS,
    SensorKinematics,
    SensorStage,
    WrenchError,
    joint_torques,
    sensor_kinematics,
    validate_wrenches,
)

needs_numba = pytest.mark.skipif(not _compiled.AVAILABLE, reason="numba not installed")
LENGTHS = {"paper": LinkLengths.paper_simulation(), "mid": LinkLengths.mid_range()}

#: Placements off the segments and away from the defaults: every offset component and
#: fraction matters to the Jacobian.
OFFSET_SENSORS = {
    "upper_arm": SensorPlacement(0.3, (0.04, -0.03, 0.05)),
    "forearm": SensorPlacement(0.85, (-0.06, 0.02, -0.01)),
    "handle": SensorPlacement(0.4, (0.01, 0.03, -0.02)),
}

FD_STEP = 1e-6
#: Central differences at FD_STEP: truncation ~h^2 (1e-12), round-off ~eps |c| / h (1e-10).
FD_TOLERANCE = 1e-7


def make_model(lengths="paper", path="numpy", sensors=None) -> ExoskeletonModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper's Lu, Lf are outside their ranges
        return ExoskeletonModel(LENGTHS[lengths], allow_out_of_range=True,
                                compiled=path == "compiled", sensors=sensors)


@pytest.fixture(params=[pytest.param((n, p), id=f"{n}-{p}",
                                      marks=[needs_numba] if p == "compiled" else [])
                         for n in LENGTHS for p in ("numpy", "compiled")])
def models(request):
    """(default-placement model, offset-placement model), one length set, one code path."""
    lengths, path = request.param
    return make_model(lengths, path), make_model(lengths, path, OFFSET_SENSORS)


def _poses(model, q) -> SensorKinematics:
    return sensor_kinematics(model, q=q)


def _random_wrenches(rng, scale=1.0) -> np.ndarray:
    w = np.empty((N_SENSORS, 6))
    w[:, :3] = rng.normal(size=(N_SENSORS, 3)) * 20.0 * scale
    w[:, 3:] = rng.normal(size=(N_SENSORS, 3)) * 2.0 * scale
    return w


# ---------------------------------------------------------------- Jacobians
def test_jacobians_equal_finite_differences_of_the_sensor_poses(models, rng):
    """Linear rows: d c_i / dq_j; angular rows: log(R_i(q+h) R_i(q-h)^T) / 2h."""
    for model in models:
        for q in random_configurations(model, rng, 8, margin_deg=0.0):
            sk = _poses(model, q)
            assert sk.jacobians.shape == (N_SENSORS, 6, 8)
            for j in range(8):
                dq = np.zeros(8)
                dq[j] = FD_STEP
                plus, minus = _poses(model, q + dq), _poses(model, q - dq)
                lin = (plus.positions - minus.positions) / (2 * FD_STEP)
                for s, name in enumerate(SENSOR_NAMES):
                    ang = so3.log(plus.rotations[s] @ minus.rotations[s].T) / (2 * FD_STEP)
                    np.testing.assert_allclose(sk.jacobians[s, :3, j], lin[s],
                                               atol=FD_TOLERANCE, err_msg=f"{name} v, joint {j}")
                    np.testing.assert_allclose(sk.jacobians[s, 3:, j], ang,
                                               atol=FD_TOLERANCE, err_msg=f"{name} w, joint {j}")


def test_joints_beyond_a_sensors_link_do_not_move_it(models, rng):
    for model in models:
        for q in random_configurations(model, rng, 3, margin_deg=0.0):
            sk = _poses(model, q)
            for s, name in enumerate(SENSOR_NAMES):
                k = SENSOR_FRAMES[name]
                assert not np.any(sk.jacobians[s, :, k:]), name
                # every joint up to its link turns it (the angular column is z_j, unit)
                np.testing.assert_allclose(np.linalg.norm(sk.jacobians[s, 3:, :k], axis=0), 1.0)


def test_sensor_axes_are_their_link_frames(models, rng):
    for model in models:
        for q in random_configurations(model, rng, 5, margin_deg=0.0):
            sk, fk = _poses(model, q), model.forward(q)
            for s, name in enumerate(SENSOR_NAMES):
                np.testing.assert_allclose(sk.rotations[s],
                                           fk.frames[SENSOR_FRAMES[name]][:3, :3], atol=1e-14)


def test_handle_sensor_at_the_handle_point_is_the_handle_tasks(models, rng):
    """along = 1, no offset: the handle point, and the Jacobians of tasks 2 and 3."""
    model = models[0]
    assert DEFAULT_SENSORS["handle"] == SensorPlacement(1.0)
    h = SENSOR_NAMES.index("handle")
    for q in random_configurations(model, rng, 10, margin_deg=0.0):
        sk, fk, tj = _poses(model, q), model.forward(q), model.task_jacobians(q)
        np.testing.assert_allclose(sk.positions[h], fk.handle_position, atol=1e-14)
        np.testing.assert_allclose(sk.rotations[h], fk.handle_rotation, atol=1e-14)
        np.testing.assert_allclose(sk.jacobians[h, :3], tj.position, atol=1e-13)
        np.testing.assert_allclose(sk.jacobians[h, 3:], tj.rotation, atol=1e-13)


# ---------------------------------------------------------------- placements
def test_default_cuffs_lie_on_the_limb_segments_at_their_fractions(models, rng):
    model = models[0]
    assert DEFAULT_SENSORS["upper_arm"].along == 0.5 and DEFAULT_SENSORS["forearm"].along == 0.6
    for q in random_configurations(model, rng, 10, margin_deg=0.0):
        sk, fk = _poses(model, q), model.forward(q)
        S, E, W = fk.shoulder, fk.elbow, fk.wrist
        np.testing.assert_allclose(sk.positions[0], S + 0.5 * (E - S), atol=1e-14)
        np.testing.assert_allclose(sk.positions[1], E + 0.6 * (W - E), atol=1e-14)


@pytest.mark.parametrize("along", [0.0, 0.25, 1.0])
def test_placements_are_a_fraction_of_the_segment_plus_an_offset_in_the_link_frame(along, rng):
    offset = np.array([0.03, -0.05, 0.07])
    for lengths in LENGTHS:
        base = make_model(lengths)
        moved = make_model(lengths, sensors={n: SensorPlacement(along, tuple(offset))
                                             for n in SENSOR_NAMES})
        Lh = base.lengths.hand
        for q in random_configurations(base, rng, 4, margin_deg=0.0):
            fk, sk = base.forward(q), _poses(moved, q)
            S, E, W = fk.shoulder, fk.elbow, fk.wrist
            o8, x8 = fk.frames[8][:3, 3], fk.frames[8][:3, 0]
            on_segment = (S + along * (E - S), E + along * (W - E), o8 + along * Lh * x8)
            for s, name in enumerate(SENSOR_NAMES):
                R = fk.frames[SENSOR_FRAMES[name]][:3, :3]
                np.testing.assert_allclose(sk.positions[s], on_segment[s] + R @ offset,
                                           atol=1e-14, err_msg=name)


def test_model_origins_follow_the_passive_lengths():
    """A fraction, not metres: a longer upper arm moves its cuff with the segment."""
    a = make_model("paper").sensor_origins
    b = make_model("mid").sensor_origins
    assert a.shape == (N_SENSORS, 3)
    assert np.linalg.norm(a[0]) != pytest.approx(np.linalg.norm(b[0]))


# ---------------------------------------------------------------- joint torques
def test_joint_torques_do_the_virtual_work_of_the_wrenches(models, rng):
    """tau . qdot = sum_i w_i . v_i, with v_i the sensor twists as port_power sees them and,
    independently, as finite differences of the sensor poses along qdot."""
    for model in models:
        for q in random_configurations(model, rng, 6, margin_deg=0.0):
            sk = _poses(model, q)
            for _ in range(3):
                w, qd = _random_wrenches(rng), rng.normal(size=8)
                tau = joint_torques(sk, w)
                assert tau.shape == (8,)
                power = sk.port_power(w, qd)
                assert power.shape == (N_SENSORS,)
                assert float(tau @ qd) == pytest.approx(float(power.sum()), rel=1e-12,
                                                        abs=1e-12)
                h = FD_STEP
                plus, minus = _poses(model, q + h * qd), _poses(model, q - h * qd)
                for s in range(N_SENSORS):
                    v = (plus.positions[s] - minus.positions[s]) / (2 * h)
                    om = so3.log(plus.rotations[s] @ minus.rotations[s].T) / (2 * h)
                    R = sk.rotations[s]
                    expected = (R @ w[s, :3]) @ v + (R @ w[s, 3:]) @ om
                    assert power[s] == pytest.approx(expected, abs=1e-5), SENSOR_NAMES[s]


def test_a_pure_force_at_the_handle_is_the_transposed_position_jacobian(models, rng):
    model = models[0]
    h = SENSOR_NAMES.index("handle")
    for q in random_configurations(model, rng, 10, margin_deg=0.0):
        sk, tj = _poses(model, q), model.task_jacobians(q)
        f_base = rng.normal(size=3) * 30.0
        w = np.zeros((N_SENSORS, 6))
        w[h, :3] = sk.rotations[h].T @ f_base  # the sensor reads it in its own axes
        np.testing.assert_allclose(joint_torques(sk, w), tj.position.T @ f_base, atol=1e-12)


def _chain(model, q) -> list[np.ndarray]:
    """T_0k, k = 0..8, from dh.link_transform alone (not the model's kinematics)."""
    T = [np.eye(4)]
    for row, theta in zip(model.dh, q, strict=True):
        T.append(T[-1] @ link_transform(row, theta))
    return T


@pytest.mark.parametrize("name", SENSOR_NAMES)
def test_a_torque_in_the_sensor_frame_is_rotated_into_the_base(models, rng, name):
    """A pure couple does not depend on where it acts: tau_j = z_j . (R_0k m) for j <= k."""
    model = models[1]
    s, k = SENSOR_NAMES.index(name), SENSOR_FRAMES[name]
    for q in random_configurations(model, rng, 5, margin_deg=0.0):
        sk, T = _poses(model, q), _chain(model, q)
        m = rng.normal(size=3) * 3.0
        w = np.zeros((N_SENSORS, 6))
        w[s, 3:] = m
        expected = [T[j][:3, 2] @ (T[k][:3, :3] @ m) if j <= k else 0.0 for j in range(1, 9)]
        np.testing.assert_allclose(joint_torques(sk, w), expected, atol=1e-12)
        # about the sensor's own z (its link's joint axis): exactly one newton metre on it
        w[s, 3:] = (0.0, 0.0, 1.0)
        tau = joint_torques(sk, w)
        assert tau[k - 1] == pytest.approx(1.0, abs=1e-14)
        assert not np.any(tau[k:])
        # about its own x: nothing on its own joint (x_k is normal to z_k)
        w[s, 3:] = (1.0, 0.0, 0.0)
        assert joint_torques(sk, w)[k - 1] == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("name", SENSOR_NAMES)
def test_a_force_in_the_sensor_frame_is_rotated_and_levered(models, rng, name):
    """tau_j = z_j . ((c - o_j) x R_0k f) for j <= k, from the link_transform chain."""
    model = models[1]
    s, k = SENSOR_NAMES.index(name), SENSOR_FRAMES[name]
    for q in random_configurations(model, rng, 5, margin_deg=0.0):
        sk, T = _poses(model, q), _chain(model, q)
        c = T[k][:3, :3] @ model.sensor_origins[s] + T[k][:3, 3]
        f = rng.normal(size=3) * 30.0
        w = np.zeros((N_SENSORS, 6))
        w[s, :3] = f
        fb = T[k][:3, :3] @ f
        expected = [T[j][:3, 2] @ np.cross(c - T[j][:3, 3], fb) if j <= k else 0.0
                    for j in range(1, 9)]
        np.testing.assert_allclose(joint_torques(sk, w), expected, atol=1e-12)


def test_torques_are_linear_and_zero_wrenches_hold_the_arm(models, rng):
    model = models[1]
    q = random_configurations(model, rng, 1)[0]
    sk = _poses(model, q)
    assert not np.any(joint_torques(sk, np.zeros((N_SENSORS, 6))))
    assert not np.any(sk.port_power(np.zeros((N_SENSORS, 6)), rng.normal(size=8)))
    a, b = _random_wrenches(rng), _random_wrenches(rng)
    parts = sum(joint_torques(sk, np.where(np.arange(N_SENSORS)[:, None] == i, a, 0.0))
                for i in range(N_SENSORS))
    np.testing.assert_allclose(joint_torques(sk, a), parts, atol=1e-12)
    np.testing.assert_allclose(joint_torques(sk, a + 2 * b),
                               joint_torques(sk, a) + 2 * joint_torques(sk, b), atol=1e-12)


def test_a_configuration_or_a_batch_give_the_same_sensors(models, rng):
    model = models[1]
    Q = random_configurations(model, rng, 4)
    batch = model.evaluate(Q)
    for i, q in enumerate(Q):
        a, b = sensor_kinematics(model, batch, index=i), sensor_kinematics(model, q=q)
        for f in ("positions", "rotations", "jacobians"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-13)


# ---------------------------------------------------------------- the control loop's stage
def test_the_stage_fills_its_own_buffers_with_what_the_functions_return(models, rng):
    for model in models:
        stage = SensorStage(model)
        buffers = (stage.kinematics.positions, stage.kinematics.rotations,
                   stage.kinematics.jacobians, stage.torques, stage.power)
        for q in random_configurations(model, rng, 5, margin_deg=0.0):
            kin = model.evaluate(q[None])
            w, qd = _random_wrenches(rng), rng.normal(size=8)
            sk = stage.update(kin, w, qd)
            assert sk is stage.kinematics
            ref = sensor_kinematics(model, kin)
            for f in ("positions", "rotations", "jacobians"):
                np.testing.assert_allclose(getattr(sk, f), getattr(ref, f), atol=1e-14)
            np.testing.assert_allclose(stage.torques, joint_torques(ref, w), atol=1e-12)
            np.testing.assert_allclose(stage.power, ref.port_power(w, qd), atol=1e-12)
            for a, b in zip(buffers, (sk.positions, sk.rotations, sk.jacobians, stage.torques,
                                      stage.power), strict=True):
                assert a is b  # no arrays made per step
        # without a reading only the poses move; without velocities the power stays
        tau, power = stage.torques.copy(), stage.power.copy()
        q = random_configurations(model, rng, 1)[0]
        stage.update(model.evaluate(q[None]))
        np.testing.assert_array_equal(stage.torques, tau)
        np.testing.assert_allclose(stage.kinematics.positions, _poses(model, q).positions,
                                   atol=1e-14)
        stage.update(model.evaluate(q[None]), np.zeros((N_SENSORS, 6)))
        assert not stage.torques.any()
        np.testing.assert_array_equal(stage.power, power)


def test_wrongly_shaped_inputs_are_refused_on_both_paths(models):
    """The kernels index their arrays unchecked: a wrong shape must never reach them (and the
    numpy path refuses the same inputs with the same errors)."""
    model = models[0]
    kin = model.evaluate(np.zeros((1, 8)))
    sk, stage = sensor_kinematics(model, kin), SensorStage(model)
    for bad in (np.zeros((2, 6)), np.zeros((3, 5)), np.zeros(18), np.zeros((3, 6, 2))):
        with pytest.raises(WrenchError, match="shape"):
            joint_torques(sk, bad)
        with pytest.raises(WrenchError, match="shape"):
            stage.update(kin, bad, np.zeros(8))
    with pytest.raises(WrenchError, match="shape"):
        sk.port_power(np.zeros((2, 6)), np.zeros(8))
    for qd in (np.zeros(7), np.zeros((8, 1))):
        with pytest.raises(ValueError, match="joint_velocities"):
            sk.port_power(np.zeros((N_SENSORS, 6)), qd)
        with pytest.raises(ValueError, match="joint_velocities"):
            stage.update(kin, np.zeros((N_SENSORS, 6)), qd)
        with pytest.raises(ValueError, match="joint_velocities"):
            sk.twists(qd)


def test_a_callers_sensor_kinematics_takes_the_numpy_path(models, rng):
    model = models[0]
    q = random_configurations(model, rng, 1)[0]
    sk = sensor_kinematics(model, q=q)
    assert sk._compiled == model.compiled
    mine = SensorKinematics(sk.positions.copy(), sk.rotations.copy(), sk.jacobians.copy())
    assert not mine._compiled
    w = _random_wrenches(rng)
    np.testing.assert_allclose(joint_torques(mine, w), joint_torques(sk, w), atol=1e-12)


# ---------------------------------------------------------------- bad readings
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(("sensor", "axis"), [(0, 0), (1, 2), (2, 4)])
def test_non_finite_readings_are_refused_naming_the_field(value, sensor, axis):
    w = np.zeros((N_SENSORS, 6))
    w[sensor, axis] = value
    field = f"{SENSOR_NAMES[sensor]}.{('fx', 'fy', 'fz', 'mx', 'my', 'mz')[axis]}"
    with pytest.raises(WrenchError, match=rf"{field}\b.*not finite"):
        validate_wrenches(w)
    with pytest.raises(WrenchError, match=rf"{field}\b"):
        validate_wrenches(w.tolist())


def test_forearm_fz_nan_is_named():
    w = np.zeros((N_SENSORS, 6))
    w[1, 2] = math.nan
    with pytest.raises(WrenchError, match=r"forearm\.fz"):
        validate_wrenches(w)


@pytest.mark.parametrize("shape", [(3, 5), (2, 6), (4, 6), (18,), (3, 6, 1), (6, 3), ()])
def test_wrongly_sized_readings_are_refused(shape):
    with pytest.raises(WrenchError, match="shape"):
        validate_wrenches(np.zeros(shape))


def test_a_short_row_names_its_sensor():
    w = np.zeros((N_SENSORS, 6)).tolist()
    w[2] = w[2][:5]
    with pytest.raises(WrenchError, match="handle"):
        validate_wrenches(w)
    with pytest.raises(WrenchError, match="forearm"):
        validate_wrenches({"upper_arm": [0.0] * 6, "forearm": [0.0] * 7, "handle": [0.0] * 6})


@pytest.mark.parametrize("bad", ["x", "1.5", None, True, 1j, [1.0], object()])
def test_non_numbers_are_refused_naming_the_field(bad):
    w = np.zeros((N_SENSORS, 6)).tolist()
    w[1][4] = bad
    with pytest.raises(WrenchError, match=r"forearm\.my"):
        validate_wrenches(w)


@pytest.mark.parametrize("bad", [None, "wrench", 3.0, np.zeros((3, 6), dtype=bool),
                                 np.zeros((3, 6), dtype=complex), np.full((3, 6), "1.0")])
def test_non_number_arrays_are_refused(bad):
    with pytest.raises(WrenchError):
        validate_wrenches(bad)


def test_absurd_forces_and_torques_are_refused_naming_the_sensor():
    w = np.zeros((N_SENSORS, 6))
    w[0, :3] = (MAX_SENSOR_FORCE, 0.0, 0.0)  # at the range: a reading
    w[2, 3:] = (0.0, 0.0, -MAX_SENSOR_TORQUE)
    validate_wrenches(w)
    over = w.copy()
    over[0, :3] = (300.0, 300.0, 300.0)  # 520 N: each axis in range, the magnitude not
    with pytest.raises(WrenchError, match=r"upper_arm\.force"):
        validate_wrenches(over)
    over = w.copy()
    over[2, 3:] = (0.0, 40.0, -40.0)
    with pytest.raises(WrenchError, match=r"handle\.torque"):
        validate_wrenches(over)
    with pytest.raises(WrenchError, match=r"upper_arm\.force"):
        validate_wrenches(w, max_force=100.0)
    with pytest.raises(WrenchError, match=r"handle\.torque"):
        validate_wrenches(w, max_torque=10.0)


def test_a_mapping_by_sensor_name(rng):
    w = _random_wrenches(rng)
    by_name = {n: w[s] for s, n in enumerate(SENSOR_NAMES)}
    out = validate_wrenches(dict(reversed(by_name.items())))
    np.testing.assert_array_equal(out, w)
    with pytest.raises(WrenchError, match="elbow"):
        validate_wrenches({**by_name, "elbow": [0.0] * 6})
    with pytest.raises(WrenchError, match="handle"):
        validate_wrenches({n: by_name[n] for n in ("upper_arm", "forearm")})
    with pytest.raises(WrenchError, match="unknown"):
        validate_wrenches({**by_name, 3: [0.0] * 6, "x": [0.0] * 6})


def test_a_valid_reading_comes_back_as_a_fresh_float_array(rng):
    w = _random_wrenches(rng)
    out = validate_wrenches(w)
    assert out.dtype == float and out.shape == (N_SENSORS, 6) and out is not w
    out[0, 0] += 1.0
    assert out[0, 0] != w[0, 0]
    ints = validate_wrenches(np.ones((N_SENSORS, 6), dtype=int))
    assert ints.dtype == float
    np.testing.assert_array_equal(validate_wrenches([[np.float32(1.0), 2, 3, 4, 5, 6]] * 3),
                                  [[1.0, 2, 3, 4, 5, 6]] * 3)


# ---------------------------------------------------------------- bad placements
def _with(name: str, placement) -> dict:
    return {**DEFAULT_SENSORS, name: placement}


@pytest.mark.parametrize("along", [-0.01, 1.01, math.nan, math.inf])
def test_along_outside_the_segment_is_refused_naming_the_field(along):
    with pytest.raises(SensorPlacementError, match=r"'forearm'\.along"):
        make_model(sensors=_with("forearm", SensorPlacement(along)))


@pytest.mark.parametrize("along", ["0.5", None, True, [0.5]])
def test_a_non_number_along_is_refused_naming_the_field(along):
    with pytest.raises(SensorPlacementError, match=r"'upper_arm'\.along"):
        make_model(sensors=_with("upper_arm", SensorPlacement(along)))


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.0, 0.0, 0.0, 0.0),
                                    (0.0, MAX_SENSOR_OFFSET + 1e-3, 0.0), (math.nan, 0.0, 0.0),
                                    (0.0, 0.0, -math.inf), 0.1, "abc", "123", None,
                                    (0.0, "0.1", 0.0), (True, 0.0, 0.0)])
def test_bad_offsets_are_refused_naming_the_field(offset):
    with pytest.raises(SensorPlacementError, match=r"'handle'\.offset"):
        make_model(sensors=_with("handle", SensorPlacement(1.0, offset)))


def test_offsets_at_their_bound_are_accepted():
    model = make_model(sensors=_with("handle", SensorPlacement(
        1.0, (MAX_SENSOR_OFFSET, -MAX_SENSOR_OFFSET, 0.0))))
    assert model.sensor_origins[2, 1] == -MAX_SENSOR_OFFSET


def test_unknown_and_missing_sensors_are_refused_naming_them():
    with pytest.raises(SensorPlacementError, match="wrist"):
        make_model(sensors={**DEFAULT_SENSORS, "wrist": SensorPlacement(0.5)})
    missing = {n: p for n, p in DEFAULT_SENSORS.items() if n != "forearm"}
    with pytest.raises(SensorPlacementError, match="forearm"):
        make_model(sensors=missing)
    with pytest.raises(SensorPlacementError, match="forearm"):
        sensor_origins(missing, make_model().dh, 0.05)


def test_a_placement_that_is_not_a_placement_is_refused_naming_the_sensor():
    with pytest.raises(SensorPlacementError, match="'forearm'"):
        make_model(sensors=_with("forearm", 0.6))


def test_the_model_keeps_its_own_copy_of_the_placements():
    sensors = dict(OFFSET_SENSORS)
    model = make_model(sensors=sensors)
    sensors["handle"] = SensorPlacement(0.0)
    assert model.sensors["handle"] == OFFSET_SENSORS["handle"]
