"""The follower's own stop on a wheel-level output (pure: the kinematics command core's profile).

On ``cmd_vel`` kinematics_node plays the stop profile itself (a zero twist starts it). On
``wheel_efforts`` or ``wheel_commands`` nothing downstream does, so the follower plays the same
profile, ``mecanum_kinematics.command.StopProfile``: the body twist shrinks by one common factor
from the vehicle's twist to zero, within the deceleration and jerk limits, each component going
monotonically to zero, never through it (no reverse). Per step it gives the twist and its body-frame
rate of change: wheel speed set points are the twist's wheel speeds; wheel moments are the model's
inverse dynamics for that rate (``body_moments``), so the moment drive follows the profile too.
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

    def advance(self, dt: float) -> tuple[Array, Array]:
        """One step of ``dt`` s: the body twist after it and its rate (vxd, vyd, wzd) during it."""
        before = self.profile.scale
        twist = np.array(self.profile.advance(dt, self.limits))
        # the change of scale over the step (the profile's own rate is 0 once it is done)
        return twist, (self.profile.scale - before) / dt * np.array(self.profile.start)
