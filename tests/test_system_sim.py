"""System test of the simulator stack: a teleop bag in, a recorded bag out, judged offline.

Processes: sim_stack (kinematics_node + sim_node), bag_record, bag_play of the golden
tests/fixtures/teleop_thesis bag (the thesis's simple trajectories: forward 0.3 m/s 3 s, left strafe
0.3 m/s 3 s, diagonal (0.2, 0.2) m/s 3 s, rotation 0.6 rad/s 4 s, stop 2 s). Stated tolerances:
- the body twist of ground_truth, its median over each segment after its ramp (1 s in), is the
  commanded one within 0.03 m/s and 0.05 rad/s;
- the final pose is the ideal (1.5 m, 1.5 m, 2.4 rad) within 0.08 m and 0.08 rad (acceleration
  ramps of 1 m/s^2 and 3 rad/s^2 and the speed loops shift the path a little), plus 0.3 m/s for
  each second the stack's process stalled (syslib.stalled_seconds);
- wheel odometry follows ground truth within 0.05 m and 0.05 rad along the whole path (the
  suggested model has no slip, so only encoder quantisation and timing separate them);
- the offline reference is mecanum_dynamics_sim.drive.DrivenVehicle: the suggested model of
  simulate(...), stepped at 1 kHz RK4 with the motors and speed PIDs that turn wheel-speed commands into
  the wheel moments simulate() takes, exactly what sim_node runs, but without ROS or a clock;
- an offline DrivenVehicle fed the recorded wheel_commands, each at the simulated time it arrived
  at (the recorded ground_truth pairs wall and simulated time), ends within 0.01 m / 0.01 rad of the
  recorded ground truth (measured: 0.03-0.5 mm), and one fed the recorded cmd_vel through
  kinematics_node's defaults (ramps, 120 rpm) and this run's timeout, each command at the
  simulated time kinematics_node answered it, within 0.08 m / 0.08 rad plus, for each stall of the
  stack's process (a gap in its 50 Hz wheel_commands), the stall's length at 0.3 m/s / 0.6 rad/s
  (measured: 0.4 mm in a quiet run; 0.10 m after one 0.34 s stall at the first command).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from syslib import (
    assert_ends_at_the_ideal_pose,
    assert_odometry_follows,
    first_motion_ns,
    offline_vehicle_from_cmd_vel,
    offline_vehicle_from_wheel_commands,
    play_and_record,
    session,
    stalled_seconds,
)

from mecanum_bringup.pathplot import path_from_messages
from mecanum_bringup.teleop_script import THESIS_SIMPLE_TRAJECTORIES

TOPICS = ['cmd_vel', 'odom', 'ground_truth', 'wheel_commands', 'joint_states']
# On a loaded machine the sim_stack process stalls for a few hundred ms at times; sim_node's own
# wheel-command timeout (0.5 s, judged on wall time before the queued commands are taken) then
# zeroes the wheels for the catch-up. The bag streams commands at 20 Hz and ends with a zero
# command, so a longer timeout changes nothing else (it applies to both nodes of the process).
CMD_TIMEOUT = 2.0
SIM_ARGS = ('--ros-args', '-p', f'cmd_timeout:={CMD_TIMEOUT}')


def angle_diff(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """One session for all the judgements below (the run is the expensive part)."""
    with session(tmp_path_factory.mktemp('sim')) as (processes, probe, tmp):
        processes.start('sim_stack', *SIM_ARGS)
        return play_and_record(processes, probe, tmp / 'bag', 'teleop_thesis', TOPICS,
                               ready_publishers=['/odom', '/ground_truth', '/wheel_commands'],
                               cmd_subscribers={'/cmd_vel': 2})


@pytest.mark.ros
def test_every_topic_was_recorded(recorded):
    for topic in TOPICS:
        assert len(recorded.get('/' + topic, [])) > 10, f'/{topic}: too few messages'
    assert len(recorded['/cmd_vel']) == 301  # the whole golden bag arrived


@pytest.mark.ros
def test_ground_truth_follows_each_commanded_segment(recorded):
    t0 = first_motion_ns(recorded['/cmd_vel'])
    start = 0.0
    for segment in THESIS_SIMPLE_TRAJECTORIES:
        window = [(s, m) for s, m in recorded['/ground_truth']
                  if start + 1.0 <= (s - t0) * 1e-9 <= start + segment.duration - 0.2]
        assert window, segment.name
        twist = np.median([(m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z)
                         for _, m in window], axis=0)
        np.testing.assert_allclose(twist[:2], (segment.vx, segment.vy), atol=0.03, err_msg=segment.name)
        assert twist[2] == pytest.approx(segment.wz, abs=0.05), segment.name
        start += segment.duration


@pytest.mark.ros
def test_final_pose_is_the_ideal_one(recorded):
    stalled = stalled_seconds(recorded['/wheel_commands'], first_motion_ns(recorded['/cmd_vel']))
    assert_ends_at_the_ideal_pose(recorded['/ground_truth'], 0.08 + 0.3 * stalled)


@pytest.mark.ros
def test_odometry_follows_ground_truth(recorded):
    assert_odometry_follows(recorded['/ground_truth'], recorded['/odom'])


@pytest.mark.ros
def test_matches_offline_simulation_of_the_same_commands(recorded):
    truth = path_from_messages(recorded['/ground_truth'])
    t0 = first_motion_ns(recorded['/cmd_vel'])
    until = (recorded['/cmd_vel'][-1][0] - t0) * 1e-9 + 1.0
    x, y, yaw = truth.final
    from_wheels = offline_vehicle_from_wheel_commands(recorded['/wheel_commands'], recorded['/ground_truth'])
    assert math.hypot(from_wheels.x - x, from_wheels.y - y) < 0.01
    assert abs(angle_diff(from_wheels.psi, yaw)) < 0.01
    from_cmd_vel = offline_vehicle_from_cmd_vel(recorded['/cmd_vel'], t0, until, cmd_timeout=CMD_TIMEOUT,
                                                ground_truth=recorded['/ground_truth'],
                                                wheel_commands=recorded['/wheel_commands'])
    # A stall of the simulator's process starves its kinematics node while the simulated world
    # catches up its time (as a real vehicle's would go on while its controller hangs); the offline
    # chain models no stall, so each stall may cost up to its length at the fastest commanded speed
    # (0.3 m/s, 0.6 rad/s). Stalls show as gaps in the 50 Hz wheel_commands (measured: 0.34 s once).
    stalled = stalled_seconds(recorded['/wheel_commands'], t0)
    assert math.hypot(from_cmd_vel.x - x, from_cmd_vel.y - y) < 0.08 + 0.3 * stalled
    assert abs(angle_diff(from_cmd_vel.psi, yaw)) < 0.08 + 0.6 * stalled
