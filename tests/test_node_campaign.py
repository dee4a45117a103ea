"""Unit tests of the node campaign's pure helpers (mgaxos_campaigns.node_*; no ROS
needed), and a smoke run of the campaign itself where ROS 2 Jazzy and the built packages are
available."""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mgaxos_campaigns import node_cases, node_measure, node_report
from mgaxos_campaigns.ros import node_campaign
from mgaxos_kinematics.control import (
    CommandRejected,
    build_tpik_settings,
    command_to_targets,
    tpik_param_specs,
)
from mgaxos_kinematics.limits import JointLimits
from mgaxos_kinematics.node_params import ParameterError, merge_parameters

# command_to_targets' norm of a 1e300 vector overflows to inf (and is then rejected, as it must)
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")

NOW_NS = 1_797_000_000_123_456_789
TARGET = np.array([-0.3, -0.45, -0.1])
DECOY = np.array([-0.25, -0.4, -0.15])


# ============================================================================ statistics
def test_summarize_figures_and_scale():
    s = node_measure.summarize(range(1, 101), scale=2.0)
    assert s["n"] == 100
    assert s["min"] == 2.0 and s["max"] == 200.0
    assert s["median"] == pytest.approx(101.0)
    assert s["p99"] == pytest.approx(2.0 * np.percentile(np.arange(1, 101), 99))
    assert s["mean"] == pytest.approx(101.0)


def test_summarize_ignores_non_finite_and_handles_empty():
    assert node_measure.summarize([1.0, math.nan, None, math.inf, 3.0])["n"] == 2
    empty = node_measure.summarize([])
    assert empty["n"] == 0 and empty["median"] is None and empty["p99"] is None


def test_rate_from_stamps_periodic_and_unsorted():
    stamps = [10.0 + 0.01 * k for k in range(101)]
    r = node_measure.rate_from_stamps(stamps[::-1])
    assert r["n"] == 101
    assert r["rate_hz"] == pytest.approx(100.0)
    assert r["window_s"] == pytest.approx(1.0)
    assert r["period_ms"]["median"] == pytest.approx(10.0)
    assert r["rate_at_median_period_hz"] == pytest.approx(100.0)


def test_rate_from_stamps_shows_a_missed_cycle():
    stamps = [0.01 * k for k in range(200) if k != 100]  # one cycle missing
    r = node_measure.rate_from_stamps(stamps)
    assert r["period_ms"]["max"] == pytest.approx(20.0)
    assert r["rate_hz"] == pytest.approx(198 / 1.99)
    assert node_measure.rate_within(r["rate_hz"], 100.0)


def test_rate_from_stamps_too_few():
    for stamps in ([], [1.0], [2.0, 2.0]):
        r = node_measure.rate_from_stamps(stamps)
        assert r["rate_hz"] is None and r["period_ms"]["n"] == 0


def test_rate_within():
    assert node_measure.rate_within(95.0, 100.0)
    assert node_measure.rate_within(110.0, 100.0)
    assert not node_measure.rate_within(89.9, 100.0)
    assert not node_measure.rate_within(None, 100.0)
    assert not node_measure.rate_within(800.0, 1000.0)


def test_velocity_problem():
    vmax = JointLimits().max_velocity
    assert node_measure.velocity_problem([0.5] * 8, vmax) is None
    assert node_measure.velocity_problem([1.0] * 8, vmax) is None  # at the limit
    assert node_measure.velocity_problem([1.0 + 1e-12] * 8, vmax) is None  # within the slack
    assert "over the limit" in node_measure.velocity_problem([0.0] * 7 + [1.01], vmax)
    assert node_measure.velocity_problem([0.0] * 7 + [math.nan], vmax) == "non-finite"
    assert node_measure.velocity_problem([0.0] * 7 + [-math.inf], vmax) == "non-finite"
    assert "not 8" in node_measure.velocity_problem([0.0] * 7, vmax)
    assert node_measure.velocity_problem(["a"] * 8, vmax) == "not numbers"


def test_first_matching_skips_older_and_non_matching_records():
    R = node_measure.VelocityRecord
    recs = [R(100, 110, False), R(200, 210, True), R(300, 310, False), R(400, 410, True)]
    assert node_measure.first_matching(recs, 150, True) == 1
    assert node_measure.first_matching(recs, 150, False) == 2
    assert node_measure.first_matching(recs, 200, True) == 3  # strictly later than the publish
    assert node_measure.first_matching(recs, 0, True, start=2) == 3
    assert node_measure.first_matching(recs, 400, True) is None


def test_measure_latency_matches_each_command_with_its_velocity():
    """A fake tpik: each command is answered 2 ms later (source) and received 3 ms later,
    except every third HOLD, which is never answered (a miss)."""
    import threading

    records, lock, sent = [], threading.Lock(), []

    def send(move: bool) -> int:
        t = 1_000_000_000 + 10_000_000 * len(sent)
        sent.append(move)
        with lock:  # a stale record of the other kind first: must be skipped
            records.append(node_measure.VelocityRecord(t + 1_000_000, t + 1_000_000, not move))
            if move or len(sent) % 6:
                records.append(node_measure.VelocityRecord(t + 2_000_000, t + 3_000_000, move))
        return t

    e2e, in_node, count, missed = node_measure.measure_latency(
        send, records, lock, 0.05, lambda: 0.0, min_samples=12, timeout=0.002)
    assert count == len(sent) >= 12 and count % 2 == 0 and sent[:2] == [True, False]
    assert missed == sum(1 for i, move in enumerate(sent, 1) if not move and i % 6 == 0) >= 2
    assert len(e2e) == len(in_node) == count - missed
    assert e2e == pytest.approx([3.0] * len(e2e)) and in_node == pytest.approx([2.0] * len(e2e))


def test_log_line_bound():
    assert node_measure.log_line_bound(5, 3.0) == 5 * 4
    assert node_measure.log_line_bound(5, 3.2) == 5 * 5
    assert node_measure.log_line_bound(1, 0.0) == 1
    assert node_measure.log_line_bound(3, 2.0, period_s=0.5) == 3 * 5


# ============================================================================ commands
def test_stamp_round_trip_including_negative():
    msg = node_cases.blank_command()
    for t in (0, 1, NOW_NS, -5_000_000_000, -1):
        node_cases.set_stamp(msg, t)
        assert 0 <= msg.header.stamp.nanosec < 1_000_000_000
        assert node_cases.stamp_ns(msg) == t


def test_valid_and_hold_commands_are_accepted():
    limits = JointLimits()
    cmd = command_to_targets(
        node_cases.valid_command(node_cases.blank_command(), NOW_NS, TARGET), limits)
    assert cmd.active["position"] and not cmd.is_hold
    np.testing.assert_allclose(cmd.targets.handle_position, TARGET)
    hold = command_to_targets(node_cases.hold_command(node_cases.blank_command(), NOW_NS), limits)
    assert hold.is_hold


@pytest.mark.parametrize("category", node_cases.HOSTILE_CATEGORIES)
def test_every_hostile_category_is_rejected(category):
    rng = random.Random(category)
    fields = set()
    for k in range(200):
        msg = node_cases.hostile_command(node_cases.blank_command, category, rng, now_ns=NOW_NS + k,
                                 last_valid_ns=NOW_NS, position=TARGET, decoy=DECOY)
        field = node_cases.expected_rejection(msg, NOW_NS * 1e-9)
        assert field is not None, f"{category} accepted: {msg}"
        with pytest.raises(CommandRejected):
            command_to_targets(msg, JointLimits(), previous_stamp=NOW_NS * 1e-9)
        fields.add(field)
    assert fields


def test_stale_commands_aim_at_the_decoy():
    rng = random.Random(1)
    for _ in range(50):
        msg = node_cases.hostile_command(node_cases.blank_command, "stale_stamp", rng,
                                         now_ns=NOW_NS, last_valid_ns=NOW_NS, position=TARGET,
                                         decoy=DECOY)
        assert node_cases.stamp_ns(msg) <= NOW_NS - 1000
        p = msg.handle_position
        np.testing.assert_allclose([p.x, p.y, p.z], DECOY)
        assert node_cases.expected_rejection(msg, NOW_NS * 1e-9) == "header.stamp"


def test_unknown_hostile_category():
    with pytest.raises(ValueError, match="unknown"):
        node_cases.hostile_command(node_cases.blank_command, "polite", random.Random(0),
                                   now_ns=NOW_NS, last_valid_ns=NOW_NS, position=TARGET,
                                   decoy=DECOY)


def test_hostile_schedule():
    sched = node_cases.hostile_schedule(node_cases.blank_command, random.Random(3), seconds=2.0,
                                start_ns=NOW_NS + 10**9, reference_ns=NOW_NS,
                                position=TARGET, decoy=DECOY)
    assert len(sched) == 2000
    offsets = [c.offset_s for c in sched]
    assert offsets == sorted(offsets) and offsets[-1] == pytest.approx(2.0)
    valid = [c for c in sched if c.category == "valid"]
    assert len(valid) == 100
    assert all(c.rejected_field is None for c in valid)
    assert all(c.rejected_field is not None for c in sched if c.category != "valid")
    stamps = [node_cases.stamp_ns(c.msg) for c in valid]
    assert stamps == sorted(stamps) and stamps[0] > NOW_NS
    assert {c.category for c in sched} == {"valid", *node_cases.HOSTILE_CATEGORIES}
    # in order, the node's own validation accepts exactly the valid ones
    previous = NOW_NS * 1e-9
    for c in sched:
        try:
            previous = command_to_targets(c.msg, JointLimits(), previous_stamp=previous).stamp
        except CommandRejected:
            assert c.category != "valid"
        else:
            assert c.category == "valid"


def test_hostile_schedule_is_reproducible():
    def build():
        return node_cases.hostile_schedule(node_cases.blank_command, random.Random(9), seconds=0.2,
                                   start_ns=NOW_NS, reference_ns=NOW_NS - 10**9,
                                   position=TARGET, decoy=DECOY)
    a, b = build(), build()
    assert [c.category for c in a] == [c.category for c in b]
    assert [c.rejected_field for c in a] == [c.rejected_field for c in b]


# ============================================================================ parameters
@pytest.fixture(scope="module")
def tpik_values():
    return build_tpik_settings({"allow_out_of_range": True}).values


def test_bad_parameter_requests_are_all_invalid(tpik_values):
    specs = tpik_param_specs()
    names = {s.name for s in specs}
    reqs = node_cases.bad_parameter_requests(tpik_values, random.Random(5), 300)
    assert len(reqs) == 300
    services = [r["service"] for r in reqs]
    assert services.count("set_parameters") == services.count("set_parameters_atomically")
    kinds = {"wrong type": 0, "NOT_SET": 0, "undeclared": 0, "mixed": 0, "value": 0}
    for r in reqs:
        changes = r["changes"]
        assert changes and r["what"]
        if any(v is node_cases.NOT_SET for v in changes.values()):
            kinds["NOT_SET"] += 1  # refused by rclpy: a statically typed parameter
            continue
        if set(changes) - names:
            kinds["undeclared"] += 1  # refused by rclpy (ParameterNotDeclaredException)
            continue
        if r["what"].startswith("wrong type"):
            kinds["wrong type"] += 1  # refused by rclpy's type check (statically typed)
            (name, value), = changes.items()
            spec = next(s for s in specs if s.name == name)
            assert _ros_type(value) != spec.type_name, (name, value)
            continue
        kinds["mixed" if r["what"].startswith("mixed") else "value"] += 1
        with pytest.raises(ParameterError):
            build_tpik_settings(merge_parameters(specs, tpik_values, changes))
    assert all(n > 0 for n in kinds.values()), kinds


def _ros_type(value) -> str:
    """The ROS parameter type rclpy gives a Python value (as ParamSpec.type_name)."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if all(isinstance(v, float) for v in value):
        return "double_array"
    return "other_array"


def test_mixed_requests_carry_good_changes_that_alone_are_valid(tpik_values):
    specs = tpik_param_specs()
    reqs = node_cases.bad_parameter_requests(tpik_values, random.Random(11), 200)
    mixed = [r for r in reqs if r["good"]]
    assert len(mixed) > 10
    for r in mixed:
        assert r["service"] == "set_parameters_atomically"
        assert r["what"].startswith("mixed")
        good = {k: r["changes"][k] for k in r["good"]}
        build_tpik_settings(merge_parameters(specs, tpik_values, good))  # valid alone
        assert set(r["changes"]) - set(good)  # and something bad with them
    assert all(not r["good"] for r in reqs if r["service"] == "set_parameters")


# ============================================================================ the report
def _report():
    v = node_report.Violation("hostile", "something | odd", "detail", "do this")
    return {
        "meta": {"date": "2026-12-14", "ros_distro": "jazzy", "rmw": "rmw_cyclonedds_cpp",
                 "domain_id": 82, "python": "3.11", "numpy": "1.24", "numba": False,
                 "cpus": 2, "duration_s": 60, "wall_time_s": 99.0,
                 "load_average_start": [0.5, 0.4, 0.3], "load_average_end": [1.5, 1, 1]},
        "cases": [
            {"name": "hostile", "tried": "NaN, inf", "count": 3000,
             "violations": [v.as_dict()], "figures": "1000 msg/s", "x": np.float64(math.nan)},
            {"name": "params", "tried": "bad sets", "count": 40, "violations": [],
             "figures": "0 changed", "n": np.int64(3), "flag": np.bool_(True),
             "marker": node_cases.NOT_SET},
        ],
        "performance": [{
            "rate_hz": 100.0,
            "rate": node_measure.rate_from_stamps([0.01 * k for k in range(100)]),
            "solve_ms": node_measure.summarize([0.8, 0.9]),
            "latency_e2e_ms": node_measure.summarize([5.0, 6.0, 7.0]),
            "latency_in_node_ms": node_measure.summarize([4.0, 5.0]),
        }],
        "notes": ["a note"],
    }


def test_render_markdown():
    md = node_report.render_markdown(_report())
    lines = md.splitlines()
    header = "| case | what was tried | how many | violations | figures |"
    assert header in lines
    row = next(line for line in lines if line.startswith("| hostile"))
    assert row == "| hostile | NaN, inf | 3000 | 1 | 1000 msg/s |"
    assert "| params | bad sets | 40 | 0 | 0 changed |" in lines
    perf = next(line for line in lines if line.startswith("| 100 |"))
    assert "| 100.0 |" in perf and "6.000" in perf
    assert "Violations: 1." in md
    assert "something \\| odd" not in row  # in the list, not the table
    assert "- **hostile**: something | odd (detail). Reproducer: do this" in lines
    assert "- a note" in lines
    assert "load average 0.50 at the start, 1.50 at the end" in md


def test_render_markdown_escapes_pipes_in_cells():
    rep = _report()
    rep["cases"][0]["figures"] = "a | b"
    md = node_report.render_markdown(rep)
    assert "| a \\| b |" in md


def test_write_report(tmp_path):
    jpath, mpath = node_report.write_report(tmp_path / "out", _report())
    data = json.loads(jpath.read_text())
    assert data["cases"][0]["x"] == "nan"
    assert data["cases"][1]["n"] == 3 and data["cases"][1]["flag"] is True
    assert data["cases"][1]["marker"] == "NOT_SET"
    assert mpath.read_text() == node_report.render_markdown(_report())


def test_main_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        node_campaign.main(["--out", str(tmp_path), "--duration", "0"])
    with pytest.raises(SystemExit):
        node_campaign.main(["--out", str(tmp_path), "--cycles", "0"])


# ============================================================================ smoke (ROS)
def _ros_ready() -> str | None:
    try:
        import rclpy  # noqa: F401
        from ament_index_python.packages import get_package_prefix

        import mgaxos_msgs.msg  # noqa: F401
    except ImportError as exc:
        return f"ROS 2 / built packages not importable ({exc})"
    for pkg, exe in (("mgaxos_kinematics", "tpik_node"), ("mgaxos_servo_sim", "servo_sim_node"),
                     ("mgaxos_trajectory", "trajectory_generator_node")):
        try:
            path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
        except Exception as exc:  # PackageNotFoundError
            return f"{pkg} not installed ({exc})"
        if not path.exists():
            return f"{path} missing"
    return None


@pytest.mark.skipif(_ros_ready() is not None, reason=str(_ros_ready()))
def test_smoke_run_under_ros(tmp_path):
    env = {**os.environ, "ROS_DOMAIN_ID": os.environ.get("MGAXOS_CAMPAIGN_DOMAIN_ID", "83")}
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "mgaxos_campaigns.ros.node_campaign", "--out", str(tmp_path),
         "--duration", "8", "--cycles", "1", "--domain-id", env["ROS_DOMAIN_ID"]],
        env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads((tmp_path / "node_campaign.json").read_text())
    assert (tmp_path / "node_campaign.md").is_file()
    names = {c["name"] for c in report["cases"]}
    assert {"rate_100", "latency_100", "stop_100", "hostile", "params", "servo_kill",
            "generator_kill", "rate_1k", "latency_1k", "stop_1k"} <= names
    assert report["meta"]["error"] is None
    assert report["meta"]["discovery_range"] == "LOCALHOST"
    assert "cyclonedds-localhost.xml" in report["meta"]["cyclonedds_uri"]
    unsafe = [v for c in report["cases"] for v in c["violations"]
              if v["what"] == "unsafe velocity"]
    assert unsafe == []
    assert [p["rate_hz"] for p in report["performance"]] == [100.0, 1000.0]
    assert time.monotonic() - t0 < 300
