"""Byte-level fault injection between the board and the pty (drop, corrupt, delay, silence)."""

from __future__ import annotations

import random
from dataclasses import dataclass, field


@dataclass
class Faults:
    """Byte-level fault injection; ``rng`` is seeded so a test run is reproducible."""

    drop: float = 0.0  # probability per byte
    corrupt: float = 0.0  # probability per byte (one random bit flipped)
    delay_ms: float = 0.0  # board -> host latency added to every written chunk
    direction: str = 'both'  # which way drop/corrupt apply: tx (board -> host), rx or both
    silent: bool = False  # the board writes nothing at all
    rng: random.Random = field(default_factory=lambda: random.Random(1))

    def mangle(self, data: bytes, way: str) -> bytes:
        if self.direction not in (way, 'both') or (self.drop <= 0.0 and self.corrupt <= 0.0):
            return data
        out = bytearray()
        for byte in data:
            if self.drop > 0.0 and self.rng.random() < self.drop:
                continue
            if self.corrupt > 0.0 and self.rng.random() < self.corrupt:
                byte ^= 1 << self.rng.randrange(8)
            out.append(byte)
        return bytes(out)

