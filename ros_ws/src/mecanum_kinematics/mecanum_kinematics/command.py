"""kinematics_node's command handling as a pure core: commands and ticks come with the time (s).

Rejection (non-finite, absurd, stale), the command timeout, the approach to a command and the
stop profile, on plain floats (four wheels: numpy's small-array overhead costs more than the
arithmetic).

Every way of stopping (cmd_timeout, a zero command, a rejected command, an e-stop, shutdown) runs
the same stop profile: the body twist shrinks by one common factor s from 1 to 0, so the vehicle
keeps its path and each component goes monotonically to zero, never through it (no reverse). The
rate of s is limited so that the linear (norm of vx, vy) and the yaw deceleration stay within their
limits, and its change so that the jerk does too; the deceleration is eased off before standstill
so the vehicle arrives without a jolt. An e-stop latches and uses its own, harder limits; only
``release_e_stop`` lifts it.

``WheelStop`` plays the same profile on four wheel speeds, for the drives downstream (driver_node,
sim_node) when their own commands time out or are refused.
A change to a new command (from rest or between speeds) runs the same profile on the difference:
the twist goes along the straight line from where it was to the target (each component
monotonically, never beyond the target), its acceleration within max_linear_accel and
max_angular_accel and its jerk within max_linear_jerk and max_angular_jerk. Without the jerk limit
the wheel speed PIDs lag the linear ramp and then catch up faster than the limit. A target the
wheels cannot reach is scaled into reach first, so the approach ends where the wheels can follow.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from mecanum_ros_common.parameter_spec import ParameterSpec

from .geometry import MecanumGeometry
from .limits import PARAMETER_RANGES

Twist3 = tuple[float, float, float]
ZERO: Twist3 = (0.0, 0.0, 0.0)
FINISHED = 1e-6  # s below this (a micrometre per second at 1 m/s): standstill
REST = 1e-9  # m/s, rad/s: a twist component below this is at rest (no profile, no overflow)
UNLIMITED = 1e12  # a limit of 0 (none) as a finite one no step comes near (StopLimits are finite)


@dataclass(frozen=True)
class StopLimits:
    """Deceleration (m/s^2, rad/s^2) and jerk (m/s^3, rad/s^3) limits of a stop, all positive."""

    linear_decel: float = 1.0
    angular_decel: float = 2.0
    linear_jerk: float = 2.0
    angular_jerk: float = 4.0

    def __post_init__(self) -> None:
        for name in ('linear_decel', 'angular_decel', 'linear_jerk', 'angular_jerk'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be finite and positive, got {value!r}')


    @classmethod
    def from_parameters(cls, values: Mapping[str, object], prefix: str = 'stop') -> StopLimits:
        """The limits of a node's ``<prefix>_decel``, ``<prefix>_angular_decel``, ... parameters."""
        return cls(**{field: float(values[f'{prefix}_{suffix}']) for suffix, field, *_ in LIMIT_PARAMETERS})


E_STOP_LIMITS = StopLimits(2.5, 5.0, 10.0, 20.0)  # an e-stop's: harder than a stop's

# (parameter suffix, StopLimits field, meaning for a stop, for an e-stop) of the stop limits, in
# StopLimits' order
LIMIT_PARAMETERS = (
    ('decel', 'linear_decel', 'deceleration limit of a stop (m/s^2)', 'deceleration of an e-stop (m/s^2)'),
    ('angular_decel', 'angular_decel', 'yaw deceleration limit of a stop (rad/s^2)',
     'yaw deceleration of an e-stop (rad/s^2)'),
    ('jerk', 'linear_jerk', 'jerk limit of a stop (m/s^3)', 'jerk limit of an e-stop (m/s^3)'),
    ('angular_jerk', 'angular_jerk', 'yaw jerk limit of a stop (rad/s^3)',
     'yaw jerk limit of an e-stop (rad/s^3)'),
)
STOP_PARAMETER_NAMES = tuple(f'stop_{suffix}' for suffix, *_ in LIMIT_PARAMETERS)


def stop_parameter_specs(e_stop: bool = False) -> list[ParameterSpec]:
    """The stop limits of every node that stops along the profile: one set of names, defaults and
    ranges (kinematics_node's, driver_node's, sim_node's, trajectory_follower's). ``e_stop``: the
    harder limits of an e-stop instead, ``e_stop_*`` (kinematics_node's, trajectory_follower's)."""
    prefix, limits = ('e_stop', E_STOP_LIMITS) if e_stop else ('stop', StopLimits())
    return [ParameterSpec(f'{prefix}_{suffix}', getattr(limits, field), e_stop_text if e_stop else text,
                          PARAMETER_RANGES[f'{prefix}_{suffix}'])
            for suffix, field, text, e_stop_text in LIMIT_PARAMETERS]


@dataclass(frozen=True)
class CommandLimits:
    """What the core accepts and how fast it may change the twist (the node's parameters)."""

    max_command_linear: float = 5.0     # m/s: faster commands are absurd, rejected
    max_command_angular: float = 10.0   # rad/s
    cmd_timeout: float = 0.5            # s without a command: stop
    max_linear_accel: float = 1.0       # m/s^2 of the approach to a command (0: no limit)
    max_angular_accel: float = 3.0      # rad/s^2
    max_linear_jerk: float = 2.0        # m/s^3 of that approach (0: no limit, a linear ramp)
    max_angular_jerk: float = 6.0       # rad/s^3
    max_wheel_speed: float = 4.0 * math.pi  # rad/s; all wheels scale by one factor
    stop: StopLimits = StopLimits()
    e_stop: StopLimits = E_STOP_LIMITS

    @property
    def unlimited(self) -> bool:
        """No acceleration limit at all: a command is followed at once."""
        return self.max_linear_accel <= 0.0 and self.max_angular_accel <= 0.0

    def approach(self) -> StopLimits:
        """The limits of the approach to a command, as the profile takes them (0: none)."""
        return StopLimits(*(v if v > 0.0 else UNLIMITED for v in (
            self.max_linear_accel, self.max_angular_accel, self.max_linear_jerk, self.max_angular_jerk)))


def command_problem(fields: tuple[float, ...], limits: CommandLimits) -> str | None:
    """Why a twist (linear x y z, angular x y z) is refused, or None if it is a command to follow."""
    if not all(math.isfinite(v) for v in fields):
        return 'non-finite value'
    vx, vy, wz = fields[0], fields[1], fields[5]
    if math.hypot(vx, vy) > limits.max_command_linear:
        return f'linear speed {math.hypot(vx, vy):.3g} m/s is absurd'
    if abs(wz) > limits.max_command_angular:
        return f'yaw rate {wz:.3g} rad/s is absurd'
    return None


class WheelMap:
    """The inverse kinematics and the common-factor wheel limit on plain floats (the hot path)."""

    def __init__(self, geometry: MecanumGeometry) -> None:
        scale = 1.0 / geometry.wheel_radius
        self.rows = tuple(tuple(float(v) * scale for v in row) for row in geometry.jacobian)

    def wheels(self, twist: Twist3, max_wheel_speed: float) -> tuple[list[float], float]:
        """Wheel speeds (rad/s) for ``twist`` under the limit, and the factor the twist was scaled
        by (1 when within it). The wheels stay consistent, so the twist they give is factor * twist."""
        vx, vy, wz = twist
        wheels = [a * vx + b * vy + c * wz for a, b, c in self.rows]
        peak = max(abs(w) for w in wheels)
        if peak <= max_wheel_speed:
            return wheels, 1.0
        factor = max_wheel_speed / peak
        return [w * factor for w in wheels], factor


@dataclass
class StopProfile:
    """A stop from ``start``: the twist is ``scale * start``; ``rate`` = -d(scale)/dt >= 0.
    ``residual`` (m/s): wheel rim speed no twist explains (wheels working against each other), held
    to the linear limits along with the twist."""

    start: Twist3
    scale: float = 1.0
    rate: float = 0.0
    residual: float = 0.0

    @property
    def twist(self) -> Twist3:
        s = self.scale
        return (s * self.start[0], s * self.start[1], s * self.start[2])

    @property
    def done(self) -> bool:
        return self.scale <= 0.0

    def _unit_limits(self, limits: StopLimits) -> tuple[float, float]:
        """The deceleration and jerk limits in units of scale (1/s^2, 1/s^3)."""
        linear = math.hypot(self.start[0], self.start[1]) + self.residual
        angular = abs(self.start[2])
        decel, jerk = math.inf, math.inf
        if linear > REST:
            decel, jerk = limits.linear_decel / linear, limits.linear_jerk / linear
        if angular > REST:
            decel = min(decel, limits.angular_decel / angular)
            jerk = min(jerk, limits.angular_jerk / angular)
        return decel, jerk

    def advance(self, dt: float, limits: StopLimits) -> Twist3:
        """One step of ``dt`` seconds: the fastest deceleration within the limits that can still
        be eased to zero (at the jerk limit) by standstill; returns the twist after the step."""
        if self.done or not (dt > 0.0):
            return self.twist
        decel, jerk = self._unit_limits(limits)
        if math.isinf(decel):  # already at rest
            self.scale, self.rate = 0.0, 0.0
            return ZERO
        u, r = self.scale, self.rate
        jdt = jerk * dt
        # Largest new rate whose continuous ease-off r'^2 / 2J still fits into what is left: the
        # root of r'^2 / 2J + r' dt = u, in the form without cancellation.
        fits = 2.0 * jerk * u / (jdt + math.sqrt(jdt * jdt + 2.0 * jerk * u))
        new_rate = min(min(decel, r + jdt), max(max(0.0, r - jdt), fits))
        left = u - new_rate * dt
        if left <= FINISHED:  # the last bit, within the deceleration limit (a short step may not end it)
            new_rate = min(u / dt, decel)
            left = u - new_rate * dt if new_rate < u / dt else 0.0
        self.scale, self.rate = left, (new_rate if left > 0.0 else 0.0)
        return self.twist

    def duration_bound(self, limits: StopLimits, period: float) -> float:
        """An upper bound (s) on how long the rest of this stop takes, stepped every ``period``."""
        decel, jerk = self._unit_limits(limits)
        if self.done or math.isinf(decel):
            return 0.0
        return self.scale / decel + 2.0 * decel / jerk + 2.0 * self.rate / jerk + period


class WheelStop:
    """A stop of a drive from four wheel speeds (rad/s, the ones it was commanding or measuring).

    Every set point is ``scale * start``: one common factor, so the wheels keep their ratios (the
    vehicle its path) and none goes through zero. The factor follows a ``StopProfile`` of the body
    twist those wheels make (the geometry's forward kinematics), so the deceleration and jerk limits
    hold in body terms, as in kinematics_node's stop."""

    def __init__(self, geometry: MecanumGeometry, wheels: Sequence[float]) -> None:
        start = tuple(float(w) for w in wheels)
        if len(start) != 4 or not all(math.isfinite(w) for w in start):
            raise ValueError(f'a stop starts from 4 finite wheel speeds, got {wheels!r}')
        self.start = start
        vx, vy, wz = (float(v) for v in geometry.forward(start))
        residual = geometry.wheel_radius * max(abs(float(r)) for r in geometry.residual(start))
        self.profile = StopProfile((vx, vy, wz), residual=residual if residual > REST else 0.0)
        if max(abs(w) for w in start) * geometry.wheel_radius <= REST:
            self.profile.scale = 0.0  # at rest already

    @property
    def wheels(self) -> list[float]:
        s = self.profile.scale
        return [s * w for w in self.start] if s > 0.0 else [0.0, 0.0, 0.0, 0.0]

    @property
    def done(self) -> bool:
        return self.profile.done

    def advance(self, dt: float, limits: StopLimits) -> list[float]:
        """One step of ``dt`` seconds; the wheel set points after it."""
        self.profile.advance(dt, limits)
        return self.wheels


def profile_acceleration(profile: StopProfile) -> Twist3:
    """The rate of change (m/s^2, m/s^2, rad/s^2) of a profile's twist over its last step."""
    r = profile.rate
    return (-r * profile.start[0], -r * profile.start[1], -r * profile.start[2])


@dataclass
class Approach(StopProfile):
    """The way from one twist to ``goal``: the stop profile run on their difference, so the twist
    is ``goal + scale * start`` (``start``: where it began minus ``goal``) and reaches the goal
    along a straight line without passing it."""

    goal: Twist3 = ZERO

    @property
    def twist(self) -> Twist3:
        s, g, d = self.scale, self.goal, self.start
        return (g[0] + s * d[0], g[1] + s * d[1], g[2] + s * d[2])

    def advance(self, dt: float, limits: StopLimits) -> Twist3:
        super().advance(dt, limits)
        return self.twist  # (a difference at rest ends the profile with ZERO there: here the goal)

    @classmethod
    def between(cls, current: Twist3, goal: Twist3, acceleration: Twist3, limits: StopLimits) -> Approach:
        """From ``current`` (changing at ``acceleration``) to ``goal``. The part of the acceleration
        along the new line is kept (a joystick changes its target with every message: starting
        each from zero acceleration would hardly move); the rest, and any against it, is dropped."""
        start = (current[0] - goal[0], current[1] - goal[1], current[2] - goal[2])
        # In fractions of the limits, so metres and radians compare; the way normalised to its
        # largest part, so no limit however small overflows the sums.
        scales = (limits.linear_decel, limits.linear_decel, limits.angular_decel)
        way = [-d / s for d, s in zip(start, scales, strict=True)]
        largest = max(abs(w) for w in way)
        profile = cls(start, goal=goal)
        if largest > 0.0:
            way = [w / largest for w in way]
            along = sum(a / s * w for a, s, w in zip(acceleration, scales, way, strict=True))
            rate = max(0.0, along / sum(w * w for w in way) / largest)
            profile.rate = min(rate, profile._unit_limits(limits)[0])  # never above the limit
        return profile


@dataclass
class CommandCounters:
    commands: int = 0
    rejected_commands: int = 0
    timeouts: int = 0
    ignored_in_e_stop: int = 0  # commands that came while the e-stop was latched
    e_stops: int = 0


class CommandCore:
    """Commands in, wheel speeds out; see the module docstring. All times are seconds on one clock."""

    def __init__(self, geometry: MecanumGeometry, limits: CommandLimits | None = None) -> None:
        self.limits = limits if limits is not None else CommandLimits()
        self.wheel_map = WheelMap(geometry)
        self.counters = CommandCounters()
        self.target: Twist3 = ZERO     # asked for by the last valid command
        self.current: Twist3 = ZERO    # the twist of the last wheel speeds sent
        self.stop: StopProfile | None = None  # the stop in progress, None when following commands
        self.approach: Approach | None = None  # the way to the target in progress, None when there
        self.acceleration: Twist3 = ZERO  # the rate of change of the twist over the last step
        self.e_stopped = False
        self.closed = False            # shutting down: no command is followed any more
        self.timed_out = True          # no command yet counts as timed out
        self._last_command: float | None = None
        self._last_step: float | None = None

    def set_geometry(self, geometry: MecanumGeometry) -> None:
        self.wheel_map = WheelMap(geometry)

    # --- inputs ----------------------------------------------------------------------------------
    def command(self, fields: tuple[float, ...], now: float, stamp_age: float | None = None) -> str | None:
        """Take a twist (linear x y z, angular x y z) received at ``now``; ``stamp_age`` (s) when
        its stamp is judged. Returns why it was refused (then the vehicle stops), or None."""
        self.counters.commands += 1
        if self.e_stopped or self.closed:
            self.counters.ignored_in_e_stop += self.e_stopped
            return None
        problem = command_problem(fields, self.limits)
        if problem is None and stamp_age is not None and stamp_age > self.limits.cmd_timeout:
            problem = f'stale: stamped {stamp_age:.3g} s ago, more than cmd_timeout'
        if problem is not None:
            self.counters.rejected_commands += 1
            self.begin_stop()
            return problem
        self._last_command = now
        self.timed_out = False
        twist = (float(fields[0]), float(fields[1]), float(fields[5]))
        if twist == ZERO:
            self.begin_stop()
        else:
            self.target = twist
            self.stop = None  # follow the command from wherever the stop had got to
        return None

    def judge_timeout(self, now: float) -> float | None:
        """Stop when the last command is older than cmd_timeout; returns its age when it just did."""
        if self._last_command is None or self.timed_out:
            return None
        age = now - self._last_command
        if age <= self.limits.cmd_timeout:
            return None
        self.timed_out = True
        self.counters.timeouts += 1
        self.begin_stop()
        return age

    def begin_stop(self) -> None:
        """Stop along the profile from the current twist (a stop in progress goes on)."""
        self.target = ZERO
        self.approach = None  # a command after the stop starts afresh from where the stop got to
        if self.stop is None:
            self.stop = StopProfile(self.current)

    def e_stop(self) -> None:
        """Latch the e-stop: stop at the e-stop limits, ignore commands until released."""
        if not self.e_stopped:
            self.counters.e_stops += 1
        self.e_stopped = True
        self.begin_stop()

    def close(self) -> None:
        """Shutting down: stop along the profile and follow no further command."""
        self.closed = True
        self.begin_stop()

    def halt(self) -> None:
        """Zero at once, the profile cut short (the very last command of a shutdown)."""
        self.stop = self.approach = None
        self.target = self.current = self.acceleration = ZERO

    def release_e_stop(self) -> bool:
        """Lift a latched e-stop (the vehicle stays at rest until the next command); True if it was."""
        was = self.e_stopped
        self.e_stopped = False
        return was

    # --- output ----------------------------------------------------------------------------------
    def step(self, now: float, period: float) -> list[float]:
        """Wheel speeds (rad/s, FL FR RL RR) to send at ``now``: the approach or the stop advanced by
        the time since the last step (``period`` for the first, at most two periods: a pause of this
        process is no licence for one big jump)."""
        limits = self.limits
        if self.target == ZERO and self.current == ZERO and self.stop is None:
            self._last_step = now
            return [0.0, 0.0, 0.0, 0.0]  # at rest: nothing to compute
        dt = period if self._last_step is None else min(max(now - self._last_step, 0.0), 2.0 * period)
        self._last_step = now
        acceleration = ZERO
        if self.stop is not None:
            twist = self.stop.advance(dt, limits.e_stop if self.e_stopped else limits.stop)
            acceleration = profile_acceleration(self.stop)
            if self.stop.done:
                self.stop = None
        elif limits.unlimited:
            twist, self.approach = self.target, None
        else:
            twist, acceleration = self._approach_step(dt)
        wheels, factor = self.wheel_map.wheels(twist, limits.max_wheel_speed)
        if factor < 1.0 - 1e-12:  # (a twist just at the limit: rounding, not a cut)
            twist = (twist[0] * factor, twist[1] * factor, twist[2] * factor)
            stop = self.stop
            if stop is not None and stop.scale > 0.0:  # go on from the twist actually sent
                stop.rate /= stop.scale * factor
                stop.start, stop.scale = twist, 1.0
        self.current, self.acceleration = twist, acceleration
        return wheels

    def _approach_step(self, dt: float) -> tuple[Twist3, Twist3]:
        """The twist after ``dt`` on the way to the target, and its acceleration."""
        goal = self._reachable(self.target)
        approach = self.approach
        if approach is None or approach.goal != goal:  # a new target (or a new wheel limit)
            if goal == self.current:
                self.approach = None
                return goal, ZERO
            approach = self.approach = Approach.between(self.current, goal, self.acceleration,
                                                        self.limits.approach())
        twist = approach.advance(dt, self.limits.approach())
        if approach.done:
            self.approach = None
        return twist, profile_acceleration(approach)

    def _reachable(self, twist: Twist3) -> Twist3:
        """``twist`` scaled into the wheel limit (one factor), so an approach ends where the wheels
        can follow; a straight line between two reachable twists stays reachable."""
        _, factor = self.wheel_map.wheels(twist, self.limits.max_wheel_speed)
        return twist if factor == 1.0 else (twist[0] * factor, twist[1] * factor, twist[2] * factor)

    @property
    def stopping(self) -> bool:
        return self.stop is not None

    def stop_duration(self, period: float) -> float:
        """An upper bound (s) on how long the stop in progress still takes."""
        if self.stop is None:
            return 0.0
        return self.stop.duration_bound(self.limits.e_stop if self.e_stopped else self.limits.stop, period)
