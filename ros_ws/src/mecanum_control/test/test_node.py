"""trajectory_follower as a process with sim_node (and kinematics_node for the kinematic controller).

Stated bounds: following the curve with ground_truth feedback, the ATE of ground_truth against the
follower's own reference (published at each feedback stamp) is below 0.05 m for the kinematic
controller (through kinematics_node's ramps and the sim's speed loops) and for the computed-torque
one (wheel_efforts straight to the wheels); the follower ends by itself with status 0 and its last
command is zero. A too fast trajectory ends it at start with one ``cannot start:`` line.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from mecanum_bringup.pathplot import yaw_of
from mecanum_bringup.trajectory_eval import Trajectory, evaluate

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ATE_BOUND = 0.05  # m


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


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
        brakes = ros_probe.collect(JointState, 'wheel_commands')
    processes.start('sim_node', '--ros-args', '-p', 'cmd_timeout:=2.0')
    ros_probe.wait_for(lambda: len(truth) > 0, timeout=60, what='first ground_truth')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=curve',
                               '-p', f'controller:={controller}', '-p', 'feedback_topic:=ground_truth')
    assert follower.wait(timeout=180) == 0
    assert 'Traceback' not in processes.started[-1][1].read_text()
    ros_probe.wait_for(lambda: len(commands) > 0, what='the last command')
    with ros_probe.lock:  # a snapshot: the probe's thread appends while poses() reads
        seen, followed = list(truth), list(reference)
    assert len(followed) > 100
    ev = evaluate(poses(seen), poses(followed), align='none', delta=0.5)
    assert ev.ate.rmse < ATE_BOUND, ev.ate
    last = commands[-1]
    if controller == 'kinematic':
        assert (last.linear.x, last.linear.y, last.angular.z) == (0.0, 0.0, 0.0)
    else:
        # the last command is zero wheel speeds, after the last moment: the speed loops hold the
        # vehicle (zero moments alone would let it coast)
        ros_probe.wait_for(lambda: len(brakes) > 0, what='the brake command')
        assert list(brakes[-1].velocity) == [0.0] * 4
        assert stamp(brakes[-1]) >= stamp(last)


def test_an_infeasible_trajectory_is_refused_before_anything_moves(processes):
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', 'speed:=3.0')
    assert follower.wait(timeout=60) == 2
    log = processes.started[-1][1].read_text()
    assert log.count('cannot start:') == 1 and 'infeasible: wheel speed' in log and 'Traceback' not in log


def test_a_trajectory_beyond_the_declared_motor_is_refused_before_anything_moves(processes):
    """The circle is feasible for the kit's motor, not for one with 2 N m at stall: the follower
    checked it against the kit's whatever motor_stall_torque said, and started."""
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', 'motor_stall_torque:=2.0')
    assert follower.wait(timeout=60) == 2
    log = processes.started[-1][1].read_text()
    assert log.count('cannot start:') == 1 and 'infeasible: wheel speed' in log and 'Traceback' not in log


def feedback(x: float, stamp_s: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp.sec = stamp_s
    msg.pose.pose.position.x = x
    msg.pose.pose.orientation.w = 1.0
    return msg


def test_non_finite_feedback_commands_zero_and_is_counted(processes, ros_probe):
    commands = ros_probe.collect(Twist, 'cmd_vel')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', 'feedback_topic:=fb')
    publisher = ros_probe.node.create_publisher(Odometry, 'fb', 10)
    ros_probe.wait_for_subscribers(publisher, timeout=60)
    with ros_probe.repeating(publisher, feedback(float('nan'), 1)):
        ros_probe.wait_for(lambda: len(commands) >= 3, timeout=60, what='zero commands on bad feedback')
        log = processes.started[-1][1]
        ros_probe.wait_for(lambda: 'non-finite feedback ignored, commanding zero' in log.read_text(),
                           timeout=60, what='the warning')
    assert all((c.linear.x, c.linear.y, c.angular.z) == (0.0, 0.0, 0.0) for c in commands)
    assert follower.poll() is None and 'Traceback' not in log.read_text()


def test_a_malformed_or_infeasible_path_is_refused_and_nothing_moves(processes, ros_probe):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path

    commands = ros_probe.collect(Twist, 'cmd_vel')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=path',
                               '-p', 'feedback_topic:=fb')
    paths = ros_probe.node.create_publisher(Path, 'reference_path', 1)
    odom = ros_probe.node.create_publisher(Odometry, 'fb', 10)
    ros_probe.wait_for_subscribers(paths, timeout=60)

    def path(stamps, xs) -> Path:
        msg = Path()
        for s, x in zip(stamps, xs, strict=True):
            p = PoseStamped()
            p.header.stamp.sec, p.pose.position.x, p.pose.orientation.w = s, x, 1.0
            msg.poses.append(p)
        return msg

    log = processes.started[-1][1]
    with ros_probe.repeating(odom, feedback(0.0, 1)):
        for bad, why in ((path([1, 1], [0.0, 1.0]), 'increase'), (path([1, 2], [0.0, 5.0]), 'infeasible')):
            paths.publish(bad)
            ros_probe.wait_for(lambda why=why: why in log.read_text(), timeout=60, what=f'refusal: {why}')
    assert all((c.linear.x, c.linear.y, c.angular.z) == (0.0, 0.0, 0.0) for c in commands)
    assert follower.poll() is None


def test_ctrl_c_mid_run_brakes_the_computed_torque_drive(processes, ros_probe):
    efforts = ros_probe.collect(JointState, 'wheel_efforts')
    brakes = ros_probe.collect(JointState, 'wheel_commands')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', 'controller:=computed_torque', '-p', 'feedback_topic:=fb')
    publisher = ros_probe.node.create_publisher(Odometry, 'fb', 10)
    ros_probe.wait_for_subscribers(publisher, timeout=60)
    with ros_probe.repeating(publisher, feedback(0.0, 1)):
        ros_probe.wait_for(lambda: len(efforts) > 0, timeout=60, what='a first wheel_efforts')
        assert brakes == []  # while it follows, the moments alone drive
        processes.stop(follower)
    ros_probe.wait_for(lambda: len(brakes) > 0, what='the brake command')
    assert list(brakes[-1].velocity) == [0.0] * 4 and stamp(brakes[-1]) >= stamp(efforts[-1])


# ---- the follower's own stops ----------------------------------------------------------------
STOP_DECEL = 0.8  # m/s^2 configured for the normal stop (kinematics_node's parameter names)
E_STOP_DECEL = 2.0  # m/s^2 for the e-stop
MAX_REVERSE = 0.001  # m


def linear_speed(msg: Odometry) -> float:
    return float(np.hypot(msg.twist.twist.linear.x, msg.twist.twist.linear.y))


def reverse_travel(truth: list[Odometry]) -> float:
    """From the first sample on: the largest distance travelled back against the direction of
    travel at that sample (m)."""
    xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for m in truth])
    psi = yaw_of(truth[0].pose.pose.orientation)
    vx, vy = truth[0].twist.twist.linear.x, truth[0].twist.twist.linear.y
    heading = np.array([np.cos(psi) * vx - np.sin(psi) * vy, np.sin(psi) * vx + np.cos(psi) * vy])
    along = (xy - xy[0]) @ (heading / np.linalg.norm(heading))
    return float(np.max(np.maximum.accumulate(along) - along))


def set_point_profile(commands: list[JointState]) -> tuple[np.ndarray, float]:
    """The wheel speed set points of a stop (N, 4) and their largest linear deceleration (m/s^2,
    by the commands' stamps; the body twist by the roller-constraint kinematics)."""
    from mecanum_kinematics import MecanumGeometry

    wheels = np.array([c.velocity for c in commands])
    twist = np.array([MecanumGeometry().forward(w) for w in wheels])
    speed = np.hypot(twist[:, 0], twist[:, 1])
    return wheels, float(np.max(-np.diff(speed) / np.diff([stamp(c) for c in commands])))


# The stop on wheel_efforts is speed set points (the drive's speed loop closes it): judged on the
# commands (the profile: never through zero, each wheel shrinking, within the limit) and on ground
# truth (no reverse travel, standstill). Not ground truth's peak deceleration: the speed loop lags
# the profile a little (2.39 m/s^2 at a 2.0 e-stop, quiet), and sim_node catching up after a stall
# of its own applies the newest set point at once, a step the profile never made (2.4 m/s^2 seen
# once at a 0.8 stop with the host loaded); the handover from moments is test_drive's.
@pytest.mark.parametrize('how', ['sigint', 'sigterm', 'e_stop'])
def test_a_stop_mid_trajectory_follows_the_profile_and_never_reverses(processes, ros_probe, how):
    import signal

    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger

    truth = ros_probe.collect(Odometry, 'ground_truth')
    commands = ros_probe.collect(JointState, 'wheel_commands')
    efforts = ros_probe.collect(JointState, 'wheel_efforts')
    processes.start('sim_node', '--ros-args', '-p', 'cmd_timeout:=2.0')
    ros_probe.wait_for(lambda: len(truth) > 0, timeout=60, what='first ground_truth')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=curve',
                               '-p', 'speed:=1.6', '-p', 'controller:=computed_torque',
                               '-p', 'feedback_topic:=ground_truth', '-p', f'stop_decel:={STOP_DECEL}',
                               '-p', f'e_stop_decel:={E_STOP_DECEL}')
    ros_probe.wait_for(lambda: linear_speed(truth[-1]) > 0.4, timeout=120, what='cruising at 0.4 m/s')
    start = len(truth)
    if how == 'sigint':
        assert processes.stop(follower, timeout=30) == 0
        limit = STOP_DECEL
    elif how == 'sigterm':
        follower.send_signal(signal.SIGTERM)
        assert follower.wait(timeout=30) == 0
        limit = STOP_DECEL
    else:
        e_stop = ros_probe.node.create_publisher(Bool, 'e_stop', 10)
        with ros_probe.repeating(e_stop, Bool(data=True)):
            ros_probe.wait_for(lambda: linear_speed(truth[-1]) < 1e-3, timeout=30, what='standstill')
        assert follower.poll() is None  # latched: it waits for the release
        release = ros_probe.node.create_client(Trigger, 'e_stop_release')
        assert release.wait_for_service(timeout_sec=30)
        future = release.call_async(Trigger.Request())
        ros_probe.wait_for(future.done, timeout=30, what='the release')
        assert follower.wait(timeout=30) == 1  # the run was abandoned
        limit = E_STOP_DECEL
    ros_probe.wait_for(lambda: len(truth) > start + 100, timeout=60, what='two seconds more of ground truth')
    ros_probe.wait_for(lambda: len(commands) > 0 and list(commands[-1].velocity) == [0.0] * 4,
                       what='zero set points at the end')
    with ros_probe.lock:
        stop = list(commands)
        last_effort = max((stamp(e) for e in efforts), default=-np.inf)
    assert stamp(stop[0]) > last_effort  # no moment once the stop has begun
    wheels, commanded = set_point_profile(stop)
    assert np.all(wheels * np.sign(wheels[0]) >= 0.0) and np.all(np.diff(np.abs(wheels), axis=0) <= 1e-9)
    assert commanded <= 1.1 * limit, commanded
    reverse = reverse_travel(truth[start - 1:])
    assert reverse <= MAX_REVERSE, reverse
    assert linear_speed(truth[-1]) < 1e-3
    assert 'Traceback' not in processes.started[-1][1].read_text()


def test_ctrl_c_mid_run_ends_the_follower_cleanly_every_time(processes, ros_probe):
    """Ctrl-C at different moments of a run: status 0 and no traceback (rclpy's InvalidHandle was
    seen once after a SIGINT), each run ending in zero wheel speeds."""
    commands = ros_probe.collect(JointState, 'wheel_commands')
    efforts = ros_probe.collect(JointState, 'wheel_efforts')
    processes.start('sim_node', '--ros-args', '-p', 'cmd_timeout:=2.0')
    ros_probe.wait_for_publishers('ground_truth', timeout=60)
    for run, (controller, moving) in enumerate([('computed_torque_speed', 5), ('computed_torque', 20),
                                                ('computed_torque_speed', 60)]):
        sent = commands if controller == 'computed_torque_speed' else efforts
        before = len(sent)
        follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                                   '-p', f'controller:={controller}', '-p', 'feedback_topic:=ground_truth')
        ros_probe.wait_for(lambda sent=sent, n=before + moving: len(sent) >= n, timeout=60,
                           what=f'run {run} moving')
        assert processes.stop(follower, timeout=30) == 0, run
        log = processes.started[-1][1].read_text()
        assert 'Traceback' not in log and 'InvalidHandle' not in log, log
        ros_probe.wait_for(lambda: len(commands) > 0 and list(commands[-1].velocity) == [0.0] * 4,
                           what=f'run {run}: zero wheel speeds at the end')


@pytest.mark.parametrize('controller', ['computed_torque_speed', 'computed_torque'])
def test_lost_feedback_stops_the_wheels_along_the_profile_and_abandons_the_run(processes, ros_probe,
                                                                               controller):
    """Feedback says 0.3 m/s forward, then falls silent: after feedback_timeout the follower plays
    the stop profile on wheel_commands from that speed (each wheel shrinking to zero, never through
    it, no faster than stop_decel), then ends with status 1. On wheel moments too: the stop is the
    drive's speed loop, never a moment (the follower cannot see the wheels; open-loop braking
    moments held past standstill drove the vehicle backwards)."""
    commands = ros_probe.collect(JointState, 'wheel_commands')
    efforts = ros_probe.collect(JointState, 'wheel_efforts')
    follower = processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=circle',
                               '-p', f'controller:={controller}', '-p', 'feedback_topic:=fb',
                               '-p', f'stop_decel:={STOP_DECEL}')
    publisher = ros_probe.node.create_publisher(Odometry, 'fb', 10)
    ros_probe.wait_for_subscribers(publisher, timeout=60)
    moving = feedback(0.0, 1)
    moving.twist.twist.linear.x = 0.3
    followed = commands if controller == 'computed_torque_speed' else efforts
    with ros_probe.repeating(publisher, moving):
        ros_probe.wait_for(lambda: len(followed) > 0, timeout=60, what='a first command')
    assert follower.wait(timeout=60) == 1
    log = processes.started[-1][1].read_text()
    assert 'no feedback for' in log and 'Traceback' not in log
    with ros_probe.lock:
        # the feedback's stamp stands still: one following set point, or none on moments
        stop = commands[1:] if controller == 'computed_torque_speed' else list(commands)
        wheels = np.array([c.velocity for c in stop])
        times = np.array([stamp(c) for c in stop])
        last_effort = max((stamp(e) for e in efforts), default=-np.inf)
    assert len(stop) > 10 and last_effort < times[0]  # no moment once the stop has begun
    start = wheels[0]
    assert np.all(np.abs(start) > 0.9 * 0.3 / 0.05)  # it began from the moving twist (wheel radius 0.05 m)
    assert np.all(wheels * np.sign(start) >= 0.0) and np.all(wheels[-1] == 0.0)
    assert np.all(np.diff(np.abs(wheels), axis=0) <= 1e-9)
    linear = 0.05 * np.mean(np.abs(wheels), axis=1)  # m/s: straight ahead, every wheel at v / radius
    decel = -np.diff(linear) / np.diff(times)
    assert decel.max() <= 1.1 * STOP_DECEL, decel.max()


def test_the_trajectory_clock_starts_only_once_the_drive_listens(processes, ros_probe):
    """Feedback flows but nothing subscribes cmd_vel yet: the follower publishes no reference (its
    clock has not started) instead of running the trajectory into the void; once a subscriber comes
    the run starts at its beginning (the first reference is the start pose, at rest)."""
    reference = ros_probe.collect(Odometry, 'reference')
    feedback = ros_probe.node.create_publisher(Odometry, 'odom', 10)
    processes.start('trajectory_follower', '--ros-args', '-p', 'trajectory:=curve')
    log = processes.started[-1][1]
    sent = [0]

    def feed_until(condition, seconds: float, what: str) -> None:
        """Feedback at rest at 50 Hz of stamps (the follower's clock) until ``condition`` holds."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = Odometry()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sent[0] * 20_000_000, 1_000_000_000)
            msg.pose.pose.orientation.w = 1.0
            feedback.publish(msg)
            sent[0] += 1
            with ros_probe.lock:
                if condition():
                    return
            time.sleep(0.02)
        raise AssertionError(f'timed out waiting for {what}')

    feed_until(lambda: 'waiting for a subscriber on' in log.read_text(), 60, 'the follower holding its clock')
    assert not reference, 'the trajectory started with nobody listening on cmd_vel'
    commands = ros_probe.collect(Twist, 'cmd_vel')
    feed_until(lambda: len(reference) > 5 and len(commands) > 5, 30, 'the run after a subscriber came')
    first = reference[0].twist.twist
    assert abs(first.linear.x) < 1e-6 and abs(first.linear.y) < 1e-6 and abs(first.angular.z) < 1e-6
