"""The compiled kernels of the control step against their numpy reference, and their caching.

The numpy code is the reference (and the path of an interpreter without numba): the kernels
must give its results to round-off on many random configurations, with the reconstruction
guard active (transition regions, floors, recovery below a bound, anticipation), locked
joints, faded SEW tasks, other priorities, and rank-deficient stacks (the SVD path). Any change
of what the guard is fed (StackedTasks) that the kernel does not follow shows up here.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import textwrap
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import random_configurations

from mgaxos_kinematics import _compiled, so3
from mgaxos_kinematics.dh import DEFAULT_SENSORS, HOME_POSE, LinkLengths, SensorPlacement
from mgaxos_kinematics.manipulability import factor_with_indices, projected_indices
from mgaxos_kinematics.model import ExoskeletonModel
from mgaxos_kinematics.sensors import SensorStage, joint_torques, sensor_kinematics
from mgaxos_kinematics.tasks import TASK_NAMES
from mgaxos_kinematics.tpik import TaskTargets, TpikConfig, TpikSolver

needs_numba = pytest.mark.skipif(not _compiled.AVAILABLE, reason="numba not installed")
PACKAGE_DIR = Path(_compiled.__file__).resolve().parents[1]
ORDERS = (TASK_NAMES, ("scapula", "rotation", "position", "sew"), ("position", "rotation"),
          ("sew", "position", "scapula"), ("rotation",))


def _numpy_glue(model):
    """The compiled model's kinematics and dJ (tests/test_model.py compares those with numpy's)
    with every later stage of the step on the numpy path."""
    twin = copy.copy(model)
    twin.compiled = False
    twin.evaluate = model.evaluate
    twin.jacobian_derivative = model.jacobian_derivative
    return twin


def _random_targets(model, q, rng, scale):
    fk = model.forward(q)
    geo = model.sew(q)
    return TaskTargets(
        scapula=q[0] + rng.normal() * 0.05 * scale,
        handle_position=fk.handle_position + rng.normal(size=3) * 0.03 * scale,
        handle_rotation=so3.exp(rng.normal(size=3) * 0.2 * scale) @ fk.handle_rotation,
        sew_angle=(geo.angle if geo.defined else 0.0) + rng.normal() * 0.2 * scale,
        handle_linear_velocity=rng.normal(size=3) * 0.05 * scale,
    )


def _config_near(model, q, rng, order):
    """Bounds around the indices at q, so that tasks start inside their transition regions,
    at their floors or below their bounds; random anticipation and recovery."""
    probe = TpikSolver(model, TpikConfig(reconstruction=False, priority=order))
    m = probe.step(q, _random_targets(model, q, rng, 0.0)).manipulability
    m = np.where(np.isfinite(m), m, 0.02)
    bounds, widths = m * rng.uniform(0.7, 1.02, size=4), m * rng.uniform(0.05, 0.6, size=4)
    # The scapula's index is 1 whatever q (its row is a unit vector): a bound near it would
    # guard an index with no gradient, where the numpy gradient's round-off (1e-17, exactly 0
    # in the kernel) would decide.
    bounds[0], widths[0] = 0.02, 0.02
    return TpikConfig(
        priority=order,
        manipulability_bounds=tuple(float(x) for x in bounds),
        transition_bounds=tuple(float(x) for x in widths),
        anticipation=float(rng.choice([0.0, 0.03, 0.2])),
        bound_recovery_gain=float(rng.choice([0.0, 30.0])),
    )


def _cases(model, rng, n):
    """(q, config, targets, last_qd) covering free, guarded, locked and singular steps."""
    out = []
    qs = list(random_configurations(model, rng, n, margin_deg=0.0))
    singular = [HOME_POSE, np.deg2rad([-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0]),
                np.deg2rad([-17.0, 0.0, -15.0, -90.0, 90.0, 90.0, 165.0, 0.0])]
    for base in singular:  # rank-deficient stacks: the SVD path
        qs += [base + rng.normal(size=8) * s for s in (0.0, 0.0, 1e-9, 1e-7, 1e-5)]
    for k, q in enumerate(qs):
        order = ORDERS[k % len(ORDERS)]
        cfg = _config_near(model, q, rng, order) if k % 4 else TpikConfig(priority=order)
        scale = float(rng.choice([0.3, 1.0, 5.0]))
        last = rng.normal(size=8) * 0.5 if k % 3 else None
        out.append((q, cfg, _random_targets(model, q, rng, scale), last))
    return out


@needs_numba
def test_factor_with_indices_equals_the_numpy_factorization(model, rng):
    seen = {0: 0, 1: 0, 2: 0}
    for q in random_configurations(model, rng, 300, margin_deg=0.0):
        kin = model.evaluate(q[None])
        J, dJ = kin.jacobian[0], model.jacobian_derivative(kin)
        for rows, blocks in (
            (list(range(8)), [slice(0, 1), slice(1, 4), slice(4, 7), slice(7, 8)]),
            ([1, 2, 3, 4, 5, 6], [slice(0, 3), slice(3, 6)]),
        ):
            Ja, dJa = J[rows], np.ascontiguousarray(dJ[:, rows])
            if rng.random() < 0.3:  # locked joints: columns of zeros, often rank-deficient
                locked = rng.random(8) < 0.3
                Ja, dJa = Ja.copy(), dJa.copy()
                Ja[:, locked] = 0.0
            tol = _round_off(Ja)
            for d in (dJa, None):
                fc, mc, gc = factor_with_indices(Ja, d, blocks, 1e-6, compiled=True)
                fn, mn, gn = factor_with_indices(Ja, d, blocks, 1e-6, compiled=False)
                # the indices alone (the guard's check of a step) are the same numbers
                np.testing.assert_array_equal(projected_indices(Ja, blocks, 1e-6, True), mc)
                np.testing.assert_array_equal(projected_indices(Ja, blocks, 1e-6, False), mn)
                assert fc.full_rank == fn.full_rank
                seen[2 if fc.full_rank else 1] += 1
                if not fc.full_rank:  # the SVD path: the factors are not used, and a
                    # singular block's index is round-off (or the ridge's 1e-6) in both
                    np.testing.assert_allclose(mc, mn, atol=1e-4 * max(1.0, mn.max()))
                    continue
                for a, b in ((fc.L, fn.L), (fc.Q, fn.Q), (fc.Linv, fn.Linv)):
                    np.testing.assert_allclose(a, b, atol=tol * max(1.0, np.abs(b).max()))
                np.testing.assert_allclose(mc, mn, atol=tol * mn.max())
                np.testing.assert_allclose(gc, gn, atol=10 * tol * max(np.abs(gn).max(), 1.0))
    assert seen[1] > 0 and seen[2] > 0


def _round_off(J) -> float:
    """Tolerance of two factorizations of J J^T: 1e-12 when well conditioned (smallest
    singular value >= 0.01), growing as the round-off does, with cond(J J^T)."""
    smin = float(np.linalg.svd(J, compute_uv=False)[-1])
    return 1e-12 * max(1.0, (0.01 / max(smin, 1e-12)) ** 2)


@needs_numba
def test_compiled_recursion_equals_the_numpy_recursion(model, rng):
    """The guarded recursion kernel on the very same StackedTasks as the numpy method."""
    guarded = reconstructing = 0
    for q, cfg, targets, last in _cases(model, rng, 400):
        solver = TpikSolver(model, cfg)
        solver._last_qd = last
        kin = model.evaluate(q[None])
        tasks, *_ = solver._tasks(q, kin, targets.validated(), cfg.dt)
        if not tasks:
            continue
        problem = solver._problem(kin.jacobian[0], kin, tasks, cfg.dt)
        for locked in (None, rng.random(8) < 0.25):
            fac = problem.factorization
            if locked is not None:
                Jl = problem.jacobian.copy()
                Jl[:, locked] = 0.0
                fac = factor_with_indices(Jl, None, problem.blocks, problem.cutoff, True)[0]
            if not fac.full_rank:
                continue
            dq_c, rec_c = solver._resolve_compiled(problem, fac)
            dq_n, rec_n = solver._resolve_factored(problem, fac)
            np.testing.assert_allclose(dq_c, dq_n, rtol=1e-9, atol=1e-12)
            np.testing.assert_array_equal(rec_c, rec_n)
            guarded += any(problem.lam) or any(s is not None for s in problem.slack)
            reconstructing += bool(rec_n.any())
    assert guarded > 100 and reconstructing > 30


@needs_numba
def test_compiled_step_equals_the_numpy_step(model, rng):
    """Whole steps (limits, locking, the SVD path included): compiled vs numpy glue."""
    twin = _numpy_glue(model)
    counts = {"reconstructing": 0, "locked": 0, "svd": 0, "scaled": 0}
    for q, cfg, targets, last in _cases(model, rng, 400):
        cfg = replace(cfg, dt=float(rng.choice([0.01, 0.001])))
        fast, ref = TpikSolver(model, cfg), TpikSolver(twin, cfg)
        fast._resolve_recursive = _counting(fast._resolve_recursive, counts)
        for _ in range(3):  # a few closed-loop steps: anticipation sees the last command
            fast._last_qd = ref._last_qd = last
            a, b = fast.step(q, targets), ref.step(q, targets)
            assert a.ok == b.ok and a.error == b.error
            kin = model.evaluate(q[None])
            tol = _round_off(kin.jacobian[0])  # of the 8x8 stack: no smaller than the active's
            for x, y in ((a.joint_velocities * cfg.dt, b.joint_velocities * cfg.dt),
                         (a.manipulability, b.manipulability),
                         (a.manipulability_gradient, b.manipulability_gradient)):
                np.testing.assert_allclose(x, y, atol=10 * tol * max(1.0, np.nanmax(np.abs(y))))
            for f in ("reconstructing", "joint_limited"):
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
            assert a.velocity_scale == pytest.approx(b.velocity_scale, rel=max(1e-9, 10 * tol))
            counts["reconstructing"] += bool(a.reconstructing.any())
            counts["locked"] += bool(a.joint_limited.any())
            counts["scaled"] += a.velocity_scale < 1.0
            last = a.joint_velocities
            q = np.clip(q + a.joint_velocities * cfg.dt, model.limits.lower, model.limits.upper)
    assert all(v > 20 for v in counts.values()), counts


def _counting(resolve, counts):
    def counted(*args):
        counts["svd"] += 1
        return resolve(*args)
    return counted


# ---------------------------------------------------------------- force sensors
def _sensor_models(lengths, sensors):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tuple(ExoskeletonModel(lengths, allow_out_of_range=True, sensors=sensors,
                                      compiled=c) for c in (True, False))


def _random_placements(rng):
    return {n: SensorPlacement(float(rng.uniform(0, 1)),
                               tuple(float(x) for x in rng.uniform(-0.15, 0.15, 3)))
            for n in DEFAULT_SENSORS}


@needs_numba
@pytest.mark.parametrize("lengths", [LinkLengths.paper_simulation(), LinkLengths.mid_range()],
                         ids=["paper", "mid"])
def test_sensor_kernels_equal_the_numpy_reference(lengths, rng):
    """sensor_frames, sensor_torques, sensor_port_power and sensor_stage on the very same
    frames as the numpy code (the model's own kernels are compared in test_model.py)."""
    for placements in (None, _random_placements(rng), _random_placements(rng)):
        compiled, reference = _sensor_models(lengths, placements)
        stage = SensorStage(compiled)
        for q in random_configurations(compiled, rng, 100, margin_deg=0.0):
            kin = reference.evaluate(q[None])
            a, b = sensor_kinematics(compiled, kin), sensor_kinematics(reference, kin)
            assert a._compiled and not b._compiled
            for f in ("positions", "rotations", "jacobians"):
                np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-12)
            w = np.concatenate((rng.normal(size=(3, 3)) * 100, rng.normal(size=(3, 3)) * 10), 1)
            qd = rng.normal(size=8)
            tau, power = joint_torques(b, w), b.port_power(w, qd)
            np.testing.assert_allclose(joint_torques(a, w), tau, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.port_power(w, qd), power, rtol=0, atol=1e-12)
            sk = stage.update(kin, w, qd)
            for f in ("positions", "rotations", "jacobians"):
                np.testing.assert_allclose(getattr(sk, f), getattr(b, f), rtol=0, atol=1e-12)
            np.testing.assert_allclose(stage.torques, tau, rtol=0, atol=1e-12)
            np.testing.assert_allclose(stage.power, power, rtol=0, atol=1e-12)


# ---------------------------------------------------------------- import, fallback, cache
def _run(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter that imports the package from this checkout."""
    full = {**os.environ, **env, "PYTHONPATH": os.pathsep.join(
        [str(PACKAGE_DIR), *filter(None, [os.environ.get("PYTHONPATH")])])}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=full,
                          capture_output=True, text=True, timeout=600)


STEP = """
    import warnings
    import numpy as np
    from mgaxos_kinematics import _compiled
    from mgaxos_kinematics.dh import READY_POSE, LinkLengths
    from mgaxos_kinematics.model import ExoskeletonModel
    from mgaxos_kinematics.tpik import TaskTargets, TpikSolver
    warnings.simplefilter("ignore")
    model = ExoskeletonModel(LinkLengths.paper_simulation(), allow_out_of_range=True)
    fk = model.forward(READY_POSE)
    t = TaskTargets(scapula=0.0, handle_position=fk.handle_position + [0.0, -0.01, 0.0],
                    handle_rotation=fk.handle_rotation, sew_angle=model.sew_angle(READY_POSE))
    res = TpikSolver(model).step(READY_POSE, t)
    assert res.ok and np.abs(res.joint_velocities).max() > 0.0, res
    print("AVAILABLE", _compiled.AVAILABLE, model.compiled)
    print("CACHE", _compiled.CACHE)
"""

#: Makes numba find every cache location unwritable except under ``ALLOW`` (a root-owned
#: install seen by an ordinary user; root itself may write anywhere, so it is simulated).
DENY = """
    import os
    import numba.core.caching as caching
    ALLOW = os.environ.get("MGAXOS_TEST_ALLOW_CACHE", "//nowhere")
    real = caching._CacheLocator.ensure_cache_path
    def ensure_cache_path(self):
        if not os.path.abspath(self.get_cache_path()).startswith(ALLOW):
            raise PermissionError(13, "Permission denied (simulated)", self.get_cache_path())
        return real(self)
    caching._CacheLocator.ensure_cache_path = ensure_cache_path
"""


def test_numpy_only_interpreter_runs_the_step():
    out = _run(STEP, {"MGAXOS_NO_NUMBA": "1"})
    assert out.returncode == 0, out.stderr
    assert "AVAILABLE False False" in out.stdout


SENSORS = """
    import warnings
    import numpy as np
    from mgaxos_kinematics import _compiled
    from mgaxos_kinematics.dh import READY_POSE, LinkLengths
    from mgaxos_kinematics.model import ExoskeletonModel
    from mgaxos_kinematics.sensors import SensorStage, joint_torques, sensor_kinematics
    warnings.simplefilter("ignore")
    model = ExoskeletonModel(LinkLengths.paper_simulation(), allow_out_of_range=True)
    kin = model.evaluate(READY_POSE[None])
    w, qd = np.ones((3, 6)), np.ones(8)
    sk = sensor_kinematics(model, kin)
    tau, power = joint_torques(sk, w), sk.port_power(w, qd)
    stage = SensorStage(model)
    stage.update(kin, w, qd)
    assert np.array_equal(stage.torques, tau) and np.array_equal(stage.power, power)
    assert abs(tau @ qd - power.sum()) < 1e-9 and np.abs(tau).max() > 0.0
    print("AVAILABLE", _compiled.AVAILABLE, model.compiled, sk._compiled)
"""


def test_numpy_only_interpreter_runs_the_sensors():
    out = _run(SENSORS, {"MGAXOS_NO_NUMBA": "1"})
    assert out.returncode == 0, out.stderr
    assert "AVAILABLE False False False" in out.stdout


@needs_numba
def test_unwritable_package_dir_caches_in_a_per_user_temporary_dir(tmp_path):
    """No writable __pycache__, NUMBA_CACHE_DIR or user cache: a per-user dir under TMPDIR."""
    env = {"TMPDIR": str(tmp_path), "MGAXOS_TEST_ALLOW_CACHE": str(tmp_path),
           "NUMBA_CACHE_DIR": ""}
    out = _run(DENY + STEP, env)
    assert out.returncode == 0, out.stderr
    assert "AVAILABLE True True" in out.stdout
    cache = tmp_path / f"mgaxos-numba-cache-{os.getuid()}"
    assert f"CACHE {cache}" in out.stdout
    assert list(cache.rglob("*.nbi")), "no kernel was cached there"
    again = _run(DENY + STEP, env)  # a second start loads the kernels from there
    assert again.returncode == 0 and f"CACHE {cache}" in again.stdout, again.stderr


@needs_numba
def test_no_writable_cache_anywhere_still_imports_and_compiles(tmp_path):
    out = _run(DENY + STEP, {"TMPDIR": str(tmp_path), "NUMBA_CACHE_DIR": ""})
    assert out.returncode == 0, out.stderr
    assert "AVAILABLE True True" in out.stdout and "CACHE none" in out.stdout
    assert not list(tmp_path.rglob("*.nbi"))


@needs_numba
def test_a_writable_cache_dir_is_numbas_own_choice(tmp_path):
    out = _run(STEP, {"NUMBA_CACHE_DIR": str(tmp_path)})
    assert out.returncode == 0, out.stderr
    assert "CACHE numba" in out.stdout
    assert list(tmp_path.rglob("*.nbi"))


def test_benchmark_runs_and_reports_every_case(tmp_path, capsys):
    """The benchmark is a figure, not a test: only that it runs and says what it timed."""
    from mgaxos_kinematics import benchmark

    out = tmp_path / "bench.json"
    argv = ["--steps", "20", "--rounds", "2", "--warmup", "2", "--json", str(out)]
    assert benchmark.main(argv) == 0
    printed = capsys.readouterr().out
    assert "load average" in printed and "numpy " + np.__version__ in printed
    report = json.loads(out.read_text())
    assert report["tpik numpy"]["median_us"] > 0 and len(report["load_before"]) == 3
    assert ("tpik" in report) == _compiled.AVAILABLE
    assert ("pink" in report) or "pink not timed" in printed
    with pytest.raises(SystemExit):
        benchmark.main(["--site", str(tmp_path / "missing")])
