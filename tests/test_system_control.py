"""System test of trajectory following with a heavy, off-centre rider, where the model matters.

Processes: one sim_node carrying a 100 kg rider 0.1 m ahead of and 0.08 m left of base_link (yaw
inertia 6 kg m^2: mecanum_control.evaluation.OFF_CENTRE_RIDER), and one trajectory_follower per run
with the same rider in its model and ground_truth as feedback, on two fast turns (the thesis's
curve and lateral arc at 1.3x: the curve then needs 72 % of the moment the motors give). Each
controller drives its own output into the same simulated vehicle: kinematic through
kinematics_node (cmd_vel -> wheel_commands, started for those runs only: its idle zero
wheel_commands would override the moments), computed torque on wheel_efforts, and computed torque
on wheel speed set points (wheel_commands, as a drive that takes only speeds; on the curve only, to
keep the run time near 100 s). Each run starts where the last one stopped (the trajectory is
anchored at the first feedback pose). A second test drives the speed set points through
driver_node into the board emulator.

Judged by the existing evaluation core (mecanum_bringup.trajectory_eval, no alignment): ATE and RPE
(pairs 0.5 m apart) of ground_truth against the reference the follower published at each feedback
stamp. Stated bounds: every run within ATE_BOUND; computed torque on moments beats the kinematic
controller by MOMENTS_FACTOR in ATE, and on speed set points by SPEEDS_FACTOR (the model's own
feed-forward, the feedback path being the kinematic one); both have a smaller RPE. Measured in
three runs, two on a loaded host (ATE, mm): curve 7.4-9.0 / 0.27-0.58 / 1.7-2.7, lateral arc
6.8-10.8 / 0.67-2.5 (kinematic / moments / speeds; kinematics_node's ramps and one more DDS hop
cost the kinematic controller more than offline, where bench/bench_control.py gives
2.8 / 0.2 / 0.6 and 2.1 / 0.2 / 0.4).
"""

from __future__ import annotations

import pytest
from nav_msgs.msg import Odometry

from mecanum_bringup.pathplot import yaw_of
from mecanum_bringup.trajectory_eval import Evaluation, Trajectory, evaluate
from mecanum_control.evaluation import OFF_CENTRE_RIDER

pytestmark = [pytest.mark.ros, pytest.mark.slow]
TRAJECTORIES = ('curve', 'lateral_arc')
SPEEDS_ON = 'curve'  # computed torque on speed set points: one trajectory (run time)
SPEED = 1.3
ATE_BOUND = 0.02  # m
BOARD_ATE_BOUND = 0.04  # m, through driver_node and the emulator
MOMENTS_FACTOR = 0.35
SPEEDS_FACTOR = 0.6
RIDER = OFF_CENTRE_RIDER
SIM_RIDER = [f'payload_mass:={RIDER.mass}', f'payload_x:={RIDER.x}', f'payload_y:={RIDER.y}',
             f'payload_yaw_inertia:={RIDER.yaw_inertia}']
FOLLOWER_RIDER = [f'rider_mass:={RIDER.mass}', f'rider_x:={RIDER.x}', f'rider_y:={RIDER.y}',
                  f'rider_yaw_inertia:={RIDER.yaw_inertia}']


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def poses(messages: list) -> Trajectory:
    return Trajectory([stamp(m) for m in messages],
                      [(m.pose.pose.position.x, m.pose.pose.position.y) for m in messages],
                      [yaw_of(m.pose.pose.orientation) for m in messages])


def ros_args(*params: str) -> list[str]:
    return ['--ros-args', *(arg for p in params for arg in ('-p', p))]


def follow(processes, ros_probe, truth: list, reference: list, name: str, controller: str) -> Evaluation:
    """One run of the follower to its end; ground truth against its reference."""
    first = len(reference)
    follower = processes.start('trajectory_follower', *ros_args(
        f'trajectory:={name}', f'speed:={SPEED}', f'controller:={controller}', 'feedback_topic:=ground_truth',
        'settle_time:=0.5', *FOLLOWER_RIDER))
    assert follower.wait(timeout=120) == 0, f'{name} {controller}'
    assert 'Traceback' not in processes.started[-1][1].read_text()
    ros_probe.wait_for(lambda: len(reference) > first + 100, what=f'{name} {controller}: the reference')
    with ros_probe.lock:
        run, seen = reference[first:], list(truth)
    return evaluate(poses(seen), poses(run), align='none', delta=0.5)


def test_model_based_control_beats_kinematic_with_a_heavy_off_centre_rider_in_fast_turns(processes,
                                                                                         ros_probe):
    truth = ros_probe.collect(Odometry, 'ground_truth')
    reference = ros_probe.collect(Odometry, 'reference')
    processes.start('sim_node', *ros_args('cmd_timeout:=2.0', *SIM_RIDER))
    ros_probe.wait_for(lambda: len(truth) > 0, timeout=60, what='first ground_truth')
    runs = [(name, 'computed_torque') for name in TRAJECTORIES] + [(SPEEDS_ON, 'computed_torque_speed')]
    results = {run: follow(processes, ros_probe, truth, reference, *run) for run in runs}
    kinematics = processes.start('kinematics_node', *ros_args('cmd_timeout:=2.0'))
    ros_probe.wait_for_publishers('wheel_commands', timeout=60)
    for name in TRAJECTORIES:
        results[name, 'kinematic'] = follow(processes, ros_probe, truth, reference, name, 'kinematic')
    processes.stop(kinematics)
    summary = {key: (round(ev.ate.rmse * 1000, 2), round(ev.rpe.trans_rmse * 1000, 2))
               for key, ev in results.items()}  # mm, shown on failure
    print('ATE / RPE (mm):', summary)
    factors = {'computed_torque': MOMENTS_FACTOR, 'computed_torque_speed': SPEEDS_FACTOR}
    for (name, controller), model_based in results.items():
        assert model_based.ate.rmse < ATE_BOUND, summary
        if controller != 'kinematic':
            kinematic = results[name, 'kinematic']
            assert model_based.ate.rmse < factors[controller] * kinematic.ate.rmse, summary
            assert model_based.rpe.trans_rmse < kinematic.rpe.trans_rmse, summary


def test_speed_set_points_drive_the_board_through_driver_node(processes, ros_probe, tmp_path):
    """computed_torque_speed on the hardware path: wheel_commands -> driver_node -> the board
    emulator on a pty (the Nexus protocol), feedback from kinematics_node's wheel odometry (its own
    wheel_commands remapped away, they would fight the follower's). The curve at 1.3x is followed
    within BOARD_ATE_BOUND in odom (measured 4.5 and 7.1 mm in quiet runs, 9 and 17 mm on a
    loaded host: three more processes that stall), and the run ends in zero wheel speeds."""
    from sensor_msgs.msg import JointState

    odom = ros_probe.collect(Odometry, 'odom')
    reference = ros_probe.collect(Odometry, 'reference')
    commands = ros_probe.collect(JointState, 'wheel_commands')
    link = tmp_path / 'nexus'
    processes.start('nexus_emulator', '--link', str(link))
    ros_probe.wait_for(link.exists, timeout=30, what='the emulator pty link')
    processes.start('driver_node', *ros_args(f'port:={link}'))
    processes.start('kinematics_node', '--ros-args', '-r', 'wheel_commands:=unused_wheel_commands')
    ros_probe.wait_for(lambda: len(odom) > 0, timeout=60, what='first odom')
    follower = processes.start('trajectory_follower', *ros_args(
        'trajectory:=curve', f'speed:={SPEED}', 'controller:=computed_torque_speed', 'feedback_topic:=odom',
        'settle_time:=0.5'))
    assert follower.wait(timeout=120) == 0
    assert 'Traceback' not in processes.started[-1][1].read_text()
    ros_probe.wait_for(lambda: len(reference) > 100, what='the reference')
    with ros_probe.lock:
        ev = evaluate(poses(list(odom)), poses(list(reference)), align='none', delta=0.5)
        last = list(commands[-1].velocity)
    print(f'through driver_node: ATE {ev.ate.rmse * 1000:.2f} mm, RPE {ev.rpe.trans_rmse * 1000:.2f} mm')
    assert ev.path_length > 2.0 and ev.ate.rmse < BOARD_ATE_BOUND, ev.ate
    assert last == [0.0] * 4
