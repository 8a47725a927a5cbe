"""driver_node: wheel_commands -> Nexus board over the serial link; encoders -> joint_states, odom.

wheel_duty (JointState effort = duty fraction, by joint name) -> SET_PWM, open loop (calibration
runs), under the same rules as wheel_commands: a bad message, a timeout or shutdown stops the wheels
along the stop profile (the link's ``StopConfig``; from the measured speeds after a duty). Each SET_PWM
the board ACKed is published on wheel_duty_applied (effort = the duty, stamped when the board got
it), and joint_states are stamped when the board measured them: a record of the two says when each
duty acted and when each angle was taken, whatever the host's threads and the links delayed.

Thin ROS glue: parameters and messages. The link logic (handshake, version check, sequence
numbers, command rate, stale/NaN commands, counters, reconnect backoff) is ``link.Link``; the
port itself is served by one I/O thread so reads are answered without waiting for the executor. A
new command wakes that thread (a pipe in its select), so it goes to the board at once, not at the
next refresh tick.

    ros2 run nexus_driver driver_node --ros-args -p port:=/dev/ttyUSB0
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict

import numpy as np
import serial
from rclpy.executors import SingleThreadedExecutor
from rclpy.time import Time
from sensor_msgs.msg import JointState

from mecanum_kinematics import PARAMETER_RANGES, MecanumGeometry, WheelOdometry, limit_wheel_speeds
from mecanum_kinematics.command import STOP_PARAMETER_NAMES, StopLimits, stop_parameter_specs
from mecanum_kinematics.gains import payload_gains
from mecanum_kinematics.joint_commands import MAX_COMMAND_SPEED, checked_values, pick_joints
from mecanum_kinematics.odometry import ODOMETRY_PARAMETERS
from mecanum_ros_common.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher
from mecanum_ros_common.odometry_msgs import OdometryPublisher, odometry_message
from mecanum_ros_common.parameter_spec import ParameterSpec, positive, signs
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.ranges import Range
from mecanum_ros_common.start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)

from .feedback import SampleClock
from .firmware_model import DEFAULT_GAINS
from .link import (
    EventThrottle,
    Link,
    LinkConfig,
    LinkState,
    SentDuty,
    StopConfig,
    WheelFeedback,
    runaway_names,
)
from .protocol import MAX_DUTY, MAX_WHEEL_SPEED, MIN_STREAM_PERIOD_MS, StatusFlag

THROTTLE_S = 5.0
SHUTDOWN_STOP_MAX_S = 5.0  # the stop played on shutdown is cut off after this (then zero)
DEFAULT_MAX_DUTY = 0.6  # open-loop duty: a bound below full voltage for calibration runs
BITS_PER_BYTE = 10  # 8N1: start, 8 data, stop
RECORD_DEPTH = 100  # history of the topics a calibration run records (2 s at 50 Hz)
STANDARD_BAUD_RATES = tuple(serial.Serial.BAUDRATES)  # what termios sets on every Linux port
MIN_COMMAND_SPACING = 0.005  # s: new commands at most at 200 Hz (docs/protocol.md's link budget)


def check_baud(value: object) -> int:
    """``value`` if it is one of the standard baud rates, else ValueError (a start error)."""
    if isinstance(value, bool) or not isinstance(value, int) or value not in STANDARD_BAUD_RATES:
        raise ValueError(f'baud must be a standard rate ({", ".join(map(str, STANDARD_BAUD_RATES))}; '
                         f'the firmware uses 115200), got {value!r}')
    return value


# Every parameter of driver_node: declared, checked at start and on update, and the README's table.
DRIVER_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('port', '/dev/ttyUSB0', 'serial device of the board', read_only=True),
    ParameterSpec('baud', 115200, 'baud rate, a standard one (the firmware uses 115200)', read_only=True,
                  check=lambda name, value: check_baud(value)),
    *MecanumGeometry.parameter_specs(),
    ParameterSpec('max_wheel_speed', 4.0 * math.pi, 'wheel speed limit (rad/s): commands are scaled by one '
                  'factor to stay below it (and below the protocol\'s 15 rad/s); 120 rpm',
                  PARAMETER_RANGES['max_wheel_speed']),
    ParameterSpec('command_rate', 50.0, 'rate (Hz) of re-sending the last command when no new one came '
                  '(a new one goes out at once, at most every 5 ms) and of the driver\'s own stop steps',
                  Range(5.0, 500.0, 'Hz'), read_only=True),
    # the board streams at most every MIN_STREAM_PERIOD_MS (10 ms) and refuses faster
    ParameterSpec('feedback_rate', 50.0, 'FEEDBACK rate asked of the board with SET_STREAM (Hz)',
                  Range(1.0, 1000.0 / MIN_STREAM_PERIOD_MS, 'Hz'), read_only=True),
    ParameterSpec('max_command_speed', MAX_COMMAND_SPEED, 'wheel_commands beyond this (rad/s) are rejected '
                  '(the wheels stop along the stop profile), as sim_node does', check=positive),
    ParameterSpec('cmd_timeout', 0.5, 'no wheel command for this long (s): the wheels stop along the stop '
                  'profile', check=positive),
    # Every stop of the driver's own (timeout, rejected command, shutdown) follows these in body terms
    # (through the geometry), as kinematics_node's: one factor on all wheels, none reverses.
    *stop_parameter_specs(),
    ParameterSpec('wheel_signs', [1, 1, 1, 1], '+1/-1 per wheel FL FR RL RR: board motor direction of a '
                  'forward wheel', check=signs(4)),
    ParameterSpec('encoder_signs', [1, 1, 1, 1], '+1/-1 per wheel FL FR RL RR: board count direction of a '
                  'forward wheel', check=signs(4)),
    *ODOMETRY_PARAMETERS,
    # calibration: the open-loop duty input (wheel_duty -> SET_PWM)
    ParameterSpec('max_duty', DEFAULT_MAX_DUTY, 'wheel_duty beyond this duty fraction is rejected (speed '
                  'set points from the measured speeds down to zero)',
                  Range(0.0, MAX_DUTY, '(duty fraction)')),
    # the board's speed loop: its gains for the rider aboard (mecanum_kinematics.gains)
    ParameterSpec('payload_mass', 0.0, "payload (rider) mass (kg): above 0 the board's speed-loop gains "
                  "are scheduled by it (SET_PID after every handshake), at 0 it keeps its own",
                  Range(0.0, 300.0, 'kg'), read_only=True),
]


def board_gains(payload_mass: float) -> tuple[float, float, float] | None:
    """The board's speed-loop gains for ``payload_mass`` kg aboard (None: none aboard, its own)."""
    return payload_gains(DEFAULT_GAINS, payload_mass) if payload_mass > 0.0 else None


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
        values = declare_parameters(self, DRIVER_PARAMETERS, self._apply_updates)
        self._lock = threading.Lock()
        self._cached: dict = {}
        for name in ('max_wheel_speed', 'max_command_speed', 'max_duty', 'cmd_timeout', 'wheel_signs',
                     'encoder_signs', *STOP_PARAMETER_NAMES,
                     'wheel_joint_names', 'odom_frame_id', 'base_frame_id', 'publish_tf',
                     'pose_covariance_diagonal', 'twist_covariance_diagonal'):
            self._cached[name] = values[name]
        self.geometry = MecanumGeometry.from_parameters(values)
        self.odometry = WheelOdometry(self.geometry)
        self.rejected_messages = 0
        command_period = 1.0 / self.get_parameter('command_rate').value
        self.link = Link(LinkConfig(
            command_period=command_period,
            min_command_spacing=min(MIN_COMMAND_SPACING, command_period),
            cmd_timeout=self._cached['cmd_timeout'],
            feedback_period_ms=max(1, round(1000.0 / self.get_parameter('feedback_rate').value)),
            stop=self._stop_config(),
            pid_gains=board_gains(self.get_parameter('payload_mass').value)))

        # 2 s of history: a recorder on a loaded host that falls behind for a moment loses nothing
        self.joint_pub = self.create_publisher(JointState, 'joint_states', RECORD_DEPTH)
        self._sample_clock = SampleClock()  # serial thread only
        self.duty_pub = self.create_publisher(JointState, 'wheel_duty_applied', RECORD_DEPTH)
        self._last_duty_ns = 0  # serial thread only
        self.odom = OdometryPublisher(self)
        self.diagnostics = DiagnosticsPublisher(self, 'serial link', f'nexus_10011@{values["port"]}')
        self.create_subscription(JointState, 'wheel_commands', self._on_wheel_commands, 10)
        self.create_subscription(JointState, 'wheel_duty', self._on_wheel_duty, 10)
        self.create_timer(1.0, self._publish_diagnostics)

        self.port_path = self.get_parameter('port').value
        self.baud = values['baud']
        self._port: SerialPort | None = None
        self._throttle = EventThrottle(THROTTLE_S)
        self.io_errors = 0  # exceptions in the serial thread (each reported, the port reopened)
        self._stop = threading.Event()
        self._wake_read, self._wake_write = os.pipe()  # a new command wakes the serial thread's select
        os.set_blocking(self._wake_read, False)
        os.set_blocking(self._wake_write, False)
        self._io = threading.Thread(target=self._io_loop, name='nexus_io', daemon=True)
        self._io.start()
        self.get_logger().info(f'driving the board on {self.port_path} at {self.baud} baud')

    # --- parameters -------------------------------------------------------------------------
    def _apply_updates(self, updates: Mapping[str, object]) -> None:
        """A valid update takes effect at once (the geometry is read-only: fixed at start)."""
        with self._lock:
            self._cached.update({k: v for k, v in updates.items() if k in self._cached})
            if 'cmd_timeout' in updates:
                self.link.config.cmd_timeout = updates['cmd_timeout']
            self.link.config.stop = self._stop_config()

    def _stop_config(self) -> StopConfig:
        c = self._cached
        return StopConfig(self.geometry, StopLimits.from_parameters(c),
                          tuple(map(float, c['wheel_signs'])), tuple(map(float, c['encoder_signs'])))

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
            self._wake()

    def _on_wheel_duty(self, msg: JointState) -> None:
        duty = pick_joints(msg, 'effort', self._cached['wheel_joint_names'], float(self._cached['max_duty']))
        if isinstance(duty, str):
            self._reject(duty, 'wheel_duty')
            return
        board = duty * np.asarray(self._cached['wheel_signs'], dtype=float)
        with self._lock:
            self.link.set_command(board, time.monotonic(), kind='duty')
            self._wake()

    def _wake(self) -> None:
        """Wake the serial thread so the new command goes out now (one byte is enough: a full pipe
        already wakes it). Call with the lock held (``close`` closes the pipe under it)."""
        if self._wake_write >= 0:
            with contextlib.suppress(BlockingIOError, OSError):
                os.write(self._wake_write, b'\0')

    def _reject(self, reason: str, topic: str = 'wheel_commands') -> None:
        """A bad wheel command: the wheels stop along the stop profile (never the previous command,
        never zero at once), counted, logged."""
        with self._lock:
            self.link.reject_command(time.monotonic())
        self.rejected_messages += 1
        self.get_logger().warning(f'{topic} rejected ({reason}): stopping along the stop profile '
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
            readable, _, _ = select.select([self._port.fd, self._wake_read], [], [], timeout)
            if self._wake_read in readable:
                with contextlib.suppress(BlockingIOError, OSError):
                    os.read(self._wake_read, 4096)
            data = self._port.read() if self._port.fd in readable else b''
        except (OSError, ValueError, serial.SerialException) as error:
            self._lost(str(error))
            return
        with self._lock:
            out = self.link.receive(data, time.monotonic()) if data else []
            out += self.link.poll(time.monotonic())
            samples = _drain(self.link.feedback)
            events = _drain(self.link.events)
            duties = _drain(self.link.duty_acked)
        self._write(out)
        for level, text in events:
            self._log(level, text)
        for sample in samples:
            self._publish_feedback(sample)
        for duty in duties:  # after the samples: the sample clock knows how the clocks relate now
            self._publish_applied_duty(duty)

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
        # stamped when the board measured it, not when this thread got round to reading it
        received = self.get_clock().now().nanoseconds * 1e-9
        stamp = Time(nanoseconds=round(self._sample_clock.stamp(sample.board_time, received) * 1e9)).to_msg()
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

    def _publish_applied_duty(self, sent: SentDuty) -> None:
        """A SET_PWM the board ACKed, in wheel sense, stamped when its last byte reached the board
        (serial thread only: the sample clock's)."""
        on_wire = sent.frame_bytes * BITS_PER_BYTE / self.baud
        ago = time.monotonic() - sent.sent - on_wire
        arrived = self.get_clock().now().nanoseconds * 1e-9 - ago
        # on the joint_states' time base, which follows the board's clock; in the order the board obeyed
        stamp_ns = max(round(self._sample_clock.host_stamp(arrived) * 1e9), self._last_duty_ns + 1000)
        self._last_duty_ns = stamp_ns
        msg = JointState()
        msg.header.stamp = Time(nanoseconds=stamp_ns).to_msg()
        msg.name = list(self._cached['wheel_joint_names'])
        signs = np.asarray(self._cached['wheel_signs'], dtype=float)
        msg.effort = [float(v) for v in signs * np.asarray(sent.duty, dtype=float)]
        self.duty_pub.publish(msg)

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
        flags = int(values.get('status_flags', '0'))
        if state == LinkState.VERSION_MISMATCH.value:
            level, message = ERROR, (values['fault']
                                     or 'protocol version mismatch: not driving (flash matching firmware)')
        elif values['fault']:  # until the board ACKs a motion command again
            level = ERROR
            message = f'{values["fault"]} (link {state}: not driving until the board obeys again)'
        elif state != LinkState.READY.value:
            level, message = WARN, f'link {state}: not driving'
        elif values.get('runaway_wheels'):
            level, message = ERROR, (f'board runaway guard: all wheels stopped (wheel '
                                     f'{values["runaway_wheels"]}); check wheel_signs/encoder_signs with '
                                     'nexus_bringup, CLEAR releases')
        elif flags & int(StatusFlag.ESTOP):
            level, message = ERROR, 'board e-stopped: wheels held, commands refused until CLEAR'
        elif flags & int(StatusFlag.WATCHDOG):
            level, message = WARN, 'board watchdog tripped: wheels stopped'
        else:
            level, message = OK, 'driving'
        self.diagnostics.publish(level, message, values)

    def close(self) -> None:
        """Play the stop out (while the board is ours, at most SHUTDOWN_STOP_MAX_S), then stop the
        I/O thread; it sends a last zero command if the board is ours."""
        if not self._stop.is_set():
            with self._lock:
                self.link.close()
                deadline = time.monotonic() + min(SHUTDOWN_STOP_MAX_S, self.link.stop_duration())
            while time.monotonic() < deadline and self._io.is_alive():
                with self._lock:
                    if not self.link.stopping or self.link.state is not LinkState.READY:
                        break
                time.sleep(0.01)
        self._stop.set()
        self._io.join(timeout=2.0)
        with self._lock:
            if not self._io.is_alive() and self._wake_read >= 0:
                for fd in (self._wake_read, self._wake_write):
                    os.close(fd)
                self._wake_read = self._wake_write = -1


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
