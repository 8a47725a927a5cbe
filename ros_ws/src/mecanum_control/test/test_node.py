"""trajectory_follower as a process with sim_node (and kinematics_node for the kinematic controller).

Stated bounds: following the curve with ground_truth feedback, the ATE of ground_truth against the
follower's own reference (published at each feedback stamp) is below 0.05 m for the kinematic
controller (through kinematics_node's ramps and the sim's speed loops) and for the computed-torque
one (wheel_efforts straight to the wheels); the follower ends by itself with status 0 and its last
command is zero. A too fast trajectory ends it at start with one ``cannot start:`` line.
"""

from __future__ import annotations

import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from mecanum_bringup.pathplot import yaw_of
from mecanum_bringup.trajectory_eval import Trajectory, evaluate

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ATE_BOUND = 0.05  # m


def poses(messages: list) -> Trajectory:
    t = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
    xy = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in messages]
    return Trajectory(t, xy, [yaw_of(m.pose.pose.orientation) for m in messages])


@pytest.mark.parametrize('controller', ['kinematic', 'computed_torque'])
def test_the_follower_drives_the_simulated_vehicle_along_the_curve(processes, ros_probe, controller):
    truth = ros_probe.collect(Odometry, 'ground_truth')
    reference = ros_probe.collect(Odometry, 'reference')
    if controller == 'kinematic':
        commands = ros_probe.collect(Twist, 'cmd_vel')
        processes.start('kinematics_node', '--ros-args', '-p', 'cmd_timeout:=2.0')
    else:
        commands = ros_probe.collect(JointState, 'wheel_efforts')
    processes.start('sim_node', '--ros-args', '-p', 'cmd_timeout:=2.0')
    ros_probe.wait_for(lambda: len(truth) > 0, timeout=60, what='first ground_truth')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=curve',
                               '-p', f'controller:={controller}', '-p', 'feedback_topic:=ground_truth')
    assert follower.wait(timeout=180) == 0
    ros_probe.wait_for(lambda: len(commands) > 0, what='the last command')
    assert len(reference) > 100
    ev = evaluate(poses(truth), poses(reference), align='none', delta=0.5)
    assert ev.ate.rmse < ATE_BOUND, ev.ate
    last = commands[-1]
    if controller == 'kinematic':
        assert (last.linear.x, last.linear.y, last.angular.z) == (0.0, 0.0, 0.0)
    else:
        assert list(last.effort) == [0.0] * 4


def test_an_infeasible_trajectory_is_refused_before_anything_moves(processes):
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', 'speed:=3.0')
    assert follower.wait(timeout=60) == 2
    log = processes.started[-1][1].read_text()
    assert log.count('cannot start:') == 1 and 'infeasible: wheel speed' in log and 'Traceback' not in log
