# The node suite on a stock ROS 2 Jazzy install (the official image), built with colcon.
#
#   docker build -f docker/Dockerfile -t mecanum:jazzy .        # from the repository root
#   docker run --rm -it --net=host --ipc=host mecanum:jazzy     # sim_node (see docker/README.md)
#
# Dependencies come from the package.xml files (rosdep); what rosdep has no key for is pip-installed
# (the versions pinned in requirements.txt). No docker engine runs in this project's CI: the tests
# check what they can (tests/test_colcon_build.py, tests/test_package_deps.py).
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PYTHONUNBUFFERED=1 \
    MPLBACKEND=Agg

WORKDIR /ws
COPY ros_ws/src /ws/src

# Declared dependencies (exec, build and test keys of every package.xml), plus teleop for the
# documented `docker run ... teleop_twist_keyboard` and the mcap storage plugin of `ros2 bag`.
RUN apt-get update \
 && rosdep update --rosdistro "$ROS_DISTRO" \
 && rosdep install --from-paths src --ignore-src -y --rosdistro "$ROS_DISTRO" \
 && apt-get install -y --no-install-recommends \
      python3-pip \
      "ros-$ROS_DISTRO-teleop-twist-keyboard" \
      "ros-$ROS_DISTRO-rosbag2-storage-mcap" \
 && rm -rf /var/lib/apt/lists/*

# No rosdep keys: rosbags (bag_record/bag_play, mocap_to_bag) and c3d (mocap_bridge C3D files).
RUN pip3 install --no-cache-dir --break-system-packages rosbags==0.11.9 c3d==0.6.0

RUN source "/opt/ros/$ROS_DISTRO/setup.bash" \
 && colcon build --event-handlers console_direct- \
 && rm -rf build log

COPY docker/entrypoint.sh /entrypoint.sh
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "mecanum_dynamics_sim", "sim_node"]
