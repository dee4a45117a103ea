<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS profile that keeps all MGAXOS DDS traffic on this host (loopback only).
  Element names follow the Cyclone DDS 0.10.x configuration reference (the release that ROS 2
  Jazzy's rmw_cyclonedds_cpp uses). Use it through scripts/env.sh, which sets
    RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    CYCLONEDDS_URI=file://<repo>/config/cyclonedds-localhost.xml
  With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_cyclonedds_cpp already adds AllowMulticast
  false, ParticipantIndex auto, MaxAutoParticipantIndex 32 and a "localhost" peer in front of
  this file; the values below agree with those, and this file additionally pins the interface
  to loopback so the settings hold even where the discovery range is not set.
  On macOS the loopback interface is "lo0", not "lo".
  For a real two-machine command/control split, do not use this file: the launch arguments
  dds_interface:=<name> dds_peers:=<addr>,<addr> generate a profile of the same shape for that
  link (docs/two_machines.md).
-->
<CycloneDDS xmlns="https://cdds.io/config"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:schemaLocation="https://cdds.io/config https://raw.githubusercontent.com/eclipse-cyclonedds/cyclonedds/releases/0.10.x/etc/cyclonedds.xsd">
  <Domain Id="any">
    <General>
      <Interfaces>
        <!-- only the loopback interface; never multicast on it -->
        <NetworkInterface name="lo" multicast="false"/>
      </Interfaces>
      <!-- no multicast at all: discovery goes to the unicast peers below -->
      <AllowMulticast>false</AllowMulticast>
      <!-- SO_DONTROUTE: never hand a packet to a gateway, whatever the routing table says -->
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <!-- unicast discovery needs predictable ports: one participant index per process -->
      <ParticipantIndex>auto</ParticipantIndex>
      <!-- room for up to 33 ROS 2 processes on this host (nodes, ros2 CLI, its daemon, tests) -->
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
