"""The `ros2 run` path: kinematics_node and sim_node as two processes (not the one-process sim_stack).

Same golden teleop bag and tolerances as test_system_sim: the end pose is the ideal one (1.5 m,
1.5 m, 2.4 rad) within 0.08 m / 0.08 rad, and the simulator's encoder odometry follows its ground
truth within 0.05 m / 0.05 rad. kinematics_node runs with publish_odom:=false (sim_node publishes
odom, as in sim_stack), so every topic has one publisher.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from syslib import play_and_record, session

from mecanum_bringup.pathplot import path_from_messages
from mecanum_bringup.teleop_script import THESIS_SIMPLE_TRAJECTORIES, ideal_poses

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
    truth = path_from_messages(recorded['/ground_truth'])
    x, y, yaw = ideal_poses(THESIS_SIMPLE_TRAJECTORIES)[-1]
    assert truth.final[0] == pytest.approx(x, abs=0.08)
    assert truth.final[1] == pytest.approx(y, abs=0.08)
    assert math.remainder(truth.final[2] - yaw, 2 * math.pi) == pytest.approx(0.0, abs=0.08)
    assert recorded['_publishers'] == {'/odom': 1, '/wheel_commands': 1}


@pytest.mark.ros
def test_odometry_of_the_separate_simulator_follows_its_ground_truth(recorded):
    truth = path_from_messages(recorded['/ground_truth'])
    odom = path_from_messages(recorded['/odom'])
    times = odom.t[(odom.t >= truth.t[0]) & (odom.t <= truth.t[-1])]
    assert len(times) > 100
    gx, gy = (np.interp(times, truth.t, a) for a in (truth.x, truth.y))
    ox, oy = (np.interp(times, odom.t, a) for a in (odom.x, odom.y))
    assert np.max(np.hypot(ox - gx, oy - gy)) < 0.05
