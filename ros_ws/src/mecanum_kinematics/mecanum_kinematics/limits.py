"""Speed and acceleration limits that keep the direction of motion, and the physical ranges of the
nodes' parameters."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_ros_common.ranges import Range

from .geometry import GEOMETRY_RANGES


def limit_wheel_speeds(speeds: ArrayLike, max_speed: float) -> NDArray[np.float64]:
    """Scale all four wheel speeds by one factor so that none exceeds ``max_speed`` (rad/s).

    One common factor keeps the ratios between the wheels and so the direction of the body twist
    (clamping each wheel on its own would bend the path). Works on (4,) and row-wise on (N, 4).
    """
    if not (math.isfinite(max_speed) and max_speed > 0.0):
        raise ValueError(f'max_speed must be finite and positive, got {max_speed}')
    values = np.asarray(speeds, dtype=float)
    peak = np.max(np.abs(values), axis=-1, keepdims=True)
    scale = np.ones_like(peak)
    np.divide(max_speed, peak, out=scale, where=peak > max_speed)
    return values * scale


def limit_body_acceleration(
    target: ArrayLike,
    current: ArrayLike,
    dt: float,
    max_linear_accel: float,
    max_angular_accel: float,
) -> NDArray[np.float64]:
    """Move the body twist (vx, vy, wz) from ``current`` towards ``target`` within one time step.

    The change is scaled by a single factor so that the linear acceleration stays within
    ``max_linear_accel`` (m/s^2, on the norm of (ax, ay)) and the angular one within
    ``max_angular_accel`` (rad/s^2); the change keeps its direction. A limit <= 0 means no limit.
    """
    goal = np.asarray(target, dtype=float)
    now = np.asarray(current, dtype=float)
    change = goal - now
    if max_linear_accel <= 0.0 and max_angular_accel <= 0.0:
        return goal.copy()  # no limit: the step's length does not matter (a clock standing still)
    if dt <= 0.0 or not math.isfinite(dt):
        return now.copy()
    scale = 1.0
    linear = math.hypot(change[0], change[1])
    if max_linear_accel > 0.0 and linear > max_linear_accel * dt:
        scale = min(scale, max_linear_accel * dt / linear)
    angular = abs(change[2])
    if max_angular_accel > 0.0 and angular > max_angular_accel * dt:
        scale = min(scale, max_angular_accel * dt / angular)
    return now + scale * change


# One rule per parameter, for the start values and run-time updates of every node that has it: the
# geometry's, and bounds that keep the timers and limits sane.
PARAMETER_RANGES: dict[str, Range] = {
    **GEOMETRY_RANGES,
    'max_wheel_speed': Range(0.1, 200.0, 'rad/s'),
    'max_linear_accel': Range(0.0, 50.0, 'm/s^2 (0: no limit)'),
    'max_angular_accel': Range(0.0, 100.0, 'rad/s^2 (0: no limit)'),
    'max_linear_jerk': Range(0.0, 200.0, 'm/s^3 (0: no limit)'),
    'max_angular_jerk': Range(0.0, 500.0, 'rad/s^3 (0: no limit)'),
    'max_command_linear': Range(0.01, 20.0, 'm/s'),
    'max_command_angular': Range(0.01, 50.0, 'rad/s'),
    'cmd_timeout': Range(0.02, 600.0, 's'),
    'stop_decel': Range(0.05, 20.0, 'm/s^2'),
    'stop_angular_decel': Range(0.05, 50.0, 'rad/s^2'),
    'stop_jerk': Range(0.05, 200.0, 'm/s^3'),
    'stop_angular_jerk': Range(0.05, 500.0, 'rad/s^3'),
    'e_stop_decel': Range(0.05, 20.0, 'm/s^2'),
    'e_stop_angular_decel': Range(0.05, 50.0, 'rad/s^2'),
    'e_stop_jerk': Range(0.05, 200.0, 'm/s^3'),
    'e_stop_angular_jerk': Range(0.05, 500.0, 'rad/s^3'),
    'publish_rate': Range(1.0, 1000.0, 'Hz'),
}


def check_ranges(updates: Mapping[str, object], ranges: Mapping[str, Range] = PARAMETER_RANGES) -> None:
    """ValueError naming the first value in ``updates`` outside its parameter's range."""
    for name, value in updates.items():
        if name in ranges:
            ranges[name].check(name, value)
