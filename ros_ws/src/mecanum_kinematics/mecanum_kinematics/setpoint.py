"""The wheel-speed set point between two speed commands: a ramp, not a step (pure, numpy).

A drive that takes each command as a step follows an uneven staircase when the commands arrive
unevenly (a loaded host bunches them in time), and braking along a stop profile then peaks above the
profile's deceleration. Instead each wheel keeps the last commanded speed (``target``) and a set
point (``setpoint``) that its speed PID sees, moved towards the target by at most ``rate * dt`` per
control period and never past it (a first-order hold: the staircase becomes its ramps). On a
command that changes a wheel's target its rate becomes

    max(min(step / period, mean rate), (target - setpoint) / CATCH_UP)

- ``step / period``: this command's change over the estimated command period (an average of the
  arrival intervals, weight 1/32, within [MIN_PERIOD, MAX_PERIOD]; longer gaps are pauses, not
  periods, and are left out). Right when the commands are sent evenly and arrive unevenly. (An
  average of the intervals of a stream delayed by up to d can be off by weight * d: at 30 ms of
  delivery jitter and 20 ms periods 19 % with weight 1/8, 5 % with 1/32.)
- mean rate: the target's change over the last WINDOW commands divided by the time they took.
  Right when each command is a sample of the profile at its own (uneven) instant. The lesser of the
  two never outruns a ramp sampled either way, so the set point keeps the ramp's slope.
- the last term: what is left is done within CATCH_UP (a lagging set point catches up, a step
  becomes a ramp of CATCH_UP), also when the target then stays; a fixed time, not periods: over a
  period estimate that shrank in a burst of commands it overshot the ramp by 40 %.
A command that leaves a wheel's target as it was keeps that wheel's rate. The set point never
leaves the segment from where it was to the target, so it stays within the targets' limit and a
reversal passes zero on the ramp. The same law runs in the board's firmware (nexus_driver
firmware/src/main.c ``ramp_command``/``ramp_step``), its model (nexus_driver.firmware_model) and
sim_node's drives.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

START_PERIOD = 0.02  # s: the command period assumed before any interval was seen (50 Hz)
MIN_PERIOD = 0.005  # s: a shorter interval counts as this (a burst is no 200 Hz stream)
MAX_PERIOD = 0.06  # s: a longer interval is a pause, left out of the period estimate
PERIOD_WEIGHT = 1.0 / 32.0  # of a new interval in the period estimate
WINDOW = 4  # commands over which the target's mean rate is taken
CATCH_UP = 0.08  # s: what is left of a ramp is done within this (WINDOW start periods)


class SetpointRamp:
    """``n`` wheels' set points between speed commands (see the module docstring); times in s."""

    def __init__(self, n: int = 4) -> None:
        self.n = int(n)
        self.setpoint = np.zeros(self.n)
        self.target = np.zeros(self.n)
        self.rate = np.zeros(self.n)  # |d setpoint/dt| allowed, rad/s^2
        self.period = START_PERIOD  # the host's command period: kept from one start to the next
        self._history: deque[tuple[float, NDArray[np.float64]]] = deque(maxlen=WINDOW)
        self.start(np.zeros(self.n), 0.0)

    def start(self, speeds: ArrayLike, now: float) -> None:
        """Begin at ``speeds`` (the measured speeds: the loop takes over where the wheels are), as if
        held there for WINDOW commands, one period apart, up to ``now``."""
        self.setpoint = np.array(speeds, dtype=float).reshape(self.n)
        self.target = self.setpoint.copy()
        self.rate = np.zeros(self.n)
        self._history.clear()
        for k in range(WINDOW, 0, -1):
            self._history.append((now - k * self.period, self.setpoint.copy()))

    def command(self, targets: ArrayLike, now: float) -> None:
        """A speed command arriving at ``now``: new targets, and the rate of each changed wheel."""
        target = np.array(targets, dtype=float).reshape(self.n)
        last_time = self._history[-1][0]
        interval = now - last_time
        if interval <= MAX_PERIOD:
            self.period += (max(interval, MIN_PERIOD) - self.period) * PERIOD_WEIGHT
        oldest_time, oldest = self._history[0]
        span = max(now - oldest_time, WINDOW * MIN_PERIOD)
        step = np.abs(target - self.target)
        mean_rate = np.abs(target - oldest) / span
        catch_up = np.abs(target - self.setpoint) / CATCH_UP
        rate = np.maximum(np.minimum(step / self.period, mean_rate), catch_up)
        self.rate = np.where(step > 0.0, rate, self.rate)
        self.target = target
        self._history.append((now, target.copy()))

    def hold(self, values: ArrayLike) -> None:
        """Set point and target both at ``values`` now (a profile already stepped every period, as
        the watchdog's stop): no ramp."""
        self.setpoint = np.array(values, dtype=float).reshape(self.n)
        self.target = self.setpoint.copy()
        self.rate = np.zeros(self.n)

    def step(self, dt: float) -> NDArray[np.float64]:
        """One control period: the set points moved towards the targets, never past them."""
        room = self.rate * dt
        gap = self.target - self.setpoint
        # exactly the target once within reach (a stop's set point must become exactly 0)
        self.setpoint = np.where(np.abs(gap) <= room, self.target, self.setpoint + np.sign(gap) * room)
        return self.setpoint.copy()
