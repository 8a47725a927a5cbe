<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>nexus_emulator</name>
  <version>0.1.0</version>
  <description>
    The Nexus 10011 board emulator: the firmware's protocol behaviour as a pure board model, on a
    pseudo-terminal with fault injection and a control socket, its motors and vehicle simulated by
    mecanum_dynamics_sim. For tests and benches; a real robot needs only nexus_driver.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>nexus_driver</exec_depend>
  <exec_depend>mecanum_dynamics_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>  <!-- params_file: cli.py reads the params file as rcl does -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-serial</test_depend>
  <test_depend>mecanum_kinematics</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
