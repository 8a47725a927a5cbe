"""trajectory_follower: thin ROS glue around the pure cores (trajectories, feasibility, controllers).

    feedback (nav_msgs/Odometry: odom, mocap/vehicle/odom or ground_truth)  -> controller
    reference_path (nav_msgs/Path, pose stamps give the timing; trajectory:=path only)
    -> cmd_vel (geometry_msgs/Twist, kinematic) or wheel_efforts (sensor_msgs/JointState, N m;
       a stop also sends zero wheel speeds on wheel_commands, to brake rather than coast),
       reference (nav_msgs/Odometry: the reference pose at each feedback stamp)

A built-in trajectory is checked against the limits before anything moves: an infeasible one ends
the process with one ``cannot start:`` line; an infeasible or malformed path is refused (counted,
warned, the vehicle kept still). The trajectory is anchored at the first feedback pose and timed
by the feedback's stamps (simulated time under sim_node). The controller runs on each feedback
message (at most ``rate`` Hz); a non-finite feedback, or none for ``feedback_timeout`` s, commands
zero. At the end (after ``settle_time``) and on any stop it commands zero and exits.
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from mecanum_bringup.pathplot import yaw_of
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.params import Body, VehicleParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_kinematics.joint_commands import JOINT_NAMES
from mecanum_ros_common.odometry_msgs import odometry_message
from mecanum_ros_common.parameter_spec import ParameterSpec, one_of
from mecanum_ros_common.parameters import declare_parameters
from mecanum_ros_common.ranges import Range
from mecanum_ros_common.start import IntAsFloatNode, construct_or_exit, init_or_exit, run_until_shutdown

from .evaluation import CONTROLLERS, make_controller
from .feasibility import Limits, check
from .trajectories import BUILTIN, Anchored, SplineTrajectory, Trajectory, builtin

NAME = 'trajectory_follower'
# Every parameter of trajectory_follower, all fixed at start (one trajectory per run).
FOLLOWER_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('trajectory', 'circle', f"built-in ({', '.join(BUILTIN)}) or path (a timed nav_msgs/Path "
                  'on reference_path)', read_only=True, check=one_of(*BUILTIN, 'path')),
    ParameterSpec('speed', 1.0, 'speed factor of a built-in trajectory (1: as designed)',
                  Range(0.01, 10.0, ''), read_only=True),
    ParameterSpec('controller', 'kinematic', 'kinematic (cmd_vel) or computed_torque (wheel_efforts)',
                  read_only=True, check=one_of(*CONTROLLERS)),
    ParameterSpec('feedback_topic', 'odom', 'odom, mocap/vehicle/odom or ground_truth', read_only=True),
    ParameterSpec('rate', 50.0, 'control rate (Hz)', Range(1.0, 1000.0, 'Hz'), read_only=True),
    ParameterSpec('feedback_timeout', 0.5, 'no feedback for this long (s): zero command',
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
]
THROTTLE_S = 2.0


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
        rider = Body(get('rider_mass'), get('rider_x'), get('rider_y'), get('rider_yaw_inertia'))
        self.vehicle = VehicleParams(payload=rider if rider.mass > 0.0 else None)
        self.limits = Limits.of_motor()
        self.controller = make_controller(self.kind, self.vehicle, self.limits)
        self.dynamics = InverseDynamics(self.vehicle)
        self.period, self.timeout = 1.0 / get('rate'), get('feedback_timeout')
        self.settle = get('settle_time')
        self.trajectory: Trajectory | None = None
        self.rejected = {'feedback': 0, 'path': 0}
        self.done = False
        self._start: float | None = None
        self._last_t = -math.inf
        self._last_feedback_wall = None
        if get('trajectory') == 'path':
            self.create_subscription(Path, 'reference_path', self._on_path, 1)
        else:
            self._accept(builtin(get('trajectory'), get('speed')), fatal=True)
        if self.kind == 'kinematic':
            self.cmd_pub = self.create_publisher(Twist, 'cmd_vel', 10)
        else:
            self.effort_pub = self.create_publisher(JointState, 'wheel_efforts', 10)
            # zero moments would let a moving vehicle coast on: a stop also sends zero wheel speeds,
            # which the speed loops (sim_node, the board) brake to standstill
            self.brake_pub = self.create_publisher(JointState, 'wheel_commands', 10)
        # the reference at each feedback stamp: for plots and for judging the run (ATE against it)
        self.reference_pub = self.create_publisher(Odometry, 'reference', 10)
        self.create_subscription(Odometry, get('feedback_topic'), self._on_feedback, 10)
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
                               f'with the '
                               f'{self.kind} controller: {report.message()}')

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
        if self.done:
            return
        state = self._feedback_state(msg)
        if state is None:
            self.rejected['feedback'] += 1
            self.get_logger().warning(f'non-finite feedback ignored, commanding zero '
                                      f'({self.rejected["feedback"]} so far)',
                                      throttle_duration_sec=THROTTLE_S)
            self.publish_zero()
            return
        self._last_feedback_wall = self.get_clock().now()
        if self.trajectory is None:
            return
        if self._start is None:
            self._start = state.t
            self.trajectory = Anchored(self.trajectory, (state.x, state.y, state.psi))
        t = state.t - self._start
        if t < self._last_t + 0.5 * self.period:
            return
        self._last_t = t
        if t > self.trajectory.duration + self.settle:
            self.finish()
            return
        ref = self.trajectory.sample([t])
        self.reference_pub.publish(odometry_message(msg.header.stamp, msg.header.frame_id, 'reference',
                                                    *ref.pose[0], *ref.body_twist()[0]))
        if self.kind == 'kinematic':
            self._publish_twist(self.controller.twist(state, ref.pose[0], ref.velocity[0]))
        else:
            self._publish_efforts(self.controller.moments(state, ref.pose[0], ref.velocity[0],
                                                          ref.acceleration[0]))

    def _watchdog(self) -> None:
        if self._start is None or self.done or self._last_feedback_wall is None:
            return
        silent = (self.get_clock().now() - self._last_feedback_wall).nanoseconds * 1e-9
        if silent > self.timeout:
            self.get_logger().warning(f'no feedback for {silent:.1f} s: commanding zero',
                                      throttle_duration_sec=THROTTLE_S)
            self.publish_zero()

    # ---- outputs ----------------------------------------------------------------------------
    def _publish_twist(self, twist: np.ndarray) -> None:
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = (float(v) for v in twist)
        self.cmd_pub.publish(msg)

    def _joints(self) -> JointState:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(JOINT_NAMES)
        return msg

    def _publish_efforts(self, moments: np.ndarray) -> None:
        msg = self._joints()
        msg.effort = [float(m) for m in moments]
        self.effort_pub.publish(msg)

    def publish_zero(self) -> None:
        if self.kind == 'kinematic':
            self._publish_twist(np.zeros(3))
        else:
            self._publish_efforts(np.zeros(4))
            brake = self._joints()
            brake.velocity = [0.0] * 4
            self.brake_pub.publish(brake)

    def finish(self) -> None:
        """Zero command, one summary line, then end the process (the spin loop sees the shutdown)."""
        self.done = True
        for _ in range(3):
            self.publish_zero()
        self.get_logger().info(f'trajectory done; rejected feedback {self.rejected["feedback"]}, '
                               f'paths {self.rejected["path"]}')
        self.context.try_shutdown()


def main(args: list[str] | None = None) -> None:
    init_or_exit(args, NAME)
    node = construct_or_exit(TrajectoryFollower, NAME, also=(InfeasibleTrajectory,))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    run_until_shutdown(executor, node.publish_zero)


if __name__ == '__main__':
    main()
