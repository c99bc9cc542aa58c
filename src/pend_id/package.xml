<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pend_id</name>
  <version>0.1.0</version>
  <description>Identification of the cart-pole: excitation, rosbag2 recording, ARX/ARMAX, model-against-measurement diagnosis.</description>
  <maintainer email="maintainers@pend.invalid">pend maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>pend_plant</exec_depend>
  <exec_depend>pend_control</exec_depend>
  <exec_depend>pend_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <!-- rosbags (MCAP/sqlite3 rosbag2 reading and writing) has no system package: rosdep installs it
       from PyPI through its pip key; here the pinned requirements.txt does (make venv). -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
