<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pend_bridge</name>
  <version>0.1.0</version>
  <description>Serial bridge between ROS 2 and the Arduino Due firmware of the real plant.</description>
  <maintainer email="maintainers@pend.invalid">pend maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>pend_plant</exec_depend>
  <exec_depend>pend_control</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- pend_bridge.fuzz (the protocol fuzzing of the tests and bench/fuzz_protocol.py) -->
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
