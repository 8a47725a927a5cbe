"""The main job (drive_demo, what `./dev run` starts) end to end: the bag, the PNG and the report.

Judged: the process ends with 0; the bag holds the five topics with the whole scripted drive
(cmd_vel carries every segment's twist); the PNG is a PNG; the report names both files and says how
to drive the vehicle yourself; the simulated vehicle ends near the commanded pose (0.15 m, 0.3 rad:
loose, the judging of the simulator lives in test_system_sim.py).
"""

from __future__ import annotations

import math

import pytest

from mecanum_bringup.pathplot import path_from_messages
from mecanum_bringup.teleop_script import THESIS_SIMPLE_TRAJECTORIES, ideal_poses
from mecanum_ros_common.bagio import bag_topics, deserialize_all


@pytest.mark.ros
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_drive_demo_writes_bag_and_plot_and_tells_how_to_drive(tmp_path, processes, storage):
    """Both storages the README offers (sqlite3: the recorder writes from the spin thread)."""
    demo = processes.start('drive_demo', '--out', str(tmp_path / 'out'), '--storage', storage)
    demo.wait(120)
    log = processes.logs()
    assert demo.returncode == 0, log
    (run,) = (tmp_path / 'out').iterdir()
    bag, png = run / 'bag', run / 'path.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert str(bag) in log and str(png) in log
    assert 'teleop_twist_keyboard' in log and 'Shift' in log and 'geometry_msgs/msg/Twist' in log
    assert any(bag.glob('*.db3' if storage == 'sqlite3' else '*.mcap'))
    assert set(bag_topics(bag)) == {'/cmd_vel', '/odom', '/ground_truth', '/wheel_commands', '/joint_states'}
    recorded = deserialize_all(bag, ['/cmd_vel', '/ground_truth'])
    twists = {(m.linear.x, m.linear.y, m.angular.z) for _, m in recorded['/cmd_vel']}
    assert {(s.vx, s.vy, s.wz) for s in THESIS_SIMPLE_TRAJECTORIES} <= twists
    x, y, yaw = path_from_messages(recorded['/ground_truth']).final
    ix, iy, iyaw = ideal_poses(THESIS_SIMPLE_TRAJECTORIES)[-1]
    assert math.hypot(x - ix, y - iy) < 0.15
    assert abs(yaw - iyaw) < 0.3
