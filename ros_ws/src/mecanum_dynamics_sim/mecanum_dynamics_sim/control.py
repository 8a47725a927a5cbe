"""Per-wheel speed PID as the Nexus board's vendor library runs it (PID_Beta6 under MotorWheel).

The vendor's PID_Beta6 ``Compute()`` (Brett Beauregard's Arduino PID, beta 6) is the ideal form on
signals scaled to their span, evaluated every sample period Ts (10 ms in the Nexus examples,
``PIDEnable(0.31, 0.01, 0, 10)``)::

    e      = (setpoint - input) / span_in
    accErr += e                 only if the last output is not pegged at a limit in e's direction
    out    = Kc (e + Ts/TauI accErr - TauD/Ts (input - lastInput) / span_in)   clamped to [0, 1]

i.e. conditional integration against reset windup, derivative on measurement (no kick on a set
point change), output saturation, and a bumpless change of tunings (the accumulated error is
rescaled so the integral term keeps its value). The vendor runs it on speed magnitudes with the
direction pin set separately; here the same law runs on signed speeds with a signed duty in
[-1, 1], which is what the magnitude form does while the direction does not change.

Gains here are in SI on the unscaled signals: duty = kp e + ki integral(e dt) - kd d(speed)/dt with
e in rad/s, so kp [1/(rad/s)], ki [1/rad], kd [s/rad]. ``PidGains.from_vendor`` converts the
vendor's (Kc, TauI, TauD) with its input span: kp = Kc/span, ki = Kc/(TauI span), kd = Kc TauD/span.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_kinematics import gains as schedule
from mecanum_kinematics.gains import RIDER_GAINS_FROM  # noqa: F401  (re-exported with RIDER_GAINS)
from mecanum_kinematics.limits import CurrentLimit

VENDOR_KC = 0.31       # Nexus examples: Omni4WD.PIDEnable(0.31, 0.01, 0, 10)
VENDOR_TAU_I = 0.01    # s
VENDOR_TAU_D = 0.0     # s
VENDOR_PERIOD = 0.01   # s (10 ms)
WHEEL_SPEED_SPAN = 4.0 * math.pi  # rad/s: 120 rpm at the wheel (Table 4.2), the input span


@dataclass(frozen=True)
class PidGains:
    """Parallel-form gains on unscaled signals: kp per rad/s, ki per rad, kd in s per rad (output: duty)."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ('kp', 'ki', 'kd'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'PID gain {name} must be finite and non-negative, got {value!r}')
            object.__setattr__(self, name, value)

    @classmethod
    def from_vendor(cls, kc: float = VENDOR_KC, tau_i: float = VENDOR_TAU_I, tau_d: float = VENDOR_TAU_D,
                    span: float = WHEEL_SPEED_SPAN) -> PidGains:
        """PID_Beta6's (Kc, TauI, TauD) on signals scaled by ``span`` (rad/s); TauI = 0 means no integral."""
        if not (math.isfinite(span) and span > 0.0):
            raise ValueError(f'span must be finite and positive, got {span!r}')
        ki = 0.0 if tau_i == 0.0 else kc / (tau_i * span)
        return cls(kp=kc / span, ki=ki, kd=kc * tau_d / span)


RIDER_GAINS = PidGains(*schedule.RIDER_GAINS)  # (mecanum_kinematics.gains: why and from which mass)


def payload_gains(empty: PidGains, payload_mass: float) -> PidGains:
    """The speed PID's gains with ``payload_mass`` kg aboard (``mecanum_kinematics.gains``): ``empty``
    (the vehicle's own) at none, RIDER_GAINS from RIDER_GAINS_FROM on, linear in between."""
    return PidGains(*schedule.payload_gains((empty.kp, empty.ki, empty.kd), payload_mass))


class SpeedPID:
    """``n`` independent wheel-speed PIDs sampled every ``period`` seconds (vectorised).

    ``update(target, measured)`` is one PID_Beta6 ``Compute()``: call it once per period. Targets
    beyond ``speed_limit`` (rad/s) are clamped as the vendor clamps its set point to the input span.

    With a ``current_limit`` (the motors' constants) the output is clipped, per wheel and period, to
    the duties that keep the moment within the driver's limit at the measured speed, and those are
    the limits of the conditional integration: while the current limit holds a wheel back the
    integral stops, as it does at full duty (without, it winds up and the wheel passes its target).
    """

    def __init__(self, gains: PidGains | None = None, period: float = VENDOR_PERIOD,
                 output_limit: float = 1.0, speed_limit: float = WHEEL_SPEED_SPAN, n: int = 4, *,
                 current_limit: CurrentLimit | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period must be finite and positive, got {period!r}')
        if not (math.isfinite(output_limit) and output_limit > 0.0):
            raise ValueError(f'output_limit must be finite and positive, got {output_limit!r}')
        if not (math.isfinite(speed_limit) and speed_limit > 0.0):
            raise ValueError(f'speed_limit must be finite and positive, got {speed_limit!r}')
        self.period = float(period)
        self.output_limit = float(output_limit)
        self.speed_limit = float(speed_limit)
        self.n = int(n)
        self.current_limit = current_limit
        self._gains = gains if gains is not None else PidGains.from_vendor()
        self.integral = np.zeros(self.n)      # integral of the error, rad
        self.output = np.zeros(self.n)        # last duty
        self._low = np.full(self.n, -self.output_limit)  # the last output's limits
        self._high = np.full(self.n, self.output_limit)
        self._direction = np.zeros(self.n)    # sign of the last non-zero set point
        self._last_measured: NDArray[np.float64] | None = None

    @property
    def gains(self) -> PidGains:
        return self._gains

    def set_gains(self, gains: PidGains) -> None:
        """Change the tunings bumplessly: the integral term ki * integral keeps its value."""
        if gains.ki == 0.0:
            self.integral[:] = 0.0
        elif self._gains.ki != 0.0:
            self.integral *= self._gains.ki / gains.ki
        self._gains = gains

    def reset(self, measured: ArrayLike | None = None, output: ArrayLike | None = None) -> None:
        """Clear the integral and the output; the next derivative starts from ``measured``. With
        ``output`` (the duty in force, taking over from open loop) the integral term starts at it,
        so the loop takes over without a jump (without ki it cannot: it starts from zero)."""
        self.integral[:] = 0.0
        self.output[:] = 0.0
        if output is not None and self._gains.ki != 0.0:
            self.output[:] = np.clip(np.asarray(output, dtype=float), -self.output_limit, self.output_limit)
            self.integral[:] = self.output / self._gains.ki
        self._low[:], self._high[:] = -self.output_limit, self.output_limit
        self._direction[:] = 0.0
        self._last_measured = None if measured is None else np.array(measured, dtype=float)

    def update(self, target: ArrayLike, measured: ArrayLike) -> NDArray[np.float64]:
        """One sample: duty (n,) in [-output_limit, output_limit] for the targets and measured speeds."""
        setpoint = np.clip(np.asarray(target, dtype=float), -self.speed_limit, self.speed_limit)
        speed = np.asarray(measured, dtype=float)
        if setpoint.shape != (self.n,) or speed.shape != (self.n,):
            raise ValueError(f'target and measured must have shape ({self.n},)')
        error = setpoint - speed
        # Conditional integration (PID_Beta6): not while pegged at a limit in the error's direction.
        pegged = ((self.output >= self._high) & (error > 0.0)) | ((self.output <= self._low) & (error < 0.0))
        # Stopping (a zero set point) while the wheel still turns the way it was driven: P alone
        # brakes it (a first-order loop, no overshoot). The integral would otherwise wind up while
        # braking and drive the wheel through zero into reverse, and what it held for driving on
        # would keep pushing the wheel on. Turning against the way it was driven (rolling back on a
        # slope), the integral works as always and holds the wheel.
        self._direction = np.where(setpoint != 0.0, np.sign(setpoint), self._direction)
        braking = (setpoint == 0.0) & (speed * self._direction > 0.0)
        integral = np.where(pegged | braking, self.integral, self.integral + error * self.period)
        integral = np.where(braking & (integral * self._direction > 0.0), 0.0, integral)
        # And it never pushes against a moving set point's direction (a reversal starts from none).
        self.integral = np.where(setpoint > 0.0, np.maximum(integral, 0.0),
                                 np.where(setpoint < 0.0, np.minimum(integral, 0.0), integral))
        last = speed if self._last_measured is None else self._last_measured
        slope = (speed - last) / self.period  # derivative on measurement
        g = self._gains
        raw = g.kp * error + g.ki * self.integral - g.kd * slope
        self._low, self._high = self._output_limits(speed)
        self.output = np.clip(raw, self._low, self._high)
        self._last_measured = speed.copy()
        return self.output.copy()

    def _output_limits(self, speed: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """This period's duty limits per wheel: +-output_limit, narrowed to the current limit."""
        if self.current_limit is None:
            return np.full(self.n, -self.output_limit), np.full(self.n, self.output_limit)
        return self.current_limit.duty_interval(speed, self.output_limit)
