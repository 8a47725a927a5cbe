"""Playback planning: which recorded message goes out when, on which topic (pure core).

The original receive stamps give the timing: message k is due ``(t_k - t_first - start_offset) / rate``
seconds after playback starts; messages before the start offset are skipped. Remaps rename topics
('old:=new', as on the ros2 command line).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

from mecanum_ros_common.bagio import BagMessage


@dataclass(frozen=True)
class Scheduled:
    due_s: float  # seconds after the start of this pass
    topic: str    # after remapping
    message: BagMessage


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """['cmd_vel:=/robot1/cmd_vel', ...] → {'/cmd_vel': '/robot1/cmd_vel'} (names made absolute)."""
    remaps: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old.strip() or not new.strip():
            raise ValueError(f'a remap is old:=new, not {item!r}')
        remaps[_absolute(old.strip())] = _absolute(new.strip())
    return remaps


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


MIN_RATE, MAX_RATE = 1e-3, 1e3  # beyond these a pass takes years (sleep overflows) or is instant


def check_rate(rate: float) -> float:
    if not (math.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE):
        raise ValueError(f'rate must be a number from {MIN_RATE:g} to {MAX_RATE:g}, not {rate!r}')
    return float(rate)


def schedule(messages: Iterable[BagMessage], *, rate: float = 1.0, start_offset: float = 0.0,
             remaps: dict[str, str] | None = None) -> list[Scheduled]:
    """The playback plan of one pass over ``messages`` (any order; sorted by stamp here)."""
    rate = check_rate(rate)
    if not (math.isfinite(start_offset) and start_offset >= 0.0):
        raise ValueError(f'start offset must be >= 0 s, not {start_offset!r}')
    remaps = remaps or {}
    ordered = sorted(messages, key=lambda m: m.stamp_ns)
    if not ordered:
        return []
    length_s = (ordered[-1].stamp_ns - ordered[0].stamp_ns) / 1e9
    if start_offset > length_s:  # compared in seconds: 1e300 s has no integer nanoseconds
        raise ValueError(f'start offset {start_offset:g} s is past the end of the bag '
                         f'({length_s:.3f} s long)')
    first = ordered[0].stamp_ns + round(start_offset * 1e9)
    return [
        Scheduled((m.stamp_ns - first) / 1e9 / rate, remaps.get(_absolute(m.topic), _absolute(m.topic)), m)
        for m in ordered if m.stamp_ns >= first
    ]


def passes(plan: Sequence[Scheduled], loop: bool) -> Iterator[Sequence[Scheduled]]:
    """The plan once, or forever when looping (an empty plan is never looped)."""
    yield plan
    while loop and plan:
        yield plan
