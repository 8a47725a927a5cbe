<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nexus_driver</name>
  <version>0.1.0</version>
  <description>
    Nexus 10011 Mecanum kit: the framed binary serial protocol (Python and C codecs, shared test
    vectors), the ATmega328P firmware, the wiring check and the driver node. Needs no simulator
    (its tests start the board emulator of nexus_emulator).
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>mecanum_kinematics</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- the hardware-path tests start the nexus_emulator executable (emulator_harness); not a
       test_depend: nexus_emulator depends on this package, a cycle colcon refuses -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
