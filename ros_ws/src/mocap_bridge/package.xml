<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mocap_bridge</name>
  <version>0.1.0</version>
  <description>
    A.R.T. DTrack2 motion capture into ROS 2: a fast parser of the DTrack2 ASCII UDP stream, sources
    (UDP, recorded DTrack streams, C3D, TRC, CSV), a node publishing body poses, markers and the
    vehicle's ground-truth odometry, a DTrack2 sender, and a bag converter. The propulsion analysis
    on its recordings is the wheelchair_propulsion package.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>  <!-- bag writer, jit (the numba shim) -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip-only (no rosdep key on Jazzy): c3d (C3D reader/writer) and rosbags (under
       mecanum_ros_common's bag writer, which mocap_to_bag uses). Install them with
       `pip install c3d rosbags` (requirements.txt pins them). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
