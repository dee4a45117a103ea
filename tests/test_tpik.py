"""TPIK solver (eq. 9), manipulability gradients, reconstruction (eqs. 11-13), safety."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import COMFORT_DEG, paper_model, random_configurations
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mgaxos_kinematics import so3
from mgaxos_kinematics.dh import HOME_POSE
from mgaxos_kinematics.dls import DlsSolver
from mgaxos_kinematics.ik import IkFailed, solve_ik
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import (
    TaskTargets,
    TpikConfig,
    TpikSolver,
    reconstruction_weight,
)

FIG4_TYPE2_DEG = (-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0)
FIG4_TYPE3_DEG = (-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0)
NO_RECONSTRUCTION = TpikConfig(reconstruction=False, joint_limits=False, velocity_limits=False)


def current_targets(model, q, **overrides) -> TaskTargets:
    """Targets equal to the task values at q (zero error)."""
    fk = model.forward(q)
    t = TaskTargets(scapula=q[0], handle_position=fk.handle_position,
                    handle_rotation=fk.handle_rotation, sew_angle=model.sew_angle(q))
    return replace(t, **overrides)


def achieved_changes(model, q, dq) -> dict[str, np.ndarray]:
    J = model.task_jacobians(q)
    return {"scapula": J.scapula @ dq, "position": J.position @ dq,
            "rotation": J.rotation @ dq, "sew": J.sew @ dq}


def well_conditioned(model, rng, n):
    out = []
    for q in random_configurations(model, rng, 20 * n):
        if model.sew(q).arm_bend > 0.1:
            solver = TpikSolver(model, NO_RECONSTRUCTION)
            m = solver.step(q, current_targets(model, q)).manipulability
            if np.all(m > 0.02):
                out.append(q)
        if len(out) == n:
            break
    return out


# ---------------------------------------------------------------- eq. (9), priorities
def test_feasible_tasks_are_all_achieved_to_first_order(model, rng):
    solver = TpikSolver(model, NO_RECONSTRUCTION)
    for q in well_conditioned(model, rng, 30):
        rates = TaskTargets(scapula_rate=rng.normal() * 0.1,
                            handle_linear_velocity=rng.normal(size=3) * 0.05,
                            handle_angular_velocity=rng.normal(size=3) * 0.2,
                            sew_rate=rng.normal() * 0.2)
        targets = replace(current_targets(model, q), scapula_rate=rates.scapula_rate,
                          handle_linear_velocity=rates.handle_linear_velocity,
                          handle_angular_velocity=rates.handle_angular_velocity,
                          sew_rate=rates.sew_rate)
        res = solver.step(q, targets)
        assert res.ok
        got = achieved_changes(model, q, res.joint_velocities)
        np.testing.assert_allclose(got["scapula"], [targets.scapula_rate], atol=1e-9)
        np.testing.assert_allclose(got["position"], targets.handle_linear_velocity, atol=1e-9)
        np.testing.assert_allclose(got["rotation"], targets.handle_angular_velocity, atol=1e-9)
        np.testing.assert_allclose(got["sew"], [targets.sew_rate], atol=1e-8)


def test_closed_loop_change_is_rate_plus_gain_times_error(model):
    q = np.deg2rad(COMFORT_DEG)
    solver = TpikSolver(model, replace(NO_RECONSTRUCTION, gain=10.0, dt=0.01))
    err = np.array([0.003, -0.002, 0.001])
    t = current_targets(model, q)
    t = replace(t, handle_position=t.handle_position + err)
    res = solver.step(q, t)
    got = achieved_changes(model, q, res.joint_velocities)
    np.testing.assert_allclose(got["position"], 10.0 * err, atol=1e-9)
    np.testing.assert_allclose(res.task_errors["position"], err, atol=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 3),
       order=st.sampled_from([TASK_NAMES, ("scapula", "rotation", "position", "sew")]))
def test_lower_tasks_never_change_what_higher_tasks_achieve(seed, k, order):
    """Adding tasks below priority k leaves the changes of tasks 1..k exactly as they were."""
    model = _MODEL
    rng = np.random.default_rng(seed)
    q = random_configurations(model, rng, 1)[0]
    if model.sew(q).arm_bend < 0.1:
        return
    fk = model.forward(q)
    targets = TaskTargets(
        scapula=q[0] + rng.normal() * 0.05,
        handle_position=fk.handle_position + rng.normal(size=3) * 0.05,
        handle_rotation=so3.exp(rng.normal(size=3) * 0.3) @ fk.handle_rotation,
        sew_angle=model.sew_angle(q) + rng.normal() * 0.3,
    )
    full = TpikSolver(model, replace(NO_RECONSTRUCTION, priority=order))
    head = TpikSolver(model, replace(NO_RECONSTRUCTION, priority=order[:k]))
    a = achieved_changes(model, q, full.step(q, targets).joint_velocities)
    b = achieved_changes(model, q, head.step(q, targets).joint_velocities)
    for name in order[:k]:
        np.testing.assert_allclose(a[name], b[name], atol=1e-8)


def test_conflicting_tasks_keep_the_higher_one(model):
    """At a near-singular pose the position task wins over rotation when it comes first."""
    q = np.deg2rad(FIG4_TYPE2_DEG)
    fk = model.forward(q)
    targets = TaskTargets(
        scapula=q[0], handle_position=fk.handle_position + np.array([0.0, 0.0, 0.01]),
        handle_rotation=so3.exp([0.3, 0.0, 0.0]) @ fk.handle_rotation,
        sew_angle=model.sew_angle(q),
    )
    for order, first in ((TASK_NAMES, "position"), (("scapula", "rotation", "position", "sew"),
                                                    "rotation")):
        res = TpikSolver(model, replace(NO_RECONSTRUCTION, priority=order)).step(q, targets)
        got = achieved_changes(model, q, res.joint_velocities)
        want = 10.0 * res.task_errors[first]  # K e, per second
        np.testing.assert_allclose(got[first], want, atol=1e-9)


def test_factored_and_literal_recursions_agree(model, rng):
    solver = TpikSolver(model)
    for q in well_conditioned(model, rng, 25):
        fk = model.forward(q)
        targets = TaskTargets(scapula=q[0] + 0.02, handle_position=fk.handle_position + 0.01,
                              handle_rotation=so3.exp([0.05, -0.02, 0.03]) @ fk.handle_rotation,
                              sew_angle=model.sew_angle(q) + 0.05)
        kin = model.evaluate(q[None])
        tasks, *_ = solver._tasks(q, kin, targets.validated(), 0.01)
        problem = solver._problem(kin.jacobian[0], kin, tasks, 0.01)
        assert problem.factorization.full_rank
        dq_fast, rec_fast = solver._resolve_factored(problem, problem.factorization)
        dq_ref, rec_ref = solver._resolve_recursive(problem, problem.jacobian)
        np.testing.assert_allclose(dq_fast, dq_ref, atol=1e-10)
        np.testing.assert_array_equal(rec_fast, rec_ref)


def test_zero_projected_jacobian_is_not_inverted(model):
    """Two identical scapula-like tasks: the second one's projected Jacobian is zero."""
    q = np.deg2rad(COMFORT_DEG)
    solver = TpikSolver(model, replace(NO_RECONSTRUCTION, priority=("scapula",)))
    res = solver.step(q, current_targets(model, q, scapula=q[0] + 0.1))
    assert res.ok and np.all(np.isfinite(res.joint_velocities))
    # At home the arm is straight: SEW is undefined and must simply drop out.
    res = TpikSolver(model, NO_RECONSTRUCTION).step(
        HOME_POSE, TaskTargets(scapula=HOME_POSE[0], sew_angle=0.3,
                               handle_position=model.forward(HOME_POSE).handle_position))
    assert res.ok and not res.sew_defined and res.task_weights[3] == 0.0
    assert np.all(np.isfinite(res.joint_velocities))


# ---------------------------------------------------------------- manipulability (eq. 10)
@pytest.mark.parametrize("source", ["projected", "task"])
def test_manipulability_gradients_match_finite_differences(any_model, rng, source):
    solver = TpikSolver(any_model, TpikConfig(manipulability_source=source))
    h = 1e-6
    for q in well_conditioned(any_model, rng, 15):
        t = current_targets(any_model, q)
        res = solver.step(q, t)
        fd = np.zeros((4, 8))
        for j in range(8):
            dq = np.zeros(8)
            dq[j] = h
            fd[:, j] = (solver.step(q + dq, t).manipulability
                        - solver.step(q - dq, t).manipulability) / (2 * h)
        scale = np.maximum(1.0, np.abs(fd).max(axis=1, keepdims=True))
        assert np.all(np.abs(res.manipulability_gradient - fd) < 1e-5 * scale)


def test_projected_manipulability_is_that_of_the_projected_jacobian(model, rng):
    solver = TpikSolver(model, NO_RECONSTRUCTION)
    for q in well_conditioned(model, rng, 10):
        res = solver.step(q, current_targets(model, q))
        J = model.task_jacobians(q)
        N = np.eye(8)
        for i, Ji in enumerate((J.scapula, J.position, J.rotation, J.sew)):
            Jh = Ji @ N
            assert res.manipulability[i] == pytest.approx(
                math.sqrt(np.linalg.det(Jh @ Jh.T)), rel=1e-8)
            N = N - np.linalg.pinv(Jh) @ Jh


# ---------------------------------------------------------------- reconstruction
def test_reconstruction_weight_is_smooth_and_monotone():
    m = np.linspace(0.0, 0.06, 601)
    w = np.array([reconstruction_weight(x, 0.02, 0.02) for x in m])
    assert np.all(w[m <= 0.02] == 1.0) and np.all(w[m >= 0.04] == 0.0)
    assert np.all(np.diff(w) <= 0.0)
    assert np.max(np.abs(np.diff(w))) < 0.02  # no jump
    assert reconstruction_weight(0.021, 0.02, 0.0) == 0.0


def run_line(model, solver, q, direction, speed, steps, hold=True):
    """Drive the handle along a straight line, integrating the joint velocities."""
    t0 = current_targets(model, q)
    v = speed * np.asarray(direction, float) / np.linalg.norm(direction)
    ratios, speeds = [], []
    for k in range(steps):
        t = replace(t0, handle_position=t0.handle_position + v * k * solver.config.dt,
                    handle_linear_velocity=v)
        if not hold:
            t = replace(t, handle_rotation=None)
        res = solver.step(q, t)
        assert res.ok, res.error
        qd = res.joint_velocities
        assert np.all(np.isfinite(qd))
        speeds.append(np.max(np.abs(qd) / model.limits.max_velocity))
        q = q + qd * solver.config.dt
        bounds = np.array(solver.config.manipulability_bounds)
        active = (res.task_weights > 0) & (bounds > 0)
        ratios.append(np.where(active, res.manipulability / np.where(bounds > 0, bounds, 1),
                               np.inf))
    return q, np.array(ratios), np.array(speeds)


@pytest.mark.slow
def test_reconstruction_keeps_every_index_above_its_bound(model, rng):
    """Thousands of steps of straight lines into the boundary and the Fig. 4 regions."""
    starts = [np.deg2rad(COMFORT_DEG), np.deg2rad(FIG4_TYPE2_DEG) + np.deg2rad([0, 0, -10, 0,
              0, 0, 0, 0]), np.deg2rad(FIG4_TYPE3_DEG) + np.deg2rad([0, 0, -10, 0, 0, 0, 0, 0])]
    configs = [TpikConfig(), TpikConfig(manipulability_bounds=(0, 0.02, 0.4, 0.02),
                                        transition_bounds=(0, 0.02, 0.4, 0.02))]
    worst = np.inf
    total = 0
    for cfg in configs:
        solver = TpikSolver(model, cfg)
        for q0 in starts:
            for _ in range(3):
                d = rng.normal(size=3)
                _, ratios, speeds = run_line(model, solver, q0, d, 0.1, 400)
                total += len(ratios)
                # a start already inside a bound (the Type 3 pose has m3 < 0.4) may not be
                # pushed deeper: the reference is min(bound, start)
                ref = np.minimum(1.0, ratios[0])
                worst = min(worst, float(np.min(ratios / ref)))
                assert np.all(speeds <= 1.0 + 1e-9)
    assert total >= 5000
    assert worst >= 0.98, worst


def test_handle_slides_along_the_workspace_boundary(model):
    q = np.deg2rad(COMFORT_DEG)
    solver = TpikSolver(model)
    q_end, ratios, _ = run_line(model, solver, q, [0, -1, 0], 0.05, 1500)
    assert ratios[:, 1].min() >= 0.98
    assert ratios[-1, 1] < 1.05  # on the boundary at the end
    # the handle stopped short of the commanded point: the path was reconstructed
    start = model.forward(q).handle_position
    reached = model.forward(q_end).handle_position
    assert reached[1] - start[1] > -0.05 * 15.0 + 0.1


def test_reconstruction_never_blocks_motion_that_increases_m(model):
    q = np.deg2rad(COMFORT_DEG)
    solver = TpikSolver(model)
    q_edge, _, _ = run_line(model, solver, q, [0, -1, 0], 0.05, 800)
    res = solver.step(q_edge, current_targets(model, q_edge))
    assert res.manipulability[1] < 0.04  # in the transition region
    # moving back toward the shoulder increases m2: it must be executed in full
    t = current_targets(model, q_edge)
    t = replace(t, handle_linear_velocity=np.array([0.0, 0.05, 0.0]))
    res = solver.step(q_edge, t)
    got = achieved_changes(model, q_edge, res.joint_velocities)["position"]
    assert not res.reconstructing[1]
    # executed in full, up to the uniform velocity-limit scaling
    np.testing.assert_allclose(got, res.velocity_scale * np.array([0.0, 0.05, 0.0]), atol=1e-9)


def test_sew_task_fades_out_before_the_arm_straightens(model):
    """Extending the elbow toward 0: task 4 fades, velocities stay bounded, then comes back."""
    q = HOME_POSE.copy()
    q[4] = math.radians(25.0)
    # no reconstruction: the position bound would otherwise keep the elbow from straightening
    solver = TpikSolver(model, TpikConfig(reconstruction=False, joint_limits=False))
    weights = []
    for k in range(300):
        q_target = q.copy()
        t = current_targets(model, q) if model.sew(q).defined else None
        elbow = math.radians(25.0) * (1 - k / 150) if k < 150 else math.radians(25.0) * (
            (k - 150) / 150)
        qc = HOME_POSE.copy()
        qc[4] = max(elbow, 0.0)
        fk = model.forward(qc)
        t = TaskTargets(scapula=qc[0], handle_position=fk.handle_position,
                        handle_rotation=fk.handle_rotation, sew_angle=0.0)
        res = solver.step(q_target, t)
        assert res.ok and np.all(np.isfinite(res.joint_velocities))
        assert np.max(np.abs(res.joint_velocities)) <= 1.0 + 1e-9
        weights.append(res.task_weights[3])
        q = q + res.joint_velocities * 0.01
    weights = np.array(weights)
    assert weights.min() < 0.5 and weights[0] == 1.0 and weights[-1] == 1.0
    assert np.max(np.abs(np.diff(weights))) < 0.5


# ---------------------------------------------------------------- safety
def test_velocity_limit_scales_uniformly(model):
    q = np.deg2rad(COMFORT_DEG)
    far = current_targets(model, q)
    far = replace(far, handle_position=far.handle_position + np.array([0.0, -0.2, 0.1]))
    capped = TpikSolver(model, TpikConfig(reconstruction=False, joint_limits=False))
    free = TpikSolver(model, replace(NO_RECONSTRUCTION))
    a, b = capped.step(q, far), free.step(q, far)
    assert a.velocity_saturated and not b.velocity_saturated
    assert np.max(np.abs(a.joint_velocities) / model.limits.max_velocity) == pytest.approx(1.0)
    np.testing.assert_allclose(a.joint_velocities, a.velocity_scale * b.joint_velocities,
                               atol=1e-12)


def test_joint_limits_are_never_crossed(model):
    lim = model.limits
    solver = TpikSolver(model)
    q = np.deg2rad(COMFORT_DEG)
    t = current_targets(model, q)
    # ask for a handle far above the head: several joints run into their stops
    t = replace(t, handle_position=t.handle_position + np.array([0.3, 0.0, 0.6]))
    limited = False
    for _ in range(600):
        res = solver.step(q, t)
        limited |= bool(res.joint_limited.any())
        q = q + res.joint_velocities * 0.01
        assert np.all(q <= lim.safe_upper + 1e-9) and np.all(q >= lim.safe_lower - 1e-9)
    assert limited


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda t: replace(t, handle_position=[np.nan, 0, 0]), "handle_position"),
        (lambda t: replace(t, handle_position=[0, 0]), "handle_position"),
        (lambda t: replace(t, handle_rotation=np.eye(3) * 2), "handle_rotation"),
        (lambda t: replace(t, handle_rotation=np.full((3, 3), np.inf)), "handle_rotation"),
        (lambda t: replace(t, handle_rotation=np.eye(2)), "handle_rotation"),
        (lambda t: replace(t, sew_angle=np.inf), "sew_angle"),
        (lambda t: replace(t, scapula="up"), "scapula"),
        (lambda t: replace(t, handle_linear_velocity=[0, np.nan, 0]), "handle_linear_velocity"),
        (lambda t: replace(t, sew_rate=None), "sew_rate"),
    ],
)
def test_bad_targets_give_zero_velocity_and_a_reason(model, mutate, message):
    q = np.deg2rad(COMFORT_DEG)
    res = TpikSolver(model).step(q, mutate(current_targets(model, q)))
    assert not res.ok and message in res.error
    np.testing.assert_array_equal(res.joint_velocities, np.zeros(8))


@pytest.mark.parametrize("q", [np.full(8, np.nan), np.zeros(7), [0] * 7 + [np.inf], "q"])
def test_bad_configuration_gives_zero_velocity(model, q):
    res = TpikSolver(model).step(q, TaskTargets(scapula=0.0))
    assert not res.ok and np.all(res.joint_velocities == 0.0)


@pytest.mark.parametrize("dt", [0.0, -0.01, np.nan, np.inf])
def test_bad_period_gives_zero_velocity(model, dt):
    q = np.deg2rad(COMFORT_DEG)
    res = TpikSolver(model).step(q, current_targets(model, q), dt=dt)
    assert not res.ok and "dt" in res.error and np.all(res.joint_velocities == 0.0)


@pytest.mark.parametrize(
    "kwargs",
    [{"dt": 0.0}, {"gain": -1.0}, {"priority": ("position", "position")},
     {"priority": ("elbow",)}, {"manipulability_bounds": (0.02,) * 3},
     {"transition_bounds": (0, -1, 0, 0)}, {"manipulability_source": "svd"},
     {"sew_fade": (0.1, 0.05)}, {"singular_value_cutoff": 0.0}],
)
def test_invalid_configurations_are_refused(kwargs):
    with pytest.raises(ValueError):
        TpikConfig(**kwargs)


def test_reconfigure_is_all_or_nothing(model):
    solver = TpikSolver(model)
    before = solver.config
    with pytest.raises(ValueError):
        solver.reconfigure(gain=5.0, dt=-1.0)
    assert solver.config is before
    solver.reconfigure(gain=5.0, manipulability_bounds={"position": 0.03})
    assert solver.config.gain == 5.0 and solver.config.manipulability_bounds[1] == 0.03


def test_default_configuration_is_the_papers():
    cfg = TpikConfig()
    assert cfg.dt == 0.01 and cfg.gain == 10.0 and cfg.priority == TASK_NAMES
    assert cfg.manipulability_bounds == (0.02,) * 4 and cfg.transition_bounds == (0.02,) * 4


# ---------------------------------------------------------------- DLS baseline and IK
def test_dls_baseline_is_exact_above_its_damping_threshold(model, rng):
    dls = DlsSolver(model, NO_RECONSTRUCTION)
    checked = 0
    for q in well_conditioned(model, rng, 30):
        J = model.task_jacobians(q).stacked()
        if np.linalg.svd(J, compute_uv=False)[-1] < dls.damping.threshold:
            continue  # damped: not an exact inverse there, by design
        t = current_targets(model, q)
        t = replace(t, handle_linear_velocity=np.array([0.01, 0.0, 0.0]))
        res = dls.step(q, t)
        assert res.ok and res.manipulability.shape == (4,)
        got = achieved_changes(model, q, res.joint_velocities)["position"]
        np.testing.assert_allclose(got, [0.01, 0.0, 0.0], atol=1e-9)
        checked += 1
    assert checked >= 3


def test_dls_stays_finite_at_a_singularity(model):
    res = DlsSolver(model).step(HOME_POSE, TaskTargets(
        scapula=HOME_POSE[0], handle_position=model.forward(HOME_POSE).handle_position
        + np.array([0, -0.1, 0])))
    assert res.ok and np.all(np.isfinite(res.joint_velocities))


def test_ik_recovers_the_fig4_pose_on_the_flexed_branch(model):
    q = np.deg2rad(FIG4_TYPE2_DEG)
    res = solve_ik(model, current_targets(model, q))
    assert res.converged and res.q[4] > 0
    fk, want = model.forward(res.q), model.forward(q)
    np.testing.assert_allclose(fk.handle_position, want.handle_position, atol=1e-9)
    assert np.linalg.norm(so3.rotation_error(want.handle_rotation, fk.handle_rotation)) < 1e-9
    assert model.limits.contains(res.q)


def test_ik_refuses_an_unreachable_target(model):
    with pytest.raises(IkFailed):
        solve_ik(model, TaskTargets(handle_position=[0.0, -2.0, 0.0]))


_MODEL = paper_model()
