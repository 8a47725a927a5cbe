"""FEEDBACK frames as continuous values: 32-bit counters unwrapped across wrap and reboot, and
the host time at which the board took each sample."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

SAMPLE_CLOCK_WINDOW_S = 5.0  # board time over which the smallest link latency is looked for
SAMPLE_CLOCK_NOW_S = 0.2  # the same over a short time: how board and host clock relate right now
# s the offset may grow per s of board time: the stamps of a board clock that skipped stretch to at
# most twice the board's spacing (the identification bridges that; it refuses a gap beyond three)
SAMPLE_CLOCK_MAX_RISE = 1.0


class CountUnwrapper:
    """Turns the board's 32-bit counters into continuous Python ints across wrap and reboot."""

    def __init__(self, bits: int = 32) -> None:
        self.modulo = 1 << bits
        self._last: int | None = None
        self.total: int | None = None  # the first sample is taken as it is (signed)

    def rebase(self) -> None:
        """The next raw value continues ``total`` instead of jumping (after a board reboot)."""
        self._last = None

    def step(self, raw: int) -> int:
        """The signed count change ``raw`` would add (0 before the first or after a rebase)."""
        if self._last is None:
            return 0
        delta = (int(raw) - self._last) % self.modulo
        return delta - self.modulo if delta >= self.modulo // 2 else delta

    def update(self, raw: int) -> int:
        raw = int(raw) % self.modulo
        if self.total is None:
            self.total = raw - self.modulo if raw >= self.modulo // 2 else raw
        elif self._last is not None:
            delta = (raw - self._last) % self.modulo
            if delta >= self.modulo // 2:
                delta -= self.modulo
            self.total += delta
        self._last = raw
        return self.total


def runaway_names(runaway: Sequence[bool]) -> str:
    """'FR, RL' for the runaway bits of FEEDBACK (wheel order FL, FR, RL, RR)."""
    return ', '.join(name for name, flag in zip(('FL', 'FR', 'RL', 'RR'), runaway, strict=True) if flag)


@dataclass
class WheelFeedback:
    """One FEEDBACK frame mapped to continuous values (still in the board's sign convention)."""

    board_time: float  # s, continuous across the 16-bit wrap of the frame's ms clock
    counts: tuple[int, ...]  # cumulative counts since the link core started, continuous
    speeds: tuple[float, ...]  # rad/s as measured by the board
    battery_mv: int
    status: int
    runaway: tuple[bool, ...] = (False, False, False, False)  # the board's runaway guard, per wheel


class SampleClock:
    """The host time at which the board took a sample: its board time plus the smallest
    host-minus-board offset among the samples of the last ``window`` s of board time.

    The host reads a frame some time after the board sent it, and that time varies: a loaded host
    reads a few frames at once after a pause. The smallest offset in the window belongs to the
    frame read soonest, so board time + that offset is the sample's own time on the host's clock
    (late by the shortest link latency only) and keeps the board's even spacing whatever the reads
    did. The window lets the mapping follow a board clock that drifts, or skips (the emulator
    skips a long stall of its own process); the offset then grows by at most ``max_rise`` s per s of
    board time, so the stamps stretch for a moment instead of jumping (a record with a gap is
    refused by the identification). A board time that goes back (a reboot) starts it again. Stamps
    strictly increase. ``host_stamp`` puts a host time (a command sent) on the same time base, by
    how the clocks relate right now (the smallest offset of the last ``now_window`` s), so a record
    of both says when a command reached the board in the samples' time, even while the stamps are
    still catching up with a skip."""

    def __init__(self, window: float = SAMPLE_CLOCK_WINDOW_S,
                 max_rise: float = SAMPLE_CLOCK_MAX_RISE) -> None:
        self.window, self.max_rise = float(window), float(max_rise)
        self.now_window = min(SAMPLE_CLOCK_NOW_S, self.window)
        self._offsets: deque[tuple[float, float]] = deque()  # (board time, offset), offsets rising
        self._recent: deque[tuple[float, float]] = deque()  # the same over now_window
        self._last: tuple[float, float, float] | None = None  # (board time, stamp, offset) of the last

    def reset(self) -> None:
        self._offsets.clear()
        self._recent.clear()
        self._last = None

    def host_stamp(self, host_time: float) -> float:
        """A host time (s) on the stamps' time base: unchanged before the first sample."""
        if self._last is None:
            return host_time
        return host_time - self._recent[0][1] + self._last[2]

    def stamp(self, board_time: float, received: float) -> float:
        """The host time of the sample taken at ``board_time`` (s) and received at ``received``
        (s on the host's clock)."""
        if self._last is not None and board_time <= self._last[0]:
            self.reset()
        for window, offsets in ((self.window, self._offsets), (self.now_window, self._recent)):
            _push_min(offsets, board_time, received - board_time, window)
        offset = self._offsets[0][1]
        if self._last is not None:
            offset = min(offset, self._last[2] + self.max_rise * (board_time - self._last[0]))
        stamp = board_time + offset
        if self._last is not None:
            stamp = max(stamp, self._last[1] + 1e-6)
        self._last = (board_time, stamp, offset)
        return stamp


def _push_min(offsets: deque[tuple[float, float]], board_time: float, offset: float, window: float) -> None:
    """A sliding minimum: ``offsets`` keeps rising offsets of the last ``window`` s, the smallest first."""
    while offsets and offsets[-1][1] >= offset:
        offsets.pop()  # a smaller offset seen later wins for the whole window
    offsets.append((board_time, offset))
    while offsets[0][0] < board_time - window:
        offsets.popleft()
