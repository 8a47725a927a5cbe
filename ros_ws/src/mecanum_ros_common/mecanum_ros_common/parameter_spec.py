"""Declarative parameters (pure: no rclpy): one spec per parameter, from which a node declares it,
checks its start value and every update, and the README renders its table.

The type of a parameter is the type of its default (float, int, bool, str or a list of one of them),
as rclpy infers it at declaration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from .ranges import Range

# A check beyond type and range: raises ValueError naming the parameter.
ValueCheck = Callable[[str, object], None]


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node: name, default (its type), range, read-only, description."""

    name: str
    default: object
    description: str
    range: Range | None = None
    read_only: bool = False
    check: ValueCheck | None = None

    def validate(self, value: object) -> None:
        """ValueError naming the parameter unless ``value`` lies in its range and passes its check."""
        if self.range is not None:
            self.range.check(self.name, value)
        if self.check is not None:
            self.check(self.name, value)

    @property
    def type_name(self) -> str:
        if isinstance(self.default, (list, tuple)):
            return f'{type(self.default[0]).__name__}[]'
        return type(self.default).__name__


def check_values(specs: Iterable[ParameterSpec], values: Mapping[str, object]) -> None:
    """ValueError naming the first of ``values`` that its spec refuses (names without a spec pass)."""
    by_name = {spec.name: spec for spec in specs}
    for name, value in values.items():
        if name in by_name:
            by_name[name].validate(value)


def defaults(specs: Iterable[ParameterSpec]) -> dict[str, object]:
    return {spec.name: spec.default for spec in specs}


def replaced(specs: Iterable[ParameterSpec], **changes: Mapping[str, object]) -> list[ParameterSpec]:
    """``specs`` with the fields of some changed by name: ``replaced(specs, publish_tf={...})``."""
    return [replace(spec, **changes.get(spec.name, {})) for spec in specs]


# --- checks shared by several nodes ---------------------------------------------------------
def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def distinct_names(count: int) -> ValueCheck:
    def check(name: str, value: object) -> None:
        if len(value) != count or len(set(value)) != count:
            raise ValueError(f'{name} must be {count} distinct names, got {list(value)!r}')
    return check


def variances(count: int) -> ValueCheck:
    def check(name: str, value: object) -> None:
        if len(value) != count or not all(_finite(v) and v >= 0 for v in value):
            raise ValueError(f'{name} must hold {count} finite variances >= 0, got {list(value)!r}')
    return check


def signs(count: int) -> ValueCheck:
    def check(name: str, value: object) -> None:
        if len(value) != count or any(v not in (-1, 1) for v in value):
            raise ValueError(f'{name} must be {count} values of +1 or -1, got {list(value)!r}')
    return check


def positive(name: str, value: object) -> None:
    if not (_finite(value) and value > 0):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')


def non_negative(name: str, value: object) -> None:
    if not (_finite(value) and value >= 0):
        raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')


def one_of(*choices: object) -> ValueCheck:
    def check(name: str, value: object) -> None:
        if value not in choices:
            raise ValueError(f'{name} must be one of {", ".join(map(repr, choices))}, got {value!r}')
    return check


def non_blank(name: str, value: object) -> None:
    if not (isinstance(value, str) and value.strip()):
        raise ValueError(f'{name} must not be empty, got {value!r}')


# --- the README table -----------------------------------------------------------------------
def _shown(value: object, in_list: bool = False) -> str:
    if isinstance(value, str):
        return repr(value) if in_list or not value else value
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        text = f'{value:.6g}'
        return text if any(c in text for c in '.en') else text + '.0'  # 1.0, not the integer 1
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_shown(v, in_list=True) for v in value) + ']'
    return str(value)


def _range_text(bounds: Range | None) -> str:
    if bounds is None:
        return ''
    return f'{bounds.low:g} .. {bounds.high:g} {bounds.unit}'.rstrip()


def markdown_table(specs: Sequence[ParameterSpec]) -> str:
    """The parameter table of a README: one row per spec, in the order of the spec list."""
    rows = ['| parameter | type | default | range | read-only | meaning |', '|---|---|---|---|---|---|']
    for spec in specs:
        cells = (f'`{spec.name}`', spec.type_name, f'`{_shown(spec.default)}`', _range_text(spec.range),
                 'yes' if spec.read_only else '', spec.description.replace('|', '\\|'))
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(rows) + '\n'
