"""mecanum_bringup: rosbag2 record/play (rclpy raw messages + the rosbags container) and drive_demo.

Pure cores: ``msgtypes`` (type name → class, definition, hash), ``bagio`` (bag writing/reading),
``playback`` (timing plan), ``teleop_script`` (the scripted drive), ``pathplot`` (the PNG). ROS glue:
``record_node`` (bag_record), ``play_node`` (bag_play), ``demo`` (drive_demo).
"""
