<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mecanum_bringup</name>
  <version>0.1.0</version>
  <description>
    sim_stack and hardware_stack: kinematics_node beside the simulator or the Nexus driver in one
    process; rosbag2 bag_record / bag_play for any importable message type (rclpy raw subscriptions and
    the rosbags container, metadata version 9), and drive_demo: the simulator stack driven through
    the thesis's simple trajectories, recorded to a bag and plotted; odom_eval: odometry against a
    ground truth (motion capture or the simulator) from a bag, SE(2) alignment, ATE and RPE.
  </description>
  <maintainer email="dev@mecanum.local">Mecanum developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>mecanum_ros_common</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>mecanum_kinematics</exec_depend>
  <exec_depend>mecanum_dynamics_sim</exec_depend>
  <exec_depend>nexus_driver</exec_depend>
  <exec_depend>nexus_emulator</exec_depend>  <!-- stop_trial starts it (bench, system test) -->
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags has no rosdep key: pip install rosbags (docker/Dockerfile does it) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>builtin_interfaces</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
