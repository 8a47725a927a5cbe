"""kinematics_node as a real process, talked to over DDS from the test process."""

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.node import JOINT_NAMES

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
    pub.publish(twist(0.2, 0.1, 0.3))
    ros_probe.wait_for(lambda: seen(wheels, expected), what='commanded wheels')
    moving = next(m for m in list(wheels) if np.allclose(m.velocity, expected))
    assert list(moving.name) == JOINT_NAMES
    np.testing.assert_allclose(moving.velocity, [-0.28, 8.28, 3.72, 4.28], atol=1e-12)


def test_speed_limit_scales_all_wheels_and_timeout_stops(processes, ros_probe):
    wheels, diagnostics = start_node(processes, ros_probe, 'timeout', *NO_RAMP,
                                     '-p', 'cmd_timeout:=0.3', '-p', 'max_wheel_speed:=10.0')
    pub = ros_probe.node.create_publisher(Twist, '/timeout/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    pub.publish(twist(1.0, 0.0, 0.0))  # 20 rad/s on every wheel before the limit
    ros_probe.wait_for(lambda: seen(wheels, [10.0] * 4), what='limited wheels')
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 0.0), what='zeros after the timeout')
    ros_probe.wait_for(lambda: counter(diagnostics, 'timeout', 'timeouts') >= 1, what='timeout count')


def test_timeout_gives_zeros_at_once_even_with_the_acceleration_ramp(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'cut', '-p', 'cmd_timeout:=0.3')  # default ramps
    pub = ros_probe.node.create_publisher(Twist, '/cut/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    deadline = time.monotonic() + 15.0
    while not seen(wheels, [6.0] * 4):  # 6 rad/s, reached by the 1 m/s^2 ramp in 0.3 s
        assert time.monotonic() < deadline, 'full speed not reached'
        pub.publish(twist(0.3, 0.0, 0.0))  # commanding on: the ramp must not race the timeout
        time.sleep(0.05)
    ros_probe.wait_for(lambda: seen(wheels, [0.0] * 4) and not np.allclose(wheels[-1].velocity, 6.0),
                       what='zeros after the timeout')
    speeds = [m.velocity[0] for m in list(wheels)]
    last_full = max(i for i, v in enumerate(speeds) if v == pytest.approx(6.0))
    assert speeds[last_full + 1] == 0.0  # no ramp down from full speed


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
def test_bad_commands_give_zero_and_are_counted(processes, ros_probe, bad):
    # a long timeout: the zeros below come from the rejection, not from the timeout
    wheels, diagnostics = start_node(processes, ros_probe, 'bad', *NO_RAMP, '-p', 'cmd_timeout:=30.0')
    pub = ros_probe.node.create_publisher(Twist, '/bad/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    pub.publish(twist(0.3, 0.0, 0.0))
    ros_probe.wait_for(lambda: seen(wheels, [6.0] * 4), what='moving')
    pub.publish(bad)
    ros_probe.wait_for(lambda: counter(diagnostics, 'bad', 'rejected_commands') >= 1, what='reject count')
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 0.0), what='zeros')
    speeds = [np.array(m.velocity) for m in list(wheels)]
    full = [np.allclose(v, 6.0) for v in speeds]
    after = speeds[max(i for i, f in enumerate(full) if f) + 1]
    np.testing.assert_array_equal(after, 0.0)  # straight from full speed to zero, never the bad value
    assert all(np.all(np.isfinite(m.velocity)) and np.max(np.abs(m.velocity)) <= 4 * math.pi + 1e-9
               for m in list(wheels))


def test_twist_stamped_mode(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'stamped', *NO_RAMP, '-p', 'cmd_vel_stamped:=true')
    pub = ros_probe.node.create_publisher(TwistStamped, '/stamped/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    msg = TwistStamped()
    msg.twist = twist(0.0, 0.25, 0.0)
    pub.publish(msg)
    ros_probe.wait_for(lambda: seen(wheels, [-5, 5, 5, -5]), what='strafe wheels')


def test_acceleration_limit_ramps_the_wheels(processes, ros_probe):
    wheels, _ = start_node(processes, ros_probe, 'ramp', '-p', 'max_linear_accel:=0.5',
                           '-p', 'cmd_timeout:=5.0')
    pub = ros_probe.node.create_publisher(Twist, '/ramp/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    pub.publish(twist(0.4, 0.0, 0.0))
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
    for name, value in [('wheel_radius', -0.05), ('half_track', math.nan), ('max_wheel_speed', 0.0),
                        ('publish_rate', -5.0), ('rho_front', math.inf)]:
        result = set_parameter(ros_probe, '/params/kinematics_node', name, value)
        assert not result.successful, name
        assert name in result.reason
    result = set_parameter(ros_probe, '/params/kinematics_node', 'wheel_radius', 0.1)
    assert result.successful
    pub = ros_probe.node.create_publisher(Twist, '/params/cmd_vel', 10)
    ros_probe.wait_for_subscribers(pub)
    pub.publish(twist(0.5, 0.0, 0.0))
    ros_probe.wait_for(lambda: np.allclose(wheels[-1].velocity, 5.0), what='wheels for R = 0.1 m')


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
