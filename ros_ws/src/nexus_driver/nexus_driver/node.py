"""driver_node: wheel_commands -> Nexus board over the serial link; encoders -> joint_states, odom.

wheel_duty (JointState effort = duty fraction, by joint name) -> SET_PWM, open loop (calibration
runs), under the same rules as wheel_commands: a bad message or a timeout sends zero.

Thin ROS glue: parameters and messages. The link logic (handshake, version check, sequence
numbers, command rate, stale/NaN commands, counters, reconnect backoff) is ``link.Link``; the
port itself is served by one I/O thread so reads are answered without waiting for the executor.

    ros2 run nexus_driver driver_node --ros-args -p port:=/dev/ttyUSB0
"""

from __future__ import annotations

import contextlib
import math
import select
import threading
import time
from collections import deque
from dataclasses import asdict

import numpy as np
import serial
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from mecanum_kinematics import MecanumGeometry, WheelOdometry, limit_wheel_speeds
from mecanum_kinematics.joint_commands import MAX_COMMAND_SPEED, checked_values, pick_joints
from mecanum_kinematics.node import JOINT_NAMES
from mecanum_kinematics.ros_odometry import OdometryPublisher, odometry_message
from mecanum_kinematics.ros_parameters import (
    check_positive,
    check_wheel_and_odometry_parameters,
    geometry_from_parameters,
    start_values,
)
from mecanum_kinematics.ros_parameters import parameter_descriptor as describe
from mecanum_kinematics.ros_start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)

from .link import EventThrottle, Link, LinkConfig, LinkState, WheelFeedback, runaway_names
from .protocol import MAX_DUTY, MAX_WHEEL_SPEED, MIN_STREAM_PERIOD_MS, StatusFlag

THROTTLE_S = 5.0
DEFAULT_MAX_DUTY = 0.6  # open-loop duty: a bound below full voltage for calibration runs
STANDARD_BAUD_RATES = tuple(serial.Serial.BAUDRATES)  # what termios sets on every Linux port


def check_baud(value: object) -> int:
    """``value`` if it is one of the standard baud rates, else ValueError (a start error)."""
    if isinstance(value, bool) or not isinstance(value, int) or value not in STANDARD_BAUD_RATES:
        raise ValueError(f'baud must be a standard rate ({", ".join(map(str, STANDARD_BAUD_RATES))}; '
                         f'the firmware uses 115200), got {value!r}')
    return value


class SerialPort:
    """The few pyserial calls the I/O thread needs; any failure means 'unplugged'."""

    def __init__(self, path: str, baud: int) -> None:
        self.port = serial.Serial(path, baudrate=baud, timeout=0, write_timeout=0.5, exclusive=True)
        self.fd = self.port.fileno()

    def read(self) -> bytes:
        waiting = self.port.in_waiting
        data = self.port.read(waiting if waiting else 1)
        return data

    def write(self, data: bytes) -> None:
        self.port.write(data)

    def close(self) -> None:
        with contextlib.suppress(OSError, serial.SerialException):
            self.port.close()


class DriverNode(IntAsFloatNode):
    """Drives the Nexus 10011 board from wheel_commands and publishes its encoders."""

    def __init__(self, **kwargs) -> None:
        super().__init__('driver_node', **kwargs)
        declare = self.declare_parameter
        declare('port', '/dev/ttyUSB0', describe('serial device of the board', read_only=True))
        declare('baud', 115200, describe('baud rate, a standard one (the firmware uses 115200)',
                                         read_only=True))
        declare('wheel_radius', 0.05, describe('wheel radius R (m), Table 4.2'))
        declare('half_track', 0.18, describe('l: centre of mass to each wheel plane (m)'))
        declare('rho_front', 0.2, describe('rho2: centre of mass to the front axle (m)'))
        declare('rho_rear', 0.2, describe('rho1: centre of mass to the rear axle (m)'))
        declare('roller_angles', [math.pi / 4] * 4,
                describe('delta1..delta4 (rad): roller axis to wheel axle, FL FR RL RR'))
        declare('max_wheel_speed', 4.0 * math.pi,
                describe('wheel speed limit (rad/s), all wheels scaled by one factor; 120 rpm'))
        declare('command_rate', 50.0, describe('SET_WHEEL_SPEEDS rate (Hz)', 5.0, 500.0, read_only=True))
        # the board streams at most every MIN_STREAM_PERIOD_MS (10 ms) and refuses faster
        declare('feedback_rate', 50.0, describe('FEEDBACK rate asked of the board (Hz)', 1.0,
                                                   1000.0 / MIN_STREAM_PERIOD_MS, read_only=True))
        declare('max_command_speed', MAX_COMMAND_SPEED,
                describe('wheel_commands beyond this (rad/s) are rejected (zero sent), as sim_node does'))
        declare('cmd_timeout', 0.5, describe('a wheel command older than this (s) is sent as zero'))
        declare('wheel_signs', [1, 1, 1, 1],
                describe('+1/-1 per wheel FL FR RL RR: board motor direction of a forward wheel'))
        declare('encoder_signs', [1, 1, 1, 1],
                describe('+1/-1 per wheel FL FR RL RR: board count direction of a forward wheel'))
        declare('wheel_joint_names', JOINT_NAMES, describe('joint names FL, FR, RL, RR'))
        declare('odom_frame_id', 'odom', describe('parent frame of odom'))
        declare('base_frame_id', 'base_link', describe('child frame of odom; twist is in it'))
        declare('publish_tf', True, describe('odom -> base_link on /tf (where tf2_msgs exists)'))
        declare('pose_covariance_diagonal', [0.001, 0.001, 1e6, 1e6, 1e6, 0.01],
                describe('x y z roll pitch yaw variances of odom pose'))
        declare('twist_covariance_diagonal', [0.001, 0.001, 1e6, 1e6, 1e6, 0.01],
                describe('vx vy vz wx wy wz variances of odom twist'))
        # --- calibration: open-loop duty input (wheel_duty -> SET_PWM) ---
        declare('max_duty', DEFAULT_MAX_DUTY, describe(
            'wheel_duty beyond this duty fraction is rejected (zero sent)', 0.0, MAX_DUTY))

        self._lock = threading.Lock()
        self._cached: dict = {}
        for name in ('max_wheel_speed', 'max_command_speed', 'max_duty', 'cmd_timeout', 'wheel_signs',
                     'encoder_signs',
                     'wheel_joint_names', 'odom_frame_id', 'base_frame_id', 'publish_tf',
                     'pose_covariance_diagonal', 'twist_covariance_diagonal'):
            self._cached[name] = self.get_parameter(name).value
        self.geometry = self._check_updates(start_values(self))
        self.odometry = WheelOdometry(self.geometry)
        self.rejected_messages = 0
        self.link = Link(LinkConfig(
            command_period=1.0 / self.get_parameter('command_rate').value,
            cmd_timeout=self._cached['cmd_timeout'],
            feedback_period_ms=max(1, round(1000.0 / self.get_parameter('feedback_rate').value))))
        self.add_on_set_parameters_callback(self._validate_parameters)

        self.joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.odom = OdometryPublisher(self)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(JointState, 'wheel_commands', self._on_wheel_commands, 10)
        self.create_subscription(JointState, 'wheel_duty', self._on_wheel_duty, 10)
        self.create_timer(1.0, self._publish_diagnostics)

        self.port_path = self.get_parameter('port').value
        self.baud = check_baud(self.get_parameter('baud').value)
        self._port: SerialPort | None = None
        self._throttle = EventThrottle(THROTTLE_S)
        self.io_errors = 0  # exceptions in the serial thread (each reported, the port reopened)
        self._stop = threading.Event()
        self._io = threading.Thread(target=self._io_loop, name='nexus_io', daemon=True)
        self._io.start()
        self.get_logger().info(f'driving the board on {self.port_path} at {self.baud} baud')

    # --- parameters -------------------------------------------------------------------------
    @staticmethod
    def _check_signs(values, name: str) -> None:
        if len(values) != 4 or any(v not in (-1, 1) for v in values):
            raise ValueError(f'{name} must be four values of +1 or -1 (FL FR RL RR), got {list(values)}')

    def _check_updates(self, updates: dict[str, object]) -> MecanumGeometry:
        """The geometry with ``updates`` applied; ValueError naming the first invalid value."""
        geometry = geometry_from_parameters(self, updates)
        check_positive(updates, ('max_wheel_speed', 'max_command_speed', 'cmd_timeout'))
        for name in ('wheel_signs', 'encoder_signs'):
            if name in updates:
                self._check_signs(updates[name], name)
        check_wheel_and_odometry_parameters(updates)
        return geometry

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        updates = {p.name: p.value for p in parameters}
        try:
            geometry = self._check_updates(updates)
        except (ValueError, TypeError) as error:
            self.get_logger().warning(f'parameter update refused: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        with self._lock:
            self._cached.update({k: v for k, v in updates.items() if k in self._cached})
            if 'cmd_timeout' in updates:
                self.link.config.cmd_timeout = updates['cmd_timeout']
            if geometry != self.geometry:
                self.geometry = geometry
                self.odometry.geometry = geometry
        return SetParametersResult(successful=True)

    # --- commands ---------------------------------------------------------------------------
    def _on_wheel_commands(self, msg: JointState) -> None:
        limit = float(self._cached['max_command_speed'])
        if msg.name:
            speeds = pick_joints(msg, 'velocity', self._cached['wheel_joint_names'], limit)
        elif len(msg.velocity) == 4:  # unnamed: FL, FR, RL, RR
            speeds = checked_values(msg.velocity, 'velocity', limit)
        else:
            speeds = 'no joint names and not 4 velocities'
        if isinstance(speeds, str):
            self._reject(speeds)
            return
        # within the command limit: scaled by one factor to what the wheels (and the board) can do
        drive_limit = min(float(self._cached['max_wheel_speed']), MAX_WHEEL_SPEED)
        board = limit_wheel_speeds(speeds, drive_limit) * np.asarray(self._cached['wheel_signs'], dtype=float)
        with self._lock:
            self.link.set_command(board, time.monotonic())

    def _on_wheel_duty(self, msg: JointState) -> None:
        duty = pick_joints(msg, 'effort', self._cached['wheel_joint_names'], float(self._cached['max_duty']))
        if isinstance(duty, str):
            self._reject(duty, 'wheel_duty')
            return
        board = duty * np.asarray(self._cached['wheel_signs'], dtype=float)
        with self._lock:
            self.link.set_command(board, time.monotonic(), kind='duty')

    def _reject(self, reason: str, topic: str = 'wheel_commands') -> None:
        """A bad wheel command: the wheels get zero (never the previous command), counted, logged."""
        with self._lock:
            self.link.reject_command(time.monotonic())
        self.rejected_messages += 1
        self.get_logger().warning(f'{topic} rejected ({reason}): sending zero '
                                  f'[{self.rejected_messages} rejected so far]',
                                  throttle_duration_sec=THROTTLE_S)

    # --- the port ---------------------------------------------------------------------------
    def _io_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._io_step()
            except Exception as error:  # whatever it is: reported, the port reopened
                self._io_failed(error)
        if self._port is not None:
            with self._lock:
                out = self.link.shutdown(time.monotonic())
            self._write(out)
            self._port.close()
            self._port = None

    def _io_failed(self, error: Exception) -> None:
        """An exception in the serial thread: its reason in the log (throttled) and diagnostics,
        the port closed and reopened after the link's backoff; the thread goes on."""
        if self._stop.is_set():
            return  # shutting down: the context may be gone under a publish
        reason = f'{type(error).__name__}: {error}'
        self.io_errors += 1
        if self._port is not None:
            self._port.close()
            self._port = None
        with self._lock:
            self.link.io_failed(time.monotonic(), reason)
            _drain(self.link.events)  # the disconnect's own warning: the error below says it all
        self._log('error', f'serial thread error ({reason}); reopening {self.port_path} after a backoff '
                           f'[{self.io_errors} so far]')
        # the link's backoff paces the reopening; this pause also paces a failure outside that path
        self._stop.wait(self.link.config.backoff_initial)

    def _io_step(self) -> None:
        """One turn of the serial thread: open the port when due, or read, answer and publish."""
        now = time.monotonic()
        if self._port is None:
            with self._lock:
                due = self.link.connect_due(now)
                wait = max(0.0, self.link.next_deadline(now) - now)
            if not due:
                self._stop.wait(min(wait, 0.05))
                return
            try:
                self._port = SerialPort(self.port_path, self.baud)
            except (OSError, serial.SerialException) as error:
                with self._lock:
                    self.link.connect_failed(now)
                self._log('warn', f'cannot open {self.port_path}: {error}; retrying')
                return
            with self._lock:
                out = self.link.connected(time.monotonic())
            self._log('info', f'opened {self.port_path}; handshaking')
            self._write(out)
            return
        with self._lock:
            timeout = min(max(0.0, self.link.next_deadline(now) - now), 0.05)
        try:
            readable, _, _ = select.select([self._port.fd], [], [], timeout)
            data = self._port.read() if readable else b''
        except (OSError, ValueError, serial.SerialException) as error:
            self._lost(str(error))
            return
        with self._lock:
            out = self.link.receive(data, time.monotonic()) if data else []
            out += self.link.poll(time.monotonic())
            samples = _drain(self.link.feedback)
            events = _drain(self.link.events)
        self._write(out)
        for level, text in events:
            self._log(level, text)
        for sample in samples:
            self._publish_feedback(sample)

    def _write(self, frames: list[bytes]) -> None:
        if not frames or self._port is None:
            return
        try:
            self._port.write(b''.join(frames))
        except (OSError, serial.SerialException) as error:
            self._lost(str(error))

    def _lost(self, reason: str) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None
        with self._lock:
            self.link.disconnected(time.monotonic(), reason)
            events = _drain(self.link.events)
        for level, text in events:
            self._log(level, text)

    def _log(self, level: str, text: str) -> None:
        """Serial thread only. Each kind of line at most every THROTTLE_S (EventThrottle)."""
        line = self._throttle.admit(level, text, time.monotonic())
        if line is None:
            return
        logger = self.get_logger()
        if level == 'error':
            logger.error(line)
        elif level == 'warn':
            logger.warning(line)
        else:
            logger.info(line)

    # --- feedback ---------------------------------------------------------------------------
    def _publish_feedback(self, sample: WheelFeedback) -> None:
        version = self.link.board_version
        if version is None:
            return
        stamp = self.get_clock().now().to_msg()
        signs = np.asarray(self._cached['encoder_signs'], dtype=float)
        positions = signs * np.asarray(sample.counts, dtype=float) * (2.0 * math.pi / version.counts_per_turn)
        speeds = signs * np.asarray(sample.speeds, dtype=float)
        joints = JointState()
        joints.header.stamp = stamp
        joints.name = list(self._cached['wheel_joint_names'])
        joints.position = [float(p) for p in positions]
        joints.velocity = [float(v) for v in speeds]
        self.joint_pub.publish(joints)
        with self._lock:
            state = self.odometry.update(positions, sample.board_time)
        if state is None:
            return
        c = self._cached
        self.odom.publish(odometry_message(
            stamp, c['odom_frame_id'], c['base_frame_id'], state.x, state.y, state.yaw,
            state.vx, state.vy, state.wz, c['pose_covariance_diagonal'], c['twist_covariance_diagonal']),
            c['publish_tf'])

    # --- diagnostics ------------------------------------------------------------------------
    def diagnostic_values(self) -> dict[str, str]:
        with self._lock:
            values = {k: str(v) for k, v in asdict(self.link.counters).items()}
            values.update({f'decoder_{k}': str(v) for k, v in self.link.decoder_counters().items()})
            last = self.link.last_feedback
            values['link_state'] = self.link.state.value
            values['fault'] = self.link.fault
            version = self.link.board_version
            jumps = self.link.counters.count_jumps
        values['rejected_messages'] = str(self.rejected_messages)
        values['io_errors'] = str(self.io_errors)
        # FEEDBACKs the link dropped for impossible count jumps never reached the odometry: its rejects
        values['odometry_rejected_samples'] = str(self.odometry.rejected + jumps)
        values['port'] = self.port_path
        if version is not None:
            values['firmware_version'] = str(version.firmware_version)
            values['protocol_version'] = str(version.protocol_version)
            values['counts_per_turn'] = str(version.counts_per_turn)
        if last is not None:
            values['battery_mv'] = str(last.battery_mv)
            values['status_flags'] = str(last.status)
            values['runaway_wheels'] = runaway_names(last.runaway)
            values['board_time_s'] = f'{last.board_time:.3f}'
        return values

    def _publish_diagnostics(self) -> None:
        values = self.diagnostic_values()
        state = values['link_state']
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: serial link'
        status.hardware_id = f'nexus_10011@{self.port_path}'
        flags = int(values.get('status_flags', '0'))
        if state == LinkState.VERSION_MISMATCH.value:
            status.level = DiagnosticStatus.ERROR
            status.message = (values['fault']
                              or 'protocol version mismatch: not driving (flash matching firmware)')
        elif values['fault']:  # until the board ACKs a motion command again
            status.level = DiagnosticStatus.ERROR
            status.message = f'{values["fault"]} (link {state}: not driving until the board obeys again)'
        elif state != LinkState.READY.value:
            status.level = DiagnosticStatus.WARN
            status.message = f'link {state}: not driving'
        elif values.get('runaway_wheels'):
            status.level = DiagnosticStatus.ERROR
            status.message = (f'board runaway guard: all wheels stopped (wheel {values["runaway_wheels"]}); '
                              'check wheel_signs/encoder_signs with nexus_bringup, CLEAR releases')
        elif flags & int(StatusFlag.ESTOP):
            status.level = DiagnosticStatus.ERROR
            status.message = 'board e-stopped: wheels held, commands refused until CLEAR'
        elif flags & int(StatusFlag.WATCHDOG):
            status.level = DiagnosticStatus.WARN
            status.message = 'board watchdog tripped: wheels stopped'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'driving'
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)

    def close(self) -> None:
        """Stop the I/O thread; it sends a last zero command if the board is ours."""
        self._stop.set()
        self._io.join(timeout=2.0)


def _drain(queue: deque) -> list:
    """Take everything queued (call with the node's lock held)."""
    items = list(queue)
    queue.clear()
    return items


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, 'driver_node')
    node = construct_or_exit(DriverNode, 'driver_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, node.close)
    node.close()  # also when the context was gone before the shutdown callback could run


if __name__ == '__main__':
    main()
