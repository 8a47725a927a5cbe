"""The firmware's wheel-side logic as a pure model (numpy, no I/O): what ``nexus_emulator`` runs.

- **Encoder phase.** The vendor's hardware and library (Nexus Robot MotorWheel, its ``irqISR``
  macro for the Faulhaber motors) count on encoder A's rising edge and take the direction from the
  level of B at that edge: B high is "advance", the sense its ``runPWM`` drives with DIR HIGH. So a
  motor turning in its DIR-HIGH sense shows B leading A. ``encoder_state`` gives the two levels of a
  pin count in that phase; ``QuadratureDecoder`` is the firmware's x4 table (``main.c``
  ``quad_step``) stepped edge by edge over them. A decoder or a phase with the wrong sign counts a
  forward motor backwards, and the speed loop below then runs away, as it would on the kit.
- **Speed loop and runaway guard** (``main.c`` ``control``/``runaway_suspect``): per wheel every
  10 ms, u = kp e + integral (clamped to +-1) + kd de/dt, clipped to the duties that keep the
  motor's moment within the driver's current limit at the measured speed (``current_limit``,
  config.h ``MOTOR_*``); the integral does not integrate while u is held at that limit in the
  error's direction (conditional integration: no windup while a loaded wheel lags). A wheel whose
  output is held at a limit toward its set point while its measured speed falls back (against that
  sense) more than ``RUNAWAY_RISE`` from the furthest it got since the output pushed that way (the
  current limit caps a wrong sign's runaway at a slow creep, so the run counts from the first push;
  a set point coming back toward the wheel restarts it), ``RUNAWAY_PERIODS`` periods in a row,
  trips the guard. Judged on the speed, not the error: a
  loaded wheel at its current limit lags a ramp, so its error grows, but it still speeds up toward
  the set point; a runaway moves away from it.
- **No overshoot at a stop** (``main.c`` ``braking``/``brake_error``/``integrated``, the rule of
  the simulator's ``SpeedPID``): at set point 0 while a wheel still turns the way of its last
  non-zero set point, P alone brakes it on the lesser of its 40 ms speed and its last period's (so
  it stops braking as soon as the counts stop), and an integral pushing that way is dropped; with a
  set point the integral never pushes against it. A wheel never driven since boot (no direction
  yet) is left alone at set point 0 (duty 0).
- **PWM -> speed hand-over** (``main.c`` ``take_over_from_duty``): from open-loop duties to the
  speed loop each integral starts at the duty in force (``SpeedLoop.reset(duty)``), so set points at
  the measured speeds keep that duty; with ki = 0 it starts at zero (P alone, not bumpless).
- **Set-point ramp** (``main.c`` ``ramp_start``/``ramp_command``/``ramp_step``): the PID follows a
  set point that ramps from one SET_WHEEL_SPEEDS to the next, never past it, at the lesser of the
  step over the command period and the target's mean rate over four commands (at least finishing
  in 80 ms); it starts at the measured speeds when the loop takes over. The law is
  ``mecanum_kinematics.setpoint.SetpointRamp``, shared with sim_node's drives; config.h's
  ``RAMP_*`` are its constants.
- **The command watchdog's stop** (``main.c`` ``stop_begin``/``stop_step``): the set points (or
  SET_PWM duties) shrink by one factor along kinematics_node's stop profile law, the fastest wheel
  within ``STOP_DECEL`` and ``STOP_JERK``, then the motors stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_kinematics.command import StopLimits, StopProfile
from mecanum_kinematics.limits import CurrentLimit
from mecanum_kinematics.setpoint import SetpointRamp  # noqa: F401  (main.c ramp_*: the same law)

# main.c quad_step[old << 2 | new] with a wheel's two pins read as s = B << 1 | A
QUAD_STEP = (0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0)
# (A, B) shown for pin count c mod 4 in the vendor's phase: B rises first going up (B leads A)
VENDOR_PHASE = ((0, 0), (0, 1), (1, 1), (1, 0))

CONTROL_PERIOD_S = 0.01  # config.h CONTROL_PERIOD_MS
# 12 CPR encoders before the 64:1 gearbox (docs/design.md#nexus-10011-kit) are 768 edges of one
# channel per wheel turn; the firmware decodes both channels on both edges (x4).
COUNTS_PER_TURN = 4 * 12 * 64  # config.h COUNTS_PER_TURN, reported in VERSION
FIRMWARE_VERSION = (2, 0, 0)  # config.h FIRMWARE_VERSION_MAJOR, _MINOR, _PATCH
DEFAULT_GAINS = (0.05, 1.0, 0.0)  # config.h PID_KP, PID_KI, PID_KD
RUNAWAY_PERIODS = 5  # config.h
RUNAWAY_RISE = 1.0  # rad/s, config.h RUNAWAY_RISE_RAD_S
STOP_DECEL = 20.0  # rad/s^2, config.h STOP_DECEL_RAD_S2 (1 m/s^2 at the 0.05 m wheel)
STOP_JERK = 40.0  # rad/s^3, config.h STOP_JERK_RAD_S3 (2 m/s^3)
MOTOR_FULL_DUTY_SPEED = 13.0  # rad/s, config.h MOTOR_FULL_DUTY_RAD_S: a duty's speed for the stop
# config.h MOTOR_STALL_TORQUE_NM, MOTOR_DAMPING_NMS, MOTOR_TORQUE_LIMIT_NM: the Table 4.2 drive (the
# simulator's MotorParams defaults: G_u = 3.6 N m, no-load 4 pi rad/s, the driver's 0.9 N m)
MOTOR_CURRENT_LIMIT = CurrentLimit(stall_torque=3.6, damping=0.2864789, max_torque=0.9)
# the profile on the fastest wheel's speed as its only (linear) component
_WHEEL_STOP = StopLimits(linear_decel=STOP_DECEL, linear_jerk=STOP_JERK)


def encoder_state(pin_count: int) -> int:
    """s = B << 1 | A of the encoder pins at ``pin_count`` (vendor phase)."""
    a, b = VENDOR_PHASE[pin_count % 4]
    return (b << 1) | a


def _edge_steps(direction: int) -> tuple[int, ...]:
    """The decoder's step for the edge leaving pin count c (c mod 4 = 0..3) towards c + direction."""
    return tuple(QUAD_STEP[(encoder_state(c) << 2) | encoder_state(c + direction)] for c in range(4))


@dataclass
class QuadratureDecoder:
    """The firmware's x4 decoding of the pins as they move one edge at a time, one wheel."""

    pins: int = 0  # pin count last seen
    count: int = 0  # what the firmware has counted (its own sense, before config.h's sign)
    _up: tuple[int, ...] = field(default_factory=lambda: _edge_steps(1), repr=False)
    _down: tuple[int, ...] = field(default_factory=lambda: _edge_steps(-1), repr=False)

    def follow(self, pins: int) -> int:
        """Step over every edge from the last pin count to ``pins``; returns the count."""
        n = pins - self.pins
        steps, sign = (self._up, 1) if n > 0 else (self._down, -1)
        whole, rest = divmod(abs(n), 4)
        self.count += whole * sum(steps) + sum(steps[(self.pins + sign * k) % 4] for k in range(rest))
        self.pins = pins
        return self.count


@dataclass
class SpeedLoop:
    """The firmware's four speed PIDs and runaway guard (main.c ``control``), one call per period."""

    kp: float = DEFAULT_GAINS[0]
    ki: float = DEFAULT_GAINS[1]
    kd: float = DEFAULT_GAINS[2]
    period: float = CONTROL_PERIOD_S
    integral: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))
    previous_error: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))
    least_lag: NDArray[np.float64] = field(default_factory=lambda: np.full(4, math.inf))
    guard_target: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))  # last period's
    guard_sense: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))  # and its sense
    suspect_periods: NDArray[np.int64] = field(default_factory=lambda: np.zeros(4, dtype=np.int64))
    direction: NDArray[np.float64] = field(default_factory=lambda: np.zeros(4))  # kept across resets
    current_limit: CurrentLimit = MOTOR_CURRENT_LIMIT
    # +1 / -1: the last output was held at the current limit's high / low duty, 0: within it
    pegged: NDArray[np.int64] = field(default_factory=lambda: np.zeros(4, dtype=np.int64))

    def reset(self, duty: ArrayLike | None = None) -> None:
        """Integrals, errors and runaway runs cleared; with ``duty`` (the duty in force, taking over
        from open loop) each integral starts at it, so the first output at set points at the measured
        speeds is that duty. With ki = 0 it starts at zero: an integral that cannot integrate would
        hold the duty as a fixed offset."""
        self.integral[:] = 0.0 if duty is None or self.ki == 0.0 else np.clip(duty, -1.0, 1.0)
        self.previous_error[:] = 0.0
        self.least_lag[:] = math.inf
        self.suspect_periods[:] = 0
        self.pegged[:] = 0

    def set_gains(self, kp: float, ki: float, kd: float) -> None:
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.reset()

    def update(self, targets: ArrayLike, measured: ArrayLike,
               recent: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Duty (within the current limit and +-1; |u| = 1 is saturated) and the wheels whose runaway
        guard trips now, from the 40 ms speeds ``measured`` and the last period's ``recent``
        (default: the same)."""
        target = np.asarray(targets, dtype=float)
        speed = np.asarray(measured, dtype=float)
        last = speed if recent is None else np.asarray(recent, dtype=float)
        self.direction = np.where(target != 0.0, np.sign(target), self.direction)
        along = speed * self.direction
        braking = (target == 0.0) & (along > 0.0)
        brake_error = -self.direction * np.minimum(np.maximum(last * self.direction, 0.0), along)
        error = np.where(braking, brake_error, target - speed)
        integral = np.where(self._held_at_limit(error), self.integral,
                            np.clip(self.integral + self.ki * error * self.period, -1.0, 1.0))
        integral = np.where(((target > 0.0) & (integral < 0.0)) | ((target < 0.0) & (integral > 0.0)),
                            0.0, integral)
        held = np.where(self.integral * self.direction > 0.0, 0.0, self.integral)
        self.integral = np.where(braking, held, integral)
        slope = (error - self.previous_error) / self.period
        self.previous_error = error
        duty = self.kp * error + self.integral + self.kd * slope
        # a wheel never driven since boot (no direction) is left alone at set point 0
        idle = self.direction == 0.0
        self.integral[idle], self.previous_error[idle], duty[idle] = 0.0, 0.0, 0.0
        duty = self._within_current_limit(duty, speed)
        self.pegged[idle] = 0
        # runaway guard: held at the limit toward the set point while the speed falls back against
        # that sense from the furthest it got since the output pushed that way (a run restarts when
        # the set point comes back toward the wheel); at set point 0 toward is the error's sense
        sense = np.where(target != 0.0, target, error)
        lag = np.where(sense > 0.0, -speed, speed)
        pushing = np.where(sense > 0.0, duty > 0.0, duty < 0.0) & ~idle
        sign = np.where(sense > 0.0, 1.0, -1.0)
        eased = (sign != self.guard_sense) | np.where(sign > 0.0, target < self.guard_target,
                                                       target > self.guard_target)
        self.guard_target, self.guard_sense = target.copy(), sign
        run = pushing & ~eased
        self.least_lag = np.where(run, np.minimum(self.least_lag, lag), math.inf)
        held = np.where(sense > 0.0, self.pegged > 0, self.pegged < 0)
        suspect = run & held & (lag > self.least_lag + RUNAWAY_RISE)
        self.suspect_periods = np.where(suspect, self.suspect_periods + 1, 0)
        return duty, self.suspect_periods >= RUNAWAY_PERIODS

    def _held_at_limit(self, error: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The wheels whose last output was held at the current limit in the error's direction: their
        integral waits (main.c ``integrated``), as the wheel cannot go faster toward the set point."""
        return ((self.pegged > 0) & (error > 0.0)) | ((self.pegged < 0) & (error < 0.0))

    def _within_current_limit(self, duty: NDArray[np.float64],
                              speed: NDArray[np.float64]) -> NDArray[np.float64]:
        """The duty clipped into the current limit's duties at the measured speed (main.c
        ``within_current_limit``); notes which wheels it held there (``pegged``)."""
        low, high = self.current_limit.duty_interval(speed)
        self.pegged = np.where(duty >= high, 1, np.where(duty <= low, -1, 0))
        return np.clip(duty, low, high)


class WatchdogStop:
    """The command watchdog's stop (main.c ``stop_begin``/``stop_step``): the set points (rad/s) or
    duties at the trip times one factor from 1 to 0, one ``step`` per control period."""

    def __init__(self, base: ArrayLike, pwm: bool) -> None:
        self.base = np.asarray(base, dtype=float)
        self.pwm = pwm
        peak = float(np.max(np.abs(self.base))) * (MOTOR_FULL_DUTY_SPEED if pwm else 1.0)
        self._profile = StopProfile((peak, 0.0, 0.0), scale=1.0 if peak > 0.0 else 0.0)

    @property
    def done(self) -> bool:
        return self._profile.done

    def step(self) -> NDArray[np.float64] | None:
        """This period's set points or duties, truncated toward zero to the firmware's 1/1000 steps
        (never across zero); None when the profile has ended and the motors stop."""
        self._profile.advance(CONTROL_PERIOD_S, _WHEEL_STOP)
        if self._profile.done:
            return None
        return np.trunc(self.base * 1000.0 * self._profile.scale) / 1000.0
