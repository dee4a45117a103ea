"""The pure helpers of the two-host probe (mgaxos_campaigns.ros.two_hosts) and the tagged commands
of docs/two_machines.md that the two-host test runs, without ROS."""

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from mgaxos_campaigns.node_cases import blank_command, valid_command
from mgaxos_campaigns.ros import two_hosts

ROOT = Path(__file__).resolve().parents[1]
NETNS = ROOT / "scripts" / "netns_hosts.sh"


def test_command_fields_are_every_field_in_a_fixed_order():
    msg = valid_command(blank_command(), 1_700_000_000_123_456_789, (-0.2, -0.4, 0.0),
                        (0.0, -0.01, 0.0))
    f = two_hosts.command_fields(msg)
    assert len(f) == len(two_hosts.COMMAND_FIELDS) == 24
    assert f[:3] == [1_700_000_000, 123_456_789, "mgaxos_base"]
    assert f[4:7] == [-0.2, -0.4, 0.0] and f[14] == -0.01
    assert f[-4:] == [False, True, False, False]
    other = valid_command(blank_command(), 1_700_000_000_123_456_789, (-0.2, -0.4, 1e-12))
    assert two_hosts.command_fields(other) != f  # any difference shows


def test_stamp_offset():
    assert two_hosts.stamp_offset_ns(5.0) == 5_000_000_000
    assert two_hosts.stamp_offset_ns(-0.6) == -600_000_000
    with pytest.raises(ValueError):
        two_hosts.stamp_offset_ns(float("nan"))


def test_match_request():
    status = [1.0, 2_000, 1, "clock skew: command stamps 5.000 s ahead of this node's clock", 3,
              [0.0] * 4]
    m = two_hosts.match_request
    assert m(status, "status", {"state": [1, 2], "text": "clock skew", "stamp_after_ns": 1_999})
    assert not m(status, "status", {"state": [3]})
    assert not m(status, "status", {"stamp_after_ns": 2_000})
    assert m(status, "status", {"pattern": r"^clock skew: .* (4\.9|5\.0)\d* s ahead"})
    assert not m(status, "status", {"pattern": r"^(?!clock skew)"})
    log = [1.0, "trajectory_generator", 30, "control computer lost: no TPIK status"]
    assert m(log, "rosout", {"node": "trajectory_generator", "text": "lost"})
    assert not m(log, "rosout", {"node": "tpik"})
    assert m([1.0, 5, 6, True], "velocity", {"nonzero": True})
    with pytest.raises(ValueError):
        m(log, "nothing", {})


def test_the_doc_has_the_commands_the_test_runs():
    text = (ROOT / "docs" / "two_machines.md").read_text()
    blocks = {m.group(1): m.group(2) for m in
              re.finditer(r"```bash\n#\s*\[(.+?)\]\n(.*?)```", text, flags=re.S)}
    assert set(blocks) == {"control computer", "command computer", "command computer: check"}
    for tag, launch in (("control computer", "control"), ("command computer", "command")):
        (cmd,) = [ln for ln in blocks[tag].splitlines() if ln.strip()]
        assert cmd.startswith(f"ros2 launch mgaxos_trajectory {launch}.launch.py ")
        assert "dds_interface:=$IFACE dds_peers:=$PEERS" in cmd


def test_netns_script_names_the_hosts():
    out = subprocess.run(["bash", str(NETNS), "env", "ctl"], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["NETNS=mgaxos_ctl", "IFACE=mgx-ctl", "ADDR=10.213.57.2",
                   "PEERS=10.213.57.1,10.213.57.2"]
    assert subprocess.run(["bash", str(NETNS)], capture_output=True).returncode == 2  # usage


def test_netns_script_refuses_without_root():
    cmd = ["bash", str(NETNS), "up"]
    if os.geteuid() == 0:  # as nobody
        if shutil.which("setpriv") is None:
            pytest.skip("running as root and no setpriv to drop it")
        cmd = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *cmd]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 1 and "needs root" in r.stderr, r.stderr
