"""The range of a parameter's value (pure: no rclpy), checked at start and on every update."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """The physical range of a parameter, both ends included; a list is checked value by value."""

    low: float
    high: float
    unit: str
    per_element: bool = False

    def check(self, name: str, value: object) -> None:
        """ValueError naming ``name`` unless ``value`` (each element of a list) is a finite number
        within the range."""
        values = list(value) if self.per_element and not isinstance(value, str) else [value]
        for v in values:
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    and self.low <= v <= self.high):
                raise ValueError(
                    f'{name} must lie in [{self.low:g}, {self.high:g}] {self.unit}, got {value!r}')

