"""sim_stack and hardware_stack as real processes, driven on cmd_vel and judged over DDS from the
test process (hardware_stack against the board emulator on a real pty)."""

from __future__ import annotations

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from mecanum_dynamics_sim.motor import MotorParams
from mecanum_kinematics import MecanumGeometry
from nexus_driver.emulator_harness import control_request

pytestmark = pytest.mark.ros

GEOMETRY = MecanumGeometry()


def test_sim_stack_cmd_vel_drives_the_simulated_vehicle(processes, ros_probe):
    # cmd_timeout 5 s: a stall of this test process between two commands must not brake the vehicle
    stack = processes.start('sim_stack', '--ros-args', '-r', '__ns:=/stack', '-p', 'real_time_factor:=2.0',
                            '-p', 'cmd_timeout:=5.0')
    odom = ros_probe.collect(Odometry, '/stack/odom')
    truth = ros_probe.collect(Odometry, '/stack/ground_truth')
    pub = ros_probe.node.create_publisher(Twist, '/stack/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    msg = Twist()
    msg.linear.y, msg.angular.z = 0.15, 0.3
    with ros_probe.repeating(pub, msg):
        ros_probe.wait_for(lambda: len(truth) > 0 and truth[-1].pose.pose.position.y > 0.2,
                           timeout=30, what='moving left')
    # the first sample past 0.2 m, taken while the commands still came (not one from the braking
    # after the timeout, which a late look could find)
    last = next(t for t in list(truth) if t.pose.pose.position.y > 0.2)
    assert last.twist.twist.linear.y == pytest.approx(0.15, abs=0.01)
    assert last.twist.twist.angular.z == pytest.approx(0.3, abs=0.01)
    assert last.twist.twist.linear.x == pytest.approx(0.0, abs=0.01)
    # odom comes from the simulator's encoders only (the kinematics node's odom is off): one odom
    # per ground-truth sample, not two.
    assert len(odom) <= len(truth) + 2
    pair_truth, pair_odom = ros_probe.latest_pair(truth, odom)
    assert pair_truth.pose.pose.position.y > 0.15
    assert pair_odom.pose.pose.position.y == pytest.approx(pair_truth.pose.pose.position.y, abs=5e-3)
    assert pair_odom.pose.pose.position.x == pytest.approx(pair_truth.pose.pose.position.x, abs=5e-3)
    # Ctrl-C: a clean exit, no callback left publishing into a shut-down context.
    assert processes.stop(stack) == 0
    log = processes.started[-1][1].read_text()
    assert 'Traceback' not in log and 'never retrieved' not in log




def test_sim_stack_survives_absurd_rates_set_at_run_time(processes, ros_probe):
    """publish_rate 1e-300 (OverflowError in the timer) killed the whole stack; now both nodes
    refuse it and the stack runs on."""
    stack = processes.start('sim_stack', '--ros-args', '-r', '__ns:=/absurd')
    truth = ros_probe.collect(Odometry, '/absurd/ground_truth')
    ros_probe.wait_for(lambda: len(truth) > 0, what='first ground_truth')
    for node in ('/absurd/sim_node', '/absurd/kinematics_node'):
        assert ros_probe.set_doubles(node, publish_rate=1e-300) == [('publish_rate', False)]
        assert ros_probe.set_doubles(node, cmd_timeout=1e-300) == [('cmd_timeout', False)]
    # in its range, but 1 / 50 / 1e-300 s was a timer rclpy could not make (the stack died)
    assert ros_probe.set_doubles('/absurd/sim_node', real_time_factor=1e-300,
                       publish_rate=1.0) == [('real_time_factor', True), ('publish_rate', True)]
    assert ros_probe.set_doubles('/absurd/sim_node', real_time_factor=1.0) == [('real_time_factor', True)]
    count = len(truth)
    ros_probe.wait_for(lambda: len(truth) > count + 3, what='still simulating')
    assert stack.poll() is None




def drive_ahead(processes, ros_probe, namespace: str, speed: float, until_x: float, timeout: float,
                what: str, *params: str) -> list:
    """A sim_stack in ``namespace`` driven straight ahead at ``speed`` (a held teleop key) until ground
    truth passes ``until_x``; its ground truth so far."""
    processes.start('sim_stack', '--ros-args', '-r', f'__ns:=/{namespace}', '-p', 'cmd_timeout:=5.0', *params)
    truth = ros_probe.collect(Odometry, f'/{namespace}/ground_truth')
    pub = ros_probe.node.create_publisher(Twist, f'/{namespace}/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    msg = Twist()
    msg.linear.x = speed
    with ros_probe.repeating(pub, msg):
        ros_probe.wait_for(lambda: len(truth) > 0 and truth[-1].pose.pose.position.x > until_x,
                           timeout=timeout, what=what)
    return truth


def test_sim_stack_cmd_vel_beyond_the_motors_gives_the_motors_speed(processes, ros_probe):
    """cmd_vel 1 m/s forward with the kinematics limit lifted (20 rad/s per wheel asked): the motors
    of Table 4.2 top out at their no-load speed, so ground truth moves at R * omega_0, not 1 m/s."""
    truth = drive_ahead(processes, ros_probe, 'fast', 1.0, 1.5, 30, 'driving flat out',
                        '-p', 'max_wheel_speed:=30.0', '-p', 'real_time_factor:=2.0')
    cruising = next(t for t in list(truth) if t.pose.pose.position.x > 1.5)
    top = GEOMETRY.wheel_radius * MotorParams().no_load_speed
    assert top < 0.9  # the command is beyond what the motors can do
    assert cruising.twist.twist.linear.x == pytest.approx(top, rel=0.03)
    assert abs(cruising.twist.twist.linear.y) < 0.01 and abs(cruising.twist.twist.angular.z) < 0.01


def peak_acceleration(truth: list, window: float = 0.1) -> float:
    """The largest mean acceleration (m/s^2) of ground truth's (vx, vy) over ``window`` s of
    simulated time (its stamps), from each sample to the first one at least that much later.
    Over 20 ms the means jitter by up to 30 %: sim_node holds the latest wheel command for a whole
    20 ms chunk of simulated time, and kinematics_node's commands come on other wall-clock ticks."""
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in truth]
    speeds = [(m.twist.twist.linear.x, m.twist.twist.linear.y) for m in truth]
    peak, j = 0.0, 0
    for i, t in enumerate(stamps):
        j = max(j, i + 1)
        while j < len(stamps) and stamps[j] - t < window:
            j += 1
        if j == len(stamps):
            break
        dv = math.hypot(speeds[j][0] - speeds[i][0], speeds[j][1] - speeds[i][1])
        peak = max(peak, dv / (stamps[j] - t))
    return peak


def test_sim_stack_a_held_command_starts_within_the_acceleration_limit(processes, ros_probe):
    """A held teleop key (0.5 m/s ahead) on sim_stack: before the start was jerk-limited the speed
    PIDs lagged kinematics_node's linear ramp and caught up faster than its 1.0 m/s^2 (measured over
    0.1 s: 1.17-1.58 m/s^2, and 9-11 mm/s past the command; now 0.92-1.16 and none)."""
    truth = drive_ahead(processes, ros_probe, 'start', 0.5, 0.8, 60, 'driving at 0.5 m/s')
    moving = [m for m in list(truth) if m.pose.pose.position.x <= 0.8]
    assert max(m.twist.twist.linear.x for m in moving) <= 0.5 + 3e-3  # never past the command
    # max_linear_accel 1.0 plus 25 %: a stall of the stack's process under load (the simulator
    # catches up on the held command, then the commands go on) adds to the jitter (measured: 1.16)
    assert peak_acceleration(moving) <= 1.25


def start_emulator(processes, tmp_path):
    """nexus_emulator on a real pty (a stable link to it) with its control socket; the socket's path."""
    link, control = tmp_path / 'nexus', tmp_path / 'nexus.ctl'
    board = processes.start('nexus_emulator', '--link', str(link), '--control', str(control))
    deadline = time.monotonic() + 30.0
    while not (link.exists() and control.exists()):
        assert board.poll() is None and time.monotonic() < deadline, 'nexus_emulator did not start'
        time.sleep(0.02)
    return link, control


def test_cmd_vel_through_hardware_stack_moves_odometry_as_commanded(processes, ros_probe, tmp_path):
    link, control = start_emulator(processes, tmp_path)
    # cmd_timeout 2 s: a stall of this (test) process between two commands must not stop the wheels
    processes.start('hardware_stack', '--ros-args', '-r', '__ns:=/hw', '-p', f'port:={link}',
                    '-p', 'max_linear_accel:=0.0', '-p', 'cmd_timeout:=2.0')
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    odom = ros_probe.collect(Odometry, '/hw/odom')
    ros_probe.wait_for(lambda: len(odom) > 3, timeout=30.0, what='odom from the hardware stack')
    wheels = ros_probe.collect(JointState, '/hw/wheel_commands')
    pub = ros_probe.node.create_publisher(Twist, '/hw/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    command = Twist()
    command.linear.x, command.linear.y, command.angular.z = 0.15, 0.1, 0.0
    with ros_probe.repeating(pub, command):  # at 20 Hz: 2 s from the first command taken, then the stop
        ros_probe.wait_for(lambda: any(any(m.velocity) for m in wheels), what='the first command taken')
        time.sleep(2.0)
    with ros_probe.repeating(pub, Twist()):  # the stop too is a stream (cmd_vel is best effort)
        ros_probe.wait_for(lambda: max(map(abs, control_request(control, 'state')['wheel_speeds'])) < 1e-3,
                           what='the simulated vehicle at rest')
    truth = control_request(control, 'state')['pose']
    # The encoder odometry follows the simulated ground truth (the model has no slip) ...
    ros_probe.wait_for(lambda: math.hypot(odom[-1].pose.pose.position.x - truth[0],
                                          odom[-1].pose.pose.position.y - truth[1]) < 0.02,
                       what='odometry at the ground truth')
    # ... and the vehicle moved as commanded: 2 s at (0.15, 0.1) m/s, less the PID's lag, plus the
    # stop profile's run-out after the zero command (0.042, 0.028) m.
    assert 0.24 < truth[0] < 0.37 and 0.16 < truth[1] < 0.25 and abs(truth[2]) < 0.05
    assert truth[1] / truth[0] == pytest.approx(0.1 / 0.15, rel=0.1)  # in the commanded direction
    link_states = [kv.value for array in diagnostics for status in array.status
                   if status.name.startswith('/hw/driver_node')
                   for kv in status.values if kv.key == 'link_state']
    assert link_states and link_states[-1] == 'ready'
