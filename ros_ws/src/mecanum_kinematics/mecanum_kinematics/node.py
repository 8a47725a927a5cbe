"""kinematics_node: cmd_vel -> wheel_commands through the roller constraints; joint_states -> odom.

Thin ROS glue around the pure core (geometry, limits, odometry): parameters and messages only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from .geometry import MecanumGeometry
from .limits import check_ranges, wheel_command
from .odometry import OdometryState, WheelOdometry
from .ros_odometry import OdometryPublisher, odometry_message
from .ros_parameters import (
    check_wheel_and_odometry_parameters,
    geometry_from_parameters,
    parameter_descriptor,
    ranged_descriptor,
    start_values,
)

# The shared start path, also imported from here by the other nodes.
from .ros_start import (  # noqa: F401
    IntAsFloatNode,
    NodeT,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
    warn_unknown_parameters,
)

JOINT_NAMES = [
    'front_left_wheel_joint',
    'front_right_wheel_joint',
    'rear_left_wheel_joint',
    'rear_right_wheel_joint',
]
THROTTLE_S = 5.0
# The command timeout is judged this often whatever publish_rate is (at 0.1 Hz it came 7 s late).
WATCHDOG_PERIOD_S = 0.02
PUBLISHER_CHECK_PERIOD_S = 1.0  # how often the types of cmd_vel's publishers are looked at
CMD_VEL_TYPES = {False: 'geometry_msgs/msg/Twist', True: 'geometry_msgs/msg/TwistStamped'}
# cmd_vel is taken best effort: a reliable publisher then never re-sends its history to this node,
# so the commands a cut link held back (measured: 10, seconds old, 1.6 s after the link returned)
# cannot arrive late and move the vehicle unasked. Reliable and best-effort publishers both match.
CMD_VEL_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


@dataclass
class Counters:
    commands: int = 0
    rejected_commands: int = 0
    timeouts: int = 0
    joint_states: int = 0
    rejected_joint_states: int = 0
    wrong_type_publishers: int = 0  # publishers on cmd_vel of the other message type, now


class KinematicsNode(IntAsFloatNode):
    """Mecanum inverse kinematics with limits and a command timeout, plus wheel odometry."""

    def __init__(self, **kwargs) -> None:
        super().__init__('kinematics_node', **kwargs)
        declare = self.declare_parameter
        ranged = ranged_descriptor
        declare('wheel_radius', 0.05, ranged('wheel_radius', 'wheel radius R (m), Table 4.2'))
        declare('half_track', 0.18, ranged('half_track', 'l: centre of mass to each wheel plane (m)'))
        declare('rho_front', 0.2, ranged('rho_front', 'rho2: centre of mass to the front axle (m)'))
        declare('rho_rear', 0.2, ranged('rho_rear', 'rho1: centre of mass to the rear axle (m)'))
        declare('roller_angles', [math.pi / 4] * 4,
                ranged('roller_angles', 'delta1..delta4 (rad): roller axis to wheel axle, FL FR RL RR'))
        declare('max_wheel_speed', 4.0 * math.pi,
                ranged('max_wheel_speed', 'wheel speed limit (rad/s); all wheels are scaled by one '
                       'factor. 120 rpm, Table 4.2'))
        declare('max_linear_accel', 1.0, ranged('max_linear_accel', 'body acceleration limit (m/s^2)'))
        declare('max_angular_accel', 3.0, ranged('max_angular_accel', 'yaw acceleration limit (rad/s^2)'))
        declare('max_command_linear', 5.0,
                ranged('max_command_linear', 'cmd_vel above this speed (m/s) is rejected as absurd'))
        declare('max_command_angular', 10.0,
                ranged('max_command_angular', 'cmd_vel above this yaw rate (rad/s) is rejected as absurd'))
        declare('cmd_timeout', 0.5, ranged('cmd_timeout', 'no cmd_vel for this long (s): wheels to zero'))
        declare('publish_rate', 50.0,
                ranged('publish_rate', 'wheel_commands rate (Hz), also sent on each cmd_vel'))
        declare('cmd_vel_stamped', False,
                parameter_descriptor('subscribe geometry_msgs/TwistStamped instead of Twist', read_only=True))
        declare('use_command_stamp', False, parameter_descriptor(
            'TwistStamped only: a command whose header.stamp is older than cmd_timeout is stale and '
            'stops the wheels (off: the clocks of two hosts differ; a zero stamp counts as now)'))
        declare('wheel_joint_names', JOINT_NAMES, parameter_descriptor('joint names FL, FR, RL, RR'))
        declare('odom_frame_id', 'odom', parameter_descriptor('parent frame of odom'))
        declare('base_frame_id', 'base_link', parameter_descriptor('child frame of odom; twist is in it'))
        declare('publish_odom', True, parameter_descriptor(
            'integrate joint_states into odom (off when another node, e.g. sim_node, publishes odom)',
            read_only=True))
        declare('publish_tf', True, parameter_descriptor('odom -> base_link on /tf (where tf2_msgs exists)'))
        declare('pose_covariance_diagonal', [0.001, 0.001, 1e6, 1e6, 1e6, 0.01],
                parameter_descriptor('x y z roll pitch yaw variances of odom pose'))
        declare('twist_covariance_diagonal', [0.001, 0.001, 1e6, 1e6, 1e6, 0.01],
                parameter_descriptor('vx vy vz wx wy wz variances of odom twist'))

        self.counters = Counters()
        self.geometry = geometry_from_parameters(self, {})
        self.odometry = WheelOdometry(self.geometry)
        self._target = np.zeros(3)  # body twist asked for by the last valid command
        self._current = np.zeros(3)  # body twist of the last wheel command sent
        self._last_command_time = None
        self._last_publish_time = None
        self._last_watchdog_wall = time.monotonic()
        self._timed_out = True
        self._check_updates(start_values(self))
        self._cached = {}
        self._cache_parameters()
        self.add_on_set_parameters_callback(self._validate_parameters)

        self.wheel_pub = self.create_publisher(JointState, 'wheel_commands', 10)
        self.odom = None
        if self._cached['publish_odom']:  # no idle odom publisher beside another node's odom
            self.odom = OdometryPublisher(self)
            self.create_subscription(JointState, 'joint_states', self._on_joint_states, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        if self._cached['cmd_vel_stamped']:
            self._cmd_vel = self.create_subscription(TwistStamped, 'cmd_vel', self._on_stamped_command,
                                                    CMD_VEL_QOS)
        else:
            self._cmd_vel = self.create_subscription(Twist, 'cmd_vel', self._on_command, CMD_VEL_QOS)
        self._timer = self.create_timer(1.0 / self._cached['publish_rate'], self._publish_wheels)
        self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog)
        self.create_timer(PUBLISHER_CHECK_PERIOD_S, self._check_cmd_vel_publishers)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f'ready: {self.geometry}')

    # --- parameters -------------------------------------------------------------------------
    def _cache_parameters(self) -> None:
        for name in ('max_wheel_speed', 'max_linear_accel', 'max_angular_accel', 'max_command_linear',
                     'max_command_angular', 'cmd_timeout', 'publish_rate', 'cmd_vel_stamped',
                     'use_command_stamp', 'wheel_joint_names', 'odom_frame_id', 'base_frame_id',
                     'publish_odom', 'publish_tf',
                     'pose_covariance_diagonal', 'twist_covariance_diagonal'):
            self._cached[name] = self.get_parameter(name).value

    def _check_updates(self, updates: dict[str, object]) -> MecanumGeometry:
        """The geometry with ``updates`` applied; ValueError naming the first invalid value."""
        geometry = geometry_from_parameters(self, updates)
        check_ranges(updates)  # bounded rates and limits: no timer of 1e300 s, no NaN wheel command
        check_wheel_and_odometry_parameters(updates)
        return geometry

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        updates = {p.name: p.value for p in parameters}
        try:
            geometry = self._check_updates(updates)
        except (ValueError, TypeError) as error:
            self.get_logger().warning(f'parameter update refused: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        # Valid: apply now (the callback runs right before the values are stored).
        self._cached.update({k: v for k, v in updates.items() if k in self._cached})
        if geometry != self.geometry:
            self.geometry = geometry
            self.odometry.geometry = geometry
        if 'publish_rate' in updates:
            self._timer.cancel()
            self._timer = self.create_timer(1.0 / updates['publish_rate'], self._publish_wheels)
        return SetParametersResult(successful=True)

    # --- commands ---------------------------------------------------------------------------
    def _reject(self, reason: str) -> None:
        self.counters.rejected_commands += 1
        self.get_logger().warning(
            f'cmd_vel rejected ({reason}); wheels commanded to zero '
            f'[{self.counters.rejected_commands} rejected so far]', throttle_duration_sec=THROTTLE_S)
        self._target = np.zeros(3)
        self._current = np.zeros(3)  # a bad command stops at once, no ramp from the old speed
        self._publish_wheels()

    def _on_stamped_command(self, msg: TwistStamped) -> None:
        stamp = msg.header.stamp
        if self._cached['use_command_stamp'] and (stamp.sec or stamp.nanosec):
            age = (self.get_clock().now().nanoseconds - (stamp.sec * 10**9 + stamp.nanosec)) * 1e-9
            if age > self._cached['cmd_timeout']:
                self.counters.commands += 1
                self._reject(f'stale: stamped {age:.3g} s ago, more than cmd_timeout')
                return
        self._on_command(msg.twist)

    def _on_command(self, msg: Twist) -> None:
        self.counters.commands += 1
        fields = (msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z)
        if not all(math.isfinite(v) for v in fields):
            self._reject('non-finite value')
            return
        vx, vy, wz = msg.linear.x, msg.linear.y, msg.angular.z
        if math.hypot(vx, vy) > self._cached['max_command_linear']:
            self._reject(f'linear speed {math.hypot(vx, vy):.3g} m/s is absurd')
            return
        if abs(wz) > self._cached['max_command_angular']:
            self._reject(f'yaw rate {wz:.3g} rad/s is absurd')
            return
        self._target = np.array([vx, vy, wz])
        self._last_command_time = self.get_clock().now()
        self._timed_out = False
        self._publish_wheels()

    def _on_watchdog(self) -> None:
        now = self.get_clock().now()
        wall = time.monotonic()
        late = wall - self._last_watchdog_wall > max(3.0 * WATCHDOG_PERIOD_S, 0.1)
        self._last_watchdog_wall = wall
        # After a stall of this process the timer runs before the cmd_vel queued meanwhile:
        # judge the timeout on the next punctual tick, once those commands have been taken.
        if self._last_command_time is None or self._timed_out or late:
            return
        age = (now - self._last_command_time).nanoseconds * 1e-9
        if age > self._cached['cmd_timeout']:
            self._timed_out = True
            self.counters.timeouts += 1
            # zeros at once, no ramp: a lost command stream is a fault, not a command to follow
            self._target = np.zeros(3)
            self._current = np.zeros(3)
            self.get_logger().info(f'no cmd_vel for {age:.2f} s: wheels to zero')
            self._publish_wheels()

    def _check_cmd_vel_publishers(self) -> None:
        """Warn about publishers of the other message type on cmd_vel: DDS never delivers their
        commands here, so without a word the vehicle would just not move."""
        stamped = self._cached['cmd_vel_stamped']
        expected = CMD_VEL_TYPES[stamped]
        others = [info for info in self.get_publishers_info_by_topic(self._cmd_vel.topic_name)
                  if info.topic_type != expected]
        self.counters.wrong_type_publishers = len(others)
        if others:
            who = ', '.join(sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name} ({i.topic_type})'
                                    for i in others}))
            self.get_logger().warning(
                f'{self._cmd_vel.topic_name} has publishers of another type: {who}; this node takes '
                f'{expected} (cmd_vel_stamped:={str(stamped).lower()}), so their '
                'commands never arrive and move no wheel', throttle_duration_sec=THROTTLE_S)

    def _publish_wheels(self) -> None:
        now = self.get_clock().now()
        period = 1.0 / self._cached['publish_rate']
        if self._last_publish_time is None:
            dt = period
        else:
            # Cap the step so a long pause never allows one big jump.
            dt = min((now - self._last_publish_time).nanoseconds * 1e-9, 2.0 * period)
        self._last_publish_time = now
        c = self._cached
        wheels, self._current = wheel_command(
            self.geometry, self._target, self._current, dt,
            c['max_linear_accel'], c['max_angular_accel'], c['max_wheel_speed'])
        msg = JointState()
        msg.header.stamp = now.to_msg()
        msg.name = list(self._cached['wheel_joint_names'])
        msg.velocity = [float(w) for w in wheels]
        self.wheel_pub.publish(msg)

    def publish_zero(self) -> None:
        """Send one zero wheel command (on shutdown)."""
        self._target = np.zeros(3)
        self._current = np.zeros(3)
        self._publish_wheels()

    # --- odometry ---------------------------------------------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        self.counters.joint_states += 1
        index = {name: i for i, name in enumerate(msg.name)}
        names = self._cached['wheel_joint_names']
        if not all(name in index and index[name] < len(msg.position) for name in names):
            self._reject_joint_state('missing wheel joints or positions')
            return
        positions = [msg.position[index[name]] for name in names]
        header_stamp = msg.header.stamp
        if header_stamp.sec == 0 and header_stamp.nanosec == 0:  # unstamped: use the receive time
            header_stamp = self.get_clock().now().to_msg()
        before = self.odometry.rejected
        state = self.odometry.update(positions, header_stamp.sec + header_stamp.nanosec * 1e-9)
        if self.odometry.rejected > before:
            self._reject_joint_state('non-finite positions or time going backwards')
        if state is not None:
            self._publish_odometry(state, header_stamp)

    def _reject_joint_state(self, reason: str) -> None:
        self.counters.rejected_joint_states += 1
        self.get_logger().warning(f'joint_states sample skipped: {reason}', throttle_duration_sec=THROTTLE_S)

    def _publish_odometry(self, state: OdometryState, stamp) -> None:
        c = self._cached
        self.odom.publish(odometry_message(
            stamp, c['odom_frame_id'], c['base_frame_id'], state.x, state.y, state.yaw,
            state.vx, state.vy, state.wz, c['pose_covariance_diagonal'], c['twist_covariance_diagonal']),
            c['publish_tf'])

    # --- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        c = self.counters
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: cmd_vel to wheels'
        status.hardware_id = 'mecanum_kinematics'
        warn = c.rejected_commands or c.wrong_type_publishers
        status.level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        status.message = 'timed out, wheels stopped' if self._timed_out else 'following cmd_vel'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('commands', c.commands), ('rejected_commands', c.rejected_commands),
            ('timeouts', c.timeouts), ('cmd_vel_wrong_type_publishers', c.wrong_type_publishers),
            ('joint_states', c.joint_states),
            ('rejected_joint_states', c.rejected_joint_states),
            ('odometry_rejected_samples', self.odometry.rejected))]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, 'kinematics_node')
    node = construct_or_exit(KinematicsNode, 'kinematics_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, node.publish_zero)


if __name__ == '__main__':
    main()
