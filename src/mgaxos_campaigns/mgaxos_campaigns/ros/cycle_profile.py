"""Where the tpik node's control cycle spends its time under ROS 2 (issue 12).

    python3 -m mgaxos_campaigns.ros.cycle_profile [--seconds 8] [--rate-hz 1000]
        [--domain-id 84] [--out DIR]

Run it under ROS 2 Jazzy after ``colcon build`` and ``source install/setup.bash``, on a host
with nothing else running. DDS stays on loopback as in the node campaign
(:mod:`.node_campaign`), in a domain of its own. Five measurements, one after the other, each for
``--seconds`` at ``--rate-hz``:

==============================  ==============================================================
sleep floor                     a plain Python loop sleeping to absolute deadlines (no ROS),
                                skipping missed ones as an rcl timer does: how late this host
                                wakes a sleeping process. No loop that sleeps between cycles
                                can be steadier on this host.
rclpy timer floor               an rclpy node with nothing but an empty rclpy timer, spun
                                by a SingleThreadedExecutor: rclpy's own CPU and jitter per
                                cycle when a timer drives it (two wait-set rebuilds a cycle).
run_node cycle loop floor       the same node with an empty control cycle run at its
                                deadlines by ``run_node``'s loop, as ``tpik_node`` runs its
                                cycle (one rebuild a cycle).
tpik node, rclpy timer          the tpik node (``TpikNode``, ``config/tpik.yaml``) in this
                                process, as composed into an executor (its own rclpy timer),
                                tracking the node campaign's moving 100 Hz command stream (a
                                child process) against a ``servo_sim`` process; its methods
                                wrapped with timers (:class:`.cycle_parts.PartTimer`).
tpik node, run_node cycle loop  the same, spun as its executable ``tpik_node`` spins it.
==============================  ==============================================================

Before them, the start-up of ``tpik_node`` (the installed executable) to its first velocity
command, cold (numba's cache empty: ``NUMBA_CACHE_DIR`` a new directory, so the kernels are
compiled) and warm (the same directory again: the kernels are loaded).

The parts table divides the tpik process's CPU over the window by its control cycles: each
wrapped part, then *the rest* (CPU minus the top-level parts): rclpy's executor rebuilding its
wait set every spin, Cyclone DDS's threads in this process, and the wrappers themselves
(~1 us a call). The CPU of servo_sim and of the stream over the same window is in the notes:
the node campaign runs these and its own recorder beside tpik on the same cores.

Writes ``DIR/cycle_profile.json`` and ``.md`` with ``--out``; prints the Markdown.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cycle_parts import deadline_loop, late_periods, measurement, render
from ..node_processes import _config_dir, _loopback_environment, _Proc
from ..node_report import _has_numba, _jsonable

__all__ = ["main", "run"]


def _sleep_floor(seconds: float, rate_hz: float) -> dict[str, Any]:
    t0, c0 = time.monotonic(), time.process_time()
    starts = deadline_loop(seconds, 1.0 / rate_hz)
    row = measurement("sleep floor: Python loop, no ROS", starts, time.process_time() - c0,
                      time.monotonic() - t0)
    row["late"] = late_periods(starts, 1.0 / rate_hz)
    return row


def run(seconds: float, rate_hz: float, domain_id: int, log_dir: Path) -> dict[str, Any]:
    """The five measurements (needs ROS 2 and the built packages); returns the report."""
    os.environ.update(_loopback_environment(domain_id))
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    from ament_index_python.packages import get_package_prefix

    from . import cycle_rig  # rclpy: only when the profile runs

    config = _config_dir()
    log_dir.mkdir(parents=True, exist_ok=True)
    load_start = os.getloadavg()
    rows = [_sleep_floor(seconds, rate_hz)]
    cycle_rig.init(["--ros-args", "--params-file", str(config / "tpik.yaml")])
    procs: dict[str, _Proc] = {}
    startup: dict[str, float | None] = {}
    try:
        tpik_exe = Path(get_package_prefix("mgaxos_kinematics")) / "lib/mgaxos_kinematics/tpik_node"
        with tempfile.TemporaryDirectory(prefix="mgaxos-numba-") as cache:
            for which in ("cold", "warm"):
                startup[which] = cycle_rig.startup(
                    [str(tpik_exe), "--ros-args", "--params-file", str(config / "tpik.yaml")],
                    Path(cache), log_dir / f"tpik-startup-{which}.log")
        rows.append(cycle_rig.executor_floor(seconds, rate_hz, loop=False))
        rows.append(cycle_rig.executor_floor(seconds, rate_hz, loop=True))
        servo = Path(get_package_prefix("mgaxos_servo_sim")) / "lib/mgaxos_servo_sim/servo_sim_node"
        procs["servo_sim"] = _Proc(
            "servo_sim", [str(servo), "--ros-args", "-r", "__node:=servo_sim", "--params-file",
                          str(config / "servo_sim.yaml")], dict(os.environ),
            log_dir / "servo_sim.log")
        procs["command stream"] = _Proc(
            "command stream",
            [sys.executable, "-m", __spec__.name, "--stream",
             str(2 * (seconds + cycle_rig.WARM_UP) + cycle_rig.TRACKING_TIMEOUT + 10.0)],
            dict(os.environ), log_dir / "stream.log")
        pids = {k: p.pid for k, p in procs.items()}
        tpik = [cycle_rig.tpik_cycle(seconds, rate_hz, pids, loop=False),
                cycle_rig.tpik_cycle(seconds, rate_hz, pids, loop=True)]
    finally:
        for p in procs.values():
            p.stop()
        cycle_rig.shutdown()
    rows += [t["row"] for t in tpik]
    notes = []
    for t in tpik:
        others = ", ".join(f"{k} {'n/a' if v is None else f'{100 * v:.0f}'}"
                           for k, v in t["other_cpu_fraction"].items())
        notes.append(f"{t['row']['name']}: state at the end {t['state']}; task commands "
                     f"rejected {t['rejected']}; CPU of the other processes meanwhile "
                     f"[% of a core]: {others}.")
    notes.insert(0, "tpik_node start-up, process start -> its first velocity command here: "
                    + ", ".join(f"{k} {'none' if v is None else f'{v:.2f} s'}"
                                for k, v in startup.items())
                    + " (cold: numba's cache empty, the kernels compiled; warm: loaded).")
    notes += ["Cycle stamps: the start of every TpikCore.tick (the control cycle takes the "
              "queued inputs first); the floors' stamps are their callbacks' starts.",
              "'periods > 1.5 periods' counts the periods longer than 1.5 nominal periods."]
    return {
        "meta": {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "seconds": seconds,
                 "rate_hz": rate_hz, "domain_id": domain_id,
                 "ros_distro": os.environ.get("ROS_DISTRO", "?"),
                 "rmw": os.environ.get("RMW_IMPLEMENTATION", "?"),
                 "python": platform.python_version(), "numpy": np.__version__,
                 "numba": _has_numba(), "cpus": os.cpu_count(),
                 "load_average_start": list(load_start),
                 "load_average_end": list(os.getloadavg())},
        "measurements": rows,
        "parts": {t["row"]["name"]: t["parts"] for t in tpik},
        "tpik": [{k: v for k, v in t.items() if k not in ("row", "parts")} for t in tpik],
        "startup_s": startup,
        "notes": notes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m mgaxos_campaigns.ros.cycle_profile",
        description="Where the tpik node's control cycle spends its time (loopback DDS only).")
    parser.add_argument("--seconds", type=float, default=8.0,
                        help="length of each measurement [s] (default 8)")
    parser.add_argument("--rate-hz", type=float, default=1000.0,
                        help="control rate [Hz] (default 1000)")
    parser.add_argument("--domain-id", type=int, default=84, help="ROS_DOMAIN_ID (default 84)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write cycle_profile.json/.md and the logs here")
    parser.add_argument("--stream", type=float, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.stream is not None:  # the command stream child process
        from . import cycle_rig

        return cycle_rig.stream(args.stream)
    if not (args.seconds > 0 and 0 < args.rate_hz <= 2000):
        parser.error("--seconds must be > 0 and --rate-hz in (0, 2000]")
    out = args.out or Path(f"/tmp/mgaxos-cycle-profile-{os.getpid()}")
    report = run(args.seconds, args.rate_hz, args.domain_id, out / "logs")
    text = render(report)
    print(text)
    if args.out is not None:
        import json

        (out / "cycle_profile.json").write_text(
            json.dumps(_jsonable(report), indent=2, allow_nan=False) + "\n")
        (out / "cycle_profile.md").write_text(text)
        print(f"[cycle_profile] wrote {out / 'cycle_profile.json'} and .md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
