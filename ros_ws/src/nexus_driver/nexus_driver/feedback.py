"""FEEDBACK frames as continuous values: 32-bit counters unwrapped across wrap and reboot."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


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
