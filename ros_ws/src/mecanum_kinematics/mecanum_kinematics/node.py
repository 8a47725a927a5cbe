"""kinematics_node: cmd_vel -> wheel_commands through the roller constraints; joint_states -> odom.

Thin ROS glue around the pure core (geometry, limits, odometry): parameters and messages only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from .command import CommandCore, CommandLimits, StopLimits
from .geometry import MecanumGeometry
from .limits import check_ranges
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
# cmd_vel_best_effort: a reliable publisher then never re-sends its history to this node, so the
# commands a cut link held back (measured: 10, seconds old, 1.6 s after the link returned) cannot
# arrive late and move the vehicle unasked. Reliable and best-effort publishers both match; off by
# default, as a single command published the moment the node is discovered can then be lost.
CMD_VEL_QOS = {False: QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
               True: QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)}
SHUTDOWN_STOP_MAX_S = 5.0  # the stop profile played on shutdown is cut off after this
STOP_PARAMETERS = ('stop_decel', 'stop_angular_decel', 'stop_jerk', 'stop_angular_jerk')
E_STOP_PARAMETERS = ('e_stop_decel', 'e_stop_angular_decel', 'e_stop_jerk', 'e_stop_angular_jerk')


@dataclass
class Counters:  # the command counters are the core's (self.core.counters)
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
        declare('cmd_timeout', 0.5, ranged('cmd_timeout', 'no cmd_vel for this long (s): stop'))
        # Every stop (timeout, zero or bad command, shutdown) follows these; no reverse, ever.
        declare('stop_decel', 1.0, ranged('stop_decel', 'deceleration limit of a stop (m/s^2)'))
        declare('stop_angular_decel', 2.0, ranged('stop_angular_decel', 'yaw decel of a stop (rad/s^2)'))
        declare('stop_jerk', 2.0, ranged('stop_jerk', 'jerk limit of a stop (m/s^3)'))
        declare('stop_angular_jerk', 4.0, ranged('stop_angular_jerk', 'yaw jerk of a stop (rad/s^3)'))
        declare('e_stop_decel', 2.5, ranged('e_stop_decel', 'deceleration of an e-stop (m/s^2)'))
        declare('e_stop_angular_decel', 5.0, ranged('e_stop_angular_decel', 'yaw deceleration of an e-stop'))
        declare('e_stop_jerk', 10.0, ranged('e_stop_jerk', 'jerk limit of an e-stop (m/s^3)'))
        declare('e_stop_angular_jerk', 20.0, ranged('e_stop_angular_jerk', 'yaw jerk of an e-stop (rad/s^3)'))
        declare('publish_rate', 50.0,
                ranged('publish_rate', 'wheel_commands rate (Hz), also sent on each cmd_vel'))
        declare('cmd_vel_stamped', False,
                parameter_descriptor('subscribe geometry_msgs/TwistStamped instead of Twist', read_only=True))
        declare('cmd_vel_best_effort', False, parameter_descriptor(
            'take cmd_vel best effort: commands a cut network link held back never arrive late '
            '(robot and operator on two machines)', read_only=True))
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
        self._last_watchdog_wall = time.monotonic()
        self._check_updates(start_values(self))
        self._cached = {}
        self._cache_parameters()
        self.core = CommandCore(self.geometry, self._command_limits())
        self.add_on_set_parameters_callback(self._validate_parameters)

        self.wheel_pub = self.create_publisher(JointState, 'wheel_commands', 10)
        self.odom = None
        if self._cached['publish_odom']:  # no idle odom publisher beside another node's odom
            self.odom = OdometryPublisher(self)
            self.create_subscription(JointState, 'joint_states', self._on_joint_states, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        qos = CMD_VEL_QOS[self._cached['cmd_vel_best_effort']]
        if self._cached['cmd_vel_stamped']:
            self._cmd_vel = self.create_subscription(TwistStamped, 'cmd_vel', self._on_stamped_command, qos)
        else:
            self._cmd_vel = self.create_subscription(Twist, 'cmd_vel', self._on_command, qos)
        self.create_subscription(Bool, 'e_stop', self._on_e_stop, 10)
        self.create_service(Trigger, 'e_stop_release', self._on_e_stop_release)
        self._timer = self.create_timer(1.0 / self._cached['publish_rate'], self._publish_wheels)
        self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog)
        self.create_timer(PUBLISHER_CHECK_PERIOD_S, self._check_cmd_vel_publishers)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(f'ready: {self.geometry}')

    # --- parameters -------------------------------------------------------------------------
    def _cache_parameters(self) -> None:
        for name in ('max_wheel_speed', 'max_linear_accel', 'max_angular_accel', 'max_command_linear',
                     'max_command_angular', 'cmd_timeout', 'publish_rate', 'cmd_vel_stamped',
                     'cmd_vel_best_effort', 'use_command_stamp', 'wheel_joint_names', 'odom_frame_id',
                     'base_frame_id', 'publish_odom', 'publish_tf',
                     'pose_covariance_diagonal', 'twist_covariance_diagonal',
                     *STOP_PARAMETERS, *E_STOP_PARAMETERS):
            self._cached[name] = self.get_parameter(name).value

    def _command_limits(self) -> CommandLimits:
        c = self._cached
        return CommandLimits(
            max_command_linear=c['max_command_linear'], max_command_angular=c['max_command_angular'],
            cmd_timeout=c['cmd_timeout'], max_linear_accel=c['max_linear_accel'],
            max_angular_accel=c['max_angular_accel'], max_wheel_speed=c['max_wheel_speed'],
            stop=StopLimits(*(c[n] for n in STOP_PARAMETERS)),
            e_stop=StopLimits(*(c[n] for n in E_STOP_PARAMETERS)))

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
        self.core.limits = self._command_limits()
        if geometry != self.geometry:
            self.geometry = geometry
            self.odometry.geometry = geometry
            self.core.set_geometry(geometry)
        if 'publish_rate' in updates:
            self._timer.cancel()
            self._timer = self.create_timer(1.0 / updates['publish_rate'], self._publish_wheels)
        return SetParametersResult(successful=True)

    # --- commands ---------------------------------------------------------------------------
    def _now(self) -> tuple[object, float]:
        """The ROS time, as a Time and in seconds (one clock read per callback)."""
        now = self.get_clock().now()
        return now, now.nanoseconds * 1e-9

    def _on_stamped_command(self, msg: TwistStamped) -> None:
        stamp = msg.header.stamp
        age = None
        if self._cached['use_command_stamp'] and (stamp.sec or stamp.nanosec):
            age = self._now()[1] - (stamp.sec + stamp.nanosec * 1e-9)
        self._on_command(msg.twist, age)

    def _on_command(self, msg: Twist, stamp_age: float | None = None) -> None:
        now, seconds = self._now()
        linear, angular = msg.linear, msg.angular
        problem = self.core.command((linear.x, linear.y, linear.z, angular.x, angular.y, angular.z),
                                    seconds, stamp_age)
        if problem is not None:
            self.get_logger().warning(
                f'cmd_vel rejected ({problem}); stopping along the stop profile '
                f'[{self.core.counters.rejected_commands} rejected so far]', throttle_duration_sec=THROTTLE_S)
        self._publish_wheels(now, seconds)

    def _on_e_stop(self, msg: Bool) -> None:
        if not msg.data:
            self.get_logger().info('e_stop false ignored: only the e_stop_release service lifts an e-stop',
                                   throttle_duration_sec=THROTTLE_S)
            return
        if not self.core.e_stopped:
            self.get_logger().warning('e_stop: stopping at the e-stop deceleration; latched until '
                                      'the e_stop_release service is called')
        self.core.e_stop()
        self._publish_wheels()

    def _on_e_stop_release(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        was = self.core.release_e_stop()
        response.success = True
        response.message = ('e-stop released; at rest until the next cmd_vel' if was
                            else 'no e-stop was latched')
        self.get_logger().info(response.message)
        return response

    def _on_watchdog(self) -> None:
        wall = time.monotonic()
        late = wall - self._last_watchdog_wall > max(3.0 * WATCHDOG_PERIOD_S, 0.1)
        self._last_watchdog_wall = wall
        # After a stall of this process the timer runs before the cmd_vel queued meanwhile:
        # judge the timeout on the next punctual tick, once those commands have been taken.
        if late:
            return
        now, seconds = self._now()
        age = self.core.judge_timeout(seconds)
        if age is not None:
            self.get_logger().info(f'no cmd_vel for {age:.2f} s: stopping along the stop profile')
            self._publish_wheels(now, seconds)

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

    def _publish_wheels(self, now=None, seconds: float | None = None) -> None:
        if now is None:
            now, seconds = self._now()
        msg = JointState()
        msg.header.stamp = now.to_msg()
        msg.name = self._joint_names
        msg.velocity = self.core.step(seconds, 1.0 / self._cached['publish_rate'])
        self.wheel_pub.publish(msg)

    @property
    def _joint_names(self) -> list[str]:
        return list(self._cached['wheel_joint_names'])

    def stop_for_shutdown(self, executor: SingleThreadedExecutor) -> None:
        """On shutdown: ignore commands, play the stop profile out while ``executor`` spins (so a
        simulator or driver in the same process follows it; at most SHUTDOWN_STOP_MAX_S), then one
        last zero wheel command."""
        self.core.close()
        deadline = time.monotonic() + min(
            SHUTDOWN_STOP_MAX_S, self.core.stop_duration(1.0 / self._cached['publish_rate']))
        while self.core.stopping and time.monotonic() < deadline and self.context.ok():
            executor.spin_once(timeout_sec=0.05)
        self.publish_zero()

    def publish_zero(self) -> None:
        """Send one zero wheel command (the end of a shutdown)."""
        self.core.close()
        self.core.halt()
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
        c, commands = self.counters, self.core.counters
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: cmd_vel to wheels'
        status.hardware_id = 'mecanum_kinematics'
        warn = commands.rejected_commands or c.wrong_type_publishers or self.core.e_stopped
        status.level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        status.message = ('e-stop latched' if self.core.e_stopped else
                          'timed out, wheels stopped' if self.core.timed_out else 'following cmd_vel')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('commands', commands.commands), ('rejected_commands', commands.rejected_commands),
            ('timeouts', commands.timeouts), ('e_stops', commands.e_stops),
            ('ignored_in_e_stop', commands.ignored_in_e_stop),
            ('cmd_vel_wrong_type_publishers', c.wrong_type_publishers),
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
    run_until_shutdown(executor, lambda: node.stop_for_shutdown(executor))


if __name__ == '__main__':
    main()
