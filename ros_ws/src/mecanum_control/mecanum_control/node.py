"""trajectory_follower: thin ROS glue around the pure cores (trajectories, feasibility, controllers,
stopping).

    feedback (nav_msgs/Odometry: odom, mocap/vehicle/odom or ground_truth)  -> controller
    reference_path (nav_msgs/Path, pose stamps give the timing; trajectory:=path only)
    e_stop (std_msgs/Bool: true latches a stop), e_stop_release (std_srvs/Trigger)
    -> cmd_vel (geometry_msgs/Twist, kinematic), wheel_efforts (sensor_msgs/JointState, N m,
       computed_torque) or wheel_commands (sensor_msgs/JointState, rad/s, computed_torque_speed),
       reference (nav_msgs/Odometry: the reference pose at each feedback stamp)

A built-in trajectory is checked against the limits before anything moves: an infeasible one ends
the process with one ``cannot start:`` line; an infeasible or malformed path is refused (counted,
warned, the vehicle kept still). The trajectory is anchored at the first feedback pose and timed
by the feedback's stamps (simulated time under sim_node). The controller runs on each feedback
message (at most ``rate`` Hz).

Every stop (the end of the run, no feedback for ``feedback_timeout``, a non-finite feedback, an
e-stop, Ctrl-C or SIGTERM) follows the bounded stop profile and never reverses: on cmd_vel a zero
twist, which kinematics_node profiles (it takes the same e_stop too); on wheel_efforts or
wheel_commands the follower plays the profile itself (``stopping.FollowerStop``, on this node's
clock: set use_sim_time with a simulator not at real time) as wheel speed set points on
wheel_commands, then zero ones: the drive's speed loop closes the stop and holds the vehicle. Never
as moments: a drive holds the last moment it got, and a braking one held past standstill (this node
starved, or gone) drives the vehicle backwards. A stop
ends the run and the process: status 0 after the trajectory or Ctrl-C, 1 when the run was abandoned
(no or bad feedback; an e-stop, which stays latched until e_stop_release). A new run is a new start.
The process ends through ``run_until_shutdown`` only: no callback shuts rclpy down under the executor.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.duration import Duration
from rclpy.executors import Executor, SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from mecanum_bringup.pathplot import yaw_of
from mecanum_dynamics_sim.drive_parameters import motor_parameter_specs, pid_parameter_specs
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.params import Body, VehicleParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_kinematics.command import StopLimits, stop_parameter_specs
from mecanum_kinematics.joint_commands import JOINT_NAMES
from mecanum_kinematics.limits import limit_wheel_speeds
from mecanum_ros_common.odometry_msgs import odometry_message
from mecanum_ros_common.parameter_spec import ParameterSpec, one_of
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.ranges import Range
from mecanum_ros_common.start import IntAsFloatNode, construct_or_exit, init_or_exit, run_until_shutdown

from .evaluation import CONTROLLERS, OUTPUTS, drive_of, make_controller
from .feasibility import check
from .stopping import FollowerStop
from .trajectories import BUILTIN, Anchored, SplineTrajectory, Trajectory, builtin

NAME = 'trajectory_follower'


def fixed_at_start(specs: list[ParameterSpec], why: str) -> list[ParameterSpec]:
    """Specs shared with other nodes, read-only here (one run, one model), their meaning prefixed with
    ``why``."""
    return [replace(spec, read_only=True, description=f'{why}: {spec.description}') for spec in specs]


# Every parameter of trajectory_follower, all fixed at start (one trajectory per run).
FOLLOWER_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('trajectory', 'circle', f"built-in ({', '.join(BUILTIN)}) or path (a timed nav_msgs/Path "
                  'on reference_path)', read_only=True, check=one_of(*BUILTIN, 'path')),
    ParameterSpec('speed', 1.0, 'speed factor of a built-in trajectory (1: as designed)',
                  Range(0.01, 10.0, ''), read_only=True),
    ParameterSpec('controller', 'kinematic', ', '.join(f'{kind} ({out})' for kind, out in OUTPUTS.items()),
                  read_only=True, check=one_of(*CONTROLLERS)),
    ParameterSpec('feedback_topic', 'odom', 'odom, mocap/vehicle/odom or ground_truth', read_only=True),
    ParameterSpec('rate', 50.0, 'control rate (Hz)', Range(1.0, 1000.0, 'Hz'), read_only=True),
    ParameterSpec('feedback_timeout', 0.5, 'no feedback for this long (s): stop, the run abandoned',
                  Range(0.02, 60.0, 's'), read_only=True),
    ParameterSpec('settle_time', 1.0, 'time (s) held at the end pose before the run ends',
                  Range(0.0, 60.0, 's'), read_only=True),
    ParameterSpec('rider_mass', 0.0, "rider's mass (kg) in the controller's model", Range(0.0, 300.0, 'kg'),
                  read_only=True),
    ParameterSpec('rider_x', 0.0, "rider's centre of mass x in base_link (m)", Range(-2.0, 2.0, 'm'),
                  read_only=True),
    ParameterSpec('rider_y', 0.0, "rider's centre of mass y in base_link (m)", Range(-2.0, 2.0, 'm'),
                  read_only=True),
    ParameterSpec('rider_yaw_inertia', 0.0, "rider's yaw inertia about its own centre (kg m^2)",
                  Range(0.0, 100.0, 'kg m^2'), read_only=True),
    # the drive (sim_node's and the board's, the same specs): its PI, as it is by default, takes the
    # computed_torque_speed set points; its motor bounds every trajectory and command
    *fixed_at_start(pid_parameter_specs(derivative=False), "computed_torque_speed, the drive's"),
    *fixed_at_start(motor_parameter_specs(), "the drive's motor (the limits of every run)"),
    # the stops the wheel-level outputs play themselves (kinematics_node's specs)
    *fixed_at_start([*stop_parameter_specs(), *stop_parameter_specs(e_stop=True)], 'wheel-level output'),
]
THROTTLE_S = 2.0
SHUTDOWN_STOP_MAX_S = 10.0  # a stop on Ctrl-C is played out for at most this long (wall clock)
ACK_WAIT_S = 1.0  # the last zero command: wait this long at most for its subscribers to take it
# The stop's set points come this often at least: each one steps the drive's set point, and its P
# term kicks at each step; finer steps, beating against the drive's own period, jitter less
STOP_STEP_S = 0.005


class InfeasibleTrajectory(ValueError):
    """The trajectory asks more of the wheels than the motors give."""


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def path_trajectory(msg: Path) -> SplineTrajectory:
    """A timed Path as a trajectory; ValueError for too few poses, bad stamps or poses."""
    t = [_stamp(p) for p in msg.poses]
    poses = [(p.pose.position.x, p.pose.position.y, yaw_of(p.pose.orientation)) for p in msg.poses]
    return SplineTrajectory(t, poses, name='path')


class TrajectoryFollower(IntAsFloatNode):
    def __init__(self) -> None:
        super().__init__(NAME)
        values = declare_parameters(self, FOLLOWER_PARAMETERS)
        get = values.__getitem__
        self.kind = get('controller')
        self.output = OUTPUTS[self.kind]
        rider = Body(get('rider_mass'), get('rider_x'), get('rider_y'), get('rider_yaw_inertia'))
        self.vehicle = VehicleParams(payload=rider if rider.mass > 0.0 else None)
        # the motor declared, not the default one: a weaker motor must refuse what it cannot drive
        self.limits, loop = drive_of(values)
        self.controller = make_controller(self.kind, self.vehicle, self.limits, loop)
        self.dynamics = InverseDynamics(self.vehicle)
        self.stop_limits = {False: StopLimits.from_parameters(values, 'stop'),
                            True: StopLimits.from_parameters(values, 'e_stop')}
        self.period, self.timeout = 1.0 / get('rate'), get('feedback_timeout')
        self.stop_period = min(self.period, STOP_STEP_S)
        self.settle = get('settle_time')
        self.trajectory: Trajectory | None = None
        self.rejected = {'feedback': 0, 'path': 0}
        self.state: VehicleState | None = None  # the last good feedback
        self.stop: FollowerStop | None = None  # the stop being played (wheel-level outputs)
        self.stopping = False  # a stop has begun: no more following
        self.e_stopped = False
        self.ended = False  # the run is over: run_until_shutdown ends the process
        self.exit_status = 0
        self._start: float | None = None
        self._last_t = -math.inf
        self._last_feedback_wall: float | None = None
        self._last_stop_step: float | None = None
        self._stop_timer = None  # steps the stop (made when the first stop begins)
        if get('trajectory') == 'path':
            self.create_subscription(Path, 'reference_path', self._on_path, 1)
        else:
            self._accept(builtin(get('trajectory'), get('speed')), fatal=True)
        if self.output == 'cmd_vel':
            self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
            self.output_pub = self.cmd_pub
        else:
            self.effort_pub = self.create_publisher(JointState, 'wheel_efforts', 10)
            # speed set points (computed_torque_speed) and, for either wheel-level output, every stop:
            # its set points, then zero wheel speeds, which the speed loops hold
            self.speed_pub = self.create_publisher(JointState, 'wheel_commands', 10)
            self.output_pub = self.effort_pub if self.output == 'wheel_efforts' else self.speed_pub
        # the reference at each feedback stamp: for plots and for judging the run (ATE against it)
        self.reference_pub = self.create_publisher(Odometry, 'reference', 10)
        self.create_subscription(Odometry, get('feedback_topic'), self._on_feedback, 10)
        self.create_subscription(Bool, 'e_stop', self._on_e_stop, 10)
        self.create_service(Trigger, 'e_stop_release', self._on_e_stop_release)
        self.create_timer(0.1, self._watchdog)

    def _accept(self, trajectory: Trajectory, fatal: bool) -> None:
        report = check(trajectory, self.dynamics, self.limits)
        if not report.ok:
            if fatal:
                raise InfeasibleTrajectory(f'trajectory {getattr(trajectory, "name", "")} {report.message()}')
            self.rejected['path'] += 1
            self.get_logger().error(f'reference_path refused ({self.rejected["path"]} so far): '
                                    f'{report.message()}', throttle_duration_sec=THROTTLE_S)
            return
        self.trajectory = trajectory
        self.get_logger().info(f'{getattr(trajectory, "name", "path")} ({trajectory.duration:.1f} s) '
                               f'with the {self.kind} controller on {self.output}: {report.message()}')

    # ---- inputs -----------------------------------------------------------------------------
    def _on_path(self, msg: Path) -> None:
        if self._start is not None:
            return  # one trajectory per run: a new path while moving would jump the reference
        try:
            self._accept(path_trajectory(msg), fatal=False)
        except ValueError as error:
            self.rejected['path'] += 1
            self.get_logger().error(f'reference_path refused ({self.rejected["path"]} so far): {error}',
                                    throttle_duration_sec=THROTTLE_S)

    def _feedback_state(self, msg: Odometry) -> VehicleState | None:
        p, v = msg.pose.pose, msg.twist.twist
        values = (_stamp(msg), p.position.x, p.position.y, yaw_of(p.orientation), v.linear.x, v.linear.y,
                  v.angular.z)
        if not all(math.isfinite(x) for x in values):
            return None
        speeds = self.vehicle.geometry.inverse(*values[4:])
        return VehicleState(*values, wheel_speeds=speeds)

    def _on_feedback(self, msg: Odometry) -> None:
        if self.stopping:
            return
        state = self._feedback_state(msg)
        if state is None:
            self.rejected['feedback'] += 1
            then = 'commanding zero' if self._start is None else 'stopping, the run abandoned'
            self.get_logger().warning(f'non-finite feedback ignored, {then} ({self.rejected["feedback"]} '
                                      'so far)', throttle_duration_sec=THROTTLE_S)
            if self._start is None:
                self.publish_zero()  # not moving yet: keep it so
            else:
                self.begin_stop('non-finite feedback', abandoned=True)
            return
        self.state = state
        self._last_feedback_wall = time.monotonic()
        if self.trajectory is None:
            return
        if self._start is None:
            # the clock of a timed trajectory starts once the drive listens: commands sent before
            # discovery matched its subscription are lost (cmd_vel is best effort), the run late
            if self.output_pub.get_subscription_count() == 0:
                self.get_logger().info(f'waiting for a subscriber on {self.output_pub.topic_name}',
                                       throttle_duration_sec=THROTTLE_S)
                return
            self._start = state.t
            self.trajectory = Anchored(self.trajectory, (state.x, state.y, state.psi))
        t = state.t - self._start
        if t < self._last_t + 0.5 * self.period:
            return
        dt = self.period if math.isinf(self._last_t) else t - self._last_t
        self._last_t = t
        if t > self.trajectory.duration + self.settle:
            self.begin_stop('trajectory done')
            return
        ref = self.trajectory.sample([t])
        self.reference_pub.publish(odometry_message(msg.header.stamp, msg.header.frame_id, 'reference',
                                                    *ref.pose[0], *ref.body_twist()[0]))
        pose, velocity, acceleration = ref.at(0)
        if self.output == 'cmd_vel':
            self._publish_twist(self.controller.twist(state, pose, velocity))
        elif self.output == 'wheel_efforts':
            self._publish_efforts(self.controller.moments(state, pose, velocity, acceleration))
        else:
            self._publish_speeds(self.controller.wheel_speeds(state, pose, velocity, acceleration, dt))

    def _on_e_stop(self, msg: Bool) -> None:
        if not msg.data:
            self.get_logger().info('e_stop false ignored: only the e_stop_release service lifts an e-stop',
                                   throttle_duration_sec=THROTTLE_S)
            return
        if not self.e_stopped:
            self.get_logger().warning('e_stop: stopping at the e-stop deceleration, the run abandoned; '
                                      'latched until the e_stop_release service is called')
        self.e_stopped = True
        self.begin_stop('e-stop', abandoned=True)

    def _on_e_stop_release(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = True
        if not self.e_stopped:
            response.message = 'no e-stop was latched'
        else:
            response.message = 'e-stop released; the run was abandoned: the follower ends (start a new run)'
            self.e_stopped = False
            self.ended = self.stop is None  # else once the stop has been played out
        self.get_logger().info(response.message)
        return response

    def _watchdog(self) -> None:
        if self._start is None or self.stopping or self._last_feedback_wall is None:
            return
        silent = time.monotonic() - self._last_feedback_wall
        if silent > self.timeout:
            self.begin_stop(f'no feedback for {silent:.1f} s', abandoned=True)

    # ---- stops ------------------------------------------------------------------------------
    def begin_stop(self, reason: str, abandoned: bool = False) -> None:
        """Stop along the profile (the e-stop's when latched). A stop in progress goes on; an e-stop
        during it goes on from where it has got to at the e-stop limits."""
        if abandoned:
            self.exit_status = 1
        harder = self.e_stopped and self.stop is not None and self.stop.limits is not self.stop_limits[True]
        if self.stopping and not harder:
            return
        if not self.stopping:
            self.get_logger().info(f'{reason}: stopping along the {"e-stop" if self.e_stopped else "stop"} '
                                   f'profile; rejected feedback {self.rejected["feedback"]}, '
                                   f'paths {self.rejected["path"]}')
        self.stopping = True
        if self.output == 'cmd_vel':  # kinematics_node profiles a zero twist
            for _ in range(3):
                self.publish_zero()
            self.ended = not self.e_stopped
            return
        twist = self.stop.profile.twist if self.stop is not None else (
            (self.state.vx, self.state.vy, self.state.wz) if self.state is not None else (0.0, 0.0, 0.0))
        if self.stop is None:
            self._last_stop_step = None  # a fresh stop; an e-stop taking over goes on in its time
        self.stop = FollowerStop(twist, self.stop_limits[self.e_stopped])
        if self._stop_timer is None:
            self._stop_timer = self.create_timer(self.stop_period, self._step_stop)
        self._step_stop()

    def _step_stop(self) -> None:
        """One step of the stop being played (a timer every ``stop_period``) as wheel speed set
        points, then zero wheel speeds."""
        if self.stop is None:
            return
        clock = self.get_clock().now()  # the profile's time, and the stamp of its set point
        now = clock.nanoseconds * 1e-9
        # a stalled step advances the profile by two control periods at most: a late set point
        # never jumps (the stop then takes longer, never harder)
        dt = self.stop_period if self._last_stop_step is None else min(max(now - self._last_stop_step, 0.0),
                                                                       2.0 * self.period)
        self._last_stop_step = now
        twist = self.stop.advance(dt)
        if self.stop.done:
            self.stop = None
            for _ in range(3):
                self.publish_zero()
            self.ended = not self.e_stopped
            return
        # On either wheel-level output the stop is speed set points: the drive's own speed loop
        # closes it. Open-loop moments of the profile's deceleration, held by the drive past their
        # time (this node starved, or gone), would drive the vehicle backwards.
        self._publish_speeds(limit_wheel_speeds(self.vehicle.geometry.inverse(*twist),
                                                self.limits.max_wheel_speed), clock.to_msg())

    def stop_for_shutdown(self, executor: Executor) -> None:
        """Ctrl-C or SIGTERM: the stop played out while ``executor`` spins (at most
        SHUTDOWN_STOP_MAX_S), then the last zero command, delivered before the process ends (at
        most ACK_WAIT_S): a drive left with an older command holds it until its own timeout."""
        self.begin_stop('shutdown')
        deadline = time.monotonic() + SHUTDOWN_STOP_MAX_S
        while self.stop is not None and time.monotonic() < deadline and self.context.ok():
            executor.spin_once(timeout_sec=self.period)
        self.publish_zero()
        self._zero_pub().wait_for_all_acked(Duration(seconds=ACK_WAIT_S))

    # ---- outputs ----------------------------------------------------------------------------
    def _publish_twist(self, twist: np.ndarray) -> None:
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in twist)
        self.cmd_pub.publish(msg)

    def _joints(self, stamp: TimeMsg | None = None) -> JointState:
        msg = JointState()
        msg.header.stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        return msg

    def _publish_efforts(self, moments: np.ndarray) -> None:
        msg = self._joints()
        msg.effort = [float(m) for m in moments]
        self.effort_pub.publish(msg)

    def _publish_speeds(self, speeds: np.ndarray, stamp: TimeMsg | None = None) -> None:
        msg = self._joints(stamp)
        msg.velocity = [float(w) for w in speeds]
        self.speed_pub.publish(msg)

    def _zero_pub(self):
        return self.cmd_pub if self.output == 'cmd_vel' else self.speed_pub

    def publish_zero(self) -> None:
        """Zero twist, or zero wheel speeds (which the speed loops brake to and hold)."""
        if self.output == 'cmd_vel':
            self._publish_twist(np.zeros(3))
        else:
            self._publish_speeds(np.zeros(4))


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, NAME)
    node = construct_or_exit(TrajectoryFollower, NAME, also=(InfeasibleTrajectory,))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, lambda: node.stop_for_shutdown(executor), done=lambda: node.ended)
    raise SystemExit(node.exit_status)


if __name__ == '__main__':
    main()
