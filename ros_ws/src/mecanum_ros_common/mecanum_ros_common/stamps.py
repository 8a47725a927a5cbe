"""builtin_interfaces/Time and seconds (float), both ways."""

from __future__ import annotations

import math
from typing import Protocol

from builtin_interfaces.msg import Time


class Stamp(Protocol):
    sec: int
    nanosec: int


def stamp_seconds(stamp: Stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_from_seconds(seconds: float) -> Time:
    """The Time of ``seconds`` >= 0; the nanoseconds never round up to a full second."""
    whole = math.floor(seconds)
    nanoseconds = min(round((seconds - whole) * 1e9), 999_999_999)
    return Time(sec=int(whole), nanosec=int(nanoseconds))
