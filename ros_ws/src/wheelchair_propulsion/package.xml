<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wheelchair_propulsion</name>
  <version>0.1.0</version>
  <description>
    The wheelchair-propulsion analysis of the thesis's chapter 5 (pure numpy/scipy, no rclpy): joint
    angles, push detection and push angles, stroke patterns, plots, synthetic captures with known
    truth, and the mocap_analyze CLI. Recordings are read through mocap_bridge.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mocap_bridge</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>ament_index_python</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
