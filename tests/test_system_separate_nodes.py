"""The `ros2 run` path: kinematics_node and sim_node as two processes (not the one-process sim_stack).

Same golden teleop bag and tolerances as test_system_sim: the end pose is the ideal one (1.5 m,
1.5 m, 2.4 rad) within 0.08 m / 0.08 rad, and the simulator's encoder odometry follows its ground
truth within 0.05 m / 0.05 rad. kinematics_node runs with publish_odom:=false (sim_node publishes
odom, as in sim_stack), so every topic has one publisher.
"""

from __future__ import annotations

import pytest
from syslib import assert_ends_at_the_ideal_pose, assert_odometry_follows, play_and_record, session

TOPICS = ['cmd_vel', 'odom', 'ground_truth', 'wheel_commands']
TIMEOUT = ('-p', 'cmd_timeout:=2.0')  # see test_system_sim.SIM_ARGS


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    with session(tmp_path_factory.mktemp('separate')) as (processes, probe, tmp):
        processes.start('sim_node', '--ros-args', *TIMEOUT)
        processes.start('kinematics_node', '--ros-args', '-p', 'publish_odom:=false', *TIMEOUT)
        bag = play_and_record(processes, probe, tmp / 'bag', 'teleop_thesis', TOPICS,
                              ready_publishers=['/odom', '/ground_truth', '/wheel_commands'],
                              cmd_subscribers={'/cmd_vel': 2})
        bag['_publishers'] = {t: probe.node.count_publishers(t) for t in ('/odom', '/wheel_commands')}
        return bag


@pytest.mark.ros
def test_two_processes_drive_the_ideal_path(recorded):
    assert_ends_at_the_ideal_pose(recorded['/ground_truth'])
    assert recorded['_publishers'] == {'/odom': 1, '/wheel_commands': 1}


@pytest.mark.ros
def test_odometry_of_the_separate_simulator_follows_its_ground_truth(recorded):
    assert_odometry_follows(recorded['/ground_truth'], recorded['/odom'])
