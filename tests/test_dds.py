"""The DDS environments of mgaxos_kinematics.dds: loopback default, two-machine profiles."""

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mgaxos_kinematics import dds

CONFIG = Path(__file__).resolve().parents[1] / "config"
NS = {"c": "https://cdds.io/config"}


def _profile(text: str):
    root = ET.fromstring(text.encode())
    dom = root.find("c:Domain", NS)
    return {
        "domain": dom.get("Id"),
        "interfaces": [(i.get("name"), i.get("multicast"))
                       for i in dom.findall("c:General/c:Interfaces/c:NetworkInterface", NS)],
        "multicast": dom.findtext("c:General/c:AllowMulticast", namespaces=NS),
        "dontroute": dom.findtext("c:General/c:DontRoute", namespaces=NS),
        "peers": [p.get("Address") for p in dom.findall("c:Discovery/c:Peers/c:Peer", NS)],
        "index": dom.findtext("c:Discovery/c:ParticipantIndex", namespaces=NS),
    }


def test_network_profile_pins_the_interface_and_lists_every_peer():
    p = _profile(dds.network_dds_profile("mgx-ctl", "10.213.57.1, 10.213.57.2"))
    assert p == {"domain": "any", "interfaces": [("mgx-ctl", "false")], "multicast": "false",
                 "dontroute": "true", "peers": ["10.213.57.1", "10.213.57.2"], "index": "auto"}
    assert _profile(dds.network_dds_profile("eth0", ["fe80::1", "ctl.local"], 42))["domain"] == "42"


def test_loopback_profile_has_the_same_shape():
    p = _profile((CONFIG / dds.DDS_PROFILE).read_text())
    assert p["interfaces"] == [("lo", "false")] and p["peers"] == ["127.0.0.1"]
    assert p["multicast"] == "false" and p["index"] == "auto"


@pytest.mark.parametrize("peers", ["", " , ", "10.0.0.1,10.0.0.1", "10.0.0.300", "a b",
                                   "<x>", "10.0.0.1;10.0.0.2", "1.2.3"])
def test_bad_peers_refused(peers):
    with pytest.raises(ValueError, match="dds_peers"):
        dds.network_dds_profile("eth0", peers)


@pytest.mark.parametrize("name", ["", "a" * 16, "eth 0", "eth0/1", '"x"', "-x"])
def test_bad_interface_refused(name):
    with pytest.raises(ValueError, match="dds_interface"):
        dds.network_dds_profile(name, "10.0.0.1")


def test_launch_environment_defaults_to_the_loopback_profile(tmp_path):
    env, unset = dds.launch_dds_environment(CONFIG, localhost=True, out_dir=tmp_path)
    assert env == dds.loopback_dds_environment(CONFIG) and unset == []
    assert env["CYCLONEDDS_URI"].endswith("/config/cyclonedds-localhost.xml")
    assert list(tmp_path.iterdir()) == []  # nothing generated
    assert dds.launch_dds_environment(CONFIG, localhost=False) == ({}, [])


def test_launch_environment_for_a_split_writes_the_profile_out_of_the_repository(tmp_path):
    env, unset = dds.launch_dds_environment(CONFIG, localhost=True, interface="mgx-cmd",
                                            peers="10.213.57.1,10.213.57.2", out_dir=tmp_path)
    profile = tmp_path / "cyclonedds-mgx-cmd.xml"
    assert env == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                   "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
                   "CYCLONEDDS_URI": "file://" + str(profile.resolve())}
    assert set(unset) == {"ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"}
    assert _profile(profile.read_text())["peers"] == ["10.213.57.1", "10.213.57.2"]
    with pytest.raises(ValueError, match="needs dds_peers"):
        dds.launch_dds_environment(CONFIG, localhost=True, interface="eth0", out_dir=tmp_path)
    with pytest.raises(ValueError, match="needs dds_interface"):
        dds.launch_dds_environment(CONFIG, localhost=True, peers="10.0.0.1", out_dir=tmp_path)


def test_cli_prints_the_environment(tmp_path, capsys):
    assert dds.main(["--interface", "mgx-cmd", "--peers", "10.213.57.1,10.213.57.2",
                     "--domain-id", "90", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "unset ROS_STATIC_PEERS" in lines and "export ROS_DOMAIN_ID=90" in lines
    assert f"export CYCLONEDDS_URI=file://{tmp_path.resolve()}/cyclonedds-mgx-cmd.xml" in lines
    assert dds.main(["--interface", "mgx-cmd", "--peers", "", "--out", str(tmp_path)]) == 2
    assert "dds_peers" in capsys.readouterr().err


def test_use_loopback_dds_adds_the_test_domain_offset(monkeypatch):
    from mgaxos_kinematics.dds import DOMAIN_OFFSET_VARIABLE, use_loopback_dds

    config = Path(__file__).resolve().parents[1] / "config"
    for key in ("ROS_DOMAIN_ID", "CYCLONEDDS_URI", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                "RMW_IMPLEMENTATION", DOMAIN_OFFSET_VARIABLE):
        monkeypatch.delenv(key, raising=False)
    assert use_loopback_dds(config, 80)["ROS_DOMAIN_ID"] == "80"
    monkeypatch.setenv(DOMAIN_OFFSET_VARIABLE, "-60")
    assert use_loopback_dds(config, 80)["ROS_DOMAIN_ID"] == "20"
    assert os.environ["ROS_DOMAIN_ID"] == "20"
    for bad in ("x", "-81", "30"):  # not a number; below 0; above 101
        monkeypatch.setenv(DOMAIN_OFFSET_VARIABLE, bad)
        with pytest.raises(ValueError, match=DOMAIN_OFFSET_VARIABLE):
            use_loopback_dds(config, 80)
