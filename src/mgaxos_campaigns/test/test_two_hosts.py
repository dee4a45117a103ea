"""The command/control split across a real network link (issue 11): two hosts on one machine.

The two hosts are Linux network namespaces built by scripts/netns_hosts.sh (mgaxos_cmd,
mgaxos_ctl: one veth pair, 10.213.57.1/30 and .2/30, only the link route, no default route;
nothing else reachable). The control and command computers run the launch commands of
docs/two_machines.md, read from that file and run as written (with IFACE, PEERS and
ROS_DOMAIN_ID set per host): Cyclone DDS pinned to the veth, unicast peers, multicast off.
One probe process per host (mgaxos_campaigns.ros.two_hosts) records what reaches it and publishes
test commands; the same system on loopback (today's profile, this host's namespace) runs beside
it as the one-host reference. This test process itself starts no DDS.

1. commands cross: scenario A from the command host, TPIK and servo on the control host;
   commands arrive unchanged, status and joint states arrive back (how many of them is a
   figure: keep-last topics on a starved host lose the oldest); task errors beside the
   one-host run and the embedded runner;
2. partition: the link down for 2 s mid-move, then up (MGAXOS_PARTITION_REPEATS times, 3 by
   default): the TPIK holds (HOLD_STALE_COMMAND), zero velocity, no joint moves; tracking
   resumes without a restart; hold delays and recovery times measured;
3. the control host dies (SIGKILL of its nodes) and comes back: the command side reports it and
   recovers without a restart;
4. clock skew: command stamps 5 s ahead / behind (simulated at the publisher) are refused with
   a status message naming the clock skew; 0.6 s behind and 0.9 s ahead are tracked with that
   message; a clock stepped back by 0.9 s is named and recovers by itself;
5. latency (command-in -> velocity-out) at 100 Hz and the rate reached at rate_hz 1000, across
   the link and on loopback, in the same run.

Figures are printed (run with -s), never pass/fail thresholds: the assertions are behaviour.
Skipped without root, without ip (iproute2) or without ROS 2. One run at a time on a machine
(flock on /run/lock/mgaxos_netns_hosts.lock). ROS domains 90 (the split) and 93 (loopback).
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / "config"
NETNS = ROOT / "scripts" / "netns_hosts.sh"
DOC = ROOT / "docs" / "two_machines.md"
LOCK = Path("/run/lock/mgaxos_netns_hosts.lock")
SPLIT_DOMAIN, LOOPBACK_DOMAIN = 90, 93
COMMAND_TIMEOUT = 0.2  # config/tpik.yaml
STATE = {"HOLD_NO_COMMAND": 0, "HOLD_STALE_COMMAND": 1, "HOLD_STALE_JOINT_STATES": 2,
         "TRACKING": 3}
PARTITION_S = 2.0
PARTITIONS = int(os.environ.get("MGAXOS_PARTITION_REPEATS", "3"))
#: generous deadlines (a loaded 2-core machine shared with other test runs); measured, printed
START_DEADLINE, RECOVERY_DEADLINE = 120.0, 60.0

if os.geteuid() != 0:
    pytest.skip("needs root: the two test hosts are network namespaces (ip netns)",
                allow_module_level=True)
if shutil.which("ip") is None:
    pytest.skip("needs the ip command (iproute2) for the network namespaces",
                allow_module_level=True)
pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")
if shutil.which("ros2") is None:
    pytest.skip("the ros2 command is not on PATH: ROS 2 Jazzy not sourced",
                allow_module_level=True)

from mgaxos_kinematics.dds import (  # noqa: E402
    DISCOVERY_OVERRIDES,
    loopback_dds_environment,
    network_dds_environment,
    write_network_profile,
)

FIGURES: dict[str, object] = {}


# ============================================================================ helpers
def doc_blocks() -> dict[str, list[str]]:
    """The tagged command blocks of docs/two_machines.md: ``# [tag]`` first line -> commands."""
    blocks = {}
    for body in re.findall(r"```bash\n(.*?)```", DOC.read_text(), flags=re.S):
        lines = body.strip().splitlines()
        m = re.match(r"#\s*\[(.+?)\]", lines[0]) if lines else None
        if m:
            blocks[m.group(1)] = [ln for ln in lines[1:] if ln.strip()
                                  and not ln.lstrip().startswith("#")]
    return blocks


def host_env(which: str) -> dict[str, str]:
    """NETNS, IFACE, ADDR, PEERS of one host, from the script (the one source of truth)."""
    out = subprocess.run(["bash", str(NETNS), "env", which], check=True, capture_output=True,
                         text=True).stdout
    return dict(item.split("=", 1) for item in out.split())


def base_env(dds: dict[str, str], domain: int, log_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in DISCOVERY_OVERRIDES}
    env.update(dds)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED="1",
               RCUTILS_COLORIZED_OUTPUT="0")
    return env


class Proc:
    """A process group started by the test (a launch and its nodes, or a probe)."""

    def __init__(self, name, argv, env, log_dir: Path, netns: str | None = None, pipes=False):
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self.log = open(self.log_path, "a")  # closed in stop()
        argv = (["ip", "netns", "exec", netns] if netns else []) + list(argv)
        self.popen = subprocess.Popen(
            argv, env=env, start_new_session=True, text=True,
            stdin=subprocess.PIPE if pipes else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipes else self.log, stderr=self.log)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill_group(self, sig) -> None:
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, timeout: float = 15.0) -> int | None:
        """SIGINT to the group (launch shuts its nodes down), then SIGTERM, then SIGKILL."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self.alive():
                break
            self.kill_group(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                continue
        self.kill_group(signal.SIGKILL)  # anything of the group left behind
        self.log.close()
        return self.popen.returncode

    def tail(self, n: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


class Probe(Proc):
    """A mgaxos_campaigns.ros.two_hosts probe: one JSON request per line, one reply per line."""

    def __init__(self, name, env, log_dir, netns=None):
        super().__init__(name, [sys.executable, "-m", "mgaxos_campaigns.ros.two_hosts", "probe",
                                "--name", name], env, log_dir, netns, pipes=True)
        self.replies: queue.Queue = queue.Queue()
        self._id = 0
        threading.Thread(target=self._read, daemon=True).start()
        first = self.replies.get(timeout=START_DEADLINE)
        if not first or not first.get("ready"):
            raise RuntimeError(f"probe {name} did not start:\n{self.tail()}")

    def _read(self) -> None:
        for line in self.popen.stdout:
            try:
                self.replies.put(json.loads(line))
            except json.JSONDecodeError:
                self.log.write(line)
        self.replies.put(None)

    def __call__(self, op: str, **kw):
        self._id += 1
        self.popen.stdin.write(json.dumps({"op": op, "id": self._id, **kw}) + "\n")
        self.popen.stdin.flush()
        reply = self.replies.get(timeout=120.0 + kw.get("timeout", 0) + kw.get("seconds", 0))
        if reply is None:
            raise RuntimeError(f"probe {self.name} ended:\n{self.tail()}")
        if not reply["ok"]:
            raise RuntimeError(f"probe {self.name}: {op}: {reply['error']}")
        return reply["result"]

    def stop(self, timeout: float = 10.0):
        try:
            if self.alive():
                self("quit")
                self.popen.wait(timeout)
        except (RuntimeError, OSError, queue.Empty, subprocess.TimeoutExpired):
            pass
        return super().stop(timeout)


def netns(*args: str) -> str:
    r = subprocess.run(["bash", str(NETNS), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"netns_hosts.sh {' '.join(args)} failed: {r.stderr}{r.stdout}")
    return r.stdout


def wait_for(fn, deadline: float, what: str, step: float = 0.05):
    end = time.monotonic() + deadline
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {deadline:g} s waiting for {what}")
        time.sleep(step)


def stats(values, scale: float = 1.0) -> dict:
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float) * scale
    if a.size == 0:
        return {"n": 0, "median": None, "p99": None, "max": None}
    return {"n": int(a.size), "median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def fmt(s: dict, digits: int = 3) -> str:
    if not s or not s.get("n"):
        return "n/a"
    return (f"median {s['median']:.{digits}f}, p99 {s['p99']:.{digits}f}, max "
            f"{s['max']:.{digits}f} (n={s['n']})")


# ============================================================================ the rig
class Rig:
    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="mgaxos_two_hosts_"))
        self.procs: list[Proc] = []
        self.blocks = doc_blocks()
        for tag in ("control computer", "command computer", "command computer: check"):
            assert tag in self.blocks, f"docs/two_machines.md has no block '# [{tag}]'"
        self.cmd_host, self.ctl_host = host_env("cmd"), host_env("ctl")

    def start(self, proc: Proc) -> Proc:
        self.procs.append(proc)
        return proc

    def split_env(self, host: dict, name: str) -> dict[str, str]:
        """The environment of a terminal on that host: scripts/env.sh (loopback for anything
        not told otherwise) plus the doc's variables."""
        env = base_env(loopback_dds_environment(CONFIG), SPLIT_DOMAIN, self.dir / name)
        env.update(IFACE=host["IFACE"], PEERS=host["PEERS"])
        return env

    def doc_launch(self, tag: str, host: dict, name: str) -> Proc:
        (cmd,) = self.blocks[tag]
        return self.start(Proc(name, ["bash", "-c", "exec " + cmd], self.split_env(host, name),
                               self.dir, netns=host["NETNS"]))

    def split_probe(self, host: dict, name: str) -> Probe:
        profile = write_network_profile(self.dir / name, host["IFACE"], host["PEERS"])
        env = base_env(network_dds_environment(profile), SPLIT_DOMAIN, self.dir / name)
        return self.start(Probe(name, env, self.dir, netns=host["NETNS"]))

    def loopback(self, name: str, argv=None, probe=False):
        env = base_env(loopback_dds_environment(CONFIG), LOOPBACK_DOMAIN, self.dir / name)
        if probe:
            return self.start(Probe(name, env, self.dir))
        return self.start(Proc(name, argv, env, self.dir))

    def stop_all(self) -> None:
        for p in reversed(self.procs):
            p.stop()


@pytest.fixture(scope="module")
def rig(request):
    LOCK.parent.mkdir(parents=True, exist_ok=True)
    lock = open(LOCK, "w")  # held for the whole module
    t_lock = time.monotonic()
    while True:  # one two-host run at a time on this machine (other developers' runs)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() - t_lock > 600.0:
                pytest.fail(f"{LOCK} held by another two-host run for 600 s")
            time.sleep(0.5)
    t0 = time.monotonic()
    r = None
    failed = request.session.testsfailed
    try:
        print(netns("up").strip())
        for which in ("cmd", "ctl"):  # only the /30 link route, only lo and the veth
            h = host_env(which)
            routes = subprocess.run(["ip", "-n", h["NETNS"], "route", "show", "table", "all"],
                                    capture_output=True, text=True, check=True).stdout
            main = [ln.strip() for ln in routes.splitlines()
                    if not ln.startswith(("local ", "broadcast ", "multicast "))]
            assert main == [f"10.213.57.0/30 dev {h['IFACE']} proto kernel scope link src "
                            f"{h['ADDR']}"], routes
            links = subprocess.run(["ip", "-n", h["NETNS"], "-o", "link"], capture_output=True,
                                   text=True, check=True).stdout
            assert sorted(ln.split(": ")[1].split("@")[0] for ln in links.splitlines()) == \
                sorted(["lo", h["IFACE"]]), links
        r = Rig()
        r.ctl = r.doc_launch("control computer", r.ctl_host, "ctl_launch")
        r.cmd = r.doc_launch("command computer", r.cmd_host, "cmd_launch")
        r.lo_ctl = r.loopback("lo_ctl_launch", ["ros2", "launch", "mgaxos_trajectory",
                                                "control.launch.py", "scenario:=A"])
        r.lo_cmd = r.loopback("lo_cmd_launch", ["ros2", "launch", "mgaxos_trajectory",
                                                "command.launch.py", "scenario:=A"])
        r.cmd_probe = r.split_probe(r.cmd_host, "cmd_probe")
        r.ctl_probe = r.split_probe(r.ctl_host, "ctl_probe")
        r.lo_probe = r.loopback("lo_probe", probe=True)
        for p, what in ((r.ctl_probe, "the control host"), (r.cmd_probe, "the command host"),
                        (r.lo_probe, "loopback")):
            wait_for(lambda p=p: p("wait", stream="status", after=0.0, timeout=1.0,
                                   state=[STATE["TRACKING"]]),
                     START_DEADLINE, f"TPIK tracking scenario A, seen on {what}")
        FIGURES["start_s"] = time.monotonic() - t0
        yield r
    except BaseException:
        if r is not None:
            for p in r.procs:
                print(f"---- {p.name} (log {p.log_path}):\n{p.tail()}")
        raise
    finally:
        if r is not None:
            r.stop_all()
        try:
            print(netns("down").strip())
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            lock.close()
        FIGURES["total_s"] = time.monotonic() - t0
        print("\n== two hosts: figures\n" + json.dumps(FIGURES, indent=1, default=str))
        if r is not None:
            if request.session.testsfailed > failed or os.environ.get("MGAXOS_TWO_HOSTS_KEEP"):
                print(f"logs and generated DDS profiles kept in {r.dir}")
            else:
                shutil.rmtree(r.dir, ignore_errors=True)


# ============================================================================ 1. commands cross
def scenario_time(y: float) -> float:
    """Scenario A: y = -0.4 - 0.01 t (config/scenario_A.yaml)."""
    return (-0.4 - y) / 0.01


def task_errors(probe, t0: float, t1: float):
    """(scenario time, task errors) of the TRACKING statuses in [t0, t1], each with the last
    command received before it (its target y gives the scenario time)."""
    rec = probe("since", t=t0, streams=["status", "command"])
    cmds = [c for c in rec["command"] if c[0] <= t1]
    times = np.array([c[0] for c in cmds])
    out = []
    for s in rec["status"]:
        if s[0] > t1 or s[2] != STATE["TRACKING"]:
            continue
        i = int(np.searchsorted(times, s[0])) - 1
        if i >= 0:
            out.append((scenario_time(cmds[i][2][5]), s[5]))
    return out


def test_1_commands_cross_and_track_like_one_host(rig):
    # the doc's check on the command computer: the status arrives over the link
    check = subprocess.run(
        ["ip", "netns", "exec", rig.cmd_host["NETNS"], "bash", "-c",
         "set -e\n" + "\n".join(rig.blocks["command computer: check"])],
        env=rig.split_env(rig.cmd_host, "check"), capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stderr
    assert re.search(r"^\d+$", check.stdout, flags=re.M), check.stdout
    t0 = time.monotonic()
    time.sleep(5.0)
    t1 = time.monotonic()
    time.sleep(0.5)  # let the last ones of the window arrive everywhere
    cmd = rig.cmd_probe("since", t=t0 - 1.0, streams=["command", "status", "joint"])
    ctl = rig.ctl_probe("since", t=t0 - 1.0, streams=["command", "status", "joint"])
    # the commands the command host published in the window cross the link unchanged
    sent = {c[1]: c[2] for c in cmd["command"] if t0 <= c[0] <= t1}
    got = {c[1]: c[2] for c in ctl["command"]}
    assert len(sent) > 20, f"only {len(sent)} commands in 5 s"  # ~500 unless loaded
    missing = [s for s in sent if s not in got]
    changed = [s for s in sent if s in got and got[s] != sent[s]]
    assert not changed, f"{len(changed)} commands arrived changed"
    # How many arrived is this host's figure. The topics are reliable keep-last: a starved
    # receiver loses the oldest ones, and the TPIK tracks the newest. Loop L at 948c8e5,
    # beside 2 kHz floods at load average 9.5: 7 of 487 commands lost (run 6), 91 of 280
    # statuses (run 5). What must hold is that the streams crossed, and unchanged.
    assert len(sent) - len(missing) > 20, f"{len(missing)} of {len(sent)} did not arrive"
    # status and joint states of the control host arrived back on the command host
    for stream in ("status", "joint"):
        there = {r[1] for r in ctl[stream] if t0 <= r[0] <= t1}
        back = {r[1] for r in cmd[stream]}
        assert len(there & back) > 20, \
            f"{stream}: {len(there - back)} of {len(there)} not seen on the command host"
        FIGURES.setdefault("arrived_back", {})[stream] = f"{len(there & back)}/{len(there)}"
    FIGURES["commands_arrived"] = f"{len(sent) - len(missing)}/{len(sent)}, none changed"
    # tracking quality: across the link, on loopback, and the embedded runner at the same
    # scenario times
    x = task_errors(rig.ctl_probe, t0, t1)
    lo = task_errors(rig.lo_probe, t0, t1)
    assert len(x) > 20 and len(lo) > 20, (len(x), len(lo))  # ~500 each unless loaded
    from mgaxos_trajectory.scenario import load_scenario
    from mgaxos_trajectory.sim.runner import run_scenario

    sc = load_scenario("A", CONFIG)
    log = run_scenario(sc, steps=int(max(t for t, _ in x + lo) / sc.solver.dt) + 10)
    t_emb = np.arange(len(log.err_norm)) * sc.solver.dt
    names = ("scapula", "position", "rotation", "sew")
    figures = {}
    for label, rows in (("cross_host", x), ("loopback", lo)):
        ts = np.array([t for t, _ in rows])
        e = np.array([err for _, err in rows])
        emb = np.stack([np.interp(ts, t_emb, log.err_norm[:, k]) for k in range(4)], axis=1)
        figures[label] = {
            "scenario_time_s": [float(ts.min()), float(ts.max())],
            **{n: {"error": stats(e[:, k]), "embedded": stats(emb[:, k]),
                   "difference": stats(np.abs(e[:, k] - emb[:, k]))}
               for k, n in enumerate(names)}}
        # The held tasks (rotation, SEW) agree with the embedded runner to ~1e-6 at the same
        # scenario times. The moving one (position, 1 cm/s) lags it by v * dt, dt the phase of
        # three unsynchronised 100 Hz loops (generator, TPIK, servo; the embedded runner is
        # lock-step): a few 1e-5 m typically, more for the cycles a loaded machine delays
        # (the tail). Judged by the median, the typical cycle.
        f = figures[label]
        assert f["position"]["error"]["median"] < 5e-4, f
        assert f["rotation"]["difference"]["median"] < 1e-5, f
        assert f["sew"]["difference"]["median"] < 1e-5, f
    FIGURES["task_errors"] = figures
    for label, f in figures.items():
        print(f"[1] {label}: scenario A t = {f['scenario_time_s'][0]:.1f}-"
              f"{f['scenario_time_s'][1]:.1f} s; position error [m] "
              f"{fmt(f['position']['error'], 6)}; embedded runner "
              f"{fmt(f['position']['embedded'], 9)}; rotation error [rad] "
              f"{fmt(f['rotation']['error'], 6)}")
    # one-host reference stopped: less load for the rest (test 5 uses its control side)
    rig.lo_cmd.stop()


# ============================================================================ 2. partition
def test_2_partition_holds_and_recovers(rig):
    holds, holds_cut, servo_stop, recov_ctl, recov_cmd, ages = [], [], [], [], [], []
    stale_js, heal_script = 0, []
    for i in range(PARTITIONS):
        wait_for(lambda: rig.ctl_probe("wait", stream="status", after=time.monotonic() - 0.05,
                                       timeout=1.0, state=[STATE["TRACKING"]]),
                 RECOVERY_DEADLINE, "tracking before the cut")
        # the link is down from the end of `cut` (its last step) to the start of `heal`; the
        # recovery times are counted from the start of `heal` (an upper bound)
        netns("cut")
        t_cut, w_cut = time.monotonic(), time.time_ns()
        time.sleep(max(0.0, t_cut + PARTITION_S - time.monotonic()))
        t_heal, w_heal = time.monotonic(), time.time_ns()
        netns("heal")
        heal_script.append(time.monotonic() - t_heal)
        back = rig.ctl_probe("wait", stream="status", after=t_heal, timeout=RECOVERY_DEADLINE,
                             state=[STATE["TRACKING"]], stamp_after_ns=w_heal)
        assert back is not None, f"partition {i}: no tracking {RECOVERY_DEADLINE} s after heal"
        seen = rig.cmd_probe("wait", stream="status", after=t_heal, timeout=RECOVERY_DEADLINE,
                             stamp_after_ns=w_heal)
        assert seen is not None, f"partition {i}: no fresh status on the command host"
        rec = rig.ctl_probe("since", t=t_cut - 1.0,
                            streams=["status", "velocity", "joint", "command"])
        hold = next((s for s in rec["status"] if s[1] > w_cut
                     and s[2] == STATE["HOLD_STALE_COMMAND"]), None)
        assert hold is not None and hold[1] < w_heal, f"partition {i}: no hold while down"
        # from the hold to the heal: all zero velocity, every status a hold, no joint moves
        down_v = [v for v in rec["velocity"] if hold[1] <= v[1] < w_heal]
        assert down_v and not any(v[3] for v in down_v), f"partition {i}: motion while held"
        # (a starved servo can make joint states stale too: that hold comes first in the gate)
        down_s = [s for s in rec["status"] if hold[1] <= s[1] < w_heal]
        holding = (STATE["HOLD_STALE_COMMAND"], STATE["HOLD_STALE_JOINT_STATES"])
        assert all(s[2] in holding for s in down_s), \
            f"partition {i}: {sorted({s[2] for s in down_s})} while the link was down"
        stale_js += sum(s[2] == STATE["HOLD_STALE_JOINT_STATES"] for s in down_s)
        # the servo stops once the zero reaches it: from its first still joint state to the
        # heal, no joint moves. Counted from 0.3 s after the hold: on a loaded host the servo's
        # own watchdog may stop it first, and a non-zero command published before the hold can
        # still arrive after that (one more step of ~1e-5 rad, not a motion while held)
        js = [j for j in rec["joint"] if hold[1] + 300_000_000 <= j[1] < w_heal]
        still = next((k for k, j in enumerate(js) if not any(j[3])), None)
        assert still is not None, f"partition {i}: the servo never stopped while held"
        q = [np.array(j[2]) for j in js[still:]]
        moved = max(float(np.max(np.abs(x - q[0]))) for x in q)
        assert moved < 1e-9 and not any(any(j[3]) for j in js[still:]), \
            f"partition {i}: joints moved {moved} rad while held"
        last_cmd = max(c[0] for c in rec["command"] if c[0] < hold[0])
        holds.append(hold[0] - last_cmd)
        holds_cut.append((hold[1] - w_cut) * 1e-9)
        servo_stop.append((js[still][1] - hold[1]) * 1e-9)
        m = re.search(r"last task command is ([\d.]+) s old", hold[3])
        ages.append(float(m.group(1)) if m else None)
        recov_ctl.append((back[1] - w_heal) * 1e-9)
        recov_cmd.append(seen[0] - t_heal)
        print(f"[2] partition {i + 1}/{PARTITIONS}: hold {holds[-1] * 1e3:.0f} ms after the last "
              f"command arrived, {holds_cut[-1] * 1e3:.0f} ms after the cut (TPIK: command "
              f"{ages[-1]} s old, timeout {COMMAND_TIMEOUT} s), servo still "
              f"{servo_stop[-1] * 1e3:.0f} ms later; tracking again "
              f"{recov_ctl[-1] * 1e3:.0f} ms after heal, status back on the command host "
              f"{recov_cmd[-1] * 1e3:.0f} ms after heal")
    # the command side saw each loss and each return
    logs = rig.cmd_probe("since", t=0.0, streams=["rosout"])["rosout"]
    lost = [r for r in logs if r[1] == "trajectory_generator" and "control computer lost" in r[3]]
    assert len(lost) >= PARTITIONS, [r[3] for r in logs]
    FIGURES["partition"] = {"repeats": PARTITIONS, "down_s": PARTITION_S,
                            "hold_after_last_command_ms": stats(holds, 1e3),
                            "hold_after_cut_ms": stats(holds_cut, 1e3),
                            "servo_still_after_hold_ms": stats(servo_stop, 1e3),
                            "tpik_command_age_at_hold_s": ages,
                            "hold_cycles_with_stale_joint_states": stale_js,
                            "recovery_control_ms": stats(recov_ctl, 1e3),
                            "recovery_command_host_ms": stats(recov_cmd, 1e3),
                            "heal_script_ms": stats(heal_script, 1e3)}


# ============================================================================ 3. control dies
def restart_control(rig) -> None:
    """The control computer's launch command again (after it died or was killed)."""
    rig.ctl.stop()
    rig.procs.remove(rig.ctl)
    rig.ctl = rig.doc_launch("control computer", rig.ctl_host, "ctl_launch")


def ensure_control(rig) -> None:
    """A control host that tracks (a failed test before may have left it dead)."""
    if not rig.ctl.alive():
        restart_control(rig)
    t = time.monotonic()
    assert rig.ctl_probe("wait", stream="status", after=t, timeout=START_DEADLINE), \
        "no TPIK status on the control host"


def test_3_control_host_dies_and_comes_back(rig):
    cmd_pids = (rig.cmd.popen.pid, rig.cmd_probe.popen.pid)
    last = rig.cmd_probe("last")["status"]
    t_kill, w_kill = time.monotonic(), time.time_ns()
    rig.ctl.kill_group(signal.SIGKILL)  # the control host's nodes die at once
    rig.ctl.popen.wait(10.0)
    lost = rig.cmd_probe("wait", stream="rosout", after=t_kill, timeout=RECOVERY_DEADLINE,
                         node="trajectory_generator", text="control computer lost")
    assert lost is not None, "the command side did not report the control computer lost"
    silent = [r for r in rig.cmd_probe("since", t=t_kill, streams=["status"])["status"]
              if r[1] > w_kill]
    assert not silent, "statuses stamped after the control host died"
    t_restart = time.monotonic()
    restart_control(rig)
    first = rig.cmd_probe("wait", stream="status", after=t_restart, timeout=START_DEADLINE)
    assert first is not None, "no status from the restarted control host"
    back = rig.cmd_probe("wait", stream="rosout", after=t_restart, timeout=RECOVERY_DEADLINE,
                         node="trajectory_generator", text="control computer back")
    assert back is not None, "the command side did not report the control computer back"
    tracking = rig.cmd_probe("wait", stream="status", after=t_restart,
                             timeout=RECOVERY_DEADLINE, state=[STATE["TRACKING"]])
    assert tracking is not None, "the restarted TPIK does not track the command host"
    assert rig.cmd.alive() and rig.cmd_probe.alive()  # nothing restarted on the command side
    assert (rig.cmd.popen.pid, rig.cmd_probe.popen.pid) == cmd_pids
    FIGURES["control_host_death"] = {
        "last_status_before_kill_s": t_kill - last[0],
        "reported_lost_after_s": lost[0] - t_kill, "report": lost[3],
        "first_status_after_restart_s": first[0] - t_restart,
        "reported_back_after_restart_s": back[0] - t_restart, "report_back": back[3],
        "tracking_after_restart_s": tracking[0] - t_restart}
    print(f"[3] {FIGURES['control_host_death']}")


# ============================================================================ 4. clock skew
def test_4_clock_skew_is_refused_and_named(rig):
    rig.cmd.stop()  # the trajectory generator: from here on the probe is the command computer
    ensure_control(rig)
    p = rig.cmd_probe
    holding = [STATE["HOLD_STALE_COMMAND"], STATE["HOLD_STALE_JOINT_STATES"]]
    figures = {}
    for label, offset, refused, pattern in (
            ("5 s ahead", 5.0, True,
             r"^clock skew: command stamps (4\.9|5\.0)\d* s ahead of this node's clock"),
            ("5 s behind", -5.0, True,
             r"^clock skew: command stamps (4\.9|5\.0)\d* s behind this node's clock"),
            ("0.6 s behind", -0.6, False,
             r"^clock skew: command stamps 0\.6\d* s behind this node's clock.*: tracking"),
            ("0.9 s ahead", 0.9, False,
             r"^clock skew: command stamps 0\.[89]\d* s ahead of this node's clock.*: tracking")):
        t0 = p("stream_start", offset_s=offset)["t0"]
        first = p("wait", stream="status", after=t0, timeout=RECOVERY_DEADLINE, pattern=pattern,
                  state=[STATE["HOLD_STALE_COMMAND"] if refused else STATE["TRACKING"]])
        assert first is not None, (label, p("last")["status"])
        time.sleep(0.5)  # and it stays so
        p("stream_stop")
        rec = p("since", t=first[0], streams=["status", "velocity"])
        if refused:  # held from then on, zero velocity, the reason in every command hold
            assert all(r[2] in holding for r in rec["status"]), label
            assert all(re.search(pattern, r[3]) for r in rec["status"] if r[2] == holding[0])
            held = [v for v in rec["velocity"] if v[1] > first[1]]
            assert held and not any(v[3] for v in held), f"{label}: motion while refused"
        else:  # tracked, with the warning, nothing refused
            assert not any("refused" in r[3] for r in rec["status"]), label
            assert all(re.search(pattern, r[3]) for r in rec["status"]
                       if r[2] == STATE["TRACKING"]), label
        figures[label] = {"named_after_ms": (first[0] - t0) * 1e3, "message": first[3]}
    # the clock stepped back by 0.9 s (chrony): its commands are older than the one in force,
    # the hold names it, then it is tracked again by itself
    t0 = p("stream_start", offset_s=0.0)["t0"]
    back = p("wait", stream="status", after=t0, timeout=RECOVERY_DEADLINE,
             state=[STATE["TRACKING"]], pattern=r"^(?!clock skew)")
    p("stream_stop")
    assert back is not None, p("last")["status"]
    named = [r for r in p("since", t=t0, streams=["status"])["status"]
             if r[0] < back[0] and "older than the previous command" in r[3]]
    assert named, "the stepped-back clock was not named"
    figures["stepped back 0.9 s"] = {"tracking_again_after_ms": (back[0] - t0) * 1e3,
                                     "message": named[-1][3]}
    FIGURES["clock_skew"] = figures
    for k, v in figures.items():
        print(f"[4] {k}: {v}")


# ============================================================================ 5. latency, rate
def test_5_latency_and_rate_cross_host_and_loopback(rig):
    rig.cmd.stop()
    ensure_control(rig)
    figures = {}
    for label, probe in (("cross_host", rig.cmd_probe), ("loopback", rig.lo_probe)):
        f = figures[label] = {}
        f["latency_100hz"] = probe("latency", seconds=2.0, rate_hz=100.0,
                                    min_samples=40)
        assert probe("set_rate", rate_hz=1000.0)["ok"]
        time.sleep(0.3)
        f["rate_1khz"] = probe("rate", seconds=2.0)
        assert probe("set_rate", rate_hz=100.0)["ok"]
        lat = f["latency_100hz"]
        # how many probes got no answer in time is this host's figure (10 of 26 once, beside
        # 2 kHz floods at load 9.5); what must hold is that answers came
        assert lat["count"] > 10, (label, lat)
        # the rate reached at rate_hz 1000 is this host's figure (printed; the node campaign
        # reports it): 41 Hz once, beside a CPU hog and a benchmark. What must hold is that
        # the node kept its status stream at the new rate setting
        assert f["rate_1khz"]["n"] > 10, (label, f["rate_1khz"])
    FIGURES["latency_rate"] = figures
    print("[5] command-in -> velocity-out [ms] (in node: the tpik's publish; e2e: received "
          "back on the commanding host; transport: e2e - in node), TPIK rate at rate_hz 1000:")
    for label, f in figures.items():
        r = f["rate_1khz"]
        lat = f["latency_100hz"]
        print(f"    {label:10s} 100 Hz e2e {fmt(lat['e2e_ms'])}; in node {fmt(lat['in_node_ms'])}"
              f"; velocity transport {fmt(lat['transport_ms'])}")
        print(f"    {'':10s} rate_hz 1000: reached {r['rate_hz']:.0f} Hz, period "
              f"{fmt(r['period_ms'])} ms ({r['received_in_window']} of {r['n']} statuses "
              "received while it lasted)")
