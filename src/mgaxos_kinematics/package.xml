<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mgaxos_kinematics</name>
  <version>0.1.0</version>
  <description>
    Kinematic model of the 8-joint MGA Exoskeleton (modified D-H, task Jacobians, SEW angle,
    singularity analysis) and its task-priority inverse kinematics (TPIK) with task
    reconstruction, plus the tpik_node ROS 2 adapter. The library imports no rclpy.
  </description>
  <maintainer email="maintainers@mgaxos.invalid">MGAXOS maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>mgaxos_msgs</exec_depend>
  <!-- the compiled kernels of the control step (optional: without it the numpy path runs) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
