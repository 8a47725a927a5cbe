<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mecanum_calibration</name>
  <version>0.1.0</version>
  <description>
    mecanum_identify: the suggested model's parameters (mass, centre of mass, yaw and wheel
    inertia, bearing friction, motor gains) identified by least squares from a recorded run
    (rosbag2: encoder angles and duty or wheel moments), with standard errors, an identifiability
    check, a held-out validation and a sim_node params file; mecanum_excite: the bounded
    excitation run (multisine or PRBS per wheel) against sim_node or driver_node, recorded.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>mecanum_kinematics</exec_depend>
  <exec_depend>mecanum_dynamics_sim</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>
  <exec_depend>mecanum_bringup</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>rcl_interfaces</test_depend>
  <test_depend>nexus_driver</test_depend>
  <test_depend>nexus_emulator</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
