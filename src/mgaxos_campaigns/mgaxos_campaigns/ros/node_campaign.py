"""Node-level reliability campaign (issue 6): hostile input, faults, latency and rate.

    python3 -m mgaxos_campaigns.ros.node_campaign --out DIR [--duration S] [--cycles N]
        [--domain-id 82] [--seed 0]

Run it under ROS 2 Jazzy after ``colcon build`` and ``source install/setup.bash``. It starts
its own ``tpik``, ``servo_sim`` and ``trajectory_generator`` processes (the installed
executables, with the parameter files of ``share/mgaxos_trajectory/config``), talks to them from
one rclpy node of its own, kills and restarts them, and writes

* ``DIR/node_campaign.json``: every figure, every violation with a reproducer;
* ``DIR/node_campaign.md``: the table (what was tried, how many, violations, figures);
* ``DIR/logs/*.log``: the output of every node process it started.

DDS stays on this host: before rclpy is imported the environment is set as scripts/env.sh
sets it (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, Cyclone DDS with the loopback-only
profile ``cyclonedds-localhost.xml``, multicast off), in a domain of its own (``--domain-id``,
default 82); the campaign refuses to run without that profile. The child processes inherit it.

``--duration`` [s] is the time budget of the timed phases (rate windows, latency, stop cycles,
hostile stream); the kill/restart cycles (``--cycles`` of each) and the probes add a fixed
~10 s per cycle. The long versions of the launch tests (src/*/test/test_*faults_launch.py):

=====================  ====================================================================
rate_100, rate_1k      achieved TPIK rate (``rate_hz`` 100 and 1000) while tracking a moving
                       command stream; from the TpikStatus header stamps (node clock)
latency_100, _1k       command-in -> velocity-out latency (method below)
stop_100, stop_1k      ``tpik/stop`` while the arm moves: every velocity command published
                       after the stop's zero command (the node publishes it before it sends
                       the response) must be zero until ``tpik/resume``, by DDS source
                       timestamp; delay request -> that zero, against one control period
hostile                malformed/hostile TaskCommands at ~1 kHz (NaN, inf, non-unit and zero
                       quaternions, huge targets and rates, joint-1 limits, wrong frame ids,
                       bad and stale stamps) interleaved with a valid command at 50 Hz
params                 bursts of bad SetParameters / SetParametersAtomically requests and
                       mixed good+bad atomic sets: all rejected, every parameter unchanged
servo_kill             SIGKILL of servo_sim while tracking: zero velocity within the joint
                       state timeout, state HOLD_STALE_JOINT_STATES; restart (at the last
                       measured position): tracking resumes
generator_kill         SIGKILL of trajectory_generator during a goal move: command timeout
                       -> HOLD_STALE_COMMAND, zero velocity, the arm stays put
tpik_sigterm           probe: SIGTERM to tpik while tracking: its last velocity command must
                       be zero (it says so: "used on stop and on shutdown")
tpik_sigkill           probe: SIGKILL of tpik: the servo watchdog stops the joints
stamp probes           a negative stamp and a far-future stamp (see the report)
=====================  ====================================================================

**Latency, as measured.** The campaign alternates a *move* command (handle position 1 cm from
the arm, alternating sides) and a *HOLD* command (no task active), each published once, after
the previous one's effect was seen. ``t_pub`` = ``time.time_ns()`` just before ``publish()``
(also the command's header stamp). The velocity command *produced by* it is the first one on
``mgaxos/velocity_controller/commands`` whose DDS source timestamp is later than ``t_pub``
and which matches it (non-zero after a move, all zeros after a HOLD): every earlier one still
shows the previous command. ``e2e`` = its reception timestamp in the campaign process
minus ``t_pub`` (command transport + wait for the next control tick + solve + velocity
transport + the take here: rmw_cyclonedds_cpp stamps "reception" when the message is taken,
and the campaign's recorder takes every ``POLL_PERIOD`` = 2 ms, so up to 2 ms of it is the
recorder's); ``in_node`` = its source timestamp (the tpik node's publish) minus ``t_pub``.
Both clocks are this host's system clock (MessageInfo timestamps of rmw_cyclonedds_cpp).

**The recorder is polled.** Velocity commands and statuses come at 1 kHz each; taken through
an rclpy executor, each message cost the campaign ~0.3 ms of Python (a wait-set rebuild), the
recorder took ~75 % of a core and starved the nodes it measured (2-core host). Its
subscriptions live on a node that is never spun; a thread takes what queued every 2 ms
(:mod:`mgaxos_campaigns.ros.campaign_rig`). Each rate case reports the CPU of tpik,
servo_sim and the campaign process over its window. The
wait for the tick is uniform in [0, 1/rate] (random pauses between samples decorrelate the
phase), so the median is about half a period plus transport.

The pure helpers (statistics, rates, latency matching: ``node_measure``; hostile commands and
bad parameter sets: ``node_cases``; the report: ``node_report``) need neither rclpy nor a ROS
installation and are unit-tested in tests/test_node_campaign.py. The campaign's rclpy node is
:mod:`mgaxos_campaigns.ros.campaign_rig`, imported only when the campaign runs.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import node_faults, node_phases
from ..node_phases import _Campaign
from ..node_processes import _loopback_environment
from ..node_report import _has_numba, render_markdown, write_report

__all__ = ["main", "run"]


def run(out_dir: Path, duration: float, cycles: int, domain_id: int, seed: int) -> dict:
    """Run the whole campaign (needs ROS 2 and the built packages); returns the report."""
    env = _loopback_environment(domain_id)
    os.environ.update(env)
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.pop("ROS_STATIC_PEERS", None)
    t_wall = time.monotonic()
    load_start = os.getloadavg()
    out_dir.mkdir(parents=True, exist_ok=True)
    from .campaign_rig import _Rig  # rclpy: only when the campaign runs

    rig = _Rig(out_dir, env, seed)
    camp = _Campaign(rig, duration, cycles)
    exit_codes: dict[str, Any] = {}
    error = None
    try:
        camp.start_system()
        node_phases.rate(camp, "rate_100", 100.0, camp.budget(0.08, 2.0), 100.0)
        r100, s100 = camp.cases[-1]["rate"], camp.cases[-1]["solve_ms"]
        e100, n100 = node_phases.latency(camp, "latency_100", 100.0, camp.budget(0.12, 2.0))
        node_phases.stop_cycles(camp, "stop_100", 100.0, max(3, int(camp.budget(0.12) / 0.35)))
        node_faults.hostile(camp, camp.budget(0.2, 2.0))
        node_faults.params(camp, max(20, int(camp.budget(0.05) * 40)))
        node_faults.servo_kill(camp, cycles)
        node_faults.generator_kill(camp, cycles)
        # 1 kHz: the tpik node's rate_hz set at run time (joint states at servo_sim.yaml's
        # 100 Hz), then also the joint states at 1 kHz (a stress variant)
        (res,) = rig.set_params("set_parameters", {"rate_hz": 1000.0})
        if not res.successful:
            raise RuntimeError(f"rate_hz 1000 refused: {res.reason}")
        camp.tpik_rate = 1000.0
        node_phases.rate(camp, "rate_1k", 1000.0, camp.budget(0.08, 2.0), 100.0)
        r1k, s1k = camp.cases[-1]["rate"], camp.cases[-1]["solve_ms"]
        e1k, n1k = node_phases.latency(camp, "latency_1k", 1000.0, camp.budget(0.1, 2.0))
        node_phases.stop_cycles(camp, "stop_1k", 1000.0, max(3, int(camp.budget(0.04) / 0.3)))
        rig.set_params("set_parameters", {"publish_rate_hz": 1000.0}, node="servo_sim")
        node_phases.rate(camp, "rate_1k_js1k", 1000.0, camp.budget(0.06, 2.0), 1000.0)
        rig.set_params("set_parameters", {"publish_rate_hz": 100.0}, node="servo_sim")
        node_faults.tpik_signal(camp, signal.SIGTERM, "tpik_sigterm_1k")
        camp.tpik_rate = 100.0
        camp.ensure_tpik()
        node_faults.tpik_signal(camp, signal.SIGTERM, "tpik_sigterm_100")
        node_faults.tpik_signal(camp, signal.SIGKILL, "tpik_sigkill_100")
        node_faults.stamp_probes(camp)
        camp.performance = [
            {"rate_hz": 100.0, "rate": r100, "solve_ms": s100, "latency_e2e_ms": e100,
             "latency_in_node_ms": n100},
            {"rate_hz": 1000.0, "rate": r1k, "solve_ms": s1k, "latency_e2e_ms": e1k,
             "latency_in_node_ms": n1k},
        ]
    except Exception as exc:  # report what was done, then fail
        error = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        exit_codes = rig.shutdown()
        report = _report(camp, duration, domain_id, seed, time.monotonic() - t_wall,
                         exit_codes, error, load_start)
        write_report(out_dir, report)
    return report


def _report(camp: _Campaign, duration, domain_id, seed, wall, exit_codes, error,
            load_start=(math.nan,) * 3) -> dict:
    has_numba = _has_numba()
    notes = list(camp.notes)
    notes.append("Latency: move/HOLD commands published one at a time; the velocity command "
                 "produced is the first one with a later DDS source timestamp that matches "
                 "(non-zero / all zeros); e2e = its take time here (the recorder polls every "
                 "2 ms) - publish time, in node = its source time - publish time (module "
                 "docstring).")
    notes.append("Rate: from TpikStatus header stamps (the tpik node's clock) while tracking a "
                 "moving 100 Hz command stream.")
    if error:
        notes.append(f"The campaign stopped early: {error}")
    return {
        "meta": {
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "duration_s": duration, "cycles": camp.cycles, "seed": seed,
            "wall_time_s": wall, "domain_id": domain_id,
            "ros_distro": os.environ.get("ROS_DISTRO", "?"),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "?"),
            "discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "?"),
            "cyclonedds_uri": os.environ.get("CYCLONEDDS_URI", ""),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": has_numba, "cpus": os.cpu_count(),
            "load_average_start": list(load_start), "load_average_end": list(os.getloadavg()),
            "exit_codes_at_end": exit_codes, "error": error,
        },
        "cases": camp.cases,
        "performance": camp.performance,
        "violations": sum(len(c["violations"]) for c in camp.cases),
        "notes": notes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m mgaxos_campaigns.ros.node_campaign",
        description="Node-level reliability campaign under ROS 2 (loopback DDS only).")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--duration", type=float, default=90.0,
                        help="time budget of the timed phases [s] (default 90)")
    parser.add_argument("--cycles", type=int, default=3,
                        help="kill/restart cycles of the servo and of the generator (default 3)")
    parser.add_argument("--domain-id", type=int, default=82, help="ROS_DOMAIN_ID (default 82)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.cycles < 1:
        parser.error("--duration must be > 0 and --cycles >= 1")

    def _terminate(signum, frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _terminate)
    report = run(args.out, args.duration, args.cycles, args.domain_id, args.seed)
    print(render_markdown(report))
    print(f"[node_campaign] wrote {args.out / 'node_campaign.json'} and "
          f"{args.out / 'node_campaign.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
