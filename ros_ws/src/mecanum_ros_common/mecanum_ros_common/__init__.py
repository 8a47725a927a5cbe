"""The ROS layer shared by every node and tool of the suite; nothing in it knows the vehicle.

Bags: ``bagio`` (writing, reading, mending rosbag2 bags), ``bagstore`` (the storage files as a
recording that may be killed at any moment), ``msgtypes`` (type name → class, definition, hash),
``bagcheck`` (an independent reader for tests). Params files: ``params_file`` (read as rcl reads them).
"""
