<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mecanum_control</name>
  <version>0.1.0</version>
  <description>
    trajectory_follower: follows a timed nav_msgs/Path or a built-in trajectory with a kinematic
    controller (cmd_vel) or a computed-torque controller on the suggested model (wheel_efforts),
    after checking the whole trajectory against the wheel speed and moment limits.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>
  <exec_depend>mecanum_kinematics</exec_depend>
  <exec_depend>mecanum_dynamics_sim</exec_depend>
  <exec_depend>mecanum_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
