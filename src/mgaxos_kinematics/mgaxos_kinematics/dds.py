"""DDS environments for launch files and tests: loopback (default) or a two-machine split.

One definition for every place that starts ROS 2 processes. Pure Python.

* Loopback (:func:`loopback_dds_environment`, :func:`use_loopback_dds`), as scripts/env.sh sets
  it: ROS 2 discovery limited to this host, Cyclone DDS, and the project's Cyclone profile
  (config/cyclonedds-localhost.xml: the loopback interface only, multicast off, unicast
  discovery to 127.0.0.1). The default everywhere.
* A real two-machine command/control split (:func:`network_dds_profile`,
  :func:`write_network_profile`, :func:`network_dds_environment`): a Cyclone profile generated
  from an interface name, the peers' addresses and optionally a domain id: that interface
  only, multicast off, unicast discovery to exactly the listed peers (every host of the split,
  this one included: with multicast off Cyclone finds only listed peers, so two processes on
  one host would otherwise miss each other). The launch files' ``dds_interface:=`` and
  ``dds_peers:=`` arguments use it through :func:`launch_dds_environment`; the generated file
  goes to the launch's log directory or a temporary directory, never into the repository.
  ``python3 -m mgaxos_kinematics.dds --interface IF --peers A,B`` writes one and prints the
  environment as ``export`` lines, for the ``ros2`` CLI on such a machine
  (docs/two_machines.md).
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

#: File name of the Cyclone DDS loopback profile in the project's config directory.
DDS_PROFILE = "cyclonedds-localhost.xml"
#: Variables that would widen or change discovery behind a profile's back (ROS_LOCALHOST_ONLY
#: is deprecated in Jazzy; ROS_STATIC_PEERS adds peers).
DISCOVERY_OVERRIDES = ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS")
#: Participants per host that unicast discovery reaches (ports of participant indices 0..32),
#: as in the loopback profile and rmw_cyclonedds_cpp's own default.
MAX_AUTO_PARTICIPANT_INDEX = 32


def loopback_dds_environment(config_dir, domain_id: int | None = None) -> dict[str, str]:
    """Environment that keeps ROS 2 / DDS traffic on this host.

    Args:
        config_dir: directory holding DDS_PROFILE (the repo's or the installed config/).
        domain_id: ROS_DOMAIN_ID to add (tests use one of their own), or None.

    Raises:
        FileNotFoundError: if ``config_dir`` has no profile: nothing may then start DDS.
    """
    return _cyclone_environment(Path(config_dir) / DDS_PROFILE, "LOCALHOST", domain_id,
                                "loopback ")


def _cyclone_environment(profile: Path, discovery_range: str, domain_id,
                         what: str = "") -> dict[str, str]:
    """Cyclone DDS with ``profile``, the discovery range, and the domain if given."""
    if not profile.is_file():
        raise FileNotFoundError(f"no DDS {what}profile {profile}")
    env = {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": discovery_range,
        "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
        "CYCLONEDDS_URI": "file://" + str(profile.resolve()),
    }
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(_domain(domain_id))
    return env


#: Environment variable added to every test's ROS domain id (default 0): a second copy of the
#: suite (a by-hand run beside ``colcon test`` or a CI run) with e.g. ``-60`` cannot talk to
#: the first one's nodes, which use the same ids.
DOMAIN_OFFSET_VARIABLE = "MGAXOS_TEST_DOMAIN_OFFSET"


def use_loopback_dds(config_dir, domain_id: int) -> dict[str, str]:
    """Put this process (and the ROS 2 processes it starts) on loopback DDS in ``domain_id``
    (plus ``$MGAXOS_TEST_DOMAIN_OFFSET``, if set).

    Updates os.environ with :func:`loopback_dds_environment` and drops variables that would
    widen discovery again (ROS_LOCALHOST_ONLY is deprecated in Jazzy; ROS_STATIC_PEERS adds
    peers). Returns the environment, for launch files' SetEnvironmentVariable actions.

    Raises:
        ValueError: if the offset is not an integer or moves the id out of 0..101 (the ids
            whose DDS ports are safe on Linux).
    """
    raw = os.environ.get(DOMAIN_OFFSET_VARIABLE, "0").strip() or "0"
    try:
        offset = int(raw)
    except ValueError:
        raise ValueError(f"{DOMAIN_OFFSET_VARIABLE}={raw!r} is not an integer") from None
    domain_id = int(domain_id) + offset
    if not 0 <= domain_id <= 101:
        raise ValueError(f"ROS domain id {domain_id} (with {DOMAIN_OFFSET_VARIABLE}={offset}) "
                         f"is outside 0..101")
    env = loopback_dds_environment(config_dir, domain_id)
    os.environ.update(env)
    for key in DISCOVERY_OVERRIDES:
        os.environ.pop(key, None)
    return env


# ============================================================================ two machines
_INTERFACE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]{0,14}$")
_HOST_NAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                        r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


def parse_peers(peers: str | Sequence[str]) -> list[str]:
    """The peers of ``dds_peers:=`` (``"a,b"`` or a list): IP addresses or host names.

    Every host of the split must be listed, this one included. Raises ValueError for an
    empty list, a duplicate or an entry that is neither an IP address nor a host name.
    """
    items = peers.split(",") if isinstance(peers, str) else list(peers)
    out: list[str] = []
    for raw in items:
        item = str(raw).strip()
        try:
            item = str(ipaddress.ip_address(item))
        except ValueError:
            if not _HOST_NAME.match(item) or item.replace(".", "").isdigit():
                raise ValueError(
                    f"dds_peers: {raw!r} is not an IP address or a host name") from None
        if item in out:
            raise ValueError(f"dds_peers: {item} listed twice")
        out.append(item)
    if not out:
        raise ValueError("dds_peers: at least one peer address is needed (multicast is off)")
    return out


def check_interface(interface: str) -> str:
    """A network interface name as Cyclone takes it (ValueError if it cannot be one)."""
    name = str(interface).strip()
    if not _INTERFACE_NAME.match(name):
        raise ValueError(f"dds_interface: {interface!r} is not a network interface name")
    return name


def network_dds_profile(interface: str, peers: str | Sequence[str],
                        domain_id: int | None = None) -> str:
    """Cyclone DDS profile (XML text) for one host of a two-machine split.

    ``interface``: the network interface that faces the other host (e.g. ``eth0``); DDS uses it
    and nothing else, multicast off. ``peers``: every host's address, this one's included
    (:func:`parse_peers`). ``domain_id``: pin the profile to one ROS domain (None: any, the
    domain comes from ROS_DOMAIN_ID as usual).
    """
    name = check_interface(interface)
    addresses = parse_peers(peers)
    domain = "any" if domain_id is None else str(_domain(domain_id))
    peer_lines = "\n".join(f"        <Peer Address={quoteattr(a)}/>" for a in addresses)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS profile of one host of the MGAXOS command/control split, generated by
  mgaxos_kinematics.dds (launch arguments dds_interface and dds_peers). DDS uses the one
  interface named below, never multicast, and discovers exactly the peers listed (every host
  of the split, this one included). See docs/two_machines.md.
-->
<CycloneDDS xmlns="https://cdds.io/config"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:schemaLocation="https://cdds.io/config https://raw.githubusercontent.com/eclipse-cyclonedds/cyclonedds/releases/0.10.x/etc/cyclonedds.xsd">
  <Domain Id="{domain}">
    <General>
      <Interfaces>
        <NetworkInterface name={quoteattr(name)} multicast="false"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <!-- SO_DONTROUTE: peers are on the link itself, never behind a gateway -->
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>{MAX_AUTO_PARTICIPANT_INDEX}</MaxAutoParticipantIndex>
      <Peers>
{peer_lines}
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""


def _domain(domain_id) -> int:
    d = int(domain_id)
    if not 0 <= d <= 232:
        raise ValueError(f"domain id {domain_id!r} outside 0..232")
    return d


def write_network_profile(out_dir, interface: str, peers: str | Sequence[str],
                          domain_id: int | None = None) -> Path:
    """Write :func:`network_dds_profile` to ``out_dir/cyclonedds-<interface>.xml``."""
    text = network_dds_profile(interface, peers, domain_id)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"cyclonedds-{check_interface(interface)}.xml"
    path.write_text(text)
    return path


def network_dds_environment(profile, domain_id: int | None = None) -> dict[str, str]:
    """Environment for a generated two-machine profile (:func:`write_network_profile`).

    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: rmw_cyclonedds_cpp then adds nothing but participant
    index settings that agree with the profile (LOCALHOST would add a localhost peer, OFF a
    discovery tag that no other host has). The caller also drops :data:`DISCOVERY_OVERRIDES`.
    """
    return _cyclone_environment(Path(profile), "SUBNET", domain_id)


def launch_dds_environment(config_dir, *, localhost: bool, interface: str = "",
                           peers: str = "", out_dir=None) -> tuple[dict[str, str], list[str]]:
    """What a launch file sets for its nodes: (variables to set, variables to unset).

    ``interface`` non-empty (``dds_interface:=``): the two-machine profile for it and
    ``peers`` (``dds_peers:=``, required), written to ``out_dir`` (a new temporary directory if
    None); ``dds_localhost`` is then ignored. Otherwise ``localhost`` true (the default): the
    loopback profile of ``config_dir``; false: nothing (the caller's environment).

    Raises:
        ValueError: peers without an interface, or an interface without peers, or bad values.
    """
    interface, peers = str(interface).strip(), str(peers).strip()
    if interface:
        if not peers:
            raise ValueError(f"dds_interface:={interface} needs dds_peers:=<addr>[,<addr>...] "
                             "(every host of the split, this one included)")
        if out_dir is None:
            out_dir = tempfile.mkdtemp(prefix="mgaxos-dds-")
        profile = write_network_profile(out_dir, interface, peers)
        return network_dds_environment(profile), list(DISCOVERY_OVERRIDES)
    if peers:
        raise ValueError(f"dds_peers:={peers} needs dds_interface:=<name> (the interface that "
                         "faces the other host)")
    if localhost:
        return loopback_dds_environment(config_dir), []
    return {}, []


def main(argv: Sequence[str] | None = None) -> int:
    """``python3 -m mgaxos_kinematics.dds --interface IF --peers A,B [--out DIR]``: write the
    two-machine profile and print the environment for it as ``export`` lines (for ``eval``)."""
    ap = argparse.ArgumentParser(
        prog="python3 -m mgaxos_kinematics.dds",
        description="Write a Cyclone DDS profile for one host of a two-machine split and print "
                    "its environment as export lines: eval \"$(python3 -m "
                    "mgaxos_kinematics.dds --interface eth0 --peers "
                    "192.168.10.1,192.168.10.2)\"")
    ap.add_argument("--interface", required=True, help="interface facing the other host")
    ap.add_argument("--peers", required=True,
                    help="every host's address, comma-separated, this one's included")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="also export ROS_DOMAIN_ID (default: leave it as it is)")
    ap.add_argument("--out", default=None,
                    help="directory of the profile (default: a new temporary directory)")
    args = ap.parse_args(argv)
    try:
        out = args.out if args.out is not None else tempfile.mkdtemp(prefix="mgaxos-dds-")
        profile = write_network_profile(out, args.interface, args.peers)
        env = network_dds_environment(profile, args.domain_id)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for key in DISCOVERY_OVERRIDES:
        print(f"unset {key}")
    for key, value in env.items():
        print(f"export {key}={value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
