"""kinematics_node: cmd_vel -> wheel_commands through the roller constraints; joint_states -> odom.

Thin ROS glue around the pure core (geometry, limits, odometry): parameters and messages only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

from geometry_msgs.msg import Twist, TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from mecanum_ros_common.diagnostics import OK, WARN, DiagnosticsPublisher
from mecanum_ros_common.odometry_msgs import OdometryPublisher, odometry_message
from mecanum_ros_common.parameter_spec import ParameterSpec
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.stamps import stamp_seconds
from mecanum_ros_common.start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)

from .command import CommandCore, CommandLimits, StopLimits, stop_parameter_specs
from .geometry import GEOMETRY_RANGES, MecanumGeometry
from .limits import PARAMETER_RANGES
from .odometry import ODOMETRY_PARAMETERS, OdometryState, WheelOdometry

R = PARAMETER_RANGES
# Every parameter of kinematics_node: declared, checked at start and on update, and the README's table.
KINEMATICS_PARAMETERS: list[ParameterSpec] = [
    *MecanumGeometry.parameter_specs(),
    ParameterSpec('max_wheel_speed', 4.0 * math.pi, 'wheel speed limit (rad/s); all wheels are scaled by '
                  'one factor, so the direction is kept. 120 rpm, Table 4.2', R['max_wheel_speed']),
    ParameterSpec('max_linear_accel', 1.0, 'body acceleration limit (m/s^2) of the approach to the '
                  'commanded twist', R['max_linear_accel']),
    ParameterSpec('max_angular_accel', 3.0, 'yaw acceleration limit (rad/s^2)', R['max_angular_accel']),
    # Without a jerk limit the wheel speed PIDs lag the ramp, then catch up faster than its limit.
    ParameterSpec('max_linear_jerk', 2.0, 'jerk limit (m/s^3) of that approach: the acceleration '
                  'builds up and eases off', R['max_linear_jerk']),
    ParameterSpec('max_angular_jerk', 6.0, 'yaw jerk limit (rad/s^3) of that approach',
                  R['max_angular_jerk']),
    ParameterSpec('max_command_linear', 5.0, 'cmd_vel above this speed (m/s) is rejected as absurd '
                  '(wheels get zero)', R['max_command_linear']),
    ParameterSpec('max_command_angular', 10.0, 'cmd_vel above this yaw rate (rad/s) is rejected as absurd',
                  R['max_command_angular']),
    ParameterSpec('cmd_timeout', 0.5, 'no cmd_vel for this long (s): the vehicle stops along the stop '
                  'profile', R['cmd_timeout']),
    # Every stop (timeout, zero or bad command, shutdown) follows these; no reverse, ever.
    *stop_parameter_specs(),
    *stop_parameter_specs(e_stop=True),
    ParameterSpec('publish_rate', 50.0, 'wheel_commands rate (Hz), also sent on each cmd_vel',
                  R['publish_rate']),
    ParameterSpec('cmd_vel_stamped', False, 'subscribe geometry_msgs/TwistStamped instead of Twist',
                  read_only=True),
    ParameterSpec('cmd_vel_best_effort', True, 'take cmd_vel best effort: commands a cut network link '
                  'held back never arrive late; reliable publishers match too (false: reliable)',
                  read_only=True),
    ParameterSpec('use_command_stamp', False, 'TwistStamped only: a command whose header.stamp is older '
                  'than cmd_timeout is stale and stops the wheels (off: the clocks of two hosts differ; '
                  'a zero stamp counts as now)'),
    ParameterSpec('publish_odom', True, 'integrate joint_states into odom (off when another node, e.g. '
                  'sim_node, publishes odom: no joint_states subscription, no odom/TF publisher)',
                  read_only=True),
    *ODOMETRY_PARAMETERS,
]
CACHED_PARAMETERS = [spec.name for spec in KINEMATICS_PARAMETERS if spec.name not in GEOMETRY_RANGES]
THROTTLE_S = 5.0
# The command timeout is judged this often whatever publish_rate is (at 0.1 Hz it came 7 s late).
WATCHDOG_PERIOD_S = 0.02
PUBLISHER_CHECK_PERIOD_S = 1.0  # how often the types of cmd_vel's publishers are looked at
CMD_VEL_TYPES = {False: 'geometry_msgs/msg/Twist', True: 'geometry_msgs/msg/TwistStamped'}
# cmd_vel_best_effort (the default): a reliable publisher then never re-sends its history to this
# node, so the commands a cut link held back (measured: 10, seconds old, 1.6 s after the link
# returned) cannot arrive late and move the vehicle unasked. Reliable and best-effort publishers both
# match. The price: a command published once, while discovery is under way, can be lost; commanders
# publish a stream anyway (the timeout stops the vehicle without one).
CMD_VEL_QOS = {False: QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
               True: QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)}
SHUTDOWN_STOP_MAX_S = 5.0  # the stop profile played on shutdown is cut off after this


@dataclass
class Counters:  # the command counters are the core's (self.core.counters)
    joint_states: int = 0
    rejected_joint_states: int = 0
    wrong_type_publishers: int = 0  # publishers on cmd_vel of the other message type, now


class KinematicsNode(IntAsFloatNode):
    """Mecanum inverse kinematics with limits and a command timeout, plus wheel odometry."""

    def __init__(self, **kwargs) -> None:
        super().__init__('kinematics_node', **kwargs)
        values = declare_parameters(self, KINEMATICS_PARAMETERS, self._apply_updates)
        self.counters = Counters()
        self.geometry = MecanumGeometry.from_parameters(values)
        self.odometry = WheelOdometry(self.geometry)
        self._last_watchdog_wall = time.monotonic()
        self._cached = {name: values[name] for name in CACHED_PARAMETERS}
        self.core = CommandCore(self.geometry, self._command_limits())

        self.wheel_pub = self.create_publisher(JointState, 'wheel_commands', 10)
        self.odom = None
        if self._cached['publish_odom']:  # no idle odom publisher beside another node's odom
            self.odom = OdometryPublisher(self)
            self.create_subscription(JointState, 'joint_states', self._on_joint_states, 10)
        self.diagnostics = DiagnosticsPublisher(self, 'cmd_vel to wheels', 'mecanum_kinematics')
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
    def _apply_updates(self, updates: Mapping[str, object]) -> None:
        """A valid update takes effect at once (the geometry is read-only: fixed at start)."""
        self._cached.update({k: v for k, v in updates.items() if k in self._cached})
        self.core.limits = self._command_limits()
        if 'publish_rate' in updates:
            self._timer.cancel()
            self._timer = self.create_timer(1.0 / updates['publish_rate'], self._publish_wheels)

    def _command_limits(self) -> CommandLimits:
        c = self._cached
        return CommandLimits(
            max_command_linear=c['max_command_linear'], max_command_angular=c['max_command_angular'],
            cmd_timeout=c['cmd_timeout'], max_linear_accel=c['max_linear_accel'],
            max_angular_accel=c['max_angular_accel'], max_linear_jerk=c['max_linear_jerk'],
            max_angular_jerk=c['max_angular_jerk'], max_wheel_speed=c['max_wheel_speed'],
            stop=StopLimits.from_parameters(c), e_stop=StopLimits.from_parameters(c, 'e_stop'))

    # --- commands ---------------------------------------------------------------------------
    def _now(self) -> tuple[object, float]:
        """The ROS time, as a Time and in seconds (one clock read per callback)."""
        now = self.get_clock().now()
        return now, now.nanoseconds * 1e-9

    def _on_stamped_command(self, msg: TwistStamped) -> None:
        stamp = msg.header.stamp
        age = None
        if self._cached['use_command_stamp'] and (stamp.sec or stamp.nanosec):
            age = self._now()[1] - stamp_seconds(stamp)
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
        if self.core.stopping:  # a stop runs at this rate whatever publish_rate is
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
        state = self.odometry.update(positions, stamp_seconds(header_stamp))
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
        warn = commands.rejected_commands or c.wrong_type_publishers or self.core.e_stopped
        message = ('e-stop latched' if self.core.e_stopped else
                   'timed out, wheels stopped' if self.core.timed_out else 'following cmd_vel')
        self.diagnostics.publish(WARN if warn else OK, message, {
            'commands': commands.commands, 'rejected_commands': commands.rejected_commands,
            'timeouts': commands.timeouts, 'e_stops': commands.e_stops,
            'ignored_in_e_stop': commands.ignored_in_e_stop,
            'cmd_vel_wrong_type_publishers': c.wrong_type_publishers,
            'joint_states': c.joint_states,
            'rejected_joint_states': c.rejected_joint_states,
            'odometry_rejected_samples': self.odometry.rejected})


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, 'kinematics_node')
    node = construct_or_exit(KinematicsNode, 'kinematics_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, lambda: node.stop_for_shutdown(executor))


if __name__ == '__main__':
    main()
