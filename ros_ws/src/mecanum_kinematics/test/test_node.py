"""kinematics_node as a real process, talked to over DDS from the test process."""

import math
import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.joint_commands import JOINT_NAMES

pytestmark = pytest.mark.ros

NO_RAMP = ['-p', 'max_linear_accel:=0.0', '-p', 'max_angular_accel:=0.0']


def seen(messages, velocity) -> bool:
    """Some message so far had these wheel speeds (a late look at the newest one alone could
    find the timeout's zeros already, on a loaded machine)."""
    return any(np.allclose(m.velocity, velocity) for m in list(messages))


def twist(vx=0.0, vy=0.0, wz=0.0):
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, wz
    return msg


def start_node(processes, ros_probe, namespace, *params):
    processes.start('kinematics_node', '--ros-args', '-r', f'__ns:=/{namespace}', *params)
    wheels = ros_probe.collect(JointState, f'/{namespace}/wheel_commands')
    diagnostics = ros_probe.collect(DiagnosticArray, '/diagnostics')
    ros_probe.wait_for(lambda: len(wheels) > 0, what='first wheel_commands')
    return wheels, diagnostics


def counter(diagnostics, namespace, key):
    values = [int(kv.value) for array in diagnostics for status in array.status
              if f'/{namespace}/' in status.name for kv in status.values if kv.key == key]
    return max(values, default=0)


def test_cmd_vel_gives_the_constraint_wheel_speeds(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'values', *NO_RAMP)
    pub = ros_probe.node.create_publisher(Twist, '/values/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    expected = MecanumGeometry().inverse(0.2, 0.1, 0.3)
    with ros_probe.repeating(pub, twist(0.2, 0.1, 0.3)):  # a stream: best effort may drop the first
        ros_probe.wait_for(lambda: seen(wheels, expected), what='commanded wheels')
    moving = next(m for m in list(wheels) if np.allclose(m.velocity, expected))
    assert list(moving.name) == JOINT_NAMES
    np.testing.assert_allclose(moving.velocity, [-0.28, 8.28, 3.72, 4.28], atol=1e-12)


def test_speed_limit_scales_all_wheels_and_timeout_stops(processes, ros_probe):
    wheels, diagnostics = start_node(processes, ros_probe, 'timeout', *NO_RAMP,
                                     '-p', 'cmd_timeout:=0.3', '-p', 'max_wheel_speed:=10.0')
    pub = ros_probe.node.create_publisher(Twist, '/timeout/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, twist(1.0, 0.0, 0.0)):  # 20 rad/s on every wheel before the limit
        ros_probe.wait_for(lambda: seen(wheels, [10.0] * 4), what='limited wheels')
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 0.0), what='zeros after the timeout')
    ros_probe.wait_for(lambda: counter(diagnostics, 'timeout', 'timeouts') >= 1, what='timeout count')


def stops_along_the_profile(speeds, full) -> None:
    """From the last message at ``full`` on, every wheel slows monotonically to zero, never
    through it (no reverse), over several messages (a profile, not a step)."""
    last_full = max(i for i, v in enumerate(speeds) if np.allclose(v, full))
    after = np.array(speeds[last_full:])
    assert np.all(after >= -1e-12), 'a wheel reversed'
    assert np.all(np.diff(after, axis=0) <= 1e-12), 'a wheel sped up while stopping'
    assert np.allclose(after[-1], 0.0)
    assert np.sum(np.all(after > 0.0, axis=1) & ~np.all(np.isclose(after, full), axis=1)) >= 5


def test_timeout_stops_along_the_profile_never_reversing(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'cut', '-p', 'cmd_timeout:=0.3')  # default ramps
    pub = ros_probe.node.create_publisher(Twist, '/cut/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    deadline = time.monotonic() + 15.0
    while not seen(wheels, [6.0] * 4):  # 6 rad/s, reached by the 1 m/s^2 ramp in 0.3 s
        assert time.monotonic() < deadline, 'full speed not reached'
        pub.publish(twist(0.3, 0.0, 0.0))  # commanding on: the ramp must not race the timeout
        time.sleep(0.05)
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 0.0), what='zeros after the timeout')
    stops_along_the_profile([list(m.velocity) for m in list(wheels)], [6.0] * 4)


def test_e_stop_latches_until_the_release_service(processes, ros_probe):
    from std_msgs.msg import Bool
    from std_srvs.srv import Trigger
    wheels, diagnostics = start_node(processes, ros_probe, 'estop', *NO_RAMP, '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(Twist, '/estop/cmd_vel', 10)
    e_stop = ros_probe.node.create_publisher(Bool, '/estop/e_stop', 10)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for_subscribers(e_stop)
    with ros_probe.repeating(pub, twist(0.3, 0.0, 0.0)):
        ros_probe.wait_for(lambda: seen(wheels, [6.0] * 4), what='moving')
    e_stop.publish(Bool(data=True))
    ros_probe.wait_for(lambda: counter(diagnostics, 'estop', 'e_stops') >= 1, what='e-stop count')
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:  # commands keep coming: ignored while latched
        pub.publish(twist(0.3, 0.0, 0.0))
        e_stop.publish(Bool(data=False))  # false lifts nothing
        time.sleep(0.05)
    assert np.allclose(wheels[-1].velocity, 0.0)
    stops_along_the_profile([list(m.velocity) for m in list(wheels)], [6.0] * 4)
    client = ros_probe.node.create_client(Trigger, '/estop/e_stop_release')
    assert client.wait_for_service(timeout_sec=30.0)
    future = client.call_async(Trigger.Request())
    ros_probe.wait_for(future.done, what='release reply')
    assert future.result().success
    deadline = time.monotonic() + 15.0
    while wheels[-1].velocity[0] < 1.0:
        assert time.monotonic() < deadline, 'no motion after the release'
        pub.publish(twist(0.3, 0.0, 0.0))
        time.sleep(0.05)


@pytest.mark.parametrize(('executable', 'parameter', 'named'), [
    ('kinematics_node', 'publish_rate:=0.0', 'publish_rate'),
    ('kinematics_node', 'cmd_timeout:=-1.0', 'cmd_timeout'),
    ('kinematics_node', 'wheel_radius:=-0.05', 'wheel_radius'),
    ('sim_node', 'publish_rate:=0.0', 'publish_rate'),
    ('driver_node', 'cmd_timeout:=-1.0', 'cmd_timeout'),
    ('sim_stack', 'max_command_linear:=-1.0', 'max_command_linear'),
])
def test_a_bad_start_parameter_is_refused_with_a_clear_message(processes, executable, parameter, named):
    process = processes.start(executable, '--ros-args', '-p', parameter, '-p', 'port:=/nonexistent')
    assert process.wait(60) == 2
    log = processes.started[-1][1].read_text()
    assert 'cannot start' in log and named in log
    assert 'Traceback' not in log


@pytest.mark.parametrize('bad', [
    twist(math.nan, 0.0, 0.0), twist(0.0, math.inf, 0.0), twist(50.0, 0.0, 0.0), twist(0.0, 0.0, -1e9)])
def test_bad_commands_stop_along_the_profile_and_are_counted(processes, ros_probe, bad):
    # a long timeout: the zeros below come from the rejection, not from the timeout
    wheels, diagnostics = start_node(processes, ros_probe, 'bad', *NO_RAMP, '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(Twist, '/bad/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, twist(0.3, 0.0, 0.0)):
        ros_probe.wait_for(lambda: seen(wheels, [6.0] * 4), what='moving')
    with ros_probe.repeating(pub, bad):
        ros_probe.wait_for(lambda: counter(diagnostics, 'bad', 'rejected_commands') >= 1,
                           what='reject count')
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 0.0), what='zeros')
    # from full speed down to zero, never the bad value, never reversing
    stops_along_the_profile([list(m.velocity) for m in list(wheels)], [6.0] * 4)
    assert all(np.all(np.isfinite(m.velocity)) and np.max(np.abs(m.velocity)) <= 4 * math.pi + 1e-9
               for m in list(wheels))


def test_twist_stamped_mode(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'stamped', *NO_RAMP, '-p', 'cmd_vel_stamped:=true')
    pub = ros_probe.node.create_publisher(TwistStamped, '/stamped/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    msg = TwistStamped()
    msg.twist = twist(0.0, 0.25, 0.0)
    with ros_probe.repeating(pub, msg):
        ros_probe.wait_for(lambda: seen(wheels, [-5, 5, 5, -5]), what='strafe wheels')


def test_acceleration_limit_ramps_the_wheels(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'ramp', '-p', 'max_linear_accel:=0.5',
                           '-p', 'cmd_timeout:=5.0')
    pub = ros_probe.node.create_publisher(Twist, '/ramp/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, twist(0.4, 0.0, 0.0)):
        ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 8.0), what='full speed')
    speeds = [m.velocity[0] for m in wheels]
    steps = np.diff(speeds)
    # Never more than 2 publish periods (40 ms) of 0.5 m/s^2 = 0.02 m/s = 0.4 rad/s per message.
    assert np.max(steps) <= 0.4 + 1e-9
    assert sum(0.0 < s < 8.0 for s in speeds) >= 10  # it really went through intermediate speeds


def set_parameter(ros_probe, node_name, name, value):
    client = ros_probe.node.create_client(SetParameters, f'{node_name}/set_parameters')
    assert client.wait_for_service(timeout_sec=15.0)
    request = SetParameters.Request()
    parameter_value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request.parameters = [ParameterMsg(name=name, value=parameter_value)]
    future = client.call_async(request)
    ros_probe.wait_for(future.done, what='set_parameters answer')
    return future.result().results[0]


def test_invalid_parameter_updates_are_refused(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'params', *NO_RAMP, '-p', 'cmd_timeout:=10.0')
    # 1e-320 m and 1e-320 rad/s gave NaN wheel commands, 1e-300 Hz killed the process (OverflowError)
    for name, value in [('wheel_radius', -0.05), ('half_track', math.nan), ('max_wheel_speed', 0.0),
                        ('publish_rate', -5.0), ('rho_front', math.inf), ('wheel_radius', 1e-320),
                        ('max_wheel_speed', 1e-320), ('publish_rate', 1e-300), ('publish_rate', 0.1),
                        ('publish_rate', 1e9), ('cmd_timeout', 1e-9), ('max_linear_accel', 1e300)]:
        result = set_parameter(ros_probe, '/params/kinematics_node', name, value)
        assert not result.successful, (name, value)
        assert name in result.reason
    # the geometry is read-only in every node: the simulator's physics never disagree with it
    for name in ('wheel_radius', 'half_track', 'rho_front', 'rho_rear'):
        result = set_parameter(ros_probe, '/params/kinematics_node', name, 0.1)
        assert not result.successful and name in result.reason, (name, result.reason)
    result = set_parameter(ros_probe, '/params/kinematics_node', 'max_wheel_speed', 11.0)
    assert result.successful
    pub = ros_probe.node.create_publisher(Twist, '/params/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    with ros_probe.repeating(pub, twist(0.6, 0.0, 0.0)):  # 12 rad/s for R = 0.05 m, scaled to 11 rad/s
        ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 11.0), what='wheels under the new limit')
    assert all(np.all(np.isfinite(m.velocity)) for m in list(wheels))
    assert processes.started[-1][0].poll() is None


def sim_time(seconds):
    return Clock(clock=Time(sec=int(seconds), nanosec=round((seconds % 1.0) * 1e9) % 1_000_000_000))


def zeros_after_moving(messages) -> bool:
    speeds = [m.velocity[0] for m in list(messages)]
    moving = [i for i, v in enumerate(speeds) if v == pytest.approx(6.0)]
    return bool(moving) and any(v == 0.0 for v in speeds[moving[0]:])


def test_the_timeout_does_not_wait_for_the_publish_rate(processes, ros_probe):
    """publish_rate 1 Hz, cmd_timeout 0.2 s, on a clock the test drives (use_sim_time): the clock runs
    from the command's 100.0 s to 100.9 s and stays; the zeros come before the next 1 Hz tick could
    (at 0.1 Hz they came 7 s after the last cmd_vel: the timeout was only judged on that tick); the
    stop profile runs at the watchdog's 50 Hz, not at publish_rate."""
    clock = ros_probe.node.create_publisher(Clock, '/clock', 10)
    now, stop = [100.0], threading.Event()

    def drive_clock():
        while not stop.wait(0.01):
            clock.publish(sim_time(now[0]))

    thread = threading.Thread(target=drive_clock, daemon=True)
    thread.start()
    try:
        processes.start('kinematics_node', '--ros-args', '-r', '__ns:=/slow', *NO_RAMP,
                        '-p', 'use_sim_time:=true', '-p', 'publish_rate:=1.0', '-p', 'cmd_timeout:=0.2',
                        '-p', 'stop_decel:=20.0', '-p', 'stop_jerk:=200.0')  # a stop of 0.1 s
        wheels = ros_probe.collect(JointState, '/slow/wheel_commands')
        pub = ros_probe.node.create_publisher(Twist, '/slow/cmd_vel', 10)
        ros_probe.wait_for_subscribers(pub)
        ros_probe.wait_for(lambda: ros_probe.node.count_subscribers('/clock') >= 1, what='node on /clock')
        deadline = time.monotonic() + 15.0
        while not seen(wheels, [6.0] * 4):  # until the answer arrives (discovery), clock held at 100 s
            assert time.monotonic() < deadline, 'no answer to cmd_vel'
            pub.publish(twist(0.3, 0.0, 0.0))
            time.sleep(0.1)
        while now[0] < 100.9:  # simulated time at the wall's pace up to 100.9 s, then held
            time.sleep(0.01)
            now[0] = min(now[0] + 0.01, 100.9)
        ros_probe.wait_for(lambda: zeros_after_moving(wheels), timeout=30,
                           what='zeros while the clock never reached the next 1 Hz tick')
    finally:
        stop.set()
        thread.join()


@pytest.mark.parametrize(('stamped', 'other'), [(False, TwistStamped), (True, Twist)])
def test_a_cmd_vel_publisher_of_the_other_type_is_warned_about(processes, ros_probe, stamped, other):
    """DDS never delivers its commands: no motion, so the node says why (throttled) and counts it."""
    namespace = 'typed' if stamped else 'plain'
    wheels, diagnostics = start_node(processes, ros_probe, namespace,
                                     '-p', f'cmd_vel_stamped:={str(stamped).lower()}')
    ros_probe.node.create_publisher(other, f'/{namespace}/cmd_vel', 10)
    log = processes.started[-1][1]
    ros_probe.wait_for(lambda: counter(diagnostics, namespace, 'cmd_vel_wrong_type_publishers') >= 1,
                       timeout=30, what='the wrong-type publisher counted')
    ros_probe.wait_for(lambda: 'publishers of another type' in log.read_text(), what='the warning')
    text = log.read_text()
    assert f'(geometry_msgs/msg/{other.__name__})' in text
    assert f'cmd_vel_stamped:={str(stamped).lower()})' in text  # what this node takes
    assert all(np.allclose(m.velocity, 0.0) for m in list(wheels))


def stamped_twist(stamp, vx):
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.twist = twist(vx, 0.0, 0.0)
    return msg


def test_use_command_stamp_treats_old_commands_as_stale(processes, ros_probe):
    wheels, diagnostics = start_node(processes, ros_probe, 'stale', *NO_RAMP, '-p', 'cmd_vel_stamped:=true',
                                     '-p', 'use_command_stamp:=true', '-p', 'cmd_timeout:=0.5')
    pub = ros_probe.node.create_publisher(TwistStamped, '/stale/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    old = ros_probe.node.get_clock().now() - Duration(seconds=10.0)
    with ros_probe.repeating(pub, stamped_twist(old.to_msg(), 0.3)):
        ros_probe.wait_for(lambda: counter(diagnostics, 'stale', 'rejected_commands') >= 1,
                           what='stale counted')
    assert not seen(wheels, [6.0] * 4)
    deadline = time.monotonic() + 15.0
    while not seen(wheels, [6.0] * 4):  # fresh stamps, and a zero stamp (now), are followed
        assert time.monotonic() < deadline, 'fresh commands not followed'
        pub.publish(stamped_twist(ros_probe.node.get_clock().now().to_msg(), 0.3))
        time.sleep(0.05)
    with ros_probe.repeating(pub, stamped_twist(Time(), 0.2)):
        ros_probe.wait_for(lambda: seen(wheels, [4.0] * 4), what='a zero stamp taken as now')


def test_without_use_command_stamp_the_stamp_is_not_judged(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'anystamp', *NO_RAMP, '-p', 'cmd_vel_stamped:=true')
    pub = ros_probe.node.create_publisher(TwistStamped, '/anystamp/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    old = ros_probe.node.get_clock().now() - Duration(seconds=10.0)  # another host's clock
    with ros_probe.repeating(pub, stamped_twist(old.to_msg(), 0.3)):
        ros_probe.wait_for(lambda: seen(wheels, [6.0] * 4), what='followed')


def test_joint_states_integrate_into_odom(processes, ros_probe):
    start_node(processes, ros_probe, 'odom')
    odom = ros_probe.collect(Odometry, '/odom/odom', 100)
    pub = ros_probe.node.create_publisher(JointState, '/odom/joint_states', 100)
    ros_probe.wait_for_subscribers(pub)
    ros_probe.wait_for(lambda: ros_probe.node.get_publishers_info_by_topic('/odom/odom') and
                       all(info.node_name == 'kinematics_node'
                           for info in ros_probe.node.get_publishers_info_by_topic('/odom/odom')),
                       what='odom publisher')
    geometry = MecanumGeometry()
    rates = geometry.inverse(0.0, 0.2, 0.0)  # strafing left at 0.2 m/s
    for k in range(11):
        msg = JointState()
        msg.header.stamp.sec = 100 + k // 10
        msg.header.stamp.nanosec = (k % 10) * 100_000_000
        msg.name = list(reversed(JOINT_NAMES))  # joints matched by name, not by order
        msg.position = [float(p) for p in reversed(rates * 0.1 * k)]
        pub.publish(msg)
        time.sleep(0.02)  # paced like a real 50 Hz source, so no queue can overflow
    bad = JointState(name=JOINT_NAMES, position=[math.nan] * 4)
    pub.publish(bad)
    ros_probe.wait_for(lambda: odom and odom[-1].header.stamp.sec == 101, what='odom of the last sample')
    last = odom[-1]
    assert last.header.frame_id == 'odom' and last.child_frame_id == 'base_link'
    assert last.pose.pose.position.y == pytest.approx(0.2, abs=1e-9)
    assert last.pose.pose.position.x == pytest.approx(0.0, abs=1e-9)
    assert last.twist.twist.linear.y == pytest.approx(0.2, abs=1e-6)
    assert last.pose.covariance[0] > 0.0


@pytest.mark.parametrize(('stamped', 'best_effort'),
                         [(False, None), (True, None), (False, True), (False, False)])
def test_cmd_vel_is_best_effort_by_default_and_a_reliable_publisher_drives_it(
        processes, ros_probe, stamped, best_effort):
    """Best effort (the default, None here): a reliable publisher never re-sends its history to this
    node, so the commands a cut link held back cannot arrive seconds late and move the vehicle
    (tests/test_system_two_hosts.py); a reliable publisher, as teleop_twist_keyboard and nav2 are,
    still drives it. cmd_vel_best_effort:=false opts back into a reliable subscription."""
    namespace = f'qos_{int(stamped)}{best_effort}'.lower()
    choice = [] if best_effort is None else ['-p', f'cmd_vel_best_effort:={str(best_effort).lower()}']
    wheels, _ = start_node(processes, ros_probe, namespace, *NO_RAMP,
                           '-p', f'cmd_vel_stamped:={str(stamped).lower()}', *choice)
    topic = f'/{namespace}/cmd_vel'
    ros_probe.wait_for(lambda: ros_probe.node.count_subscribers(topic) >= 1, what='the cmd_vel subscriber')
    readers = ros_probe.node.get_subscriptions_info_by_topic(topic)
    want = ReliabilityPolicy.RELIABLE if best_effort is False else ReliabilityPolicy.BEST_EFFORT
    assert [r.qos_profile.reliability for r in readers] == [want]
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = ros_probe.node.create_publisher(TwistStamped if stamped else Twist, topic, reliable)
    ros_probe.wait_for_subscribers(pub)
    command = twist(0.0, 0.25, 0.0)
    if stamped:
        command = TwistStamped(twist=command)
    with ros_probe.repeating(pub, command):
        ros_probe.wait_for(lambda: seen(wheels, [-5, 5, 5, -5]), what='strafe wheels')
