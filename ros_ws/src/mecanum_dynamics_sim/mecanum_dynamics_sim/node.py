"""sim_node: the simulated vehicle (motors, speed PIDs, suggested dynamics) as a ROS 2 node.

Thin glue around ``drive.DrivenVehicle``: parameters and messages only.

    wheel_commands (JointState velocity, rad/s) -> PIDs -> motors -> dynamics
    wheel_efforts  (JointState effort, N m)     -> dynamics (moment mode, motors bypassed)
    wheel_duty     (JointState effort, duty)    -> motors -> dynamics (open-loop PWM, as SET_PWM)
    (wheel_duty stamped ahead in simulated time takes effect at that time, and while such a stream
    runs the simulation waits for it: ``input_schedule``)
    -> odom (simulated encoders + WheelOdometry), ground_truth, joint_states, /clock, /tf,
       path (nav_msgs/Path of C), vehicle_marker (visualization_msgs/Marker), /diagnostics

A command timeout, a rejected command and shutdown stop the wheels along the stop profile
(mecanum_kinematics' ``WheelStop``, in simulated time): speed targets from the ones followed (or, after
duty or moments, from the measured wheel speeds) down to zero, as driver_node does on the board.
What drives the wheels and when the simulation may advance is ``input_schedule.InputSchedule``'s
decision (a pure core); this node maps messages to its events and logs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from mecanum_kinematics import PARAMETER_RANGES, MecanumGeometry, Range, WheelOdometry
from mecanum_kinematics.command import StopLimits, stop_parameter_specs
from mecanum_kinematics.joint_commands import MAX_COMMAND_SPEED, pick_joints
from mecanum_kinematics.odometry import ODOMETRY_PARAMETERS
from mecanum_ros_common.diagnostics import OK, WARN, DiagnosticsPublisher
from mecanum_ros_common.odometry_msgs import OdometryPublisher, odometry_message
from mecanum_ros_common.parameter_spec import ParameterSpec, ValueCheck, non_negative, replaced
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.stamps import stamp_from_seconds
from mecanum_ros_common.start import (
    IntAsFloatNode,
    construct_or_exit,
    init_or_exit,
    run_until_shutdown,
)

from .control import PidGains, payload_gains
from .drive import DrivenVehicle
from .drive_parameters import motor_parameter_specs, pid_parameter_specs
from .input_schedule import DEFAULT_EFFORT_TIMEOUT_S, DrivePlant, InputSchedule, MessageKind
from .models import MODELS
from .pacing import Pacer
from .params import MassProperties
from .state import VehicleState
from .vehicle_config import (
    PAYLOAD_PARAMETERS,
    VEHICLE_DEFAULTS,
    VEHICLE_RANGES,
    payload_of,
    vehicle_setup,
)

THROTTLE_S = 5.0
SHUTDOWN_STOP_MAX_S = 5.0  # wall s: the stop played on shutdown is cut off after this
# The physics rate the drive loop can run (25 us per step: 10 kHz is 4x slower than real time at most;
# 1e12 Hz hung the process); the other bounds keep the models and timers finite.
SIM_RANGES: dict[str, Range] = {
    **PARAMETER_RANGES,
    **VEHICLE_RANGES,  # geometry, masses, payload, losses, motor, slope: shared with the emulator
    'physics_rate': Range(100.0, 10_000.0, 'Hz'),
    'control_rate': Range(1.0, 1000.0, 'Hz'),
    'real_time_factor': Range(0.0, 1000.0, '(0: as fast as possible)'),
    'initial_x': Range(-1e6, 1e6, 'm'),
    'initial_y': Range(-1e6, 1e6, 'm'),
    'initial_yaw': Range(-1e3, 1e3, 'rad'),
    'max_command_speed': Range(0.1, 1000.0, 'rad/s'),
    'max_command_effort': Range(0.001, 1000.0, 'N m'),
    'effort_timeout': Range(0.005, 600.0, 's'),
    'max_command_duty': Range(0.0, 1.0, '(duty fraction)'),
}


def _sim_spec(name: str, default: object, text: str, read_only: bool = False,
              check: ValueCheck | None = None) -> ParameterSpec:
    return ParameterSpec(name, default, text, SIM_RANGES.get(name), read_only, check)


def _one_or_four(name: str, value: object) -> None:
    if len(value) not in (1, 4):
        raise ValueError(f'{name} must hold 1 value or 4 (FL FR RL RR), got {len(value)}')


_D = VEHICLE_DEFAULTS
# Every parameter of sim_node: declared, checked at start and on update, and the README's table.
SIM_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('model', 'suggested', f'dynamics model: {", ".join(sorted(MODELS))}', read_only=True),
    _sim_spec('physics_rate', 1000.0, 'RK4 steps per simulated second (Hz)', read_only=True),
    _sim_spec('control_rate', 100.0, 'speed PID rate (Hz), 10 ms as on the Nexus board; physics_rate '
              'must be a multiple', read_only=True),
    _sim_spec('publish_rate', 50.0, 'odom/joint_states/ground_truth/clock rate (Hz of simulated time)'),
    _sim_spec('real_time_factor', 1.0, 'simulated s per wall s; 0: as fast as possible'),
    *MecanumGeometry.parameter_specs(),
    _sim_spec('m0', _D['m0'], 'chassis mass (kg), Table 4.2; inertias from the thesis\'s formulas',
              read_only=True),
    _sim_spec('m1', _D['m1'], 'mass of one wheel (kg), Table 4.2', read_only=True),
    _sim_spec('max_wheel_torque', _D['max_wheel_torque'], 'motor driver current limit as wheel moment (N m)',
              read_only=True),
    _sim_spec('initial_x', 0.0, 'initial x of C (m) in odom; the encoder odometry starts there too',
              read_only=True),
    _sim_spec('initial_y', 0.0, 'initial y of C (m) in odom', read_only=True),
    _sim_spec('initial_yaw', 0.0, 'initial heading (rad)', read_only=True),
    _sim_spec('cmd_timeout', 0.5, 'no valid wheel command for this long (s, wall clock): the wheels stop '
              'along the stop profile'),
    # Every stop of the simulator's own (timeout, rejected command, shutdown) follows these in body
    # terms, as kinematics_node's: one factor on all wheels, none reverses.
    *stop_parameter_specs(),
    _sim_spec('max_command_speed', MAX_COMMAND_SPEED, 'wheel_commands beyond this (rad/s) are rejected; '
              'within it the PIDs clamp to the motor\'s 120 rpm'),
    _sim_spec('max_command_effort', 5.0, 'wheel_efforts beyond this (N m) are rejected'),
    _sim_spec('effort_timeout', DEFAULT_EFFORT_TIMEOUT_S, 'a wheel moment held this long (s, wall clock) '
              'after its wheel_efforts message: the wheels stop along the stop profile from the '
              'measured speeds (a held braking moment reverses the vehicle)'),
    _sim_spec('max_command_duty', 1.0, 'wheel_duty beyond this (duty fraction) is rejected'),
    *pid_parameter_specs(),
    ParameterSpec('encoder_counts_per_rev', 768, 'encoder counts per wheel turn for odom and joint_states '
                  '(12 CPR x 64:1); 0: exact angles', read_only=True, check=non_negative),
    *replaced([spec for spec in ODOMETRY_PARAMETERS if 'covariance' not in spec.name],
              wheel_joint_names={'read_only': True},
              odom_frame_id={'description': 'parent frame of odom, ground_truth, path, marker'},
              base_frame_id={'description': 'child frame (at the centre of mass C)'}),
    ParameterSpec('publish_clock', True, 'publish the simulated time on /clock (off for all but one of '
                  'several simulated vehicles)', read_only=True),
    ParameterSpec('path_length', 2000, 'poses kept in the path (0: no path)', check=non_negative),
    # calibration: payload (run time), whole mass properties, losses, motor constants, slope
    _sim_spec('payload_mass', 0.0, 'payload (rider) mass (kg), changeable at run time'),
    _sim_spec('payload_x', 0.0, "payload's centre x in base_link (m), changeable at run time"),
    _sim_spec('payload_y', 0.0, "payload's centre y in base_link (m), changeable at run time"),
    _sim_spec('payload_yaw_inertia', 0.0,
              "payload's yaw inertia about its own centre (kg m^2), changeable at run time"),
    _sim_spec('mass', _D['mass'], 'whole vehicle mass without payload (kg); left at this default: '
              'm0 + 4 m1', read_only=True),
    _sim_spec('com_x', _D['com_x'], 'centre of mass x in base_link without payload (m)', read_only=True),
    _sim_spec('com_y', _D['com_y'], 'centre of mass y in base_link without payload (m)', read_only=True),
    _sim_spec('yaw_inertia', _D['yaw_inertia'], 'yaw inertia about the centre of mass without payload '
              '(kg m^2); left at this default: from m0, m1 and the geometry', read_only=True),
    _sim_spec('wheel_inertia', _D['wheel_inertia'], 'J1: one wheel about its axle (kg m^2); left at '
              'this default: from m1 and wheel_radius', read_only=True),
    _sim_spec('viscous_friction', [0.0], 'bearing viscous friction D (N m s/rad): 1 value or 4 '
              '(FL FR RL RR)', read_only=True, check=_one_or_four),
    _sim_spec('dry_friction', [0.0], 'bearing dry friction fc (N m): 1 value or 4 (FL FR RL RR)',
              read_only=True, check=_one_or_four),
    *motor_parameter_specs(),
    _sim_spec('slope_angle', 0.0, 'ground inclination (deg)', read_only=True),
    _sim_spec('slope_direction', 0.0, 'direction in odom in which the ground rises (rad)', read_only=True),
]
RUNTIME_PARAMETERS = [spec.name for spec in SIM_PARAMETERS if not spec.read_only]


def scheduled_gains(values: Mapping[str, object]) -> PidGains:
    """The speed PIDs' gains: pid_kp/ki/kd are the empty vehicle's, scheduled by payload_mass
    (``control.payload_gains``: a rider's start reaches its target from below)."""
    empty = PidGains(*(float(values[n]) for n in ('pid_kp', 'pid_ki', 'pid_kd')))
    return payload_gains(empty, float(values['payload_mass']))


class SimNode(IntAsFloatNode):
    """The simulated Mecanum vehicle; see the module docstring and the README (mecanum_dynamics_sim)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_node', **kwargs)
        values = declare_parameters(self, SIM_PARAMETERS, self._apply_updates)
        get = values.__getitem__
        self.setup = vehicle_setup(values)
        self.vehicle = self.setup.vehicle
        physics_rate, control_rate = get('physics_rate'), get('control_rate')
        if control_rate > physics_rate:
            raise ValueError('control_rate must not exceed physics_rate')
        self.drive = DrivenVehicle(
            self.vehicle, self.setup.motor, model=get('model'),
            physics_dt=1.0 / physics_rate, control_period=1.0 / control_rate,
            gains=scheduled_gains(values),
            initial_state=VehicleState(x=get('initial_x'), y=get('initial_y'), psi=get('initial_yaw')),
            slope=self.setup.slope)
        self.drive.simulator.set_mass_properties(self.setup.loaded)
        self.joint_names = list(get('wheel_joint_names'))
        counts = int(get('encoder_counts_per_rev'))
        self._encoder_step = 2.0 * math.pi / counts if counts > 0 else 0.0
        self.odometry = WheelOdometry(self.vehicle.geometry)
        self.odometry.reset(get('initial_x'), get('initial_y'), get('initial_yaw'))
        self._cached = {name: get(name) for name in RUNTIME_PARAMETERS}
        self.schedule = InputSchedule(self.vehicle.geometry, DrivePlant(self.drive),
                                      self._cached['cmd_timeout'], StopLimits.from_parameters(self._cached),
                                      self._cached['effort_timeout'])
        self.counters = self.schedule.counters
        self._wall_start = time.monotonic()
        self.pacer = Pacer(self._cached['publish_rate'], self._cached['real_time_factor'], self._wall_start)
        self._publishes = 0
        self._path = Path()

        # compile the model's kernels now: a node that publishes and then stalls in its first tick
        # looks ready to anyone waiting for its topics, and a drive played then is lost
        self.drive.simulator.warm_up()
        self.odom = OdometryPublisher(self)
        self.truth_pub = self.create_publisher(Odometry, 'ground_truth', 10)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.clock_pub = None
        if self.get_parameter('publish_clock').value:
            self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.path_pub = self.create_publisher(Path, 'path', 1)
        self.marker_pub = self.create_publisher(Marker, 'vehicle_marker', 1)
        self.diagnostics = DiagnosticsPublisher(self, 'simulated vehicle', 'mecanum_dynamics_sim')
        self.create_subscription(JointState, 'wheel_commands', self._on_wheel_commands, 10)
        self.create_subscription(JointState, 'wheel_efforts', self._on_wheel_efforts, 10)
        # a stream stamped ahead arrives in bursts after a stall of its commander: keep a second's worth
        self.create_subscription(JointState, 'wheel_duty', self._on_wheel_duty, 100)
        self._timer = self.create_timer(self.pacer.timer_period, self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_outputs()
        self.get_logger().info(
            f'ready: model {self.drive.model}, {physics_rate:g} Hz physics, {control_rate:g} Hz PID, '
            f'real-time factor {self._cached["real_time_factor"]:g}')

    # --- parameters -------------------------------------------------------------------------
    def _apply_updates(self, updates: Mapping[str, object]) -> None:
        """A valid update takes effect at once: new PID gains, a new payload, a new tick period."""
        cached = {**self._cached, **{k: v for k, v in updates.items() if k in self._cached}}
        payload = {name: cached[name] for name in PAYLOAD_PARAMETERS}
        loaded = self._loaded(payload)  # ValueError on an invalid payload, before any change
        if any(name in updates for name in ('pid_kp', 'pid_ki', 'pid_kd', 'payload_mass')):
            self.drive.pid.set_gains(scheduled_gains(cached))  # (refused before any change)
        if payload != {name: self._cached[name] for name in PAYLOAD_PARAMETERS}:
            self.drive.simulator.set_mass_properties(loaded)  # pose, twist, wheel angles unchanged
            self.get_logger().info(f'payload now {payload}: mass {loaded.mass:g} kg')
        self._cached = cached
        self.schedule.cmd_timeout = cached['cmd_timeout']
        self.schedule.effort_timeout = cached['effort_timeout']
        self.schedule.stop_limits = StopLimits.from_parameters(cached)
        if 'publish_rate' in updates or 'real_time_factor' in updates:
            self.pacer.retune(self._cached['publish_rate'], self._cached['real_time_factor'])
            self._timer.cancel()
            self._timer = self.create_timer(self.pacer.timer_period, self._on_tick)

    def _loaded(self, payload: Mapping[str, float]) -> MassProperties:
        """The whole vehicle with this payload (ValueError on an invalid one)."""
        return self.setup.with_payload(payload_of(payload))

    # --- commands ---------------------------------------------------------------------------
    def _on_wheel_commands(self, msg: JointState) -> None:
        self._receive('wheel_commands', msg, 'velocity', 'max_command_speed')

    def _on_wheel_efforts(self, msg: JointState) -> None:
        self._receive('wheel_efforts', msg, 'effort', 'max_command_effort')

    def _on_wheel_duty(self, msg: JointState) -> None:
        """Applied now, or at its stamp when that lies ahead in simulated time (an excitation run
        whose record says when each duty acted, however the simulation is paced)."""
        at = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self._receive('wheel_duty', msg, 'effort', 'max_command_duty', at)

    def _receive(self, kind: MessageKind, msg: JointState, field: str, limit: str,
                 stamp: float = 0.0) -> None:
        """The message's four values (or why not) to the schedule; a refusal logged (throttled)."""
        values = pick_joints(msg, field, self.joint_names, self._cached[limit])
        problem = self.schedule.receive(kind, values, time.monotonic(), stamp)
        if problem is not None:
            self.get_logger().warning(
                f'{kind} rejected ({problem}); stopping along the stop profile '
                f'[{getattr(self.counters, f"rejected_{kind}")} rejected so far]',
                throttle_duration_sec=THROTTLE_S)

    # --- simulation -------------------------------------------------------------------------
    def _on_tick(self) -> None:
        now = time.monotonic()
        # After a stall of this process the tick runs before the commands queued meanwhile: judge
        # the timeout on the next, punctual tick, once those commands have been taken.
        if self.pacer.start_tick(now):
            age = self.schedule.judge_timeout(now)
            if age is not None:
                self.get_logger().info(f'no wheel command for {age:.2f} s: stopping along the stop profile')
            held = self.schedule.judge_effort_age(now)
            if held is not None:
                self.get_logger().warning(
                    f'wheel moments held {held:.3f} s, beyond effort_timeout: stopping along the stop '
                    f'profile [{self.counters.effort_timeouts} so far]', throttle_duration_sec=THROTTLE_S)
        while self.pacer.chunk_due(time.monotonic()):
            if not self.schedule.run_period(self.pacer.period):
                break  # that period is dropped: the simulation runs slower, waiting for the stream
            self._publish_outputs()

    def _encoder(self, angles: np.ndarray) -> np.ndarray:
        if self._encoder_step == 0.0:
            return angles
        return np.floor(angles / self._encoder_step) * self._encoder_step

    def _publish_outputs(self) -> None:
        state = self.drive.state
        stamp = stamp_from_seconds(state.t)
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

    def stop_for_shutdown(self, executor: SingleThreadedExecutor) -> None:
        """On shutdown: follow no command, play the stop out while ``executor`` spins (the simulation
        goes on; at most SHUTDOWN_STOP_MAX_S of wall time)."""
        self.schedule.close()
        simulated = self.schedule.stop_duration(self.pacer.period)
        factor = self._cached['real_time_factor']  # 0: as fast as the machine can
        wall = simulated / factor if factor > 0.0 else 0.0
        deadline = time.monotonic() + min(SHUTDOWN_STOP_MAX_S, wall + 1.0)
        while self.schedule.stopping and time.monotonic() < deadline and self.context.ok():
            executor.spin_once(timeout_sec=0.05)

    # --- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        c = self.counters
        state = self.drive.state
        wall = time.monotonic() - self._wall_start
        rejected = c.rejected_wheel_commands + c.rejected_wheel_efforts + c.rejected_wheel_duty
        self.diagnostics.publish(
            WARN if rejected else OK,
            'stopping along the stop profile' if self.schedule.stopping
            else 'timed out, wheels stopped' if self.schedule.timed_out else f'{self.drive.mode} mode', {
                'wheel_commands': c.wheel_commands, 'rejected_wheel_commands': c.rejected_wheel_commands,
                'wheel_efforts': c.wheel_efforts, 'rejected_wheel_efforts': c.rejected_wheel_efforts,
                'wheel_duty': c.wheel_duty, 'rejected_wheel_duty': c.rejected_wheel_duty,
                'timeouts': c.timeouts, 'effort_timeouts': c.effort_timeouts,
                'odometry_rejected_samples': self.odometry.rejected,
                'mass': f'{self.drive.simulator.mass_properties.mass:g}',
                'sim_time': f'{state.t:.3f}',
                'real_time_factor_achieved': f'{state.t / wall:.3f}' if wall > 0 else 'n/a',
                'mode': self.drive.mode})


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, 'sim_node')
    node = construct_or_exit(SimNode, 'sim_node')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, lambda: node.stop_for_shutdown(executor))


if __name__ == '__main__':
    main()
