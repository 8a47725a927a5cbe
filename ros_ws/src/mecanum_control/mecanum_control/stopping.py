"""The follower's own stop on a wheel-level output (pure: the kinematics command core's profile).

On ``cmd_vel`` kinematics_node plays the stop profile itself (a zero twist starts it). On
``wheel_efforts`` or ``wheel_commands`` nothing downstream does, so the follower plays the same
profile, ``mecanum_kinematics.command.StopProfile``: the body twist shrinks by one common factor
from the vehicle's twist to zero, within the deceleration and jerk limits, each component going
monotonically to zero, never through it (no reverse). Per step it gives the twist, whose wheel
speeds are the stop's set points on either output: the drive's own speed loop closes the stop. Not
moments: open-loop braking moments are right only for as long as they were meant to act, and a
drive holds the last one it got (the follower starved, or gone) past standstill into reverse.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mecanum_kinematics.command import StopLimits, StopProfile, Twist3

Array = NDArray[np.float64]


class FollowerStop:
    """A stop from ``twist`` (body vx, vy, wz) along the profile of ``limits``."""

    def __init__(self, twist: Twist3, limits: StopLimits) -> None:
        self.profile = StopProfile(tuple(float(v) for v in twist))  # type: ignore[arg-type]
        self.limits = limits

    @property
    def done(self) -> bool:
        return self.profile.done

    def advance(self, dt: float) -> Array:
        """One step of ``dt`` s (none for ``dt`` <= 0): the body twist after it."""
        return np.array(self.profile.advance(dt, self.limits))
