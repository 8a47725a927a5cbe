"""A log throttle per kind of line, so a flood of one kind never hides another (pure, no I/O)."""

from __future__ import annotations

import math
import re

_NUMBERS = re.compile(r'\d+(\.\d+)?')


class EventThrottle:
    """Lets each kind of log line through at most once per ``period`` s and says how many like it
    were held back meanwhile. A kind is the level and the text with its numbers masked, so a flood
    of one kind (a handshake per round trip) never hides a different line."""

    MAX_KINDS = 256  # texts carrying arbitrary error strings must not grow the table without end

    def __init__(self, period: float) -> None:
        self.period = period
        self._kinds: dict[tuple[str, str], tuple[float, int]] = {}

    def admit(self, level: str, text: str, now: float) -> str | None:
        """The line to log now (``text``, with the count held back since its last time), or None."""
        kind = (level, _NUMBERS.sub('#', text))
        last, held = self._kinds.get(kind, (-math.inf, 0))
        if now - last < self.period:
            self._kinds[kind] = (last, held + 1)
            return None
        if len(self._kinds) >= self.MAX_KINDS and kind not in self._kinds:
            self._kinds.clear()
        self._kinds[kind] = (now, 0)
        return f'{text} [{held} more like it in {now - last:.0f} s]' if held else text
