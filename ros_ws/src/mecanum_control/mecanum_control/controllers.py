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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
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
