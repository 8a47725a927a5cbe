"""Real-time pacing of the simulator node as a pure core (no rclpy, no clock of its own).

The node's timer calls ``start_tick(now)`` and then simulates one publish period each time
``chunk_due(now)`` says so; ``now`` is the caller's monotonic wall time in seconds. That keeps the
rules testable without a node, without DDS and without sleeping:

- ``real_time_factor`` simulated seconds per wall second on average (the wall time since the last
  tick, times the factor, is owed and paid in whole publish periods);
- ``real_time_factor`` 0: as fast as possible, one publish period per tick on the fastest timer;
- a tick simulates at most ``MAX_CHUNKS_PER_TICK`` periods and starts none once it has used its
  wall budget (``TICK_BUDGET_S``): signals and commands are served between ticks;
- after a stall the simulated world catches up at most ``MAX_CHUNKS_PER_TICK`` periods, never in
  one huge jump; what a tick could not simulate is dropped (run slower, never queue work up).
"""

from __future__ import annotations

import math

MAX_CHUNKS_PER_TICK = 50  # publish periods simulated per timer call at most (stays responsive)
TICK_BUDGET_S = 0.25  # wall time one tick may simulate for: signals and commands are served between
MIN_TICK_S = 1e-4  # the fastest timer (real_time_factor 0 or a large one): the pending time catches up
# The slowest timer (a slow real_time_factor or publish_rate): the command timeout is judged on each
# tick, and real_time_factor 1e-300 asked for a 1e298 s timer (the int64 nanoseconds overflow)
MAX_TICK_S = 0.02
# A tick later than this many timer periods (and 0.1 s) follows a stall of the process
STALL_PERIODS = 3.0
MIN_STALL_S = 0.1
ROUNDING = 1e-9  # relative: a pending time this close to a whole period pays for it


def tick_period(publish_rate: float, real_time_factor: float) -> float:
    """The node's timer period (wall s): one publish period of simulated time per tick, bounded."""
    if real_time_factor <= 0.0:
        return MIN_TICK_S
    return min(max(1.0 / publish_rate / real_time_factor, MIN_TICK_S), MAX_TICK_S)


class Pacer:
    """How many publish periods the simulator runs per timer tick; see the module docstring."""

    def __init__(self, publish_rate: float, real_time_factor: float, now: float) -> None:
        self.retune(publish_rate, real_time_factor)
        self._last_tick = now
        self._tick_start = now
        self._pending = 0.0  # simulated seconds owed to the wall clock
        self._chunks = 0  # periods simulated in the current tick

    def retune(self, publish_rate: float, real_time_factor: float) -> None:
        """New rates (a parameter update); the time owed so far is kept."""
        if not (math.isfinite(publish_rate) and publish_rate > 0.0):
            raise ValueError(f'publish_rate must be a positive finite number, not {publish_rate!r}')
        if not (math.isfinite(real_time_factor) and real_time_factor >= 0.0):
            raise ValueError(f'real_time_factor must be finite and >= 0, not {real_time_factor!r}')
        self.publish_rate = publish_rate
        self.real_time_factor = real_time_factor

    @property
    def period(self) -> float:
        """Simulated seconds of one chunk: one publish period."""
        return 1.0 / self.publish_rate

    @property
    def timer_period(self) -> float:
        return tick_period(self.publish_rate, self.real_time_factor)

    def start_tick(self, now: float) -> bool:
        """A timer tick at wall time ``now``: owe the elapsed wall time. True if the tick is punctual,
        False if it follows a stall of the process (then the commands queued meanwhile have not been
        taken yet, so a command timeout must not be judged on this tick)."""
        elapsed = now - self._last_tick
        self._last_tick = self._tick_start = now
        self._chunks = 0
        if self.real_time_factor > 0.0:
            self._pending += min(elapsed * self.real_time_factor, MAX_CHUNKS_PER_TICK * self.period)
        else:
            self._pending = self.period
        return elapsed <= max(STALL_PERIODS * self.timer_period, MIN_STALL_S)

    def chunk_due(self, now: float) -> bool:
        """True: simulate one ``period`` now (it is counted as done). False: the tick is over; a
        backlog it could not pay (chunk cap, wall budget) is dropped."""
        period = self.period
        if (self._pending >= period * (1.0 - ROUNDING) and self._chunks < MAX_CHUNKS_PER_TICK
                and now - self._tick_start < TICK_BUDGET_S):
            self._pending -= period
            self._chunks += 1
            return True
        if self._pending >= period:  # behind what it can simulate: run slower, never queue work up
            self._pending = 0.0
        return False
