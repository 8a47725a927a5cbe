"""The ROS layer shared by every node and tool of the suite; nothing in it knows the vehicle."""
