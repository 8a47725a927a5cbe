"""Recorded runs for the tests: DrivenVehicle in duty mode with hidden parameters, encoders as the
real board's (3072 counts per wheel turn) plus noise, written into real rosbag2 bags."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mecanum_dynamics_sim import Body, DrivenVehicle, MotorParams, VehicleParams

COUNTS_PER_TURN = 3072
RATE = 100.0  # Hz, joint_states and duty commands
JOINTS = ('front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
          'rear_right_wheel_joint')

# The hidden vehicle: a rider of 80 kg off the centre line, bearing losses, a motor unlike the rated one.
RIDER = Body(80.0, x=0.06, y=-0.04, yaw_inertia=4.0)
HIDDEN_VEHICLE = VehicleParams(payload=RIDER, viscous_friction=0.02, dry_friction=(0.03, 0.045, 0.05, 0.035))
HIDDEN_MOTOR = MotorParams(resistance=2.6, rotor_inertia=1.5e-7)


@dataclass(frozen=True)
class Run:
    t: np.ndarray          # (N,) s since the start
    angles: np.ndarray     # (N, 4) quantised, noisy encoder angles (rad)
    duty: np.ndarray       # (N, 4) the duty (or moment) commanded at t (held to the next sample)
    pose: np.ndarray       # (N, 3) true x, y, psi
    speeds: np.ndarray     # (N, 4) true wheel speeds


def record_run(duty: np.ndarray, *, vehicle: VehicleParams = HIDDEN_VEHICLE,
               motor: MotorParams = HIDDEN_MOTOR, noise_counts: float = 0.3, seed: int = 1,
               physics_dt: float = 0.002, moments: bool = False) -> Run:
    """The vehicle driven by ``duty`` (or, with ``moments``, by these wheel moments in N m)."""
    drive = DrivenVehicle(vehicle, motor, physics_dt=physics_dt, control_period=0.01)
    command = drive.set_torques if moments else drive.set_duty
    rng = np.random.default_rng(seed)
    count = len(duty)
    angles, pose, speeds = np.zeros((count, 4)), np.zeros((count, 3)), np.zeros((count, 4))
    for k in range(count):
        state = drive.state
        angles[k], speeds[k] = state.wheel_angles, state.wheel_speeds
        pose[k] = state.x, state.y, state.psi
        command(duty[k])
        drive.advance(1.0 / RATE)
    step = 2.0 * math.pi / COUNTS_PER_TURN
    measured = np.floor((angles + rng.normal(0.0, noise_counts * step, angles.shape)) / step) * step
    return Run(np.arange(count) / RATE, measured, np.array(duty, dtype=float), pose, speeds)


def _stamp(seconds: float):
    from builtin_interfaces.msg import Time

    ns = round(seconds * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def joint_message(t: float, field: str, values, names=JOINTS):
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(names))
    msg.header.stamp = _stamp(t)
    setattr(msg, field, [float(v) for v in values])
    return msg


def odometry_message(t: float, x: float, y: float, yaw: float):
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.stamp = _stamp(t)
    msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
    return msg


START_NS = 1_700_000_000_000_000_000


def bag_messages(run: Run, *, input_topic: str = 'wheel_duty', truth: bool = True,
                 inputs: np.ndarray | None = None):
    """The run as the interface's messages: joint_states and the input at RATE, truth at RATE / 2."""
    from rclpy.serialization import serialize_message

    from mecanum_calibration.bag_input import BagMessage

    values = run.duty if inputs is None else inputs
    out = []
    joint_type = 'sensor_msgs/msg/JointState'
    for k, t in enumerate(run.t):
        stamp, header_t = START_NS + round(t * 1e9), START_NS / 1e9 + t
        out.append(BagMessage('/joint_states', joint_type, stamp,
                              serialize_message(joint_message(header_t, 'position', run.angles[k]))))
        out.append(BagMessage('/' + input_topic, joint_type, stamp,
                              serialize_message(joint_message(header_t, 'effort', values[k]))))
        if truth and k % 2 == 0:
            out.append(BagMessage('/ground_truth', 'nav_msgs/msg/Odometry', stamp,
                                  serialize_message(odometry_message(header_t, *run.pose[k]))))
    return out


def write_run_bag(path: Path, run: Run, **kwargs) -> Path:
    from mecanum_calibration.bag_input import write_bag

    return write_bag(path, bag_messages(run, **kwargs))
