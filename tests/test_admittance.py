"""Task forces by virtual work (eq. A1 of admittance.py) and the passivity observer."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from mgaxos_kinematics import _compiled
from mgaxos_kinematics.admittance import (
    AdmittanceConfig,
    PassivityObserver,
    TaskAdmittance,
    task_forces,
)
from mgaxos_kinematics.dh import READY_POSE
from mgaxos_kinematics.model import TASK_ROWS, ExoskeletonModel
from mgaxos_kinematics.sensors import joint_torques, sensor_kinematics

BLOCKS = [TASK_ROWS[n] for n in ("scapula", "position", "rotation", "sew")]
CUTOFF = 1e-6
PATHS = [False] + ([True] if _compiled.AVAILABLE else [])


@pytest.fixture(scope="module")
def model() -> ExoskeletonModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ExoskeletonModel(allow_out_of_range=True)


def _poses(model, n=6, seed=3):
    rng = np.random.default_rng(seed)
    lim = model.limits
    out = [READY_POSE.copy()]
    while len(out) < n:
        q = READY_POSE + rng.uniform(-0.5, 0.5, 8)
        if lim.contains(q, with_margin=True) and model.sew(q).arm_bend > 0.2:
            out.append(q)
    return out


def _projected(J, blocks=BLOCKS):
    """J^_i = J_i N_{i-1} and pinv(J^_i) of the blocks, literally (eq. 9's quantities)."""
    N = np.eye(8)
    out = []
    for b in blocks:
        Jh = J[b] @ N
        P = np.linalg.pinv(Jh)
        out.append((Jh, P))
        N = N - P @ Jh
    return out


@pytest.mark.parametrize("compiled", PATHS)
def test_virtual_work_of_a_motion_of_one_task(model, compiled):
    """f_i . xdot_i = tau . qdot for the motion that changes task i alone, any xdot_i, and
    f . (J qdot) = tau . qdot for any qdot (eq. A1)."""
    rng = np.random.default_rng(0)
    for q in _poses(model):
        J = model.evaluate(q[None]).jacobian[0]
        tau = rng.normal(size=8)
        f = task_forces(J, BLOCKS, tau, CUTOFF, compiled)
        for b in BLOCKS:
            xdot = np.zeros(8)
            xdot[b] = rng.normal(size=b.stop - b.start)
            qdot = np.linalg.solve(J, xdot)
            assert f[b] @ xdot[b] == pytest.approx(tau @ qdot, rel=1e-9, abs=1e-12)
        qdot = rng.normal(size=8)
        assert f @ (J @ qdot) == pytest.approx(tau @ qdot, rel=1e-9)


@pytest.mark.parametrize("compiled", PATHS)
def test_forces_are_the_bottom_up_dual_of_the_recursion(model, compiled):
    """Eq. A2 from the projected Jacobians equals f = J^-T tau, and tau = J^T f."""
    rng = np.random.default_rng(1)
    for q in _poses(model):
        J = model.evaluate(q[None]).jacobian[0]
        tau = rng.normal(size=8)
        f = task_forces(J, BLOCKS, tau, CUTOFF, compiled)
        assert np.allclose(J.T @ f, tau, atol=1e-9)
        rest, ref = tau.copy(), np.zeros(8)
        for b, (_, P) in zip(reversed(BLOCKS), reversed(_projected(J)), strict=True):
            ref[b] = P.T @ rest
            rest = rest - J[b].T @ ref[b]
        assert np.allclose(f, ref, atol=1e-9)


def test_factored_and_recursive_forces_agree_and_fewer_rows_are_least_squares(model):
    """The SVD recursion (taken for a stack short of full rank) gives the factorization's
    forces; with the SEW row off (7 rows) f is the least-squares force: tau - J^T f is
    orthogonal to every row, so f . (J qdot) = tau . qdot for qdot in the row space."""
    rng = np.random.default_rng(2)
    q = _poses(model)[2]
    J = model.evaluate(q[None]).jacobian[0]
    tau = rng.normal(size=8)
    fac = task_forces(J, BLOCKS, tau, CUTOFF, False)
    from mgaxos_kinematics import admittance

    class _Rank:  # the recursion, on the same stack
        full_rank = False

    real = admittance.factorize
    admittance.factorize = lambda *a, **k: _Rank()
    try:
        rec = task_forces(J, BLOCKS, tau, CUTOFF, False)
        J7 = J[:7]
        f7 = task_forces(J7, BLOCKS[:3], tau, CUTOFF, False)
    finally:
        admittance.factorize = real
    assert np.allclose(rec, fac, atol=1e-9)
    assert np.allclose(J7 @ (tau - J7.T @ f7), 0.0, atol=1e-9)
    assert np.allclose(f7, task_forces(J7, BLOCKS[:3], tau, CUTOFF, model.compiled),
                       atol=1e-9)
    qdot = J7.T @ rng.normal(size=7)
    assert f7 @ (J7 @ qdot) == pytest.approx(tau @ qdot, rel=1e-9)
    assert not task_forces(J, BLOCKS, tau, 1e6, False).any()  # nothing above the cut-off


def test_handle_wrench_goes_to_the_handle_tasks_only(model):
    """A wrench at the handle sensor (F, M): f_position = F, f_rotation = M, and nothing to
    the scapula or the SEW angle."""
    rng = np.random.default_rng(4)
    for q in _poses(model):
        kin = model.evaluate(q[None])
        sk = sensor_kinematics(model, kin)
        F, M = rng.normal(size=3) * 10, rng.normal(size=3)
        w = np.zeros((3, 6))
        w[2, :3], w[2, 3:] = sk.rotations[2].T @ F, sk.rotations[2].T @ M
        f = task_forces(kin.jacobian[0], BLOCKS, joint_torques(sk, w), CUTOFF,
                        model.compiled)
        assert np.allclose(f[TASK_ROWS["position"]], F, atol=1e-9)
        assert np.allclose(f[TASK_ROWS["rotation"]], M, atol=1e-9)
        assert abs(f[0]) < 1e-9 and abs(f[7]) < 1e-9


def test_cuff_force_swinging_the_elbow_moves_the_sew_task(model):
    """A force at the upper-arm cuff normal to the arm's plane swings the elbow about the
    shoulder-wrist axis: the SEW task receives it, and moving along its sign (the other tasks
    held) moves the cuff along the push."""
    q = READY_POSE.copy()
    kin = model.evaluate(q[None])
    fk = model.forward(q)
    sk = sensor_kinematics(model, kin)
    normal = np.cross(fk.wrist - fk.shoulder, fk.elbow - fk.shoulder)
    normal /= np.linalg.norm(normal)
    wr = np.zeros((3, 6))
    wr[0, :3] = sk.rotations[0].T @ (10.0 * normal)
    f = task_forces(kin.jacobian[0], BLOCKS, joint_torques(sk, wr), CUTOFF, model.compiled)
    assert abs(f[7]) > 0.1  # N m about the S-W axis
    xdot = np.zeros(8)
    xdot[7] = np.sign(f[7])
    qdot = np.linalg.solve(kin.jacobian[0], xdot)
    assert sk.port_power(wr, qdot)[0] > 0.0
    assert abs(f[0]) > 0.0  # it also raises the shoulder a little: the cuff rides link 4


def test_observer_integrates_and_controller_reacts_only_when_short():
    obs = PassivityObserver(3, capacity=0.2, max_factor=10.0, rise=0.03, recovery=1.0,
                            margin=-0.01, memory=2.0, window=1e9)  # no leak: exact sums
    dt = 0.01
    for _ in range(10):  # 1 W in at port 0: banked, capped at 0.2 J by the observer
        assert obs.update(np.array([1.0, 0.0, 0.0]), dt, True) == 1.0
    assert obs.total_energy[0] == pytest.approx(0.1)
    for _ in range(30):
        obs.update(np.array([1.0, 0.0, 0.0]), dt, True)
    assert obs.energy[0] == pytest.approx(0.2) and obs.total_energy[0] == pytest.approx(0.4)
    # losing energy while banked, and down to the (negative) margin: no action
    for _ in range(20):
        assert obs.update(np.array([-1.0, 0.0, 0.0]), dt, True) == 1.0
    assert obs.energy[0] == pytest.approx(0.0, abs=1e-9)
    assert obs.update(np.array([-0.5, 0.0, 0.0]), dt, True) == 1.0  # -0.005 J: within it
    # below the margin and still losing: the factor grows by e every `rise`
    obs.update(np.array([-1.0, 0.0, 0.0]), dt, True)
    grown = obs.factor
    assert grown == pytest.approx(np.exp(dt / 0.03))
    for _ in range(500):
        obs.update(np.array([-1.0, 0.0, 0.0]), dt, True)
    assert obs.factor == 10.0  # capped
    # no longer losing: down to a floor of FLOOR_KEPT of it, which fades with `memory`
    seen = [obs.update(np.zeros(3), dt, True) for _ in range(300)]
    assert all(b <= a for a, b in itertools.pairwise(seen))
    assert seen[-1] > 1.0 + (0.7 * 10.0 - 1.0) * np.exp(-3.0 / 2.0) - 1e-9
    for _ in range(3000):
        obs.update(np.zeros(3), dt, True)
    assert obs.factor == pytest.approx(1.0, abs=1e-3)
    assert obs.update(np.array([-5.0, 0.0, 0.0]), dt, False) == 1.0  # disabled


def test_observer_energy_is_a_window_and_noise_does_not_trigger_it():
    """The observer's energy leaks with the time constant ``window``: a step of energy decays
    as exp(-t / window), and a noisy power random-walk stays bounded (a plain integral's
    grows like sqrt(t) and crosses any margin), while the total energy is the plain sum."""
    obs = PassivityObserver(1, capacity=1.0, max_factor=10.0, rise=0.015, recovery=1.0,
                            margin=-0.01, window=1.0)
    dt = 0.01
    obs.update(np.array([10.0]), dt, True)  # 0.1 J
    for _ in range(100):
        obs.update(np.array([0.0]), dt, True)
    assert obs.energy[0] == pytest.approx(0.1 * np.exp(-1.0), rel=1e-9)
    assert obs.total_energy[0] == pytest.approx(0.1)
    rng = np.random.default_rng(0)
    obs.reset()
    for _ in range(20000):  # 200 s of 0.03 W noise power (0.5 N at 6 cm/s)
        assert obs.update(rng.normal(0.0, 0.03, 1), dt, True) == 1.0


@pytest.mark.parametrize("bad, field", [
    (dict(mass=0.0, damping=1.0), "mass"),
    (dict(mass=1.0, damping=-1.0), "damping"),
    (dict(mass=1.0, damping=1.0, stiffness=float("nan")), "stiffness"),
    (dict(mass=1.0, damping=1.0, max_speed="fast"), "max_speed"),
])
def test_task_admittance_refuses_bad_values_naming_them(bad, field):
    with pytest.raises(ValueError, match=field):
        TaskAdmittance(**bad)


def test_admittance_config_refusals_name_the_field():
    with pytest.raises(ValueError, match=r"tasks\.position: mass"):
        AdmittanceConfig(tasks={"position": {"mass": -1.0, "damping": 1.0}})
    with pytest.raises(ValueError, match="unknown tasks"):
        AdmittanceConfig(tasks={"elbow": TaskAdmittance(1.0, 1.0)})
    with pytest.raises(ValueError, match="scapula_mode"):
        AdmittanceConfig(scapula_mode="free")
    with pytest.raises(ValueError, match="passivity_rise"):
        AdmittanceConfig(passivity_rise=0.0)
    with pytest.raises(ValueError, match="passivity_margin"):
        AdmittanceConfig(passivity_margin=1.0)


def test_energy_carried_from_one_port_to_another_is_not_activity():
    """A lever: what one cuff takes in, another gives back (a pre-loaded strap relaxing). The
    arm as a whole is passive: no damping is added, whatever a single port shows."""
    obs = PassivityObserver(3, capacity=0.5, max_factor=10.0, rise=0.015, recovery=1.0,
                            margin=-0.01)
    for _ in range(300):
        assert obs.update(np.array([2.0, -1.9, 0.0]), 0.01, True) == 1.0
    assert obs.total_energy[1] == pytest.approx(-5.7)
    assert obs.energy[1] < -0.5 < 0.0 < obs.arm_energy
    for _ in range(100):  # now the sum loses: the controller acts
        obs.update(np.array([1.0, -1.9, 0.0]), 0.01, True)
    assert obs.factor > 1.0 and obs.arm_energy < 0.0
