"""The two trajectory controllers (pure: numpy and the dynamics core, no ROS).

Kinematic (any base that takes a body twist, the real kit through kinematics_node): the reference's
world velocity plus a proportional pull towards the reference pose, both turned into the vehicle's
body frame,
    v_world = pd_ref + K (p_ref - p),  cmd = Rot(-psi) v_world (x, y),  wz = psid_ref + k_yaw e_psi.
One gain for x and y makes the world-frame error obey e' = -K e exactly when the base follows the
twist (the rotation drops out), so the error decays at the rate K whatever the heading. The wheel
speeds are scaled by one common factor if one exceeds the limit (the direction kept).

Computed torque (a base that takes wheel moments): the wanted world acceleration is the reference's
plus PD feedback on the pose and velocity errors,
    a = pdd_ref + Kd (pd_ref - pd) + Kp (p_ref - p),
and the suggested model's inverse dynamics (with the vehicle's mass properties) turns it into the
least-norm wheel moments; all four are scaled by one factor if one exceeds the motor's limit.
On the ideal model the closed loop is e'' + Kd e' + Kp e = 0 (critically damped with the defaults).

Computed torque through a speed-only drive (a Nexus board takes wheel speed set points; its speed
PI turns them into PWM): the wheel speeds of the kinematic controller plus, per wheel, an offset
delta that makes the drive's PI produce the duty the model's feed-forward moment needs. At the
wheel the motor gives M = M_stall d - G_e w (duty d, back-EMF damping G_e), so the moment M_ff at
the reference wheel speed w_ref needs d* = (M_ff + G_e w_ref) / M_stall. The PI acts on
e = w_set - w; on the reference (w = w_ref) it sees e = delta and gives kp delta + ki int(delta).
Asking that to be d* at each step of dt (the drive integrates before it outputs, as PID_Beta6):
    delta = (d* - ki I) / (kp + ki dt),   I <- I + delta dt,
the implicit step (stable for every dt; with ki = 0 it is delta = d* / kp: the moment divided by
the loop's proportional gain in moment per rad/s, kp M_stall). At constant speed delta -> 0 (the
drive's integral holds the cruise duty), so the offset is the lead the PI needs while the
reference accelerates. The feedback stays the kinematic controller's and the drive's own, so this
controller differs from the kinematic one by the model's feed-forward alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mecanum_dynamics_sim.control import PidGains
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_kinematics.geometry import MecanumGeometry
from mecanum_kinematics.limits import limit_wheel_speeds

Array = NDArray[np.float64]


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def pose_error(reference_pose: Array, state: VehicleState) -> Array:
    """World-frame (x, y) error and the wrapped heading error, reference minus actual."""
    return np.array([reference_pose[0] - state.x, reference_pose[1] - state.y,
                     _wrap(reference_pose[2] - state.psi)])


def world_velocity(state: VehicleState) -> Array:
    """(xd, yd, psid) of base_link from the body twist."""
    c, s = np.cos(state.psi), np.sin(state.psi)
    return np.array([c * state.vx - s * state.vy, s * state.vx + c * state.vy, state.wz])


@dataclass(frozen=True)
class KinematicController:
    """Feed-forward twist plus proportional pose feedback -> body twist (see the module docstring)."""

    geometry: MecanumGeometry
    max_wheel_speed: float  # rad/s
    k_position: float = 1.5  # 1/s
    k_yaw: float = 2.0  # 1/s

    def twist(self, state: VehicleState, pose: Array, velocity: Array) -> Array:
        """Body twist (vx, vy, wz) to command, the wheel speed limit honoured."""
        e = pose_error(pose, state)
        vxw, vyw = velocity[0] + self.k_position * e[0], velocity[1] + self.k_position * e[1]
        c, s = np.cos(state.psi), np.sin(state.psi)
        wanted = np.array([c * vxw + s * vyw, -s * vxw + c * vyw, velocity[2] + self.k_yaw * e[2]])
        speeds = limit_wheel_speeds(self.geometry.inverse(*wanted), self.max_wheel_speed)
        return self.geometry.forward(speeds)

    def wheel_speeds(self, state: VehicleState, pose: Array, velocity: Array) -> Array:
        return self.geometry.inverse(*self.twist(state, pose, velocity))


@dataclass(frozen=True)
class ComputedTorqueController:
    """Reference acceleration + PD -> inverse dynamics -> wheel moments (see the module docstring)."""

    dynamics: InverseDynamics
    max_moment: float  # N m per wheel
    kp: float = 4.0  # 1/s^2 (critically damped with kd = 2 sqrt(kp))
    kd: float = 4.0  # 1/s

    def moments(self, state: VehicleState, pose: Array, velocity: Array, acceleration: Array) -> Array:
        """Wheel moments (N m, FL FR RL RR) to command, scaled into the moment limit."""
        wanted = (np.asarray(acceleration, dtype=float) + self.kd * (velocity - world_velocity(state))
                  + self.kp * pose_error(pose, state))
        return limit_wheel_speeds(self.dynamics.moments(state, *wanted), self.max_moment)


def reference_state(t: float, pose: Array, velocity: Array, geometry: MecanumGeometry) -> VehicleState:
    """The state of a vehicle exactly on the reference (pose, world velocity) at ``t``."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    vx, vy, wz = c * velocity[0] + s * velocity[1], -s * velocity[0] + c * velocity[1], velocity[2]
    return VehicleState.trusted(float(t), float(pose[0]), float(pose[1]), float(pose[2]), float(vx),
                                float(vy), float(wz), np.zeros(4), geometry.inverse(vx, vy, wz))


_VENDOR_PID = PidGains.from_vendor()
_MOTOR = MotorParams()


@dataclass(frozen=True)
class SpeedLoop:
    """The drive that takes the set points: its speed PI (duty per rad/s, per rad) and its motor at
    the wheel, M = stall_torque * duty - damping * w (N m, N m s/rad). Defaults: the Nexus board's
    vendor PI and the kit's motor, as sim_node's."""

    kp: float = _VENDOR_PID.kp
    ki: float = _VENDOR_PID.ki
    stall_torque: float = _MOTOR.stall_torque
    damping: float = _MOTOR.damping

    def __post_init__(self) -> None:
        if not (self.kp >= 0.0 and self.ki >= 0.0 and self.kp + self.ki > 0.0 and self.stall_torque > 0.0
                and self.damping >= 0.0):
            raise ValueError(f'speed loop needs kp, ki >= 0 (not both 0), stall_torque > 0, damping >= 0: '
                             f'{self}')

    @classmethod
    def of(cls, motor: MotorParams, gains: PidGains | None = None) -> SpeedLoop:
        g = gains if gains is not None else _VENDOR_PID
        return cls(g.kp, g.ki, motor.stall_torque, motor.damping)

    def duty(self, moments: Array, wheel_speeds: Array) -> Array:
        """The duty that gives ``moments`` at ``wheel_speeds``."""
        return (np.asarray(moments) + self.damping * np.asarray(wheel_speeds)) / self.stall_torque


@dataclass
class MomentFeedForward:
    """Speed offsets that make the drive's PI give a wanted duty (see the module docstring); keeps
    the integral the offsets have built up in the drive."""

    loop: SpeedLoop
    integral: Array = field(default_factory=lambda: np.zeros(4))

    def offsets(self, duty: Array, dt: float) -> Array:
        loop = self.loop
        delta = (np.asarray(duty) - loop.ki * self.integral) / (loop.kp + loop.ki * dt)
        self.integral = self.integral + delta * dt
        return delta


@dataclass
class SpeedComputedTorqueController:
    """Kinematic wheel speeds + the moment feed-forward as speed offsets (see the module docstring)."""

    kinematic: KinematicController
    dynamics: InverseDynamics
    loop: SpeedLoop
    max_moment: float  # N m per wheel: the feed-forward asks no more of a motor
    feed_forward: MomentFeedForward = field(init=False)

    def __post_init__(self) -> None:
        self.feed_forward = MomentFeedForward(self.loop)

    @property
    def max_wheel_speed(self) -> float:
        return self.kinematic.max_wheel_speed

    def wheel_speeds(self, state: VehicleState, pose: Array, velocity: Array, acceleration: Array,
                     dt: float) -> Array:
        """Wheel speed set points (rad/s, FL FR RL RR) for the next ``dt`` s, within the speed limit."""
        on_reference = reference_state(state.t, pose, velocity, self.kinematic.geometry)
        moments = limit_wheel_speeds(self.dynamics.moments(on_reference, *acceleration), self.max_moment)
        delta = self.feed_forward.offsets(self.loop.duty(moments, on_reference.wheel_speeds), dt)
        feedback = self.kinematic.wheel_speeds(state, pose, velocity)
        wanted = feedback + delta
        # the feed-forward never turns a wheel against the way the feedback drives it (no reverse)
        wanted = np.where(feedback * wanted < 0.0, 0.0, wanted)
        return limit_wheel_speeds(wanted, self.max_wheel_speed)
