"""Playback planning: which recorded message goes out when, on which topic (pure core).

The original receive stamps give the timing: message k is due ``(t_k - t_first - start_offset) / rate``
seconds after playback starts; messages before the start offset are skipped. Remaps rename topics
('old:=new', as on the ros2 command line). ``SubscriberWait`` says when playing may start.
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


# A subscriber matches a publisher a moment after the publisher has matched it (each side learns of
# the other from its own discovery message), and a best-effort subscriber (kinematics_node's
# cmd_vel) never says when: what is published in between is lost to it. Measured on 2 loaded cores:
# 9 of 60 fresh best-effort subscribers missed the first 1-2 messages of a 100 Hz stream that began
# as soon as the publisher counted them; none of 60 after a 0.5 s settle.
DEFAULT_SETTLE_S = 0.5


@dataclass
class SubscriberWait:
    """Playing may start once every topic has ``count`` matched subscribers and has kept them for
    ``settle_s`` seconds (a topic losing one starts the settling again)."""

    count: int = 1
    settle_s: float = DEFAULT_SETTLE_S
    _since: float | None = None  # when every topic last came to have its subscribers

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f'the subscribers to wait for are at least 1, not {self.count!r}')
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0.0):
            raise ValueError(f'the settle time must be >= 0 s, not {self.settle_s!r}')

    def ready(self, now: float, matched: Iterable[int]) -> bool:
        """``matched``: each topic's count of matched subscribers, seen at monotonic time ``now`` (s)."""
        if not all(n >= self.count for n in matched):
            self._since = None
            return False
        if self._since is None:
            self._since = now
        return now - self._since >= self.settle_s
