<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tog_bringup</name>
  <version>0.1.0</version>
  <description>Starts the tog node graph: the sim and osc (tog_sim), the synergy decoder (tog_synergy) and optionally the serving grasp policy (tog_policy), as processes or composed in one (ros2 run tog_bringup bringup), or by launch/tog.launch.py on a ROS 2 install with launch_ros. The only package that knows every node; the packages it starts know nothing of each other.</description>
  <maintainer email="dev@tog.invalid">tog developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>tog_msgs</exec_depend>
  <exec_depend>tog_ros</exec_depend>
  <exec_depend>tog_sim</exec_depend>
  <exec_depend>tog_synergy</exec_depend>
  <exec_depend>tog_policy</exec_depend>
  <!-- launch/tog.launch.py needs these on a real Jazzy install (not on the package index here) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
