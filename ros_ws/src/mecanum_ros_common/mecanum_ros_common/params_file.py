"""ROS 2 parameter files (``--params-file``) read as rcl reads them, for tools that are no node (pure:
no rclpy).

The rules are rcl_yaml_param_parser's (rcl/rcl_yaml_param_parser/src/parse.c) and the node-name
matching of rclpy and rclcpp:

- entries: the keys above ``ros__parameters``, joined with '/' (``ns: {node: {ros__parameters: ..}}``
  is the entry ``ns/node``); each a valid name, ``*`` or ``**`` standing for namespace tokens or the
  node name. The same entry met twice is one entry, at its first place.
- matching: an entry is made absolute (a leading '/'), ``/*`` is one token, ``/**`` any number of
  tokens (``/**`` every node, ``/ns/*`` every node in ``/ns``); the fully qualified name must match
  all of it.
- order: the matching entries apply in file order, a later one's value replacing an earlier one's
  (so a ``/**`` below ``/sim_node`` wins).
- names: nested mappings under ``ros__parameters`` flatten with '.'.
- values: a quoted scalar or one tagged ``!!str`` is a string; otherwise rcl's order: the YAML 1.1
  booleans (y, yes, true, on and n, no, false, off in three cases), an integer as C's strtoll reads it
  (base 0: 0x1f hex, 017 octal), a float as strtod reads it (1e3, .inf, nan), else the string (``~``
  and ``null`` too). A list holds one of those types; an overflowing number is the next type (an
  integer beyond 64 bits a float, a float beyond double range a string), as in rcl.
- refused, as rcl refuses them: aliases, a key that is a list or mapping, a value above
  ``ros__parameters``, mixed types in a list, a plain empty value, an invalid node name.

Refused here although rcl lets them through (each would give a node parameters nobody meant): a
file that is not one YAML mapping of entries, an entry without ``ros__parameters``, a key repeated
in one mapping, a key that reads as a number (rcl keeps every key's text, so ``y`` and ``on`` are
names), an empty list or mapping (no type, no value), a list of lists or mappings, keys like
``ros__parametersX`` (rcl takes any key that starts with ``ros__parameters``), files over 1 MiB or
nested deeper than 32 levels. Every refusal is a ValueError naming the file, the line and the entry.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

import yaml

PARAMS_KEY = 'ros__parameters'
MAX_BYTES = 1 << 20  # a params file is a few kB; this bounds memory and time on a hostile one
MAX_DEPTH = 32
STR_TAG = 'tag:yaml.org,2002:str'

ParameterValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]

_TRUE = frozenset(('Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'))
_FALSE = frozenset(('N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'))
_YAML_SPECIAL_FLOATS = frozenset(f'{sign}.{word}' for sign in ('', '+', '-')
                                 for word in ('inf', 'Inf', 'INF')) | {'.nan', '.NaN', '.NAN'}
_C_SPACE = ' \t\n\v\f\r'
_STRTOLL = re.compile(r'[ \t\n\v\f\r]*([+-]?)(?:0[xX]([0-9a-fA-F]+)|(0[0-7]*)|([1-9][0-9]*))')
_STRTOD = re.compile(r'[ \t\n\v\f\r]*[+-]?(?:'
                     r'(?P<dec>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)'
                     r'|(?P<hex>0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?)'
                     r'|(?P<inf>(?i:inf(?:inity)?))|(?P<nan>(?i:nan)(?:\([0-9A-Za-z_]*\))?))')
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_INT64 = (-(1 << 63), (1 << 63) - 1)


class NodeParameters(NamedTuple):
    """What a params file gives one node: its parameters, and the entries that applied and did not."""

    parameters: dict[str, ParameterValue]
    applied: tuple[str, ...]
    ignored: tuple[str, ...]


@dataclass(frozen=True)
class _Scalar:
    text: str
    style: str | None
    tag: str | None
    line: int


@dataclass(frozen=True)
class _Sequence:
    items: list[_Node]
    line: int


@dataclass(frozen=True)
class _Mapping:
    pairs: list[tuple[_Node, _Node]]
    line: int


_Node = _Scalar | _Sequence | _Mapping


class _Refused(Exception):
    def __init__(self, line: int, problem: str) -> None:
        super().__init__(problem)
        self.line = line
        self.problem = problem


def fully_qualified(name: str, namespace: str = '/') -> str:
    """The node's fully qualified name (``/ns/name``) from a name and a namespace as ROS takes them."""
    tokens = [t for t in namespace.strip('/').split('/') if t]
    return '/' + '/'.join([*tokens, name])


def parameters_for(source: Path | str, node: str = '/sim_node', *, bare_mapping: bool = False,
                   require_entry: bool = False, label: str | None = None) -> NodeParameters:
    """The parameters the node ``node`` (fully qualified) takes from a params file (a Path) or its
    text (a str): the matching entries merged in file order; ValueError naming the file and the
    entry when rcl would refuse the file or it is hostile. ``bare_mapping``: a mapping of plain
    values (no entry, no ``ros__parameters``) is accepted as the parameters of every node.
    ``require_entry``: a file with no entry for the node is a ValueError too (a tool that takes
    nothing from its file was given the wrong one)."""
    if not node.startswith('/') or '*' in node or _name_problem(node):
        raise ValueError(f'{node!r} is not a fully qualified node name (/namespace/name)')
    entries = read_entries(source, bare_mapping=bare_mapping, label=label)
    parameters: dict[str, ParameterValue] = {}
    applied: list[str] = []
    ignored: list[str] = []
    for entry, values in entries.items():
        if entry_matches(entry, node):
            parameters.update(values)
            applied.append(entry)
        else:
            ignored.append(entry)
    if require_entry and not applied:
        raise ValueError(f'{_label(source, label)}: no entry for {node} (entries: {", ".join(ignored)})')
    return NodeParameters(parameters, tuple(applied), tuple(ignored))


def entry_matches(entry: str, node: str) -> bool:
    """Whether the entry (as written in a file) applies to the node of fully qualified name ``node``:
    rclpy's and rclcpp's rule, '/*' one token and '/**' any number of them."""
    token = '(/[A-Za-z0-9_]+)'
    wildcards = {'*': token, '**': token + '*'}
    pattern = ''.join(wildcards.get(t, '/' + re.escape(t)) for t in entry.lstrip('/').split('/'))
    return re.fullmatch(pattern, node) is not None


def read_entries(source: Path | str, *, bare_mapping: bool = False,
                 label: str | None = None) -> dict[str, dict[str, ParameterValue]]:
    """Every entry of a params file (a Path) or its text (a str), in file order, with its flattened
    parameters; ValueError naming the file, the line and the entry for anything rcl refuses or this
    reader refuses beyond it (the module's docstring)."""
    name = _label(source, label)
    text = _text(source, name)
    try:
        root = _document(text)
        if bare_mapping and isinstance(root, _Mapping) and root.pairs and not any(
                isinstance(value, _Mapping) for _, value in root.pairs):
            return {'/**': _parameters(root, '/**')}
        return _entries(root)
    except _Refused as refused:
        raise ValueError(f'{name}: line {refused.line}: {refused.problem}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}: ' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        raise ValueError(f'{name}: {where}not YAML ({problem})') from None


def _label(source: Path | str, label: str | None) -> str:
    """How messages name the file."""
    return label or (str(source) if isinstance(source, Path) else '<params text>')


def _text(source: Path | str, name: str) -> str:
    if isinstance(source, str):
        data = source.encode('utf-8', 'surrogatepass')
    else:
        try:
            with open(source, 'rb') as stream:
                data = stream.read(MAX_BYTES + 1)
        except OSError as exc:
            raise ValueError(f'{name}: not a readable params file ({type(exc).__name__})') from None
    if len(data) > MAX_BYTES:
        raise ValueError(f'{name}: over {MAX_BYTES // 1024} kB: not a params file')
    try:
        return data.decode('utf-8')
    except UnicodeError:
        raise ValueError(f'{name}: not UTF-8 text: not a params file') from None


def _document(text: str) -> _Node:
    """The one YAML document of ``text`` as a tree that keeps what rcl looks at: each scalar's raw
    text, quoting style, explicit tag and line."""
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    events = yaml.parse(text, Loader=loader)
    root: _Node | None = None
    for event in events:
        if isinstance(event, (yaml.StreamStartEvent, yaml.DocumentEndEvent, yaml.StreamEndEvent)):
            continue
        if isinstance(event, yaml.DocumentStartEvent):
            if root is not None:
                raise _Refused(_line(event), 'more than one YAML document')
            root = _node(next(events), events, 1)
            continue
        raise _Refused(_line(event), f'unexpected YAML event {type(event).__name__}')
    if root is None:
        raise _Refused(1, 'empty: not a params file (<node>: {ros__parameters: {...}})')
    return root


def _line(event: yaml.Event) -> int:
    return event.start_mark.line + 1 if event.start_mark is not None else 0


def _node(event: yaml.Event, events: Iterator[yaml.Event], depth: int) -> _Node:
    line = _line(event)
    if depth > MAX_DEPTH:
        raise _Refused(line, f'nested deeper than {MAX_DEPTH} levels')
    if isinstance(event, yaml.ScalarEvent):
        return _Scalar(event.value, event.style, event.tag, line)
    if isinstance(event, yaml.SequenceStartEvent):
        items = []
        for item in events:
            if isinstance(item, yaml.SequenceEndEvent):
                return _Sequence(items, line)
            items.append(_node(item, events, depth + 1))
    if isinstance(event, yaml.MappingStartEvent):
        pairs = []
        for key in events:
            if isinstance(key, yaml.MappingEndEvent):
                return _Mapping(pairs, line)
            pairs.append((_node(key, events, depth + 1), _node(next(events), events, depth + 1)))
    if isinstance(event, yaml.AliasEvent):
        raise _Refused(line, f'an alias (*{event.anchor}): rcl does not support aliases')
    raise _Refused(line, f'unexpected YAML event {type(event).__name__}')


def _entries(root: _Node) -> dict[str, dict[str, ParameterValue]]:
    if not isinstance(root, _Mapping) or not root.pairs:
        raise _Refused(root.line, 'not a params file (<node>: {ros__parameters: {...}})')
    entries: dict[str, dict[str, ParameterValue]] = {}
    _collect_entries(root, '', entries)
    return entries


def _collect_entries(mapping: _Mapping, prefix: str, entries: dict[str, dict[str, ParameterValue]]) -> None:
    """The entries under ``mapping`` (keys above ros__parameters joined with '/', as rcl's namespace
    tracker joins them) into ``entries``."""
    for key, value in _unique_pairs(mapping, prefix or None):
        if key == PARAMS_KEY:
            if not prefix:
                raise _Refused(value.line, f'{PARAMS_KEY} before any node name')
            problem = _name_problem(prefix)
            if problem:
                raise _Refused(mapping.line, f'entry {prefix!r}: {problem}')
            if not isinstance(value, _Mapping):
                raise _Refused(value.line, f'entry {prefix!r}: {PARAMS_KEY} is not a mapping of parameters')
            entries.setdefault(prefix, {}).update(_parameters(value, prefix))
            continue
        if key.startswith(PARAMS_KEY):
            raise _Refused(value.line, f'entry {prefix!r}: {key!r} is not {PARAMS_KEY!r}')
        name = key if not prefix else prefix + ('' if prefix.endswith('/') else '/') + key
        if not isinstance(value, _Mapping):
            raise _Refused(value.line, f'entry {name!r}: a value above {PARAMS_KEY} '
                                       f'(<node>: {{{PARAMS_KEY}: {{...}}}})')
        if not _defines_entry(value):
            raise _Refused(value.line, f'entry {name!r} has no {PARAMS_KEY}')
        _collect_entries(value, name, entries)


def _defines_entry(mapping: _Mapping) -> bool:
    """Whether a ros__parameters key sits somewhere in ``mapping``'s node-name levels."""
    return any((isinstance(key, _Scalar) and key.text.startswith(PARAMS_KEY)) or
               (isinstance(value, _Mapping) and _defines_entry(value)) for key, value in mapping.pairs)


def _name_problem(name: str) -> str | None:
    """Why ``name`` is no entry name rcl takes (rcl's _validate_name), or None."""
    if name in ('/**', '/*'):
        return None
    namespace, _, node = name.rpartition('/')
    if node not in ('*', '**') and not _TOKEN.fullmatch(node):
        return f'{node!r} is not a node name (letters, digits and _, not starting with a digit)'
    tokens = namespace.split('/')[1:] if namespace.startswith('/') else namespace.split('/')
    for token in tokens if namespace else ():
        if not token:
            return 'repeated /'
        if token not in ('*', '**') and not _TOKEN.fullmatch(token):
            return f'{token!r} is not a namespace token (letters, digits and _, not starting with a digit)'
    return None


def _unique_pairs(mapping: _Mapping, entry: str | None) -> list[tuple[str, _Node]]:
    """The mapping's pairs with string keys, each key once (YAML keys are unique; PyYAML would keep
    the last silently, rcl merges both)."""
    seen: set[str] = set()
    pairs = []
    where = f'entry {entry!r}: ' if entry else ''
    for key, value in mapping.pairs:
        if not isinstance(key, _Scalar):
            raise _Refused(key.line, f'{where}a key that is a list or mapping')
        if key.style not in ("'", '"') and key.text == '':
            raise _Refused(key.line, f'{where}an empty key')
        if key.style not in ("'", '"') and key.tag != STR_TAG and type(_typed(key.text)) in (int, float):
            raise _Refused(key.line, f'{where}the key {key.text!r} is a number, not a name')
        if key.text in seen:
            raise _Refused(key.line, f'{where}the key {key.text!r} twice')
        seen.add(key.text)
        pairs.append((key.text, value))
    return pairs


def _parameters(mapping: _Mapping, entry: str, prefix: str = '') -> dict[str, ParameterValue]:
    """The parameters under ros__parameters, nested names flattened with '.'."""
    out: dict[str, ParameterValue] = {}
    for key, value in _unique_pairs(mapping, entry):
        name = f'{prefix}.{key}' if prefix else key
        if isinstance(value, _Mapping):
            if not value.pairs:
                raise _Refused(value.line, f'entry {entry!r}: parameter {name!r} is an empty mapping '
                                           '(no value)')
            out.update(_parameters(value, entry, name))
        elif isinstance(value, _Sequence):
            out[name] = _list(value, entry, name)
        else:
            out[name] = _value(value, entry, name)
    return out


def _value(scalar: _Scalar, entry: str, name: str) -> bool | int | float | str:
    if scalar.style not in ("'", '"') and scalar.text == '':
        raise _Refused(scalar.line, f'entry {entry!r}: parameter {name!r} has no value')
    if scalar.tag == STR_TAG or scalar.style in ("'", '"'):
        return scalar.text
    return _typed(scalar.text)


def _list(sequence: _Sequence, entry: str, name: str) -> list:
    if not sequence.items:
        raise _Refused(sequence.line, f'entry {entry!r}: parameter {name!r} is an empty list '
                                      '(a ROS list has a type)')
    values = []
    for item in sequence.items:
        if not isinstance(item, _Scalar):
            raise _Refused(item.line, f'entry {entry!r}: parameter {name!r} holds a list or mapping')
        values.append(_value(item, entry, name))
    types = sorted({type(v).__name__ for v in values})
    if len(types) > 1:
        raise _Refused(sequence.line, f'entry {entry!r}: parameter {name!r} mixes types '
                                      f'({", ".join(types)}): '
                                      'a ROS list holds one type')
    return values


def _typed(text: str) -> bool | int | float | str:
    """A plain scalar's value as rcl's get_value types it."""
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    integer = _strtoll(text)
    if integer is not None:
        return integer
    if text in _YAML_SPECIAL_FLOATS:
        return float(text.replace('.', '', 1))
    number = _strtod(text)
    return text if number is None else number


def _strtoll(text: str) -> int | None:
    """C's strtoll(text, &end, 0) when it reads all of ``text`` without overflow, else None."""
    match = _STRTOLL.fullmatch(text)
    if match is None:
        return None
    sign, hexadecimal, octal, decimal = match.groups()
    if hexadecimal is not None:
        value = int(hexadecimal, 16)
    elif octal is not None:
        value = int(octal, 8)
    else:
        value = int(decimal)
    value = -value if sign == '-' else value
    return value if _INT64[0] <= value <= _INT64[1] else None  # ERANGE: rcl tries a float


def _strtod(text: str) -> float | None:
    """C's strtod(text, &end) when it reads all of ``text`` without ERANGE, else None."""
    match = _STRTOD.fullmatch(text)
    if match is None:
        return None
    body = text.lstrip(_C_SPACE)
    negative = body.startswith('-')
    if match['nan'] is not None:
        return -math.nan if negative else math.nan
    if match['inf'] is not None:
        return -math.inf if negative else math.inf
    digits = body.lstrip('+-')
    try:
        value = float.fromhex(digits if 'p' in digits.lower() else digits + 'p0') if match['hex'] \
            else float(digits)
    except OverflowError:
        return None
    if math.isinf(value) or (abs(value) < sys.float_info.min and _inexact(digits, value)):
        return None  # overflow, or underflow with a loss: glibc's ERANGE, and rcl takes the string
    return -value if negative else value


def _inexact(digits: str, value: float) -> bool:
    """Whether a tiny result differs from the unsigned decimal or hexadecimal text it was read from."""
    hexadecimal = digits[:2].lower() == '0x'
    mantissa, _, exponent = digits[2:].lower().partition('p') if hexadecimal else \
        digits.lower().partition('e')
    whole, _, fraction = mantissa.partition('.')
    if value == 0.0:
        return (whole + fraction).strip('0') != ''  # no Fraction: 0e-999999999 would take forever
    base = 16 if hexadecimal else 10
    exact = Fraction(int(whole + fraction or '0', base), base ** len(fraction)) * \
        Fraction(2 if hexadecimal else 10) ** int(exponent or 0)
    return exact != Fraction(value)
