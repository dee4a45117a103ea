"""The wearer campaign of the library campaign (mgaxos_campaigns.wearer_cases and
wearer_trajectories; issue 23): a simulated person drives the arm in wearer mode through a
lagging servo, every step checked with the commanded trajectories' definitions.

The full run is ``mgaxos-campaign --wearer-trajectories 500`` (docs/safety.md); here a small
seeded batch must be safe, a case must replay exactly, and the checks must catch faults
planted in the controller (a campaign that could not fail would prove nothing). The bigger
batch is marked ``slow``.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from mgaxos_campaigns import common, library, report, wearer_cases, wearer_trajectories
from mgaxos_kinematics.tpik import TpikSolver
from mgaxos_servo_sim.wearer import LENGTH_NAMES

SEED = 0
N_SMALL = 10
MODEL = common.campaign_model()
LIM = MODEL.limits
UNSAFE = [k for k in wearer_trajectories.WEARER_KINDS if k != "manipulability_below_bound"]


@pytest.fixture(scope="module")
def batch():
    return wearer_trajectories.run_wearer_campaign(N_SMALL, SEED, jobs=1)


@pytest.fixture(scope="module")
def results():
    """The per-case results of the batch's first cases (run again, in this process)."""
    return {i: wearer_trajectories.run_wearer_case(wearer_cases.make_wearer_case(SEED, i, MODEL),
                                                   MODEL) for i in (1, 6)}


# ------------------------------------------------------------------------ the cases
def test_wearer_cases_are_a_pure_function_of_seed_and_index():
    a = wearer_cases.make_wearer_case(SEED, 7, MODEL)
    b = wearer_cases.make_wearer_case(SEED, 7, MODEL)
    assert json.dumps(report._jsonable(a.describe())) == json.dumps(report._jsonable(b.describe()))
    np.testing.assert_array_equal(a.q0, b.q0)
    c = wearer_cases.make_wearer_case(SEED, 8, MODEL)
    d = wearer_cases.make_wearer_case(SEED + 1, 7, MODEL)
    assert not np.array_equal(a.q0, c.q0) and not np.array_equal(a.q0, d.q0)


def test_wearer_cases_draw_what_the_campaign_claims():
    specs = [wearer_cases.make_wearer_case(SEED, i, MODEL) for i in range(80)]
    assert {s.family for s in specs} == set(wearer_cases.WEARER_FAMILIES)
    fig4 = {name: np.radians(common.FIG4_POSES_DEG[name]) for name in common.FIG4_POSES_DEG}
    for s in specs:
        assert wearer_cases.MIN_STEPS <= s.steps <= wearer_cases.MAX_STEPS
        assert LIM.contains(s.q0, with_margin=True)
        for c in s.couplings.values():
            assert 1000.0 <= c["stiffness"] <= 10000.0
            assert 0.005 <= c["damping"] / c["stiffness"] <= 0.015
        assert 0.0 <= s.servo_lag <= 0.02 and s.servo["time_constant"] == s.servo_lag
        err = dict(zip(LENGTH_NAMES, s.length_error, strict=True))
        if s.family == "past_reach":  # a longer arm than the exoskeleton's
            assert 0.003 <= err["upper_arm"] <= 0.008 and 0.003 <= err["forearm"] <= 0.008
        else:
            assert max(abs(e) for e in err.values()) <= 0.005
        if s.family == "wall":
            assert len(s.fixtures) == 1 and s.fixtures[0]["type"] == "wall"
        if s.family.startswith("fig4"):
            # every reach ends at or runs through the pose's handle position, in its posture
            kin = MODEL.evaluate(fig4[s.family][None])
            p4 = kin.handle_position[0]
            reaches = [g for g in s.intention.segments if g.type == "reach"]
            ends = [np.asarray(g.to) for g in reaches]
            p0 = MODEL.evaluate(s.q0[None]).handle_position[0]
            through = [np.linalg.norm(np.cross(e - p0, p4 - p0)) / max(np.linalg.norm(e - p0),
                                                                       1e-9) for e in ends]
            assert min(min(np.linalg.norm(e - p4) for e in ends), min(through)) < 1e-6
            np.testing.assert_allclose(reaches[-1].rotation, kin.handle_rotation[0], atol=1e-9)
    assert any(s.effects for s in specs) and not all(s.effects for s in specs)
    assert {s.bound_set for s in specs} == {"A", "B"}
    assert {s.priority_kind for s in specs} == {"default", "swapped"}
    assert any(s.fixtures for s in specs if s.family == "reach")


# ------------------------------------------------------------------------ the small batch
def test_small_batch_no_unsafe_command(batch):
    assert batch["cases"] == N_SMALL and not batch["exceptions"]
    for k in UNSAFE:
        assert batch["violations"][k] == 0, (k, batch["violation_records"])


def test_small_batch_keeps_every_armed_index_above_098_of_its_bound(batch):
    assert batch["violations"]["manipulability_below_bound"] == 0, batch["violation_records"]
    armed = [w for w in batch["worst_ratio"][1:] if w is not None]
    assert armed and min(w["ratio"] for w in armed) >= common.RATIO_LIMIT


def test_small_batch_is_not_vacuous(batch):
    """The wearer took the arm to its bounds, into a wall and to its joint stops."""
    cov = batch["coverage"]
    assert cov["reconstructing"] and cov["held"] and cov["wall_blocked"]
    assert cov["joint_limited"] and cov["velocity_saturated"]
    assert batch["drawn"]["walls"] and batch["drawn"]["sensor_effects"]
    fam = batch["families"]
    assert sum(f["cases"] for f in fam.values()) == N_SMALL
    assert all(batch["passivity"][k] is not None for k in ("min_port_energy",
                                                            "max_damping_factor"))


def test_replay_reproduces_a_case(batch, results, capsys):
    again = wearer_trajectories.run_wearer_case(wearer_cases.make_wearer_case(SEED, 6, MODEL),
                                                MODEL)
    for key in ("violations", "worst_ratio", "worst_ratio_step", "figures", "coverage"):
        assert again[key] == results[6][key], key
    assert library.main(["--seed", str(SEED), "--wearer-replay", "1"]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("wearer case 1 (seed 0): ")
    assert f"figures = {json.dumps(report._jsonable(results[1]['figures']))}" in printed


def test_report_has_the_wearer_table(batch, tmp_path):
    pj, pm = report.write_outputs({"meta": {"seed": SEED}, "wearer": batch}, tmp_path)
    data = json.loads(pj.read_text())
    assert data["wearer"]["cases"] == N_SMALL
    text = pm.read_text()
    assert "| Wearer campaign |" in text and "## Wearer campaign" in text
    assert "--wearer-replay" in text and "hard_stop_contact" in text


# ------------------------------------------------------------------------ planted faults
class _Planted:
    """A controller whose commands are changed: ``fault(k, qd) -> qd`` at step k."""

    def __init__(self, ctl, fault):
        self._ctl, self._fault, self._k = ctl, fault, 0

    def step(self, *args):
        r = self._ctl.step(*args)
        qd = self._fault(self._k, r.joint_velocities.copy())
        r.tpik = dataclasses.replace(r.tpik, joint_velocities=qd)
        self._k += 1
        return r


def _run_planted(index, fault):
    spec = wearer_cases.make_wearer_case(SEED, index, MODEL)
    spec = dataclasses.replace(spec, steps=min(spec.steps, 200))
    return wearer_trajectories.run_wearer_case(spec, MODEL,
                                               wrap_controller=lambda c: _Planted(c, fault))


def test_the_checks_catch_an_over_limit_and_a_non_finite_command():
    vmax = LIM.max_velocity

    def fault(k, qd):
        if k == 30:
            qd[2] = 1.5 * vmax[2]
        elif k == 40:
            qd[5] = math.nan
        return qd

    res = _run_planted(1, fault)
    assert res["violations"]["speed_above_limit"] == 1
    assert res["first"]["speed_above_limit"]["step"] == 30
    assert res["violations"]["non_finite_velocity"] == 1
    assert res["first"]["non_finite_velocity"]["step"] == 40


def test_the_checks_catch_a_drive_into_a_hard_stop():
    vmax = LIM.max_velocity

    def fault(k, qd):
        qd[7] = vmax[7]  # the last joint driven at full speed, whatever the wearer does
        return qd

    res = _run_planted(1, fault)
    assert res["violations"]["command_past_safe_stop"] > 0
    assert res["violations"]["hard_stop_contact"] > 0


def test_the_checks_catch_an_index_pulled_through_its_bound():
    """Without task reconstruction the wearer pulls the arm straight: m2 below 0.98 of its
    bound (the same cases are safe with it: the batches above)."""
    def no_reconstruction(ctl):
        cfg = dataclasses.replace(ctl.solver.config, reconstruction=False)
        ctl.solver = TpikSolver(MODEL, cfg)
        return ctl

    pulled = []
    for i in range(60):
        spec = wearer_cases.make_wearer_case(SEED, i, MODEL)
        if spec.family not in ("boundary", "past_reach") or spec.priority_kind != "default":
            continue
        res = wearer_trajectories.run_wearer_case(spec, MODEL, wrap_controller=no_reconstruction)
        pulled.append(res["violations"]["manipulability_below_bound"])
        if pulled[-1]:
            assert min(w for w in res["worst_ratio"] if w is not None) < common.RATIO_LIMIT
            break
    assert pulled and pulled[-1] > 0, pulled


# ------------------------------------------------------------------------ slow
@pytest.mark.slow
def test_bigger_batch_is_safe_and_independent_of_the_processes():
    big = wearer_trajectories.run_wearer_campaign(80, SEED + 1, jobs=2)
    assert not big["exceptions"]
    assert not any(big["violations"].values()), big["violation_records"]
    assert all(w is None or w["ratio"] >= common.RATIO_LIMIT for w in big["worst_ratio"])
    one = wearer_trajectories.run_wearer_campaign(6, SEED + 1, jobs=1)
    two = wearer_trajectories.run_wearer_campaign(6, SEED + 1, jobs=2, chunk=3)
    for key in ("violations", "worst_ratio", "coverage", "passivity", "families"):
        assert one[key] == two[key], key
