"""docker/ is consistent with the workspace (no docker engine here: the files are checked statically)."""

from __future__ import annotations

import re

from syslib import REPO_ROOT, packages

DOCKER = REPO_ROOT / 'docker'
STOCK = {('teleop_twist_keyboard', 'teleop_twist_keyboard')}


def ros2_runs(text: str) -> set[tuple[str, str]]:
    return set(re.findall(r'ros2 run ([A-Za-z0-9_]+) ([A-Za-z0-9_]+)', text))


def test_every_ros2_run_names_an_entry_point():
    scripts = {(p.name, s) for p in packages() for s in p.console_scripts()}
    runs = ros2_runs((DOCKER / 'Dockerfile').read_text()) | ros2_runs((DOCKER / 'README.md').read_text())
    assert ('mecanum_dynamics_sim', 'sim_node') in runs
    unknown = runs - scripts - STOCK
    assert not unknown, f'docker/ runs executables no package installs: {sorted(unknown)}'


def test_dockerfile_builds_from_ros_jazzy_with_rosdep_and_colcon():
    text = (DOCKER / 'Dockerfile').read_text()
    assert re.search(r'^FROM ros:jazzy\b', text, re.M)
    assert 'COPY ros_ws/src' in text
    assert 'rosdep install --from-paths src --ignore-src -y' in text
    assert 'colcon build' in text
    assert 'CMD ["ros2", "run", "mecanum_dynamics_sim", "sim_node"]' in text
    assert 'ENTRYPOINT ["/entrypoint.sh"]' in text


def test_entrypoint_sources_ros_and_the_install():
    text = (DOCKER / 'entrypoint.sh').read_text()
    assert text.startswith('#!/bin/bash')
    assert 'source "/opt/ros/${ROS_DISTRO:-jazzy}/setup.bash"' in text
    assert 'source /ws/install/setup.bash' in text
    assert 'exec "$@"' in text
