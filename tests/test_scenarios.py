"""Issue 4 acceptance properties of scenarios A and B, read from the runner's own outputs.

Each scenario is run once per module (A: 45 s simulated, B: 7 s with its variants off).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from mgaxos_trajectory.scenario import load_scenario, parse_scenario
from mgaxos_trajectory.sim.runner import BOUND_TOLERANCE, run_scenario, summarize

CONFIG = Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def run_a():
    log = run_scenario(load_scenario("A", CONFIG))
    return log, summarize(log)


@pytest.fixture(scope="module")
def run_b():
    log = run_scenario(load_scenario("B", CONFIG))
    return log, summarize(log)


def _finite_everywhere(log) -> bool:
    arrays = [log.q, log.q_meas, log.qd_cmd, log.qd_meas, log.p, log.R, log.vscale,
              log.solve_time]
    arrays.append(log.m[:, log.active])
    arrays.append(log.phi[~np.isnan(log.phi)])
    return all(np.all(np.isfinite(a)) for a in arrays) and bool(np.all(log.ok))


def _joint_limits_respected(log) -> None:
    lim = log.model.limits
    assert np.all(np.abs(log.qd_cmd) <= lim.max_velocity + 1e-12)
    assert np.all(np.abs(log.qd_meas) <= lim.max_velocity + 1e-12)
    assert np.all(log.q >= lim.lower - 1e-12) and np.all(log.q <= lim.upper + 1e-12)


# --------------------------------------------------------------------------- scenario A
def test_a_no_nan_and_joint_limits(run_a):
    log, s = run_a
    assert _finite_everywhere(log)
    assert s["all_finite"]
    _joint_limits_respected(log)
    assert s["max_joint_speed"] <= 1.0


def test_a_pure_minus_y_until_the_bound(run_a):
    log, _ = run_a
    k2 = log.bound_reached_index()[1]
    assert k2 is not None, "m2 never reached its bound"
    p, p0 = log.p, log.p[0]
    np.testing.assert_allclose(p0, [-0.2, -0.4, 0.0], atol=1e-9)
    assert np.max(np.abs(p[:k2, 0] - p0[0])) < 1e-3  # no x motion
    assert np.max(np.abs(p[:k2, 2] - p0[2])) < 1e-3  # no z motion
    assert np.all(np.diff(p[:k2, 1]) <= 1e-12)  # monotonically forward
    # exact tracking (feed-forward + K e) until m2 enters its transition region
    kt = int(np.flatnonzero(log.m[:, 1] <= 0.04)[0])
    assert np.max(np.linalg.norm(p[:kt] - log.p_cmd[:kt], axis=1)) < 1e-5
    # the reach limit: |p_h - S| ~ 0.70 m
    assert np.linalg.norm(p[k2] - log.points[k2, 1]) == pytest.approx(0.70, abs=0.01)


def test_a_at_the_boundary_the_handle_stops_and_slides(run_a):
    log, s = run_a
    k2 = log.bound_reached_index()[1]
    m2 = log.m[:, 1]
    assert np.min(m2) >= 0.0196
    assert s["min_manipulability_ratio"][1] >= 0.98
    after = slice(k2, None)
    assert log.t[-1] - log.t[k2] > 10.0, "the run must go well past the reach limit"
    # the command goes on (> 10 cm further) but the handle does not advance (< 2 mm)...
    assert log.p_cmd[k2, 1] - log.p_cmd[-1, 1] > 0.10
    assert np.ptp(log.p[after, 1]) < 2e-3
    # ...it stays on the boundary (m2 at its bound) and slides along it (moves in x-z)
    assert np.all(m2[after] <= BOUND_TOLERANCE * 0.02 + 1e-12)
    assert np.linalg.norm(log.p[-1, [0, 2]] - log.p[k2, [0, 2]]) > 5e-4
    # the other tasks are unaffected: rotation, SEW and scapula held
    assert s["max_rotation_error"] < 0.01
    assert s["max_sew_error"] < 0.01
    assert np.max(np.abs(log.q[:, 0] - math.radians(-30.0))) < 1e-6


def test_a_summary_bound_time(run_a):
    _, s = run_a
    t2 = s["bound_reached_time"][1]
    assert 29.0 < t2 < 34.0  # 1 cm/s from 0.4 m to the ~0.7 m reach
    assert s["bound_reached_time"][0] is None and s["bound_reached_time"][2] is None


# --------------------------------------------------------------------------- scenario B
def test_b_no_nan_and_joint_limits(run_b):
    log, _ = run_b
    assert _finite_everywhere(log)
    _joint_limits_respected(log)


def test_b_start_is_below_the_fig4_pose(run_b):
    log, _ = run_b
    q2 = np.radians([-17.0, 0.0, -15.0, -58.8, 90.0, 90.0, 90.0, 0.0])
    fk = log.model.forward(q2)
    up = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(log.p[0], fk.handle_position - 0.2 * up, atol=1e-9)
    np.testing.assert_allclose(log.p_cmd[-1], fk.handle_position + 0.1 * up, atol=1e-9)
    np.testing.assert_allclose(log.R_cmd[-1], fk.handle_rotation, atol=1e-12)
    assert math.degrees(log.phi[0]) == pytest.approx(-92.0, abs=1e-6)


def test_b_task2_reaches_its_bound_then_leaves_the_vertical_line(run_b):
    log, _ = run_b
    k2 = log.bound_reached_index()[1]
    assert k2 is not None, "m2 never reached its bound"
    horiz = np.linalg.norm(log.p[:, :2] - log.p[0, :2], axis=1)
    assert horiz[k2:].max() > 0.01  # deviates from the vertical line by > 1 cm
    ratio = log.m[k2:, 1] / 0.02
    assert ratio.min() >= 0.98 and ratio.max() <= 1.05  # while m2 stays at the bound


def test_b_manipulability_never_below_098_of_a_bound(run_b):
    _, s = run_b
    for i in (1, 2, 3):
        assert s["min_manipulability_ratio"][i] >= 0.98, (i, s["min_manipulability_ratio"])




def test_b_rotation_error_grows_only_in_task3_transition_region(run_b):
    log, _ = run_b
    b3, w3 = log.bounds[2], log.transition_bounds[2]
    inside = np.flatnonzero(log.m[:, 2] <= b3 + w3)
    k3 = int(inside[0]) if inside.size else log.n
    assert np.nanmax(log.rotation_error()[:k3]) < 1e-3


def test_b_sew_angle_held_within_half_a_degree(run_b):
    log, _ = run_b
    assert np.nanmax(np.abs(np.degrees(log.phi) + 92.0)) <= 0.5


def test_b_bound_times_reported(run_b):
    """The times compared with the paper's 1.7 s (task 3) and 3.5 s (task 2)."""
    _, s = run_b
    assert len(s["bound_reached_time"]) == 4
    assert s["bound_reached_time"][0] is None  # no bound on task 1
    assert set(s["bound_reached_time_by_tolerance"]) == {"1.001", "1.01", "1.02", "1.05"}
    assert s["transition_entered_time"][1] is not None


# --------------------------------------------------------------------------- runner
def _short(name: str, duration: float, **servo) -> object:
    raw = yaml.safe_load((CONFIG / f"scenario_{name}.yaml").read_text())
    raw = copy.deepcopy(raw)
    raw["duration"] = duration
    raw.pop("variants", None)
    raw.pop("paper", None)  # its compare list names variants
    raw["servo"].update(servo)
    return parse_scenario(raw, source=f"{name}-short")


def test_runner_is_closed_loop_on_the_measurement():
    sc = _short("B", 1.0, noise_std=1e-4, velocity_noise_std=1e-3, seed=3)
    log1, log2 = run_scenario(sc), run_scenario(sc)
    assert np.max(np.abs(log1.q_meas - log1.q)) > 1e-5  # the solver saw noisy positions
    np.testing.assert_array_equal(log1.qd_cmd, log2.qd_cmd)  # seeded: repeatable
    assert np.max(np.linalg.norm(log1.p - log1.p_cmd, axis=1)) < 2e-3


def test_runner_with_a_first_order_servo():
    sc = _short("A", 2.0, time_constant=0.02, rate_hz=500.0)
    log = run_scenario(sc)
    assert _finite_everywhere(log)
    assert np.max(np.linalg.norm(log.p - log.p_cmd, axis=1)) < 1e-3


def test_runner_preallocates_and_shortens():
    sc = _short("A", 45.0)
    log = run_scenario(sc, steps=50)
    assert log.n == 50 and log.q.shape == (50, 8) and log.m.shape == (50, 4)
    np.testing.assert_allclose(log.t[:3], [0.0, 0.01, 0.02])


def test_runner_reports_its_wall_time(run_a):
    """The loop's wall time (a figure, not a timed assertion) is in summary.json."""
    log, s = run_a
    assert s["wall_time_s"] == log.wall_time_s > float(np.sum(log.solve_time)) > 0.0
