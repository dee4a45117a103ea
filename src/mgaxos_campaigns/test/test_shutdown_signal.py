"""Every node exits 0 on SIGINT and SIGTERM while its inputs flood (the fast shutdown loop).

The long version is ``python3 -m mgaxos_campaigns.ros.shutdown_loop`` (200 cycles per node). Here
each node is started, flooded at 2 kHz per input topic and signalled a few times; every exit
code must be 0, and the tpik node's last velocity command must be all zeros. Before the fix
in ``node_tools.run_node`` (the handler raised KeyboardInterrupt, which could land inside
rclpy's message take) most cycles of every node exited 1.

DDS stays on the loopback interface, in a domain of its own (78).
"""

import random
import signal
from pathlib import Path

import pytest

from mgaxos_kinematics.dds import use_loopback_dds

DDS_ENV = use_loopback_dds(Path(__file__).resolve().parents[3] / "config", 78)

pytest.importorskip("rclpy", reason="rclpy not importable: ROS 2 Jazzy not sourced")
pytest.importorskip("mgaxos_msgs.msg", reason="mgaxos_msgs not built")

from mgaxos_campaigns.ros import shutdown_loop  # noqa: E402

CYCLES = 4  # per node: two SIGINT, two SIGTERM


@pytest.fixture(scope="module")
def flooder():
    f = shutdown_loop._Flooder(rate=2000.0)
    yield f
    f.close()


@pytest.mark.parametrize("node", list(shutdown_loop.NODES))
def test_node_exits_zero_on_signals_while_flooded(flooder, node, tmp_path):
    import os

    tally = shutdown_loop.run_cycles(
        flooder, node, CYCLES, [signal.SIGINT, signal.SIGTERM], tmp_path, dict(os.environ),
        random.Random(node), verbose=True)
    logs = {p.name: p.read_text()[-2000:] for p in tmp_path.glob("*.log")}
    assert tally.cycles == CYCLES
    assert tally.nonzero_exits == [], logs
    assert tally.nonzero_last_velocity == [], logs
