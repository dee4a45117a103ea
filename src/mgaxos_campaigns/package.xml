<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mgaxos_campaigns</name>
  <version>0.1.0</version>
  <description>
    The proving ground of the MGA Exoskeleton stack: the library campaign (mgaxos-campaign, no
    ROS), the node campaign and the cycle profile against the real nodes, and the rigs and
    harnesses of the launch tests that drive them (two-host probe, shutdown loop). No product
    package depends on it. The library imports no rclpy; only its ros/ modules do.
  </description>
  <maintainer email="maintainers@mgaxos.invalid">MGAXOS maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>mgaxos_kinematics</exec_depend>
  <exec_depend>mgaxos_msgs</exec_depend>
  <exec_depend>mgaxos_servo_sim</exec_depend>
  <exec_depend>mgaxos_trajectory</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>launch</test_depend>
  <test_depend>launch_ros</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
