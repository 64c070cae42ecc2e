<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tog_ros</name>
  <version>0.1.0</version>
  <description>The rclpy plumbing the tog nodes share: executors and spin threads, the intra-process bus, the stamp join, QoS, publish counts and refusals, endpoint matching, managed (lifecycle) nodes and their /diagnostics, and the lookup of the graph composition registered in the ament index. Below the node packages (tog_sim, tog_synergy, tog_policy); it imports no tog package.</description>
  <maintainer email="dev@tog.invalid">tog developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
