"""sim_node: the simulated vehicle (motors, speed PIDs, suggested dynamics) as a ROS 2 node.

Thin glue around ``drive.DrivenVehicle``: parameters and messages only.

    wheel_commands (JointState velocity, rad/s) -> PIDs -> motors -> dynamics
    wheel_efforts  (JointState effort, N m)     -> dynamics (moment mode, motors bypassed)
    wheel_duty     (JointState effort, duty)    -> motors -> dynamics (open-loop PWM, as SET_PWM)
    (wheel_duty stamped ahead in simulated time takes effect at that time: excitation runs whose
    record must say when each duty acted, whatever the pacing; see ``_timed``)
    -> odom (simulated encoders + WheelOdometry), ground_truth, joint_states, /clock, /tf,
       path (nav_msgs/Path of C), vehicle_marker (visualization_msgs/Marker), /diagnostics
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from mecanum_kinematics import PARAMETER_RANGES, Range, WheelOdometry, check_ranges
from mecanum_kinematics.joint_commands import pick_joints

# Shared with the kinematics node: parameter descriptors, the start and shutdown path, odom and TF.
from mecanum_kinematics.node import JOINT_NAMES
from mecanum_kinematics.ros_odometry import OdometryPublisher, odometry_message
from mecanum_kinematics.ros_parameters import (
    check_wheel_and_odometry_parameters,
    ranged_descriptor,
    start_values,
)
from mecanum_kinematics.ros_parameters import parameter_descriptor as describe
from mecanum_kinematics.ros_start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)

from .control import PidGains
from .drive import DrivenVehicle
from .models import MODELS
from .motor import MotorParams
from .params import Body, MassProperties, Slope, VehicleParams
from .state import VehicleState

THROTTLE_S = 5.0
RUNTIME_PARAMETERS = ('publish_rate', 'real_time_factor', 'cmd_timeout', 'max_command_speed',
                      'max_command_effort', 'max_command_duty', 'publish_tf', 'pid_kp', 'pid_ki',
                      'pid_kd', 'path_length', 'odom_frame_id', 'base_frame_id')
# A rider sitting down or leaning at run time: new mass properties, the state stays as it is.
PAYLOAD_PARAMETERS = ('payload_mass', 'payload_x', 'payload_y', 'payload_yaw_inertia')
# The vehicle the identification (mecanum_identify) writes; each default is the Table 4.2 vehicle's.
MASS_PARAMETERS = ('mass', 'com_x', 'com_y', 'yaw_inertia', 'wheel_inertia')
MAX_CHUNKS_PER_TICK = 50  # publish periods simulated per timer call at most (stays responsive)
TICK_BUDGET_S = 0.25  # wall time one tick may simulate for: signals and commands are served between
MIN_TICK_S = 1e-4  # the fastest timer (real_time_factor 0 or a large one): the pending time catches up
# The slowest timer (a slow real_time_factor or publish_rate): the command timeout is judged on each
# tick, and real_time_factor 1e-300 asked for a 1e298 s timer (the int64 nanoseconds overflow)
MAX_TICK_S = 0.02
MAX_LEAD_S = 1.0  # a wheel_duty stamped further ahead in simulated time than this is rejected
# The physics rate the drive loop can run (25 us per step: 10 kHz is 4x slower than real time at most;
# 1e12 Hz hung the process); the other bounds keep the models and timers finite.
SIM_RANGES: dict[str, Range] = {
    **PARAMETER_RANGES,
    'physics_rate': Range(100.0, 10_000.0, 'Hz'),
    'control_rate': Range(1.0, 1000.0, 'Hz'),
    'real_time_factor': Range(0.0, 1000.0, '(0: as fast as possible)'),
    'm0': Range(0.1, 1000.0, 'kg'),
    'm1': Range(0.001, 100.0, 'kg'),
    'max_wheel_torque': Range(0.001, 100.0, 'N m'),
    'initial_x': Range(-1e6, 1e6, 'm'),
    'initial_y': Range(-1e6, 1e6, 'm'),
    'initial_yaw': Range(-1e3, 1e3, 'rad'),
    'max_command_speed': Range(0.1, 1000.0, 'rad/s'),
    'max_command_effort': Range(0.001, 1000.0, 'N m'),
    'pid_kp': Range(0.0, 1000.0, 'duty per rad/s'),
    'pid_ki': Range(0.0, 1000.0, 'duty per rad'),
    'pid_kd': Range(0.0, 1000.0, 'duty s per rad'),
    # calibration: payload, whole mass properties, losses, motor constants, slope
    'payload_mass': Range(0.0, 500.0, 'kg'),
    'payload_x': Range(-5.0, 5.0, 'm'),
    'payload_y': Range(-5.0, 5.0, 'm'),
    'payload_yaw_inertia': Range(0.0, 500.0, 'kg m^2'),
    'mass': Range(0.1, 2000.0, 'kg'),
    'com_x': Range(-5.0, 5.0, 'm'),
    'com_y': Range(-5.0, 5.0, 'm'),
    'yaw_inertia': Range(0.0, 1000.0, 'kg m^2'),
    'wheel_inertia': Range(0.0, 1.0, 'kg m^2'),
    'viscous_friction': Range(0.0, 100.0, 'N m s/rad', per_element=True),
    'dry_friction': Range(0.0, 100.0, 'N m', per_element=True),
    'motor_stall_torque': Range(0.01, 1000.0, 'N m'),
    'motor_damping': Range(1e-4, 1000.0, 'N m s/rad'),
    'slope_angle': Range(0.0, 30.0, 'deg'),
    'slope_direction': Range(-1e3, 1e3, 'rad'),
    'max_command_duty': Range(0.0, 1.0, '(duty fraction)'),
}


def _one_or_four(name: str, values: list[float]) -> float | list[float]:
    if len(values) not in (1, 4):
        raise ValueError(f'{name} must hold 1 value or 4 (FL FR RL RR), got {len(values)}')
    return values[0] if len(values) == 1 else list(values)


def stamp_of(seconds: float) -> Time:
    whole = math.floor(seconds)
    nanoseconds = min(round((seconds - whole) * 1e9), 999_999_999)
    return Time(sec=int(whole), nanosec=int(nanoseconds))


@dataclass
class Counters:
    wheel_commands: int = 0
    rejected_wheel_commands: int = 0
    wheel_efforts: int = 0
    rejected_wheel_efforts: int = 0
    wheel_duty: int = 0
    rejected_wheel_duty: int = 0
    timeouts: int = 0


class SimNode(IntAsFloatNode):
    """The simulated Mecanum vehicle; see the module docstring and the README (mecanum_dynamics_sim)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_node', **kwargs)
        vendor = PidGains.from_vendor()
        declare = self.declare_parameter

        def ranged(name: str, default: float | list[float], text: str, read_only: bool = False) -> None:
            declare(name, default, ranged_descriptor(name, text, read_only, SIM_RANGES))

        declare('model', 'suggested', describe(f'dynamics model: {", ".join(sorted(MODELS))}',
                                                  read_only=True))
        ranged('physics_rate', 1000.0, 'RK4 steps per simulated second (Hz)', read_only=True)
        ranged('control_rate', 100.0, 'speed PID rate (Hz), 10 ms as on the Nexus board; '
               'physics_rate must be a multiple', read_only=True)
        ranged('publish_rate', 50.0, 'odom/joint_states/ground_truth/clock rate (Hz of simulated time)')
        ranged('real_time_factor', 1.0, 'simulated s per wall s; 0: as fast as possible')
        ranged('wheel_radius', 0.05, 'wheel radius R (m), Table 4.2', read_only=True)
        ranged('half_track', 0.18, 'l: centre of mass to each wheel plane (m)', read_only=True)
        ranged('rho_front', 0.2, 'rho2: centre of mass to the front axle (m)', read_only=True)
        ranged('rho_rear', 0.2, 'rho1: centre of mass to the rear axle (m)', read_only=True)
        ranged('roller_angles', [math.pi / 4] * 4,
               'delta1..delta4 (rad): roller axis to wheel axle, FL FR RL RR', read_only=True)
        ranged('m0', 20.0, 'chassis mass (kg), Table 4.2', read_only=True)
        ranged('m1', 0.3, 'mass of one wheel (kg), Table 4.2', read_only=True)
        ranged('max_wheel_torque', 0.9, 'motor driver current limit as wheel moment (N m)', read_only=True)
        ranged('initial_x', 0.0, 'initial x of C (m) in odom', read_only=True)
        ranged('initial_y', 0.0, 'initial y of C (m) in odom', read_only=True)
        ranged('initial_yaw', 0.0, 'initial heading (rad)', read_only=True)
        ranged('cmd_timeout', 0.5, 'no wheel command for this long (s): wheels to zero')
        ranged('max_command_speed', 50.0, 'wheel_commands beyond this (rad/s) are rejected')
        ranged('max_command_effort', 5.0, 'wheel_efforts beyond this (N m) are rejected')
        ranged('pid_kp', vendor.kp, 'speed PID kp (duty per rad/s); vendor Kc 0.31')
        ranged('pid_ki', vendor.ki, 'speed PID ki (duty per rad); vendor TauI 0.01 s')
        ranged('pid_kd', vendor.kd, 'speed PID kd (duty s per rad); vendor TauD 0')
        declare('encoder_counts_per_rev', 768, describe(
            'encoder counts per wheel turn for odom and joint_states (12 CPR x 64:1); 0: exact angles',
            read_only=True))
        declare('wheel_joint_names', JOINT_NAMES, describe('joint names FL, FR, RL, RR', read_only=True))
        declare('odom_frame_id', 'odom', describe('parent frame of odom, ground_truth, path, marker'))
        declare('base_frame_id', 'base_link', describe('child frame (at the centre of mass C)'))
        declare('publish_tf', True, describe('odom -> base_link on /tf (where tf2_msgs exists)'))
        declare('publish_clock', True, describe(
            'publish the simulated time on /clock (off for all but one of several simulated vehicles)',
            read_only=True))
        declare('path_length', 2000, describe('poses kept in the path (0: no path)'))

        get = lambda name: self.get_parameter(name).value  # noqa: E731
        # --- calibration parameters (payload, mass properties, losses, motor, slope, duty input) ---
        # Mass properties default to the Table 4.2 vehicle of m0, m1 and the geometry above.
        table = VehicleParams(
            m0=get('m0'), m1=get('m1'), rho_front=get('rho_front'), rho_rear=get('rho_rear'),
            half_track=get('half_track'), wheel_radius=get('wheel_radius'),
            roller_angles=tuple(get('roller_angles'))).mass_properties
        rated = MotorParams()
        ranged('payload_mass', 0.0, 'payload (rider) mass (kg), changeable at run time')
        ranged('payload_x', 0.0, "payload's centre x in base_link (m), changeable at run time")
        ranged('payload_y', 0.0, "payload's centre y in base_link (m), changeable at run time")
        ranged('payload_yaw_inertia', 0.0,
               "payload's yaw inertia about its own centre (kg m^2), changeable at run time")
        ranged('mass', table.mass, 'whole vehicle mass without payload (kg); default m0 + 4 m1',
               read_only=True)
        ranged('com_x', table.com_x, 'centre of mass x in base_link without payload (m)', read_only=True)
        ranged('com_y', table.com_y, 'centre of mass y in base_link without payload (m)', read_only=True)
        ranged('yaw_inertia', table.yaw_inertia,
               'yaw inertia about the centre of mass without payload (kg m^2)', read_only=True)
        ranged('wheel_inertia', table.wheel_inertia, 'J1: one wheel about its axle (kg m^2)',
               read_only=True)
        ranged('viscous_friction', [0.0], 'bearing viscous friction D (N m s/rad): 1 value or 4 '
               '(FL FR RL RR)', read_only=True)
        ranged('dry_friction', [0.0], 'bearing dry friction fc (N m): 1 value or 4 (FL FR RL RR)',
               read_only=True)
        ranged('motor_stall_torque', rated.stall_torque,
               'G_u: wheel moment at full duty and standstill (N m), before the current limit',
               read_only=True)
        ranged('motor_damping', rated.damping, 'G_e: back-EMF damping at the wheel (N m s/rad)',
               read_only=True)
        ranged('slope_angle', 0.0, 'ground inclination (deg)', read_only=True)
        ranged('slope_direction', 0.0, 'direction in odom in which the ground rises (rad)', read_only=True)
        ranged('max_command_duty', 1.0, 'wheel_duty beyond this (duty fraction) is rejected')

        check_ranges(start_values(self), SIM_RANGES)  # before any model is built on them
        losses = {name: _one_or_four(name, get(name)) for name in ('viscous_friction', 'dry_friction')}
        self.vehicle = VehicleParams(
            m0=get('m0'), m1=get('m1'), rho_front=get('rho_front'), rho_rear=get('rho_rear'),
            half_track=get('half_track'), wheel_radius=get('wheel_radius'),
            roller_angles=tuple(get('roller_angles')), **losses)
        physics_rate, control_rate = get('physics_rate'), get('control_rate')
        if control_rate > physics_rate:
            raise ValueError('control_rate must not exceed physics_rate')
        motor = MotorParams(max_torque=get('max_wheel_torque')).with_wheel_constants(
            get('motor_stall_torque'), get('motor_damping'))
        self.drive = DrivenVehicle(
            self.vehicle, motor, model=get('model'),
            physics_dt=1.0 / physics_rate, control_period=1.0 / control_rate,
            gains=PidGains(get('pid_kp'), get('pid_ki'), get('pid_kd')),
            initial_state=VehicleState(x=get('initial_x'), y=get('initial_y'), psi=get('initial_yaw')),
            slope=Slope.degrees(get('slope_angle'), get('slope_direction')))
        self._unloaded = MassProperties(**{name: get(name) for name in MASS_PARAMETERS})
        self._payload = {name: get(name) for name in PAYLOAD_PARAMETERS}
        self.drive.simulator.set_mass_properties(self._loaded(self._payload))
        self.joint_names = list(get('wheel_joint_names'))
        check_wheel_and_odometry_parameters({'wheel_joint_names': self.joint_names})
        counts = int(get('encoder_counts_per_rev'))
        self._encoder_step = 2.0 * math.pi / counts if counts > 0 else 0.0
        self.odometry = WheelOdometry(self.vehicle.geometry)
        self.odometry.reset(get('initial_x'), get('initial_y'), get('initial_yaw'))
        self.counters = Counters()
        self._cached = {name: get(name) for name in RUNTIME_PARAMETERS}
        self._check_updates(start_values(self))
        self.add_on_set_parameters_callback(self._validate_parameters)

        self._last_command_wall: float | None = None
        self._timed_out = True
        self._pending = 0.0
        self._last_wall = time.monotonic()
        self._wall_start = self._last_wall
        self._publishes = 0
        self._path = Path()
        self._timed: deque[tuple[float, np.ndarray]] = deque()  # (sim time, duty) still to apply

        self.odom = OdometryPublisher(self)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', 10)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.clock_pub = None
        if self.get_parameter('publish_clock').value:
            self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.path_pub = self.create_publisher(Path, 'path', 1)
        self.marker_pub = self.create_publisher(Marker, 'vehicle_marker', 1)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(JointState, 'wheel_commands', self._on_wheel_commands, 10)
        self.create_subscription(JointState, 'wheel_efforts', self._on_wheel_efforts, 10)
        self.create_subscription(JointState, 'wheel_duty', self._on_wheel_duty, 10)
        self._timer = self.create_timer(self._tick_period(), self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_outputs()
        self.get_logger().info(
            f'ready: model {self.drive.model}, {physics_rate:g} Hz physics, {control_rate:g} Hz PID, '
            f'real-time factor {self._cached["real_time_factor"]:g}')

    # --- parameters -------------------------------------------------------------------------
    def _tick_period(self) -> float:
        period = 1.0 / self._cached['publish_rate']
        factor = self._cached['real_time_factor']
        return min(max(period / factor, MIN_TICK_S), MAX_TICK_S) if factor > 0.0 else MIN_TICK_S

    def _check_updates(self, updates: dict[str, object]) -> PidGains | None:
        """The new PID gains if any change; ValueError naming the first invalid value."""
        check_ranges(updates, SIM_RANGES)
        gains = None
        if any(name in updates for name in ('pid_kp', 'pid_ki', 'pid_kd')):
            values = [updates.get(name, self._cached[name]) for name in ('pid_kp', 'pid_ki', 'pid_kd')]
            if not all(isinstance(v, float) for v in values):
                raise ValueError('PID gains must be floats')
            gains = PidGains(*values)
        if 'path_length' in updates and not (isinstance(updates['path_length'], int)
                                             and updates['path_length'] >= 0):
            raise ValueError('path_length must be an integer >= 0')
        return gains

    def _loaded(self, payload: dict[str, float]) -> MassProperties:
        """The whole vehicle with this payload (ValueError on an invalid one)."""
        body = Body(payload['payload_mass'], payload['payload_x'], payload['payload_y'],
                    payload['payload_yaw_inertia'])
        return self._unloaded.with_payload(body)

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        updates = {p.name: p.value for p in parameters}
        try:
            gains = self._check_updates(updates)
            payload = self._payload | {k: v for k, v in updates.items() if k in PAYLOAD_PARAMETERS}
            loaded = self._loaded(payload)
        except (ValueError, TypeError) as error:
            self.get_logger().warning(f'parameter update refused: {error}')
            return SetParametersResult(successful=False, reason=str(error))
        self._cached.update({k: v for k, v in updates.items() if k in self._cached})
        if gains is not None:
            self.drive.pid.set_gains(gains)
        if payload != self._payload:
            self._payload = payload
            self.drive.simulator.set_mass_properties(loaded)  # pose, twist, wheel angles unchanged
            self.get_logger().info(f'payload now {payload}: mass {loaded.mass:g} kg')
        if 'publish_rate' in updates or 'real_time_factor' in updates:
            self._timer.cancel()
            self._timer = self.create_timer(self._tick_period(), self._on_tick)
        return SetParametersResult(successful=True)

    # --- commands ---------------------------------------------------------------------------
    def _reject(self, kind: str, reason: str) -> None:
        setattr(self.counters, f'rejected_{kind}', getattr(self.counters, f'rejected_{kind}') + 1)
        self.get_logger().warning(
            f'{kind} rejected ({reason}); previous command held '
            f'[{getattr(self.counters, f"rejected_{kind}")} rejected so far]',
            throttle_duration_sec=THROTTLE_S)

    def _on_wheel_commands(self, msg: JointState) -> None:
        self._take(msg, 'wheel_commands', 'velocity', 'max_command_speed',
                   self._now_only(self.drive.set_speed_targets))

    def _on_wheel_efforts(self, msg: JointState) -> None:
        self._take(msg, 'wheel_efforts', 'effort', 'max_command_effort',
                   self._now_only(self.drive.set_torques))

    def _on_wheel_duty(self, msg: JointState) -> None:
        """Applied now, or at its stamp when that lies ahead in simulated time (an excitation run
        whose record says when each duty acted, however the simulation is paced)."""
        at = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        now = self.drive.state.t
        if at > now + MAX_LEAD_S or (self._timed and at < self._timed[-1][0]):
            self.counters.wheel_duty += 1
            self._reject('wheel_duty', f'stamp {at:.3f} s: more than {MAX_LEAD_S:g} s ahead of the '
                                       f'simulated {now:.3f} s, or before a duty already queued')
            return
        if at <= now:
            apply = self._now_only(self.drive.set_duty)
        else:
            def apply(values: np.ndarray) -> None:
                self._timed.append((at, values))
        self._take(msg, 'wheel_duty', 'effort', 'max_command_duty', apply)

    def _now_only(self, apply: Callable[[np.ndarray], None]) -> Callable[[np.ndarray], None]:
        """``apply`` after dropping the duties queued for later: the newest command rules."""
        def now(values: np.ndarray) -> None:
            self._timed.clear()
            apply(values)
        return now

    def _apply_due_duty(self) -> None:
        while self._timed and self._timed[0][0] <= self.drive.state.t + 1e-9:
            self.drive.set_duty(self._timed.popleft()[1])

    def _take(self, msg: JointState, kind: str, field: str, limit: str,
              apply: Callable[[np.ndarray], None]) -> None:
        """Count the message; apply its four values, or reject it and keep the previous command."""
        setattr(self.counters, kind, getattr(self.counters, kind) + 1)
        values = pick_joints(msg, field, self.joint_names, self._cached[limit])
        if isinstance(values, str):
            self._reject(kind, values)
            return
        apply(values)
        self._command_received()

    def _command_received(self) -> None:
        self._last_command_wall = time.monotonic()
        self._timed_out = False

    def _check_timeout(self, now: float) -> None:
        if self._timed_out or self._last_command_wall is None:
            return
        age = now - self._last_command_wall
        if age > self._cached['cmd_timeout']:
            self._timed_out = True
            self.counters.timeouts += 1
            self._timed.clear()
            self.drive.stop()
            self.get_logger().info(f'no wheel command for {age:.2f} s: speed targets zero')

    # --- simulation -------------------------------------------------------------------------
    def _on_tick(self) -> None:
        now = time.monotonic()
        elapsed, self._last_wall = now - self._last_wall, now
        # After a stall of this process the tick runs before the commands queued meanwhile: judge
        # the timeout on the next, punctual tick, once those commands have been taken.
        if elapsed <= max(3.0 * self._tick_period(), 0.1):
            self._check_timeout(now)
        period = 1.0 / self._cached['publish_rate']
        factor = self._cached['real_time_factor']
        if factor > 0.0:
            # a stalled process catches up at most a few periods, never in one huge jump
            self._pending += min(elapsed * factor, MAX_CHUNKS_PER_TICK * period)
        else:
            self._pending = period
        chunks = 0
        while (self._pending >= period * (1.0 - 1e-9) and chunks < MAX_CHUNKS_PER_TICK
               and time.monotonic() - now < TICK_BUDGET_S):
            self._advance(period)
            self._pending -= period
            chunks += 1
            self._publish_outputs()
        if self._pending >= period:  # behind what it can simulate: run slower, never queue work up
            self._pending = 0.0

    def _advance(self, period: float) -> None:
        """One publish period; timed duties take effect on their physics step."""
        if not self._timed:
            self.drive.advance(period)
            return
        end = self.drive.state.t + period
        while self._timed and self._timed[0][0] < end - 1e-9:
            self.drive.advance(max(0.0, self._timed[0][0] - self.drive.state.t))
            self._apply_due_duty()
        self.drive.advance(max(0.0, end - self.drive.state.t))

    def _encoder(self, angles: np.ndarray) -> np.ndarray:
        if self._encoder_step == 0.0:
            return angles
        return np.floor(angles / self._encoder_step) * self._encoder_step

    def _publish_outputs(self) -> None:
        state = self.drive.state
        stamp = stamp_of(state.t)
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=stamp))
        encoders = self._encoder(state.wheel_angles)
        joints = JointState()
        joints.header.stamp = stamp
        joints.name = list(self.joint_names)
        joints.position = [float(v) for v in encoders]
        joints.velocity = [float(v) for v in state.wheel_speeds]
        joints.effort = [float(v) for v in self.drive.motor_torques]
        self.joint_pub.publish(joints)

        frame, child = self._cached['odom_frame_id'], self._cached['base_frame_id']
        truth = odometry_message(stamp, frame, child, state.x, state.y, state.psi,
                                 state.vx, state.vy, state.wz)
        self.truth_pub.publish(truth)

        odom_state = self.odometry.update(encoders, state.t)
        if odom_state is not None:
            odom = odometry_message(stamp, frame, child, odom_state.x, odom_state.y, odom_state.yaw,
                                    odom_state.vx, odom_state.vy, odom_state.wz)
            self.odom.publish(odom, self._cached['publish_tf'])

        self._publishes += 1
        if self._publishes % 5 == 1:
            self._publish_visuals(truth)

    def _publish_visuals(self, truth: Odometry) -> None:
        limit = self._cached['path_length']
        if limit > 0:
            pose = PoseStamped()
            pose.header = truth.header
            pose.pose = truth.pose.pose
            self._path.poses.append(pose)
            del self._path.poses[:-limit]
            self._path.header = truth.header
            self.path_pub.publish(self._path)
        v = self.vehicle
        marker = Marker()
        marker.header = truth.header
        marker.ns = 'vehicle'
        marker.id = 0
        marker.type = Marker.CUBE
        marker.action = Marker.ADD
        marker.pose = truth.pose.pose
        # chassis box from the rear to the front axle plus a wheel radius, across both wheels
        marker.pose.position.x += (v.rho_front - v.rho_rear) / 2.0 * math.cos(self.drive.state.psi)
        marker.pose.position.y += (v.rho_front - v.rho_rear) / 2.0 * math.sin(self.drive.state.psi)
        marker.pose.position.z = v.wheel_radius
        marker.scale.x = v.rho_front + v.rho_rear + 2.0 * v.wheel_radius
        marker.scale.y = 2.0 * v.half_track
        marker.scale.z = 0.08
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.2, 0.4, 0.8, 0.8
        self.marker_pub.publish(marker)

    # --- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        c = self.counters
        state = self.drive.state
        wall = time.monotonic() - self._wall_start
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: simulated vehicle'
        status.hardware_id = 'mecanum_dynamics_sim'
        rejected = c.rejected_wheel_commands + c.rejected_wheel_efforts + c.rejected_wheel_duty
        status.level = DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK
        status.message = 'timed out, wheels stopped' if self._timed_out else f'{self.drive.mode} mode'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('wheel_commands', c.wheel_commands), ('rejected_wheel_commands', c.rejected_wheel_commands),
            ('wheel_efforts', c.wheel_efforts), ('rejected_wheel_efforts', c.rejected_wheel_efforts),
            ('wheel_duty', c.wheel_duty), ('rejected_wheel_duty', c.rejected_wheel_duty),
            ('timeouts', c.timeouts), ('odometry_rejected_samples', self.odometry.rejected),
            ('mass', f'{self.drive.simulator.mass_properties.mass:g}'),
            ('sim_time', f'{state.t:.3f}'),
            ('real_time_factor_achieved', f'{state.t / wall:.3f}' if wall > 0 else 'n/a'),
            ('mode', self.drive.mode))]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, 'sim_node')
    node = construct_or_exit(SimNode, 'sim_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, lambda: None)


if __name__ == '__main__':
    main()
