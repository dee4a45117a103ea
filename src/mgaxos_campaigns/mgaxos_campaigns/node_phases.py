"""The node campaign's state and its timed phases: achieved rate, command-in -> velocity-out
latency, and the ``tpik/stop`` service during motion. Each phase appends a case (name, tried,
count, violations, figures) to the campaign. No rclpy: the rig (the campaign's rclpy node,
:mod:`mgaxos_campaigns.ros.campaign_rig`) is passed in."""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np

from .node_cases import _circle
from .node_measure import measure_latency, rate_from_stamps, rate_within, summarize
from .node_processes import _cpu_seconds
from .node_report import Violation, _fmt, _has_numba


class _Streamer:
    """A thread publishing valid commands from ``target(t) -> (position, velocity)`` through
    ``rig.publish_valid`` (the campaign's rig) at ``rate`` [Hz]."""

    def __init__(self, rig: Any, target, rate: float = 100.0) -> None:
        self.rig, self.target, self.period = rig, target, 1.0 / rate
        self._stop = threading.Event()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            p, v = self.target(time.monotonic() - t0)
            self.rig.publish_valid(p, v)
            self.sent += 1
            k += 1
            delay = t0 + k * self.period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)


class _Campaign:
    """The campaign's state (its rig, the cases so far, the home handle position [m], the tpik
    rate [Hz]) and set-up helpers. The phases are functions of it (here and in
    :mod:`.node_faults`); each appends a case dict (name, tried, count, violations, figures).

    ``rig`` is the campaign's rclpy node, :class:`mgaxos_campaigns.ros.campaign_rig._Rig`
    (typed Any here: this module does not import ROS).
    """

    def __init__(self, rig: Any, duration: float, cycles: int) -> None:
        self.rig = rig
        self.duration = duration
        self.cycles = cycles
        self.cases: list[dict[str, Any]] = []
        self.performance: list[dict[str, Any]] = []
        self.notes: list[str] = []
        self.home = None  # handle position at the start
        self.tpik_rate = 100.0

    def budget(self, fraction: float, minimum: float = 1.0) -> float:
        return max(minimum, fraction * self.duration)

    def case(self, name: str, tried: str, count, violations: list[Violation], figures: str,
             **details) -> dict[str, Any]:
        c = {"name": name, "tried": tried, "count": count,
             "violations": [v.as_dict() for v in violations], "figures": figures, **details}
        self.cases.append(c)
        print(f"[node_campaign] {name}: {count} tried, {len(violations)} violation(s); {figures}",
              flush=True)
        return c

    # -- set-up ----------------------------------------------------------------------------
    def start_system(self) -> None:
        rig = self.rig
        rig.start_servo()
        rig.start_tpik()
        if not rig.wait(lambda: rig.status_state() is not None and rig.q() is not None, 30.0):
            raise RuntimeError("tpik or servo_sim did not come up (see logs/)")
        self.home = rig.handle()

    def ensure_tpik(self) -> None:
        rig = self.rig
        p = rig.procs.get("tpik")
        if p is None or not p.alive():
            n0 = rig.counts()[1]
            rig.start_tpik(rate_hz=self.tpik_rate)
            if not rig.wait(lambda: rig.counts()[1] > n0 + 5, 30.0):
                raise RuntimeError("tpik did not restart")
        rig.trigger("resume")

    def go_home(self, seconds: float = 1.5) -> None:
        """Track back to the start handle position (the arm stays in a good region)."""
        with _Streamer(self.rig, lambda t: (self.home, (0.0, 0.0, 0.0))):
            time.sleep(seconds)

    def _window_statuses(self, t0: float, t1: float):
        with self.rig.lock:
            return [s for s in self.rig.statuses if t0 <= s[0] <= t1]

    def _unsafe_since(self, t0: float):
        with self.rig.lock:
            return [u for u in self.rig.unsafe if u["t"] >= t0]


def _percent(fraction: float | None) -> float | None:
    return None if fraction is None else 100.0 * fraction


def rate(camp: _Campaign, label: str, nominal: float, seconds: float, servo_rate: float):
    """Achieved TPIK rate [Hz] (TpikStatus header stamps) at ``nominal`` [Hz] for ``seconds`` [s]
    while tracking a moving 100 Hz command stream, joint states at ``servo_rate`` [Hz];
    returns the rate and solve-time [ms] figures."""
    rig = camp.rig
    t_start = time.monotonic()
    # CPU of every process on these cores: tpik, servo_sim and this one (the recorder and the
    # stream), each a fraction of a core
    pids = {"tpik": rig.procs["tpik"].pid, "servo_sim": rig.procs["servo_sim"].pid,
            "campaign": os.getpid()}
    with _Streamer(rig, _circle(camp.home)):
        time.sleep(0.5)
        t0, c0 = time.monotonic(), {k: _cpu_seconds(p) for k, p in pids.items()}
        time.sleep(seconds)
        t1, c1 = time.monotonic(), {k: _cpu_seconds(p) for k, p in pids.items()}
    cpus = {k: None if c0[k] is None or c1[k] is None else (c1[k] - c0[k]) / (t1 - t0)
            for k in pids}
    cpu = cpus["tpik"]
    sts = camp._window_statuses(t0, t1)
    r = rate_from_stamps([s[1] for s in sts])
    solve = summarize([s[5] for s in sts if s[2] == 3], 1e3)
    tracking = sum(1 for s in sts if s[2] == 3)
    v = []
    if not rate_within(r["rate_hz"], nominal):
        v.append(Violation(label, f"achieved rate {_fmt(r['rate_hz'], ' Hz', 1)} not within "
                           f"10% of {nominal:g} Hz",
                           f"period median {_fmt(r['period_ms']['median'], ' ms', 3)}, p99 "
                           f"{_fmt(r['period_ms']['p99'], ' ms', 3)}; solve median "
                           f"{_fmt(solve['median'], ' ms', 3)}; tpik CPU "
                           f"{_fmt(None if cpu is None else 100 * cpu, ' %', 0)} of a core; "
                           f"numba {'installed' if _has_numba() else 'not installed'}",
                           f"tpik with rate_hz:={nominal:g}, servo_sim publish_rate_hz:="
                           f"{servo_rate:g}, a 100 Hz command stream; count TpikStatus"))
    for u in camp._unsafe_since(t_start):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    if tracking < 0.99 * len(sts):
        v.append(Violation(label, f"only {tracking} of {len(sts)} statuses TRACKING"))
    fig = (f"{_fmt(r['rate_hz'], ' Hz', 1)}; period median/p99 "
           f"{_fmt(r['period_ms']['median'], '', 3)}/{_fmt(r['period_ms']['p99'], ' ms', 3)}"
           f" (max {_fmt(r['period_ms']['max'], ' ms', 2)}); solve median/p99 "
           f"{_fmt(solve['median'], '', 3)}/{_fmt(solve['p99'], ' ms', 3)}; tpik CPU "
           f"{_fmt(None if cpu is None else 100 * cpu, ' %', 0)} of a core (servo_sim "
           f"{_fmt(_percent(cpus['servo_sim']), ' %', 0)}, this campaign's recorder "
           f"{_fmt(_percent(cpus['campaign']), ' %', 0)}); load average "
           f"{os.getloadavg()[0]:.2f}")
    camp.case(label, f"TPIK rate_hz {nominal:g} tracking a moving 100 Hz command stream for "
              f"{seconds:.0f} s (joint states at {servo_rate:g} Hz)", r["n"], v, fig,
              rate=r, solve_ms=solve, servo_rate_hz=servo_rate, tpik_cpu_fraction=cpu,
              cpu_fraction=cpus,
              load_average_1min=os.getloadavg()[0])
    return r, solve


def latency(camp: _Campaign, label: str, nominal: float, seconds: float):
    """Command-in -> velocity-out latency [ms] at TPIK rate ``nominal`` [Hz] for ``seconds`` [s]
    (the method of :mod:`.ros.node_campaign`); returns the e2e and in-node figures."""
    rig = camp.rig
    period = 1.0 / nominal
    t_start = time.monotonic()
    # start from a HOLD whose zero velocity was seen
    rig.publish_hold()
    time.sleep(0.05)
    side = [1.0]

    def send(move: bool) -> int:
        if not move:
            return rig.publish_hold()
        side[0] = -side[0]
        return rig.publish_valid(rig.handle() + np.array([0.0, 0.01 * side[0], 0.0]))

    e2e, in_node, count, missed = measure_latency(
        send, rig.velocities, rig.lock, seconds, lambda: rig.rng.uniform(0.0, 2.0 * period))
    v = []
    if missed:
        v.append(Violation(label, f"{missed} of {count} commands produced no matching "
                           "velocity command within 0.5 s"))
    for u in camp._unsafe_since(t_start):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    se, sn = summarize(e2e), summarize(in_node)
    fig = (f"e2e median/p99 {_fmt(se['median'], '', 3)}/{_fmt(se['p99'], ' ms', 3)}, "
           f"in node {_fmt(sn['median'], '', 3)}/{_fmt(sn['p99'], ' ms', 3)} "
           f"(max e2e {_fmt(se['max'], ' ms', 2)})")
    camp.case(label, f"alternating move/HOLD commands at TPIK rate_hz {nominal:g}; the first "
              "matching velocity command after each", count, v, fig,
              latency_e2e_ms=se, latency_in_node_ms=sn)
    return se, sn


def stop_cycles(camp: _Campaign, label: str, nominal: float, n: int):
    """``n`` ``tpik/stop`` calls during motion at rate ``nominal`` [Hz]: every velocity command
    published after the stop's zero must be zero; delays [ms] against one period."""
    rig = camp.rig
    period = 1.0 / nominal
    delays_pub, delays_recv, delays_resp, over_period = [], [], [], 0
    before_resp = 0
    v: list[Violation] = []
    t_start = time.monotonic()
    done = 0
    with _Streamer(rig, _circle(camp.home, 0.03, 3.0)):
        for i in range(n):
            rig.trigger("resume")
            with rig.lock:
                k0 = len(rig.velocities)
            moving = rig.wait(lambda k0=k0: any(r.nonzero for r in rig.velocities[k0:]), 2.0)
            if not moving:
                v.append(Violation(label, f"cycle {i}: no motion after resume"))
                continue
            time.sleep(rig.rng.uniform(0.02, 0.08))
            with rig.lock:
                k1 = len(rig.velocities)
            t_req_ns, t_req = time.time_ns(), time.monotonic()
            fut = rig.clients["stop"].call_async(rig.Trigger.Request())
            if not rig.wait(fut.done, 2.0, 0.0002):
                v.append(Violation(label, f"cycle {i}: stop did not answer"))
                continue
            t_resp, t_resp_ns = time.monotonic(), time.time_ns()
            time.sleep(max(0.05, 5 * period))
            state = rig.status_state()
            with rig.lock:
                recs = list(rig.velocities[k1:])
            done += 1
            fz = next((r for r in recs if not r.nonzero and r.source_ns > t_req_ns), None)
            if fz is None:
                v.append(Violation(label, f"cycle {i}: no zero velocity command after stop"))
                continue
            # publication order (one writer keeps it): nothing but zeros after the zero
            # that the stop published, hence also after the response it sent next
            later = [r for r in recs if r.source_ns > fz.source_ns and r.nonzero]
            if later:
                v.append(Violation(label, f"cycle {i}: {len(later)} non-zero velocity "
                                   "commands published after the stop's zero command"))
            before_resp += fz.source_ns <= t_resp_ns
            if state != 4:
                v.append(Violation(label, f"cycle {i}: state {state} after stop, not STOPPED"))
            delays_resp.append((t_resp - t_req) * 1e3)
            d = (fz.source_ns - t_req_ns) * 1e-6
            delays_pub.append(d)
            delays_recv.append((fz.received_ns - t_req_ns) * 1e-6)
            over_period += d > period * 1e3
    rig.trigger("resume")
    for u in camp._unsafe_since(t_start):
        v.append(Violation(label, "unsafe velocity", f"{u['problem']}: {u['data']}"))
    sp, sr, ss = summarize(delays_pub), summarize(delays_recv), summarize(delays_resp)
    fig = (f"request -> zero published median/p99/max {_fmt(sp['median'], '', 2)}/"
           f"{_fmt(sp['p99'], '', 2)}/{_fmt(sp['max'], ' ms', 2)} ({over_period} of "
           f"{sp['n']} over one period, {period * 1e3:g} ms); -> received median "
           f"{_fmt(sr['median'], ' ms', 2)}; -> response median "
           f"{_fmt(ss['median'], ' ms', 2)}; zero published before the response arrived "
           f"{before_resp}/{sp['n']}")
    camp.case(label, f"tpik/stop during motion at rate_hz {nominal:g}; every velocity "
              "command published after the stop's zero (so after the response) must be "
              "zero", done, v, fig,
              stop_to_zero_published_ms=sp, stop_to_zero_received_ms=sr,
              stop_to_response_ms=ss, delays_over_one_period=over_period)
