"""Wheel odometry: wheel angles with time stamps into the planar pose and body twist."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_ros_common.parameter_spec import ParameterSpec, distinct_names, variances

from .geometry import MecanumGeometry
from .joint_commands import JOINT_NAMES


def se2_exp(dx: float, dy: float, dtheta: float) -> tuple[float, float]:
    """Translation (in the start frame) after moving with a constant body twist whose integral is
    (dx, dy, dtheta): the SE(2) exponential, exact for a twist constant over the step."""
    if abs(dtheta) < 1e-6:
        # Taylor series of sin(t)/t and (1 - cos(t))/t, accurate to round-off here.
        a = 1.0 - dtheta * dtheta / 6.0
        b = dtheta / 2.0 - dtheta ** 3 / 24.0
    else:
        a = math.sin(dtheta) / dtheta
        b = (1.0 - math.cos(dtheta)) / dtheta
    return a * dx - b * dy, b * dx + a * dy


@dataclass
class OdometryState:
    """Pose of the body frame in the odometry frame and the body twist (base_link)."""

    stamp: float
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    wz: float
    residual: float  # rms wheel-speed disagreement over the last step (rad/s), a slip indicator


class WheelOdometry:
    """Integrates wheel positions (rad, [FL, FR, RL, RR]) stamped in seconds.

    The wheel-angle increments over a step map linearly to the body displacement (the pseudo-inverse
    of the constraint matrix, 3.196), which is then composed with the SE(2) exponential: exact for a
    twist that is constant over the step (Euler would spiral outwards on a circle).
    Bad samples never move the pose: NaN/inf positions or stamps and time going backwards are
    counted in ``rejected`` and skipped; a repeated stamp is ignored.
    """

    def __init__(self, geometry: MecanumGeometry) -> None:
        self.geometry = geometry
        self.rejected = 0
        self.reset()

    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        """Put the pose at (x, y, yaw), zero the twist and forget the last wheel sample."""
        self._last_positions: NDArray[np.float64] | None = None
        self._last_stamp: float | None = None
        self.state = OdometryState(math.nan, x, y, yaw, 0.0, 0.0, 0.0, 0.0)

    def update(self, positions: ArrayLike, stamp: float) -> OdometryState | None:
        """Take one wheel sample; returns the new state, or None when the sample was not used."""
        wheels = np.asarray(positions, dtype=float)
        if wheels.shape != (4,) or not np.all(np.isfinite(wheels)) or not math.isfinite(stamp):
            self.rejected += 1
            return None
        if self._last_positions is None or self._last_stamp is None:
            self._last_positions, self._last_stamp = wheels, stamp
            self.state.stamp = stamp
            return self.state
        dt = stamp - self._last_stamp
        if dt == 0.0:
            return None  # repeated stamp: nothing new
        if dt < 0.0:
            # Time went backwards (a restarted source, a replayed bag): re-anchor, keep the pose.
            self.rejected += 1
            self._last_positions, self._last_stamp = wheels, stamp
            return None
        increment = wheels - self._last_positions
        dx, dy, dtheta = self.geometry.forward(increment)
        rms = float(np.sqrt(np.mean(self.geometry.residual(increment) ** 2))) / dt
        step_x, step_y = se2_exp(dx, dy, dtheta)
        s = self.state
        cos_yaw, sin_yaw = math.cos(s.yaw), math.sin(s.yaw)
        self.state = OdometryState(
            stamp=stamp,
            x=s.x + cos_yaw * step_x - sin_yaw * step_y,
            y=s.y + sin_yaw * step_x + cos_yaw * step_y,
            yaw=math.atan2(math.sin(s.yaw + dtheta), math.cos(s.yaw + dtheta)),
            vx=dx / dt,
            vy=dy / dt,
            wz=dtheta / dt,
            residual=rms,
        )
        self._last_positions, self._last_stamp = wheels, stamp
        return self.state


ODOM_VARIANCES = [0.001, 0.001, 1e6, 1e6, 1e6, 0.01]  # x/vx and y/vy known well, z roll pitch unknown
# The parameters of every node publishing odom (kinematics_node, sim_node, driver_node).
ODOMETRY_PARAMETERS: list[ParameterSpec] = [
    ParameterSpec('wheel_joint_names', JOINT_NAMES, 'joint names FL, FR, RL, RR; 4 distinct names',
                  check=distinct_names(4)),
    ParameterSpec('odom_frame_id', 'odom', 'parent frame of odom'),
    ParameterSpec('base_frame_id', 'base_link', 'child frame of odom; twist is in it'),
    ParameterSpec('publish_tf', True, 'odom -> base_link on /tf (where tf2_msgs exists)'),
    ParameterSpec('pose_covariance_diagonal', ODOM_VARIANCES, 'x y z roll pitch yaw variances of odom pose',
                  check=variances(6)),
    ParameterSpec('twist_covariance_diagonal', ODOM_VARIANCES, 'vx vy vz wx wy wz variances of odom twist',
                  check=variances(6)),
]
