"""Reference trajectories: pose, velocity and acceleration of base_link in odom as smooth functions of time.

Every trajectory is sampled with ``sample(t)`` -> ``Reference``: world-frame pose (x, y, psi),
its first derivative (xd, yd, psid) and second (xdd, ydd, psidd), analytic, not differenced.

Built-in set (``builtin(name)``): a path shape p(theta), theta in [0, 1], with analytic first and
second derivatives in theta, traversed with a time law theta(t) that starts and ends at rest and is
twice continuously differentiable (quintic smoothstep ramps, constant speed between), so
    pd = p'(theta) thetad,   pdd = p''(theta) thetad^2 + p'(theta) thetadd.
The square is four straight sides, each its own rest-to-rest smoothstep, the heading turning 90 deg
along each side. A timed ``nav_msgs/Path`` becomes a ``SplineTrajectory`` (clamped cubic splines
through the poses, heading unwrapped: at rest at both ends, velocity and acceleration analytic).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

Array = NDArray[np.float64]
# a shape: theta (N,) -> (p, p', p''), each (N, 3) = (x, y, psi) and its theta-derivatives
Shape = Callable[[Array], tuple[Array, Array, Array]]


@dataclass(frozen=True)
class Reference:
    """Samples of a reference: t (N,), pose / velocity / acceleration (N, 3) in odom (x, y, psi)."""

    t: Array
    pose: Array
    velocity: Array
    acceleration: Array

    def at(self, i: int) -> tuple[Array, Array, Array]:
        return self.pose[i], self.velocity[i], self.acceleration[i]

    def body_twist(self) -> Array:
        """(N, 3) body twist (vx, vy, wz): the world velocity turned into the reference's own frame."""
        c, s = np.cos(self.pose[:, 2]), np.sin(self.pose[:, 2])
        xd, yd, wz = self.velocity.T
        return np.column_stack([c * xd + s * yd, -s * xd + c * yd, wz])


def smoothstep(u: Array) -> tuple[Array, Array, Array]:
    """Quintic rest-to-rest step s(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (clipped outside), s', s''."""
    u = np.clip(u, 0.0, 1.0)
    return (u**3 * (10.0 - 15.0 * u + 6.0 * u**2), 30.0 * u**2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def time_law(t: Array, duration: float, ramp: float) -> tuple[Array, Array, Array]:
    """theta(t) from 0 to 1 over ``duration``: speed up in ``ramp`` s (smoothstep speed), cruise,
    slow down in ``ramp`` s. Returns theta, thetad, thetadd."""
    ramp = min(ramp, duration / 2.0)
    cruise = 1.0 / (duration - ramp)  # each ramp covers half of what cruising would
    t = np.clip(np.asarray(t, dtype=float), 0.0, duration)
    up, down = np.clip(t / ramp, 0.0, 1.0), np.clip((duration - t) / ramp, 0.0, 1.0)

    def integral(u: Array) -> Array:  # int_0^u smoothstep = u^4 (2.5 - 3u + u^2)
        return u**4 * (2.5 - 3.0 * u + u**2)

    s_up, ds_up, _ = smoothstep(up)
    s_down, ds_down, _ = smoothstep(down)
    speed = cruise * np.minimum(s_up, s_down)
    theta = np.where(t < ramp, cruise * ramp * integral(up),
                     np.where(t > duration - ramp, 1.0 - cruise * ramp * integral(down),
                              cruise * (t - ramp / 2.0)))
    accel = np.where(t < ramp, cruise / ramp * ds_up,
                     np.where(t > duration - ramp, -cruise / ramp * ds_down, 0.0))
    return theta, speed, accel


@dataclass(frozen=True)
class ShapedTrajectory:
    """A path shape traversed with ``time_law`` (see the module docstring)."""

    name: str
    shape: Shape
    duration: float
    ramp: float

    def sample(self, t: ArrayLike) -> Reference:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        theta, thetad, thetadd = time_law(times, self.duration, self.ramp)
        p, dp, ddp = self.shape(theta)
        return Reference(times, p, dp * thetad[:, None], ddp * thetad[:, None] ** 2 + dp * thetadd[:, None])


@dataclass(frozen=True)
class SegmentTrajectory:
    """Straight pose-to-pose segments, each a rest-to-rest smoothstep of ``segment_time`` s."""

    name: str
    waypoints: Array  # (K + 1, 3) poses x, y, psi (psi unwrapped)
    segment_time: float

    @property
    def duration(self) -> float:
        return self.segment_time * (len(self.waypoints) - 1)

    def sample(self, t: ArrayLike) -> Reference:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip((times // self.segment_time).astype(int), 0, len(self.waypoints) - 2)
        u = (times - k * self.segment_time) / self.segment_time
        s, ds, dds = smoothstep(u)
        start, delta = self.waypoints[k], self.waypoints[k + 1] - self.waypoints[k]
        return Reference(times, start + delta * s[:, None], delta * (ds / self.segment_time)[:, None],
                         delta * (dds / self.segment_time**2)[:, None])


class SplineTrajectory:
    """A timed sequence of poses (a nav_msgs/Path) through clamped cubic splines (at rest at the ends)."""

    def __init__(self, t: ArrayLike, poses: ArrayLike, name: str = 'path') -> None:
        times = np.asarray(t, dtype=float).reshape(-1)
        values = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(times) < 2 or len(times) != len(values):
            raise ValueError(f'a path needs at least 2 timed poses, got {len(times)} stamps and '
                             f'{len(values)} poses')
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise ValueError('a path must hold finite stamps and poses')
        if not np.all(np.diff(times) > 0.0):
            raise ValueError('the path\'s stamps must increase strictly')
        values = values.copy()
        values[:, 2] = np.unwrap(values[:, 2])
        self.name = name
        self.t0 = float(times[0])
        self.duration = float(times[-1] - times[0])
        self._spline = CubicSpline(times - self.t0, values, axis=0, bc_type='clamped')

    def sample(self, t: ArrayLike) -> Reference:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        inside = np.clip(times, 0.0, self.duration)
        moving = ((times >= 0.0) & (times <= self.duration))[:, None]  # at rest before and after
        return Reference(times, self._spline(inside), self._spline(inside, 1) * moving,
                         self._spline(inside, 2) * moving)


def _rotate(values: Array, c: float, s: float) -> Array:
    return np.column_stack([c * values[:, 0] - s * values[:, 1], s * values[:, 0] + c * values[:, 1],
                            values[:, 2]])


@dataclass(frozen=True)
class Anchored:
    """A trajectory moved rigidly so that it starts at ``start`` (x, y, psi): a built-in one is
    defined from the origin and followed from wherever the vehicle stands."""

    trajectory: ShapedTrajectory | SegmentTrajectory | SplineTrajectory
    start: tuple[float, float, float]

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def sample(self, t: ArrayLike) -> Reference:
        ref = self.trajectory.sample(t)
        x0, y0, psi0 = self.start
        c, s = math.cos(psi0), math.sin(psi0)
        pose = _rotate(ref.pose, c, s) + np.array([x0, y0, psi0])
        return Reference(ref.t, pose, _rotate(ref.velocity, c, s), _rotate(ref.acceleration, c, s))


Trajectory = ShapedTrajectory | SegmentTrajectory | SplineTrajectory | Anchored

TWO_PI = 2.0 * math.pi


def _stack(*columns: Array) -> Array:
    return np.column_stack(columns)


def circle_shape(radius: float) -> Shape:
    """A full counter-clockwise circle from the origin, heading along the tangent."""
    def shape(theta: Array) -> tuple[Array, Array, Array]:
        a, z = TWO_PI * theta, np.zeros_like(theta)
        s, c = np.sin(a), np.cos(a)
        k = TWO_PI
        return (_stack(radius * s, radius * (1.0 - c), a), _stack(radius * k * c, radius * k * s, k + z),
                _stack(-radius * k * k * s, radius * k * k * c, z))
    return shape


def figure_eight_shape(size: float, yaw_amplitude: float) -> Shape:
    """A lemniscate of Gerono x = a sin(2 pi th), y = a/2 sin(4 pi th), heading swinging +-amplitude."""
    def shape(theta: Array) -> tuple[Array, Array, Array]:
        a, k = TWO_PI * theta, TWO_PI
        return (_stack(size * np.sin(a), size / 2 * np.sin(2 * a), yaw_amplitude * np.sin(a)),
                _stack(size * k * np.cos(a), size * k * np.cos(2 * a), yaw_amplitude * k * np.cos(a)),
                _stack(-size * k * k * np.sin(a), -2 * size * k * k * np.sin(2 * a),
                       -yaw_amplitude * k * k * np.sin(a)))
    return shape


def arc_shape(radius: float, angle: float, direction: float, turn: float) -> Shape:
    """An arc of ``radius`` through ``angle`` rad from the origin, turning left (turn = 1) or right
    (-1); the heading starts at 0 and turns with the arc while the path starts towards ``direction``
    (rad, in the start frame: 0 forward, pi/2 sideways to the left)."""
    c0, s0 = math.cos(direction), math.sin(direction)

    def rotated(x: Array, y: Array, psi: Array) -> Array:
        return _stack(c0 * x - s0 * y, s0 * x + c0 * y, psi)

    def shape(theta: Array) -> tuple[Array, Array, Array]:
        b, k = angle * theta, angle  # b: the angle turned so far (positive)
        s, c, z = np.sin(b), np.cos(b), np.zeros_like(theta)
        return (rotated(radius * s, turn * radius * (1.0 - c), turn * b),
                rotated(radius * k * c, turn * radius * k * s, turn * k + z),
                rotated(-radius * k * k * s, turn * radius * k * k * c, z))
    return shape


def slalom_shape(length: float, amplitude: float, waves: float) -> Shape:
    """Forward ``length`` m, strafing +-``amplitude`` m sideways ``waves`` times, heading fixed."""
    def shape(theta: Array) -> tuple[Array, Array, Array]:
        k, z = TWO_PI * waves, np.zeros_like(theta)
        return (_stack(length * theta, amplitude * np.sin(k * theta), z),
                _stack(length + z, amplitude * k * np.cos(k * theta), z),
                _stack(z, -amplitude * k * k * np.sin(k * theta), z))
    return shape


def square(side: float, segment_time: float) -> SegmentTrajectory:
    """A square of ``side`` m counter-clockwise, the heading turning 90 deg along each side."""
    corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    waypoints = np.array([(x, y, i * math.pi / 2) for i, (x, y) in enumerate(corners)])
    return SegmentTrajectory('square', waypoints, segment_time)


def builtin(name: str, speed: float = 1.0) -> Trajectory:
    """The built-in trajectory ``name`` (see ``BUILTIN``); ``speed`` > 1 runs it that much faster."""
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f'speed must be finite and positive, got {speed!r}')
    key = name.strip().lower().replace('-', '_')
    if key == 'square':
        return square(1.0, 9.0 / speed)
    try:
        shape, duration, ramp = _SHAPED[key]
    except KeyError:
        raise KeyError(f'unknown trajectory {name!r}; choose one of: {", ".join(BUILTIN)}') from None
    return ShapedTrajectory(key, shape, duration / speed, ramp / speed)


# name: (shape, duration s, ramp s) at speed 1: well within the kit's 0.63 m/s and 0.9 N m per wheel
_SHAPED: dict[str, tuple[Shape, float, float]] = {
    'circle': (circle_shape(1.0), 26.0, 3.0),
    'figure_eight': (figure_eight_shape(1.2, 0.5), 36.0, 3.0),
    # the thesis's curve (Fig. 4.17): a right turn, heading along the path
    'curve': (arc_shape(2.0, math.pi / 2, 0.0, -1.0), 14.0, 3.0),
    # the thesis's lateral arc (Fig. 4.18): moving sideways along an arc, the heading turning with it
    'lateral_arc': (arc_shape(1.5, math.pi / 2, math.pi / 2, 1.0), 14.0, 3.0),
    'slalom': (slalom_shape(4.0, 0.4, 2.0), 22.0, 3.0),
}
BUILTIN: tuple[str, ...] = ('circle', 'figure_eight', 'square', 'curve', 'lateral_arc', 'slalom')
