"""Can the vehicle follow a trajectory? Checked along all of it before it starts (not found out by
falling behind).

Along the reference (sampled every ``dt``): the wheel speeds the roller constraints need
(``MecanumGeometry.inverse`` of the reference's body twist) against the largest wheel speed, and the
least-norm wheel moments the suggested model's inverse dynamics needs (with the vehicle's mass
properties: a heavy, off-centre rider needs more) against what the motor can give at that wheel
speed (the driver's current limit, and less near the no-load speed: the back-EMF leaves less voltage).
The report names the worst sample of each kind: wheel, time, pose, value, limit and the excess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_kinematics.geometry import WHEEL_NAMES

from .trajectories import Reference, Trajectory


@dataclass(frozen=True)
class Limits:
    """Wheel speed (rad/s) and the motor whose moment-speed curve bounds the wheel moments."""

    max_wheel_speed: float
    motor: MotorParams

    @classmethod
    def of_motor(cls, motor: MotorParams | None = None, speed_fraction: float = 0.9) -> Limits:
        """The motor's no-load speed times ``speed_fraction`` (headroom for the feedback)."""
        m = motor if motor is not None else MotorParams()
        return cls(speed_fraction * m.no_load_speed, m)

    def available_moments(self, moments: np.ndarray, wheel_speeds: np.ndarray) -> np.ndarray:
        """|moment| the motor gives at full duty in the direction of ``moments`` at ``wheel_speeds``."""
        return np.abs(self.motor.torque(np.where(moments >= 0.0, 1.0, -1.0), wheel_speeds))


@dataclass(frozen=True)
class Violation:
    """The worst sample of one kind: ``value`` beyond ``limit`` at ``time`` on ``wheel``."""

    quantity: str  # 'wheel speed' or 'wheel moment'
    unit: str
    wheel: str
    time: float
    pose: tuple[float, float, float]
    value: float
    limit: float

    def __str__(self) -> str:
        x, y, psi = self.pose
        return (f'{self.quantity} {self.value:.3g} {self.unit} on {self.wheel} at t = {self.time:.2f} s '
                f'(x {x:.2f} m, y {y:.2f} m, yaw {np.degrees(psi):.0f} deg) exceeds {self.limit:.3g} '
                f'{self.unit} by {100.0 * (self.value / self.limit - 1.0):.0f} %')


@dataclass(frozen=True)
class FeasibilityReport:
    peak_wheel_speed: float  # rad/s, largest |wheel speed| along the trajectory
    peak_moment: float  # N m, largest |wheel moment|
    speed_use: float  # largest wheel speed / its limit
    moment_use: float  # largest moment / what the motor gives at that speed
    violations: tuple[Violation, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def message(self) -> str:
        if self.ok:
            return (f'feasible: wheel speed up to {self.speed_use:.0%} and moment up to '
                    f'{self.moment_use:.0%} of the limits')
        return 'infeasible: ' + '; '.join(str(v) for v in self.violations)


def wheel_demand(reference: Reference, dynamics: InverseDynamics) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) wheel speeds (rad/s) and least-norm wheel moments (N m) along ``reference``."""
    geometry = dynamics.params.geometry
    twist = reference.body_twist()
    speeds = geometry.inverse(*twist.T)
    moments = np.empty_like(speeds)
    for i, (t, (x, y, psi), (vx, vy, wz)) in enumerate(zip(reference.t, reference.pose, twist, strict=True)):
        state = VehicleState.trusted(float(t), float(x), float(y), float(psi), float(vx), float(vy),
                                     float(wz), np.zeros(4), speeds[i])
        moments[i] = dynamics.moments(state, *reference.acceleration[i])
    return speeds, moments


def _worst(quantity: str, unit: str, ratio: np.ndarray, values: np.ndarray, limits: np.ndarray,
           reference: Reference) -> Violation:
    i, w = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    pose = tuple(float(v) for v in reference.pose[i])
    return Violation(quantity, unit, WHEEL_NAMES[w], float(reference.t[i]), pose,  # type: ignore[arg-type]
                     float(values[i, w]), float(limits[i, w]))


def check(trajectory: Trajectory, dynamics: InverseDynamics, limits: Limits,
          dt: float = 0.02) -> FeasibilityReport:
    """Wheel speeds and moments along the whole of ``trajectory`` against ``limits``."""
    reference = trajectory.sample(np.arange(0.0, trajectory.duration + dt / 2, dt))
    speeds, moments = wheel_demand(reference, dynamics)
    abs_speeds, abs_moments = np.abs(speeds), np.abs(moments)
    speed_limit = np.full_like(abs_speeds, limits.max_wheel_speed)
    moment_limit = np.maximum(limits.available_moments(moments, speeds), 1e-12)
    speed_ratio, moment_ratio = abs_speeds / speed_limit, abs_moments / moment_limit
    moment_ratio[(speed_ratio > 1.0).any(axis=1)] = 0.0  # beyond the speed limit, the moment says nothing new
    violations = []
    if speed_ratio.max() > 1.0:
        violations.append(_worst('wheel speed', 'rad/s', speed_ratio, abs_speeds, speed_limit, reference))
    if moment_ratio.max() > 1.0:
        violations.append(_worst('wheel moment', 'N m', moment_ratio, abs_moments, moment_limit, reference))
    return FeasibilityReport(float(abs_speeds.max()), float(abs_moments.max()), float(speed_ratio.max()),
                             float(moment_ratio.max()), tuple(violations))
