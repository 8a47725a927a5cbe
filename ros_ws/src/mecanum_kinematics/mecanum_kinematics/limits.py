"""Speed and acceleration limits that keep the direction of motion, the duties within a motor's
current limit, and the physical ranges of the nodes' parameters."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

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


@dataclass(frozen=True)
class CurrentLimit:
    """A wheel drive's DC motor as a speed loop sees it: M = G_u duty - G_e omega at the wheel
    (``stall_torque`` G_u in N m, ``damping`` G_e in N m s/rad), the driver limiting |M| to
    ``max_torque`` (N m). It is the motor model of the thesis's sec. 4.4 relation, whose moment is
    proportional to the current that the thesis says must stay within the 0..0.9 N m range."""

    stall_torque: float
    damping: float
    max_torque: float

    def __post_init__(self) -> None:
        for name in ('stall_torque', 'damping', 'max_torque'):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and positive, got {value!r}')
            object.__setattr__(self, name, value)

    def duty_interval(self, wheel_speed: ArrayLike,
                      duty_limit: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The duties (low, high) per wheel that keep the moment within ``max_torque`` at the
        measured ``wheel_speed`` (rad/s): [(-max_torque + G_e omega)/G_u, (max_torque + G_e omega)/G_u].

        Intersected with [-duty_limit, duty_limit] and always widened to hold 0, so a loop clipped
        to it only ever brings its duty nearer to 0: at speed the braking side is duty 0 (the
        H-bridge's brake on the back-EMF, as with the motors off), never a duty along the motion,
        which mis-set constants (an identified G_u/G_e below the true no-load speed) would turn from
        braking into driving. Mis-set constants make the interval narrower (a slower start) or wider
        (the driver's own limit holds) than the true one, never a duty further from 0."""
        back_emf = self.damping * np.asarray(wheel_speed, dtype=float)
        low = np.clip((back_emf - self.max_torque) / self.stall_torque, -duty_limit, 0.0)
        high = np.clip((back_emf + self.max_torque) / self.stall_torque, 0.0, duty_limit)
        return low, high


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
