"""Tests of the cycle profile's measuring parts (mgaxos_campaigns.cycle_parts; no ROS
needed) and a smoke run of the profile where ROS 2 Jazzy and the built packages are there."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mgaxos_campaigns import cycle_parts
from mgaxos_campaigns.cycle_parts import REST, PartTimer, deadline_loop, late_periods
from mgaxos_campaigns.ros import cycle_profile


class _Clock:
    """A fake clock [s]; ``sleep`` advances it by the request plus a planned overshoot."""

    def __init__(self, overshoots=()) -> None:
        self.t = 100.0
        self.overshoots = list(overshoots)

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt + (self.overshoots.pop(0) if self.overshoots else 0.0)


class _Loop:
    """A loop body whose parts take known times on the fake clock."""

    def __init__(self, clock: _Clock) -> None:
        self.clock = clock

    def step(self) -> None:
        self.clock.t += 0.002
        self.publish()

    def publish(self) -> None:
        self.clock.t += 0.001


def test_part_timer_counts_calls_nested_parts_and_the_rest():
    clock = _Clock()
    loop = _Loop(clock)
    timer = PartTimer(clock)
    timer.wrap(loop, "step", "step", "the step", top_level=True, stamps=True)
    timer.wrap(loop, "publish", "publish", "its publish")
    for _ in range(4):
        loop.step()
    rows = {r["part"]: r for r in timer.rows(cycles=4, cpu_seconds=0.020)}
    assert rows["step"]["calls"] == 4 and rows["publish"]["calls"] == 4
    assert rows["step"]["us_per_cycle"] == pytest.approx(3000.0)  # includes its publish
    assert rows["publish"]["us_per_call"] == pytest.approx(1000.0)
    # the rest: CPU minus the top-level parts only (the nested publish is inside step)
    assert rows[REST]["us_per_cycle"] == pytest.approx(5000.0 - 3000.0)
    assert rows["total"]["us_per_cycle"] == pytest.approx(5000.0)
    assert timer.stamps("step") == pytest.approx([100.0, 100.003, 100.006, 100.009])


def test_part_timer_reset_and_restore():
    clock = _Clock()
    loop = _Loop(clock)
    own = loop.publish
    loop.own = own  # an instance attribute, not a method
    timer = PartTimer(clock)
    timer.wrap(loop, "step", "step", top_level=True, stamps=True)
    timer.wrap(loop, "own", "own")
    loop.step()
    timer.reset()
    rows = {r["part"]: r for r in timer.rows(1, 0.0)}
    assert rows["step"]["calls"] == 0 and rows["step"]["us_per_call"] is None
    assert timer.stamps("step") == []
    timer.restore()
    assert "step" not in vars(loop)  # the class's method again
    assert loop.own is own
    with pytest.raises(ValueError):
        timer.rows(0, 1.0)


def test_part_timer_refuses_a_part_twice():
    timer = PartTimer(_Clock())
    loop = _Loop(_Clock())
    timer.wrap(loop, "step", "x")
    with pytest.raises(ValueError, match="wrapped already"):
        timer.wrap(loop, "publish", "x")


def test_a_part_that_raises_is_still_timed():
    clock = _Clock()
    timer = PartTimer(clock)

    class Boom:
        def go(self):
            clock.t += 0.5
            raise RuntimeError("boom")

    b = Boom()
    timer.wrap(b, "go", "go", top_level=True)
    with pytest.raises(RuntimeError):
        b.go()
    assert timer.rows(1, 1.0)[0]["us_per_cycle"] == pytest.approx(5e5)


def test_deadline_loop_runs_on_its_deadlines():
    clock = _Clock()
    starts = deadline_loop(0.0105, 0.001, clock=clock, sleep=clock.sleep)
    assert len(starts) == 10
    assert [round(s - 100.0, 6) for s in starts] == [round(0.001 * k, 6) for k in range(1, 11)]


def test_deadline_loop_skips_missed_deadlines_like_an_rcl_timer():
    # the 3rd sleep overshoots by 2.5 periods: the deadlines passed meanwhile are skipped, not
    # run back to back on the same inputs
    clock = _Clock(overshoots=[0.0, 0.0, 0.0025])
    starts = deadline_loop(0.0105, 0.001, clock=clock, sleep=clock.sleep)
    # the late cycle runs once at 5.5 ms; then the next deadline of the original grid, 6 ms
    assert [round(s - 100.0, 6) for s in starts] == [
        0.001, 0.002, 0.0055, 0.006, 0.007, 0.008, 0.009, 0.01]
    assert late_periods(starts, 0.001) == 1
    with pytest.raises(ValueError):
        deadline_loop(0.0, 0.001)


def test_late_periods():
    assert late_periods([0.0, 1.0, 2.0, 3.6, 4.6], 1.0) == 1
    assert late_periods([0.0], 1.0) == 0


def _report() -> dict:
    m = cycle_parts.measurement("tpik node (parts timed)", [0.0, 0.001, 0.002, 0.0045], 0.003,
                                0.0045)
    m["late"] = 1
    clock = _Clock()
    timer = PartTimer(clock)
    loop = _Loop(clock)
    timer.wrap(loop, "step", "step", "solve", top_level=True)
    timer.wrap(loop, "publish", "publish", "publish")
    loop.step()
    return {"meta": {"date": "2026-12-20 23:00:00", "ros_distro": "jazzy",
                     "rmw": "rmw_cyclonedds_cpp", "python": "3.11.2", "numpy": "1.24.2",
                     "numba": True, "cpus": 2, "load_average_start": [0.1, 0, 0],
                     "load_average_end": [0.2, 0, 0], "seconds": 8.0, "rate_hz": 1000.0},
            "measurements": [m], "parts": {"tpik node (parts timed)": timer.rows(1, 0.005)},
            "notes": ["a note"]}


def test_measurement_and_render():
    report = _report()
    m = report["measurements"][0]
    assert m["rate"]["rate_hz"] == pytest.approx(3 / 0.0045)
    assert m["cpu_us_per_cycle"] == pytest.approx(750.0)
    assert m["cpu_fraction"] == pytest.approx(0.003 / 0.0045)
    text = cycle_parts.render(report)
    assert "| tpik node (parts timed) | 666.7 | 1.000 / " in text
    assert "per control cycle: tpik node (parts timed)" in text
    assert "| solve | 3000.0 | 1 | 3000.0 |" in text
    assert "| &nbsp;&nbsp;publish | 1000.0 | 1 | 1000.0 |" in text  # nested: indented
    assert "| the rest: executor, DDS threads, timers | 2000.0 |" in text
    assert "- a note" in text


def test_main_rejects_bad_arguments():
    for argv in (["--seconds", "0"], ["--rate-hz", "0"], ["--rate-hz", "5000"]):
        with pytest.raises(SystemExit):
            cycle_profile.main(argv)


# ============================================================================ smoke (ROS)
def _ros_ready() -> str | None:
    try:
        import rclpy  # noqa: F401
        from ament_index_python.packages import get_package_prefix

        import mgaxos_msgs.msg  # noqa: F401

        exe = Path(get_package_prefix("mgaxos_servo_sim")) / "lib/mgaxos_servo_sim/servo_sim_node"
    except Exception as exc:  # ImportError, PackageNotFoundError
        return f"ROS 2 / built packages not available ({exc})"
    return None if exe.exists() else f"{exe} missing"


@pytest.mark.skipif(_ros_ready() is not None, reason=str(_ros_ready()))
def test_smoke_run_under_ros(tmp_path):
    domain = os.environ.get("MGAXOS_PROFILE_DOMAIN_ID", "84")
    proc = subprocess.run(
        [sys.executable, "-m", "mgaxos_campaigns.ros.cycle_profile", "--seconds", "1",
         "--rate-hz", "200", "--domain-id", domain, "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = json.loads((tmp_path / "cycle_profile.json").read_text())
    assert [m["name"].split(":")[0] for m in report["measurements"]] == [
        "sleep floor", "rclpy timer floor", "run_node cycle loop floor",
        "tpik node, rclpy timer (as composed)",
        "tpik node, run_node cycle loop (as tpik_node runs)"]
    assert all(m["rate"]["n"] > 10 for m in report["measurements"])
    assert len(report["parts"]) == 2
    for rows in report["parts"].values():
        parts = {p["part"]: p for p in rows}
        assert parts["tick"]["calls"] > 10 and parts["velocity_publish"]["calls"] > 10
        assert parts["total"]["us_per_cycle"] > parts["tick"]["us_per_cycle"] > 0
    assert all(0.0 < report["startup_s"][k] < 60.0 for k in ("cold", "warm"))
    for t in report["tpik"]:
        assert t["state"] == "TRACKING"
        assert set(t["other_cpu_fraction"]) == {"servo_sim", "command stream"}
