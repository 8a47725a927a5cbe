"""Speed and acceleration limits that keep the direction of motion."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
