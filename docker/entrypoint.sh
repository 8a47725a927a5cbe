#!/bin/bash
# Source ROS 2 Jazzy and the workspace, then run the command (default: the simulator node).
set -e
source "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"
source /ws/install/setup.bash
exec "$@"
