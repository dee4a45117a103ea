"""The fault phases of the node campaign: the hostile command stream, bad parameter requests,
SIGKILL of servo_sim and of trajectory_generator, SIGTERM/SIGKILL of tpik, and out-of-order
stamps. Each appends a case to the campaign (:class:`~.node_phases._Campaign`)."""

from __future__ import annotations

import math
import signal
import time
from collections import Counter

import numpy as np

from mgaxos_kinematics.control import BASE_FRAME_ID

from .node_cases import (
    HOSTILE_CATEGORIES,
    _circle,
    _set_xyz,
    bad_parameter_requests,
    hostile_schedule,
    valid_command,
)
from .node_measure import log_line_bound, rate_from_stamps, rate_within, summarize
from .node_phases import _Campaign, _Streamer
from .node_report import Violation, _fmt

REJECTION_LOG_TEXT = "rejected task command"


def _differs(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return not (a == b or (math.isnan(a) and math.isnan(b)))
    return a != b


def hostile(camp: _Campaign, seconds: float):
    """The ~1 kHz stream of hostile commands for ``seconds`` [s], a valid one every 20 ms: all
    rejected, tracking kept, log lines within the throttle's bound."""
    rig = camp.rig
    label = "hostile"
    target = camp.home + np.array([0.0, -0.03, 0.02])
    decoy = camp.home + np.array([0.05, 0.04, -0.05])
    # converge on the valid target while the stream is built; the stream's stamps start
    # when the valid stream stops (so they are newer than every command before them)
    with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
        time.sleep(1.0)
        reference_ns = rig.now_ns()  # every later valid command is newer
        margin = 0.5 + 200e-6 * 1000.0 * seconds  # building takes ~60 us a command
        while True:
            start_ns = rig.now_ns() + int(margin * 1e9)
            schedule = hostile_schedule(rig.TaskCommand, rig.rng, seconds=seconds,
                                        start_ns=start_ns, reference_ns=reference_ns,
                                        position=target, decoy=decoy)
            if rig.now_ns() < start_ns - 20_000_000:
                break
            margin *= 2.0
        time.sleep(max(0.0, (start_ns - rig.now_ns()) * 1e-9 - 0.015))
    lib_accepts = sorted({c.category for c in schedule
                          if c.category != "valid" and c.rejected_field is None})
    lib_rejects_valid = sum(1 for c in schedule
                            if c.category == "valid" and c.rejected_field is not None)
    with rig.lock:
        rejected0 = rig.last_status.rejected_commands
    sent, keys = Counter(), Counter()
    valid = 0
    late = []
    t0 = time.monotonic() + (start_ns - rig.now_ns()) * 1e-9  # start_ns on this clock
    for c in schedule:
        if c.category != "valid" and c.rejected_field is None:
            continue  # the validation would accept it: reported, not sent
        delay = t0 + c.offset_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            late.append(-delay)
        rig.cmd_pub.publish(c.msg)
        if c.category == "valid":
            valid += 1
        else:
            sent[c.category] += 1
            keys[c.rejected_field] += 1
    t1 = time.monotonic()
    rig.publish_valid(target)
    time.sleep(0.3)
    t_end = time.monotonic()
    n_hostile = sum(sent.values())
    sts = camp._window_statuses(t0, t1)
    with rig.lock:
        rejected1 = rig.last_status.rejected_commands
        js = [(m, q) for m, q, _ in rig.joint_states if t0 <= m <= t_end]
        logs = [r for r in rig.rosout if t0 <= r[0] <= t_end + 1.5
                and REJECTION_LOG_TEXT in r[2]]
    r = rate_from_stamps([s[1] for s in sts])
    not_tracking = [s for s in sts if s[2] != 3]
    errs = [float(np.linalg.norm(camp.rig.model.forward(q).handle_position - target))
            for _, q in js]
    counted = rejected1 - rejected0
    bound = log_line_bound(len(keys), t1 - t0 + 1.5)
    v = []
    if not rig.procs["tpik"].alive():
        v.append(Violation(label, "tpik process died"))
    if not rate_within(r["rate_hz"], 100.0):
        v.append(Violation(label, f"status rate {_fmt(r['rate_hz'], ' Hz', 1)} not within "
                           "10% of 100 Hz"))
    if not_tracking:
        v.append(Violation(label, f"{len(not_tracking)} of {len(sts)} statuses not TRACKING",
                           f"first: state {not_tracking[0][2]} {not_tracking[0][3]!r}"))
    if counted > n_hostile:
        v.append(Violation(label, f"rejected_commands grew by {counted}, more than the "
                           f"{n_hostile} hostile commands sent (valid ones rejected)"))
    if errs and max(errs) > 0.002:
        v.append(Violation(label, f"handle left the valid target by {max(errs) * 1e3:.2f} mm",
                           "a hostile command was accepted"))
    if len(logs) > bound or not logs:
        v.append(Violation(label, f"{len(logs)} rejection log lines (bound {bound}, >= 1)"))
    for cat in lib_accepts:
        v.append(Violation(label, f"the validation accepts a hostile {cat} command"))
    if lib_rejects_valid:
        v.append(Violation(label, f"the validation rejects {lib_rejects_valid} valid commands"))
    for u in camp._unsafe_since(t0):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    achieved = (n_hostile + valid) / (t1 - t0)
    dropped = n_hostile - counted
    fig = (f"{achieved:.0f} msg/s for {t1 - t0:.1f} s; rejected_commands +{counted} "
           f"({dropped} not seen: lost from the node's command queue while it was off the "
           f"CPU, or still in flight); status rate {_fmt(r['rate_hz'], ' Hz', 1)}; "
           f"{len(keys)} rejection fields, {len(logs)} log lines (bound {bound}); "
           f"handle error max {_fmt(max(errs) * 1e3 if errs else None, ' mm', 3)}")
    camp.case(label, "malformed TaskCommands (" + ", ".join(HOSTILE_CATEGORIES)
              + f") at ~1 kHz with a valid one every 20 ms; {valid} valid",
              n_hostile, v, fig, by_category=dict(sent), rejection_fields=dict(keys),
              rate=r, log_lines=len(logs), log_bound=bound, rejected_counted=counted,
              not_seen=dropped, send_late_ms=summarize(late, 1e3))


def params(camp: _Campaign, n: int):
    """``n`` bad SetParameters / SetParametersAtomically requests: all refused, no parameter
    changed; then a good atomic set applies whole."""
    rig = camp.rig
    label = "params"
    before = rig.param_snapshot()
    with rig.lock:
        st = rig.last_status
        bounds0 = (list(st.manipulability_bound), list(st.transition_bound))
    reqs = bad_parameter_requests(before, rig.rng, n)
    v: list[Violation] = []
    kinds = Counter()
    t0 = time.monotonic()
    with _Streamer(rig, _circle(camp.home)):
        for k, req in enumerate(reqs):
            kinds[req["service"]] += 1
            results = rig.set_params(req["service"], req["changes"])
            ok = [r.successful for r in results]
            if any(ok):
                v.append(Violation(label, f"request {k} accepted: {req['what']}",
                                   f"{req['service']} {req['changes']}",
                                   "ros2 service call /tpik/" + req["service"]))
        t1 = time.monotonic()
        after = rig.param_snapshot()
        with rig.lock:
            st = rig.last_status
            bounds1 = (list(st.manipulability_bound), list(st.transition_bound))
        changed = {k: (before.get(k), after.get(k)) for k in set(before) | set(after)
                   if _differs(before.get(k), after.get(k))}
        if changed:
            v.append(Violation(label, f"parameters changed by rejected requests: {changed}"))
        if bounds1 != bounds0:
            v.append(Violation(label, "the solver's bounds changed", f"{bounds0} -> {bounds1}"))
        # control: a good atomic set applies whole, and is restored
        good = {"gain": 9.0, "manipulability_bound.position": 0.03}
        res = rig.set_params("set_parameters_atomically", good)
        now = rig.param_snapshot()
        if not res[0].successful or any(now[k] != x for k, x in good.items()):
            v.append(Violation(label, "a good atomic set was not applied", str(res[0])))
        rig.set_params("set_parameters_atomically",
                       {k: before[k] for k in good})
    r = rate_from_stamps([s[1] for s in camp._window_statuses(t0, t1)])
    if not rate_within(r["rate_hz"], camp.tpik_rate):
        v.append(Violation(label, f"status rate {_fmt(r['rate_hz'], ' Hz', 1)} during the "
                           "burst"))
    for u in camp._unsafe_since(t0):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    mixed = sum(1 for q in reqs if q["what"].startswith("mixed"))
    fig = (f"{kinds['set_parameters']} SetParameters, {kinds['set_parameters_atomically']} "
           f"SetParametersAtomically ({mixed} mixed good+bad) in {t1 - t0:.1f} s; "
           f"{len(before)} parameters compared after: {len(changed)} changed; status rate "
           f"{_fmt(r['rate_hz'], ' Hz', 1)}")
    camp.case(label, "bad parameter requests: out of range, non-finite, wrong type, "
              "inconsistent sets, NOT_SET, undeclared names; then get all", len(reqs), v,
              fig, requests=[{**q, "changes": q["changes"]} for q in reqs[:50]])


def servo_kill(camp: _Campaign, cycles: int):
    """``cycles`` SIGKILLs of servo_sim while tracking: zero velocity within the joint state
    timeout, HOLD_STALE_JOINT_STATES, tracking again after a restart at the last position."""
    rig = camp.rig
    label = "servo_kill"
    js_timeout, period = 0.1, 1.0 / camp.tpik_rate
    v: list[Violation] = []
    detect, resume_s, restart_s = [], [], []
    t_start = time.monotonic()
    for i in range(cycles):
        side = 1.0 if i % 2 == 0 else -1.0
        tgt = camp.home + np.array([0.0, -0.02, 0.02 * side])
        with _Streamer(rig, _circle(tgt, 0.03, 2.0)):
            time.sleep(0.4)
            q_last = rig.q()
            t_kill, t_kill_ns = time.monotonic(), time.time_ns()
            rig.procs["servo_sim"].signal(signal.SIGKILL)
            rig.procs["servo_sim"].wait(5.0)
            time.sleep(0.6)
            # by the publishers' stamps (system clock), not by the arrival here
            settled_ns = t_kill_ns + int((js_timeout + 2 * period + 0.03) * 1e9)
            with rig.lock:
                js_after = [t for t in rig.js_stamp_ns if t > t_kill_ns]
                q_last = rig.joint_states[-1][1].copy() if rig.joint_states else q_last
                vel = [r for r in rig.velocities if r.source_ns > t_kill_ns]
            sts = [st for st in camp._window_statuses(t_kill - 1.0, time.monotonic())
                   if st[1] * 1e9 > settled_ns]
            late = [r for r in vel if r.source_ns > settled_ns and r.nonzero]
            first_zero = next((r.source_ns for r in vel if not r.nonzero), None)
            if js_after:
                v.append(Violation(label, f"cycle {i}: joint states after SIGKILL?"))
            if late:
                v.append(Violation(label, f"cycle {i}: {len(late)} non-zero velocity "
                                   "commands later than the joint state timeout"))
            if not sts or any(st[2] != 2 or "joint states" not in st[3] for st in sts):
                v.append(Violation(label, f"cycle {i}: not HOLD_STALE_JOINT_STATES "
                                   "throughout", str({st[2] for st in sts})))
            if first_zero is not None:
                detect.append((first_zero - t_kill_ns) * 1e-6)
            # restart where the arm is (a real arm does not jump back to its start pose)
            deg = [round(float(x), 6) for x in np.degrees(q_last)]
            n0 = rig.counts()[2]
            rig.start_servo(initial_position_deg=deg)
            t_restart = time.monotonic()
            if not rig.wait(lambda n0=n0: rig.counts()[2] > n0, 30.0):
                v.append(Violation(label, f"cycle {i}: servo did not come back"))
                continue
            t_js = time.monotonic()
            ok = rig.wait(lambda: rig.status_state() == 3, 2.0)
            if not ok:
                v.append(Violation(label, f"cycle {i}: no TRACKING after the restart"))
            else:
                resume_s.append((time.monotonic() - t_js) * 1e3)
            time.sleep(0.5)
            with rig.lock:
                moved = [m for m, r in zip(rig.vel_mono, rig.velocities, strict=True)
                         if m > t_js and r.nonzero]
            if not moved:
                v.append(Violation(label, f"cycle {i}: the arm did not move after restart"))
            restart_s.append(t_js - t_restart)
    camp.go_home()
    for u in camp._unsafe_since(t_start):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    sd, sr = summarize(detect), summarize(resume_s)
    fig = (f"kill -> first zero velocity median/max {_fmt(sd['median'], '', 1)}/"
           f"{_fmt(sd['max'], ' ms', 1)} (joint state timeout 100 ms); first joint state "
           f"after restart -> TRACKING median {_fmt(sr['median'], ' ms', 1)}; process "
           f"restart {_fmt(summarize(restart_s)['median'], ' s', 1)}")
    camp.case(label, "SIGKILL servo_sim while tracking a moving command; restart it at the "
              "last measured position", cycles, v, fig, kill_to_zero_ms=sd,
              restart_to_tracking_ms=sr)


def generator_kill(camp: _Campaign, cycles: int):
    """``cycles`` SIGKILLs of trajectory_generator during a 4 cm goal move: command timeout ->
    HOLD_STALE_COMMAND, zero velocity, the arm stays put."""
    rig = camp.rig
    label = "generator_kill"
    timeout, period = 0.2, 1.0 / camp.tpik_rate
    v: list[Violation] = []
    detect, drift = [], []
    t_start = time.monotonic()
    for i in range(cycles):
        rig.publish_hold()  # the previous cycle's command must not linger
        gen = rig.start_generator()
        ok = rig.wait(lambda: any(
            n.endswith("trajectory_generator") for n in rig.node.get_node_names()), 30.0)
        time.sleep(0.5)
        here = rig.handle()
        goal = rig.TaskCommand()
        goal.header.frame_id = BASE_FRAME_ID
        p = here + np.array([0.0, 0.04 if i % 2 else -0.04, 0.0])
        _set_xyz(goal.handle_position, p)
        goal.handle_position_active = True
        with rig.lock:
            c0 = len(rig.commands_seen)
        for _ in range(10):  # until the generator's subscription has matched
            rig.goal_pub.publish(goal)
            if rig.wait(lambda c0=c0: len(rig.commands_seen) > c0 + 5, 0.3):
                break
        ok = ok and rig.wait(lambda: rig.status_state() == 3, 2.0)
        time.sleep(0.3)
        with rig.lock:
            moving = bool(rig.velocities) and rig.velocities[-1].nonzero
        if not ok or not moving:
            v.append(Violation(label, f"cycle {i}: the goal move did not start"))
        t_kill, t_kill_ns = time.monotonic(), time.time_ns()
        gen.signal(signal.SIGKILL)
        gen.wait(5.0)
        time.sleep(0.6)
        settled_ns = t_kill_ns + int((timeout + 2 * period + 0.03) * 1e9)
        with rig.lock:
            vel = [r for r in rig.velocities if r.source_ns > t_kill_ns]
            q_hold = [q for (_, q, _), t in zip(rig.joint_states, rig.js_stamp_ns,
                                                strict=True)
                      if t > settled_ns + 50_000_000]
        sts = [st for st in camp._window_statuses(t_kill - 1.0, time.monotonic())
               if st[1] * 1e9 > settled_ns]
        late = [r for r in vel if r.source_ns > settled_ns and r.nonzero]
        first_zero = next((r.source_ns for r in vel if not r.nonzero), None)
        if late:
            v.append(Violation(label, f"cycle {i}: {len(late)} non-zero velocity commands "
                               "after the command timeout"))
        if not sts or any(st[2] != 1 for st in sts):
            v.append(Violation(label, f"cycle {i}: not HOLD_STALE_COMMAND throughout",
                               str({st[2] for st in sts})))
        if first_zero is not None:
            detect.append((first_zero - t_kill_ns) * 1e-6)
        if len(q_hold) > 1:
            drift.append(float(np.max(np.abs(q_hold[-1] - q_hold[0]))))
            if drift[-1] > 1e-9:
                v.append(Violation(label, f"cycle {i}: the arm moved {drift[-1]:.3g} rad "
                                   "while holding"))
    for u in camp._unsafe_since(t_start):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    camp.go_home()
    sd = summarize(detect)
    fig = (f"kill -> first zero velocity median/max {_fmt(sd['median'], '', 1)}/"
           f"{_fmt(sd['max'], ' ms', 1)} (command timeout 200 ms); joint drift while "
           f"holding max {_fmt(max(drift) if drift else None, ' rad', 3)}")
    camp.case(label, "SIGKILL trajectory_generator during a 4 cm goal move", cycles, v, fig,
              kill_to_zero_ms=sd)


def tpik_signal(camp: _Campaign, sig: int, label: str):
    """Signal ``sig`` to tpik while it tracks: on SIGTERM its last velocity command must be
    zero; either way the servo's watchdog stops the joints."""
    rig = camp.rig
    camp.ensure_tpik()
    v: list[Violation] = []
    with _Streamer(rig, _circle(camp.home, 0.03, 2.0)):
        time.sleep(0.5)
        p = rig.procs["tpik"]
        t_kill, t_kill_ns = time.monotonic(), time.time_ns()
        p.signal(sig)
        code = p.wait(5.0)
    time.sleep(0.4)
    with rig.lock:
        vel = [r for m, r in zip(rig.vel_mono, rig.velocities, strict=True) if m > t_kill - 1]
        js = [(t, q, qd) for (_, q, qd), t in zip(rig.joint_states, rig.js_stamp_ns,
                                                  strict=True) if t > t_kill_ns]
    last_nonzero = bool(vel) and vel[-1].nonzero
    stop_ns = next((t for t, _, qd in js if qd.size and not np.any(qd)), None)
    moved = float(np.max(np.abs(js[-1][1] - js[0][1]))) if len(js) > 1 else None
    if sig == signal.SIGTERM:
        if last_nonzero:
            v.append(Violation(
                label, "the last velocity command tpik published before exiting on SIGTERM "
                "is not zero (its shutdown zero command never goes out)",
                f"exit code {code}; the servo keeps that velocity until its watchdog",
                "ros2 run mgaxos_kinematics tpik_node while tracking; kill -TERM <pid>; "
                "ros2 topic echo /mgaxos/velocity_controller/commands"))
        if code != 0:
            v.append(Violation(label, f"exit code {code} on SIGTERM (traceback in "
                               f"{rig.procs['tpik'].log_path.name})"))
    rest_ms = None if stop_ns is None else (stop_ns - t_kill_ns) * 1e-6
    if rest_ms is None or rest_ms > 100.0 + 50.0:
        v.append(Violation(label, "the servo did not stop the joints within its watchdog "
                           "(0.1 s) + 50 ms"))
    fig = (f"exit code {code}; last velocity command "
           f"{'non-zero' if last_nonzero else 'zero'}; joints at rest "
           f"{_fmt(rest_ms, ' ms', 0)} after the signal, moved {_fmt(moved, ' rad', 4)} "
           "meanwhile")
    camp.case(label, f"{signal.Signals(sig).name} to tpik while it tracks a moving command "
              f"(rate_hz {camp.tpik_rate:g})", 1, v, fig, exit_code=code)


def stamp_probes(camp: _Campaign) -> None:
    """A negative stamp and a stamp older than the last valid one (both must be rejected), then
    a far-future stamp (what the node does afterwards is reported)."""
    rig = camp.rig
    camp.ensure_tpik()
    target = camp.home + np.array([0.0, -0.02, 0.0])
    decoy = camp.home + np.array([0.0, 0.03, 0.03])
    with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
        time.sleep(1.0)
    v: list[Violation] = []
    # 1) a negative stamp (older than every valid command) aiming at the decoy
    with rig.lock:
        rej0 = rig.last_status.rejected_commands
    t_valid = rig.publish_valid(target)
    time.sleep(0.02)
    msg = valid_command(rig.TaskCommand(), -5_000_000_000, decoy)
    rig.cmd_pub.publish(msg)
    # ... then a positive stamp older than the valid command
    time.sleep(0.02)
    rig.cmd_pub.publish(valid_command(rig.TaskCommand(), t_valid - 1_000_000_000, decoy))
    time.sleep(0.15)
    with rig.lock:
        rej1 = rig.last_status.rejected_commands
    h = rig.handle()
    moved_to_decoy = float(np.linalg.norm(h - target))
    if rej1 - rej0 < 2:
        v.append(Violation(
            "stamp_negative", f"{2 - (rej1 - rej0)} of 2 out-of-order commands accepted "
            "(a negative stamp, then a stamp 1 s older than the last valid one)",
            f"handle {moved_to_decoy * 1e3:.1f} mm off the valid target after 0.15 s",
            "TaskCommand with header.stamp.sec = -5 (valid otherwise) after a valid one"))
    camp.case("stamp_negative", "a command stamped -5 s, then one stamped 1 s before the "
              "last valid one, both aiming 5 cm away", 2, v,
              f"rejected_commands +{rej1 - rej0} (expected +2); handle moved "
              f"{moved_to_decoy * 1e3:.1f} mm")
    # 2) a far-future stamp, then valid commands again
    v = []
    with _Streamer(rig, lambda t: (target, (0.0, 0.0, 0.0)), 50.0):
        time.sleep(0.5)
        rig.cmd_pub.publish(valid_command(rig.TaskCommand(),
                                          rig.now_ns() + 3600 * 10**9, target))
        time.sleep(0.6)
        state = rig.status_state()
    if state != 3:
        v.append(Violation(
            "stamp_future", "after one valid-looking command stamped 1 h ahead, every later "
            "valid command is rejected as out of order: the node holds (safe, but it cannot "
            f"be commanded until its clock passes that stamp); state {state}",
            "", "TaskCommand stamped now + 3600 s, then normal commands"))
    camp.case("stamp_future", "one command stamped 1 h in the future, then the 50 Hz valid "
              "stream", 1, v, f"state afterwards {state} (3 = TRACKING)")
    # recover: a restart clears the ordering reference
    rig.procs["tpik"].stop()
    camp.ensure_tpik()
