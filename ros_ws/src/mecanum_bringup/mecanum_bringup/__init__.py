"""mecanum_bringup: rosbag2 record/play (rclpy raw messages + the rosbags container) and drive_demo.

Bags are written and read by mecanum_ros_common (``bagio``, ``msgtypes``). Pure cores:
``playback`` (timing plan), ``teleop_script`` (the scripted drive), ``pathplot`` (the PNG). ROS glue:
``record_node`` (bag_record), ``play_node`` (bag_play), ``demo`` (drive_demo).
"""
