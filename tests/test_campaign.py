"""Fast versions of the safety campaign (mgaxos_campaigns, issue 6) for the suite.

The full campaign (10,000 trajectories, one simulated hour) is ``python -m
mgaxos_campaigns.library``; here the same code runs on 120 trajectories and two simulated
minutes (marked ``slow``: CI runs them, ``MGAXOS_SLOW=1 bash scripts/test.sh`` too), and the
checks themselves are tested on synthetic runs (a monitor that never fires would prove
nothing).

Findings of the campaign keep a one-step regression test each (``test_finding_*``): F1, motion
of joints locked at a stop that no reconstruction guard saw; F2, one step taking an index from
above 0.98 of its bound to below it; F3, servos lagging their commands carrying an index through
its bound (the whole trajectories, from the 10,000 of seed 0).
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from mgaxos_campaigns import (
    cases,
    circle,
    common,
    library,
    monitor,
    report,
    trajectories,
)
from mgaxos_campaigns import fuzz as fuzz_mod  # the fixture is named fuzz
from mgaxos_campaigns import long_run as long_run_mod  # the fixture is long_run
from mgaxos_kinematics.tasks import TASK_NAMES, TaskTargets
from mgaxos_kinematics.tpik import TpikConfig, TpikSolver
from mgaxos_trajectory.primitives import TrajectoryError

SEED = 0
N_TRAJECTORIES = 120
MODEL = common.campaign_model()
LIM = MODEL.limits
SAFETY_KINDS = [k for k in common.STEP_KINDS if k != "manipulability_below_bound"]

# ------------------------------------------------------------------------ the safety monitor
def _monitor_inputs(n=10):
    q = np.tile(np.radians([-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0]), (n, 1))
    qd = np.zeros((n, 8))
    ok = np.ones(n, dtype=bool)
    m = np.full((n, 4), 1.0)
    w = np.ones((n, 4))
    return q, q.copy(), qd, ok, m, w


def test_monitor_counts_nothing_on_a_clean_run():
    mon = monitor.SafetyMonitor(LIM)
    q, qm, qd, ok, m, w = _monitor_inputs()
    mon.feed(q, qm, qd, ok, m, w, common.BOUND_SETS["A"])
    assert not any(mon.counts.values())
    assert mon.worst_ratio == [50.0] * 4
    assert mon.steps == 10


@pytest.mark.parametrize("kind", common.STEP_KINDS[:-1])
def test_monitor_detects_each_kind(kind):
    mon = monitor.SafetyMonitor(LIM)
    q, qm, qd, ok, m, w = _monitor_inputs()
    valid = None
    k = 4
    if kind == "non_finite_velocity":
        qd[k, 3] = math.nan
    elif kind == "speed_above_limit":
        qd[k, 2] = 1.0 + 1e-6
    elif kind == "command_past_safe_stop":
        qm[k, 7] = LIM.safe_upper[7] - 1e-3
        q[k, 7] = qm[k, 7]
        qd[k, 7] = 0.2  # 2 mrad in one period, 1 mrad past the stop less the margin
    elif kind == "position_past_hard_stop":
        q[k, 4] = LIM.lower[4] - 1e-6
    elif kind == "manipulability_below_bound":
        m[:, 1] = [0.03, 0.025, 0.021, 0.0199, 0.0197, 0.0197, 0.02, 0.021, 0.03, 0.03]
        m[k, 1] = 0.0195 - 1e-9  # < 0.98 * 0.02
    elif kind == "refused_valid_input":
        ok[k] = False
    elif kind == "accepted_invalid_input":
        valid = np.ones(10, dtype=bool)
        valid[k] = False  # garbage, but ok=True
    mon.feed(q, qm, qd, ok, m, w, common.BOUND_SETS["A"], valid=valid, errors=["bad"])
    assert mon.counts[kind] == 1, mon.counts
    assert sum(mon.counts.values()) == 1, mon.counts
    assert mon.first[kind]["step"] == k


def test_monitor_command_from_outside_the_safe_range_may_only_come_back():
    mon = monitor.SafetyMonitor(LIM)
    q, qm, qd, ok, m, w = _monitor_inputs(3)
    qm[:, 4] = q[:, 4] = LIM.safe_lower[4] - 0.01  # inside the margin band (lag, noise)
    qd[0, 4] = 0.5  # back toward the safe range: fine
    qd[1, 4] = 0.0  # staying: fine
    qd[2, 4] = -0.01  # further out: a violation
    mon.feed(q, qm, qd, ok, m, w, common.BOUND_SETS["A"])
    assert mon.counts["command_past_safe_stop"] == 1
    assert mon.first["command_past_safe_stop"]["step"] == 2


def test_monitor_splits_index_violations_by_a_joint_lock_in_the_step_before():
    mon = monitor.SafetyMonitor(LIM)
    q, qm, qd, ok, m, w = _monitor_inputs(6)
    m[:, 1] = [0.03, 0.019, 0.03, 0.03, 0.019, 0.03]
    locked = np.array([True, False, False, False, False, False])
    mon.feed(q[:3], qm[:3], qd[:3], ok[:3], m[:3], w[:3], common.BOUND_SETS["A"],
             joint_limited=locked[:3])
    mon.feed(q[3:], qm[3:], qd[3:], ok[3:], m[3:], w[3:], common.BOUND_SETS["A"],
             joint_limited=locked[3:])
    assert mon.summary()["manipulability_violation_causes"] == {
        "after_joint_lock": 1, "no_joint_lock": 1, "unknown": 0}


def test_measured_position_beyond_a_stop_allows_six_noise_sigmas():
    mon = monitor.SafetyMonitor(LIM, noise_std=1e-5)
    q, qm, qd, ok, m, w = _monitor_inputs(2)
    q[:, 4] = LIM.lower[4]
    qm[0, 4] = LIM.lower[4] - 5e-5  # 5 sigma: noise
    qm[1, 4] = LIM.lower[4] - 7e-5  # 7 sigma: a violation
    mon.feed(q, qm, qd, ok, m, w, common.BOUND_SETS["A"])
    assert mon.counts["position_past_hard_stop"] == 1


def _ratios(mon, series, weights=None, ok=None, reset=None, ranks=None, batches=1):
    """Feed an m_2 series (bound 0.02) through the monitor, in ``batches`` pieces."""
    n = len(series)
    q, qm, qd, ok_, m, w = _monitor_inputs(n)
    m[:, 1] = series
    if weights is not None:
        w[:, 3] = weights
    ok_ = ok_ if ok is None else np.asarray(ok)
    m[~ok_] = np.nan
    cuts = np.linspace(0, n, batches + 1).astype(int)
    for a, b in itertools.pairwise(cuts):
        mon.feed(q[a:b], qm[a:b], qd[a:b], ok_[a:b], m[a:b], w[a:b], common.BOUND_SETS["A"],
                 ranks=ranks, reset=None if reset is None else np.asarray(reset)[a:b])
    return mon


@pytest.mark.parametrize("batches", [1, 3, 7])
def test_arming_starts_at_the_first_step_at_or_above_the_bound(batches):
    # starts below the bound (not armed), rises through it, dips to 0.985 and 0.975
    series = [0.010, 0.015, 0.019, 0.0200, 0.0210, 0.0197, 0.0199, 0.0195, 0.0201, 0.025]
    mon = _ratios(monitor.SafetyMonitor(LIM), series, batches=batches)
    assert mon.worst_ratio[1] == pytest.approx(0.975)
    assert mon.worst_step[1] == 7
    assert mon.counts["manipulability_below_bound"] == 1
    assert mon.min_active_ratio[1] == pytest.approx(0.5)  # unarmed steps count only here


def test_a_task_that_never_reached_its_bound_is_never_armed():
    mon = _ratios(monitor.SafetyMonitor(LIM), [0.01, 0.012, 0.0199, 0.005, 0.0199])
    assert mon.worst_ratio[1] is None
    assert mon.counts["manipulability_below_bound"] == 0


def test_refused_steps_neither_end_nor_arm_an_interval():
    series = [0.03, 0.02, 0.0, 0.0, 0.019]
    ok = [True, True, False, False, True]
    mon = _ratios(monitor.SafetyMonitor(LIM), series, ok=ok, batches=2)
    assert mon.worst_ratio[1] == pytest.approx(0.95)  # still armed after the refusals
    assert mon.counts["refused_valid_input"] == 2


def test_an_inactive_step_or_a_reconfiguration_ends_the_interval():
    mon = monitor.SafetyMonitor(LIM)
    q, qm, qd, ok, m, w = _monitor_inputs(6)
    m[:, 1] = [0.03, 0.03, np.nan, 0.015, 0.03, 0.015]
    w[2, 1] = 0.0  # position not in the stack at step 2: the interval ends
    reset = [False, False, False, False, False, True]
    mon.feed(q, qm, qd, ok, m, w, common.BOUND_SETS["A"], reset=reset)
    assert mon.counts["manipulability_below_bound"] == 0
    assert mon.worst_ratio[1] == pytest.approx(1.5)


def test_a_change_of_the_tasks_above_ends_the_interval():
    """With SEW above position (permuted priority), SEW fading out and back changes what m_2
    measures: the jump is not a violation (trajectory 549 of seed 0)."""
    ranks = [3, 1, 2, 0]  # sew, position, rotation, scapula
    series = [0.0087, 0.0087, 0.065, 0.0087, 0.0087]
    sew_w = [0.001, 0.0003, 0.0, 0.08, 0.1]
    mon = _ratios(monitor.SafetyMonitor(LIM), series, weights=sew_w, ranks=ranks)
    assert mon.counts["manipulability_below_bound"] == 0
    mon = _ratios(monitor.SafetyMonitor(LIM), series, weights=sew_w)  # SEW below: no change
    assert mon.counts["manipulability_below_bound"] == 2


# ------------------------------------------------------------------------ the circle primitive
def test_circular_move_geometry_rate_and_ends():
    start = np.array([-0.2, -0.4, 0.0])
    c = circle.CircularMove(start, start + np.array([0.1, 0.0, 0.05]), [0.0, 0.0, 1.0], 2.0, 2.0,
                       start_time=1.0)
    assert c.radius == pytest.approx(0.1)  # the centre is moved into the plane of start
    assert c.speed == pytest.approx(0.2)
    np.testing.assert_array_equal(c.sample(0.5)[0], start)
    np.testing.assert_array_equal(c.sample(0.5)[1], np.zeros(3))
    for t in (1.3, 1.9, 2.5):
        p, v = c.sample(t)
        assert np.linalg.norm(p - c.center) == pytest.approx(0.1)
        h = 1e-6
        fd = (c.sample(t + h)[0] - c.sample(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(v, fd, atol=1e-7)
        assert abs(v[2]) < 1e-12  # in the plane normal to z
    end = c.sample(3.0)[0]
    np.testing.assert_allclose(end, c.sample(1e9)[0])
    np.testing.assert_array_equal(c.sample(1e9)[1], np.zeros(3))
    one_turn = (math.pi, 2.0)  # rate [rad/s], duration [s]
    full = circle.CircularMove(start, start + np.array([0.1, 0.0, 0.0]), [0, 0, 1], *one_turn)
    np.testing.assert_allclose(full.sample(5.0)[0], start, atol=1e-15)
    unbounded = circle.CircularMove(start, start + np.array([0.1, 0.0, 0.0]), [0, 0, 1], -3.0)
    for t in (1e3, 1e12, 1e300):
        p, v = unbounded.sample(t)
        assert np.all(np.isfinite(p)) and np.all(np.isfinite(v))
        assert np.linalg.norm(p - unbounded.center) == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"start": [np.nan, 0, 0]}, "start"),
        ({"center": [0, 0]}, "center"),
        ({"normal": [0, 0, 0]}, "normal"),
        ({"normal": [0, 0, np.inf]}, "normal"),
        ({"angular_rate": 0.0}, "angular_rate"),
        ({"angular_rate": "fast"}, "angular_rate"),
        ({"duration": -1.0}, "duration"),
        ({"duration": np.nan}, "duration"),
        ({"start_time": np.inf}, "start_time"),
        ({"center": [0.0, 0.0, 1.0]}, "radius"),  # on the axis through start
        ({"center": [1e308, 0, 0], "start": [-1e308, 0, 0]}, "start"),  # 10 m bound
        ({"center": [11.0, 0, 0]}, "center"),
        ({"angular_rate": 1e308, "center": [9.0, 0, 0]}, "speed"),  # r rate overflows
        ({"angular_rate": 1e300, "duration": 1e300}, "turn angle"),
    ],
)
def test_circular_move_rejects_bad_parameters_naming_the_field(kwargs, field):
    args = {"start": [0.0, 0.0, 0.0], "center": [0.1, 0.0, 0.0], "normal": [0.0, 0.0, 1.0],
            "angular_rate": 1.0, **kwargs}
    with pytest.raises(TrajectoryError, match=field):
        circle.CircularMove(**args)


# ------------------------------------------------------------------------ case generation
def test_cases_are_a_pure_function_of_seed_and_index():
    a, b = cases.make_case(3, 17, MODEL), cases.make_case(3, 17, MODEL)
    assert json.dumps(report._jsonable(a.raw)) == json.dumps(report._jsonable(b.raw))
    assert a.circle == b.circle
    np.testing.assert_array_equal(a.q0, b.q0)
    c = cases.make_case(4, 17, MODEL)
    assert json.dumps(report._jsonable(a.raw)) != json.dumps(report._jsonable(c.raw))


@pytest.mark.slow
def test_cases_start_inside_the_safe_range_and_fig4_cases_hold_the_pose_targets():
    for i in range(60):
        spec = cases.make_case(SEED, i, MODEL)
        assert LIM.contains(spec.q0, with_margin=True), (i, np.degrees(spec.q0))
        if spec.family.startswith("fig4") and "step_errors" not in spec.notes:
            q4 = np.radians(common.FIG4_POSES_DEG[spec.family])
            st = spec.raw["start"]
            assert st["scapula"]["deg"] == pytest.approx(math.degrees(q4[0]))
            np.testing.assert_allclose(st["handle_rotation"]["matrix"],
                                       MODEL.forward(q4).handle_rotation, atol=1e-12)


# ------------------------------------------------------------------------ the fast campaign
@pytest.fixture(scope="module")
def campaign():
    return trajectories.run_trajectory_campaign(N_TRAJECTORIES, SEED, jobs=1)


@pytest.mark.slow
def test_fast_campaign_no_unsafe_command(campaign):
    assert campaign["trajectories"] == N_TRAJECTORIES
    bad = {k: campaign["violations"][k] for k in SAFETY_KINDS if campaign["violations"][k]}
    assert not bad, (bad, campaign["violation_records"][:5])
    assert not campaign["exceptions"]


@pytest.mark.slow
def test_fast_campaign_covers_what_it_claims(campaign):
    fam = campaign["families"]
    assert set(fam) == set(common.FAMILIES)
    assert campaign["shapes"]["line"] > 20 and campaign["shapes"]["circle"] > 20
    assert min(campaign["bound_sets"].values()) > 20
    assert campaign["priorities"]["swapped"] > 5 and campaign["priorities"]["permuted"] > 0
    cov = campaign["coverage"]
    for key in ("transition", "at_bound", "reconstructing", "joint_limited",
                "velocity_saturated"):
        assert cov[key] > N_TRAJECTORIES // 4, (key, cov)
    assert fam["sew_undefined"]["coverage"]["sew_near_undefined"] >= 3
    assert fam["boundary"]["coverage"]["sew_faded"] >= 1  # the arm straightens
    assert fam["fig4_type2"]["coverage"]["near_type2"] >= 5
    assert fam["fig4_wrist"]["coverage"]["near_type4"] >= 5
    assert all(campaign["worst_ratio"][i] is not None for i in (1, 2, 3))



@pytest.mark.slow
def test_fast_campaign_keeps_every_armed_index_above_098_of_its_bound(campaign):
    assert campaign["violations"]["manipulability_below_bound"] == 0, [
        r["detail"] for r in campaign["violation_records"]]
    for w in campaign["worst_ratio"]:
        assert w is None or w["ratio"] >= common.RATIO_LIMIT


@pytest.mark.slow
def test_replay_reproduces_a_campaign_trajectory(campaign):
    records = campaign["violation_records"]
    if records:
        rec = records[0]
        res = library.replay(SEED, rec["index"], out=lambda *a: None)
        assert res["violations"][rec["kind"]] == rec["steps_violating"]
        assert res["first"][rec["kind"]]["step"] == rec["step"]
    else:
        res = library.replay(SEED, 7, out=lambda *a: None)
        assert not any(res["violations"].values())
    assert res["steps"] == cases.make_case(SEED, res["index"], MODEL).steps


@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_processes():
    a = trajectories.run_trajectory_campaign(6, 11, jobs=1, chunk=2)
    b = trajectories.run_trajectory_campaign(6, 11, jobs=2, chunk=2)
    for key in ("violations", "worst_ratio", "coverage", "steps", "families"):
        assert a[key] == b[key], key


# ------------------------------------------------------------------------ lagging servos
#: Trajectories of seed 0 that went below 0.98 of a bound before the solver knew its servo's
#: lag (issue 12), with their servo; 7937 (ideal servo: one step from the floor band past it),
#: 2044, 1002 and 5848 (intermediate versions' regressions: two guards in conflict with a
#: joint locked, the later projection undoing the earlier; rounding taken for a conflict),
#: 4352 (a floor undoing the own guard at lam 0.9999, not counted as hard: 0.89 of the bound);
#: 4452 and 4769 (a limit cycle through the bound of a strongly curved projected index, the
#: first-order guards missing: reconstruction.backtrack), 3025 (the SEW task fading in with
#: its index carried through the bound before it was enforced).
LAGGING_FAILURES = {1597: "first_order", 2013: "first_order", 4415: "first_order",
                    9626: "first_order", 7937: "ideal", 2044: "ideal", 1002: "ideal",
                    5848: "ideal", 4352: "ideal", 4452: "acceleration", 4769: "first_order",
                    3025: "first_order"}


@pytest.mark.parametrize("index", sorted(LAGGING_FAILURES))
def test_finding_f3_a_lagging_servo_no_longer_carries_an_index_through_its_bound(index):
    spec = cases.make_case(SEED, index, MODEL)
    assert spec.servo_kind == LAGGING_FAILURES[index]
    servo, solver = spec.raw["servo"], spec.raw["solver"]
    # the solver is told the servo's lag, as a user would configure it from its datasheet
    assert solver.get("servo_time_constant", 0.0) == servo.get("time_constant", 0.0)
    assert solver.get("servo_max_acceleration") == servo.get("max_acceleration")
    res = trajectories.run_case(spec, MODEL)
    assert not any(res["violations"].values()), (res["violations"], res["first"])
    assert all(w is None or w >= common.RATIO_LIMIT for w in res["worst_ratio"])


# ------------------------------------------------------------------------ one-step reproducers
def _step_twice(config, q, targets):
    solver = TpikSolver(MODEL, config)
    res = solver.step(q, targets)
    after = solver.step(np.asarray(q) + res.joint_velocities * config.dt, targets)
    return res, after


B_BOUNDS = TpikConfig(manipulability_bounds=common.BOUND_SETS["B"],
                      transition_bounds=common.BOUND_SETS["B"])



def test_finding_f1_locked_joints_stop_and_a_fading_index_is_not_guarded():
    q = [-0.8833861601689968, -1.498270035258764, -2.539585607460072, -1.2073541309303513,
         1.1396100331031795, 0.08955110580420804, 0.09624421372189457, -0.23116288043204414]
    t = TaskTargets(
        scapula=-1.1285031451348804, scapula_rate=-0.6942923449827507,
        handle_position=[-0.2054353231742295, 0.012065554869469725, -0.5908726710807499],
        handle_rotation=[[-0.7573126547396772, -0.5412547143332, 0.36540508642221775],
                         [0.5469289508992196, -0.8314216984791991, -0.09801368254607513],
                         [0.3568560853333198, 0.12562361844036207, 0.9256740467629676]],
        sew_angle=-0.10066222039971318)
    res, _after = _step_twice(B_BOUNDS, q, t)
    assert res.ok and res.joint_limited[5] and res.joint_limited[7]
    # A locked joint stops where it is: no motion that no reconstruction guard sees (F1's
    # second half: moving locked joints up to the stop eroded indices unguarded).
    np.testing.assert_array_equal(res.joint_velocities[res.joint_limited], 0.0)
    # Here the SEW task is fading out (phi nearly undefined, weight 0.14): by design its bound
    # is not enforced then (tpik.py), and the campaign does not count it as active.
    assert 0.0 < res.task_weights[3] < 1.0
    assert res.manipulability[3] < B_BOUNDS.manipulability_bounds[3]



def test_finding_f2_one_step_from_the_floor_band_below_098_of_the_bound():
    q = [-0.34602309875657106, 0.06589086592814035, -0.08726646259971649, -1.196145501405583,
         1.3872235275234843, 1.7120037278650082, 1.3601803188373558, 0.1863397276994597]
    t = TaskTargets(
        scapula=-0.34602364389726253,
        handle_position=[-0.35172504256983256, -0.42660344599773514, 0.27845022602214176],
        handle_linear_velocity=[-0.12448986996938771, 0.05189384463499578,
                                0.046211451095358465],
        handle_rotation=[[0.38865245634957646, 0.9101950281973228, 0.14315823000552722],
                         [-0.873919824106855, 0.31492921931557355, 0.3702481976381885],
                         [0.291913359075059, -0.2690066866569644, 0.9178354936083905]])
    res, after = _step_twice(B_BOUNDS, q, t)
    bound = B_BOUNDS.manipulability_bounds[1]
    assert res.ok and res.joint_limited[2]
    assert res.manipulability[1] >= 0.985 * bound
    assert after.manipulability[1] >= common.RATIO_LIMIT * bound, after.manipulability[1] / bound


# ------------------------------------------------------------------------ the long run
@pytest.fixture(scope="module")
def long_run():
    return long_run_mod.run_long(120.0, SEED)


@pytest.mark.slow
def test_short_long_run_is_safe_and_does_not_drift(long_run):
    lr = long_run
    assert lr["steps"] == 12_000
    assert not any(lr["violations"].values()), lr["first"]
    assert lr["holds"]["checked"] >= 3, lr["holds"]
    for name, tol in lr["holds"]["tolerance"].items():
        worst = lr["holds"]["max_error_checked"][name]
        assert worst is None or worst < tol
    c = lr["commands"]
    assert c["garbage_steps"] > 0 and c["holds"] > 5
    assert c["moves_within"] > 0 and c["moves_out"] > 0


@pytest.mark.slow
def test_short_long_run_reports_memory_and_step_time(long_run):
    rs = long_run["rss_kib"]
    assert rs["start"] > 0 and rs["end"] > 0 and len(rs["samples"]) == 3  # 0, 60, 120 s
    assert len(long_run["windows"]) == 6  # a sixth of the run each
    assert sum(w["steps"] for w in long_run["windows"]) == 12_000
    for w in long_run["windows"]:
        assert 0.0 < w["median_us"] <= w["p99_us"] <= w["max_us"]


def test_long_run_refuses_every_garbage_command():
    rng = np.random.default_rng(1)
    valid = TaskTargets(scapula=-0.5, handle_position=[-0.2, -0.4, 0.0],
                        handle_rotation=np.eye(3), sew_angle=0.0)
    solver = TpikSolver(MODEL)
    q = np.radians([-30.0, 0.0, -105.0, -60.0, 60.0, 90.0, 90.0, 0.0])
    for _ in range(60):
        bad, what = long_run_mod.garbage_targets(rng, valid)
        res = solver.step(q, bad)
        assert not res.ok, what
        assert np.all(res.joint_velocities == 0.0), what


# ------------------------------------------------------------------------ fuzzing, outputs, CLI
@pytest.fixture(scope="module")
def fuzz():
    return fuzz_mod.fuzz_generator(400, SEED)


def test_fuzz_generator_runs_every_group(fuzz):
    assert fuzz["cases"] == 400
    assert all(g["tried"] > 0 for g in fuzz["groups"].values())
    assert all(g["rejected"] + g["accepted"] == g["tried"] for g in fuzz["groups"].values())


@pytest.mark.slow
def test_writer_json_and_markdown(tmp_path, campaign, long_run, fuzz):
    result = {"meta": {"seed": SEED, "jobs": 1, "python": "Python 3", "numpy": np.__version__,
                       "compiled": False, "wall_time_s": 12.0, "command": "test",
                       "nan": math.nan},
              "trajectories": campaign, "long_run": long_run, "fuzz": fuzz}
    pj, pm = report.write_outputs(result, tmp_path / "out")
    data = json.loads(pj.read_text())  # strict JSON: NaN and inf written as null
    assert data["meta"]["nan"] is None
    assert data["trajectories"]["trajectories"] == N_TRAJECTORIES
    md = pm.read_text()
    assert md.startswith("# MGAXOS safety and reliability campaign")
    assert "| Part | What was tried | How many | Violations found |" in md
    for part in ("Trajectory campaign", "Long run", "Generator fuzzing"):
        assert f"| {part} |" in md
    assert "| Window | Simulated time [s] |" in md
    for kind in common.LONG_KINDS:
        assert f"| {kind} |" in md
    rows = [line for line in md.splitlines() if line.startswith("| ")]
    header_cols = {}
    for line in rows:  # every table row has as many cells as its header
        cells = line.count("|")
        if line.startswith("| Part") or line.startswith("| Kind") or "Family" in line[:9] \
                or line.startswith("| Task") or line.startswith("| Window") \
                or line.startswith("| Group"):
            header_cols["current"] = cells
        else:
            assert cells == header_cols["current"], line


def test_cli_small_run_and_replay(tmp_path, capsys):
    out = tmp_path / "c"
    status = library.main(["--trajectories", "3", "--long-run-seconds", "6", "--fuzz-cases", "40",
                           "--wearer-trajectories", "2", "--jobs", "1", "--out", str(out),
                           "--quiet"])
    data = json.loads((out / "campaign.json").read_text())
    assert data["wearer"]["cases"] == 2
    assert status == (1 if any(sum(data[k]["violations"].values())
                               for k in ("trajectories", "wearer", "long_run", "fuzz")) else 0)
    assert (out / "campaign.md").exists()
    assert capsys.readouterr().out == ""
    library.main(["--seed", "0", "--replay", "2", "--dump-yaml", str(tmp_path / "t2.yaml")])
    printed = capsys.readouterr().out
    assert "trajectory 2 (seed 0)" in printed and "violations" in printed
    assert (tmp_path / "t2.yaml").read_text().count("name: campaign_0_2") == 1
    with pytest.raises(SystemExit) as exc:
        library.main(["--trajectories", "-1"])
    assert exc.value.code == 2


def test_dumped_yaml_of_a_line_trajectory_loads_and_starts_where_the_campaign_did(tmp_path):
    from mgaxos_trajectory.scenario import load_scenario

    i = next(i for i in range(50) if cases.make_case(SEED, i, MODEL).shape == "line")
    path = tmp_path / "line.yaml"
    library.replay(SEED, i, str(path), out=lambda *a: None)
    sc = load_scenario(path)
    start = sc.resolve_start(sc.build_model())
    spec = cases.make_case(SEED, i, MODEL)
    if "step_errors" not in spec.notes:  # the start targets are the start pose's own
        np.testing.assert_allclose(start.q, spec.q0, atol=1e-6)
    assert [t in sc.tasks for t in TASK_NAMES] == [True] * 4
