"""params_file: ROS 2 parameter files read as rcl reads them, with rclpy (rcl's parser and matching, in a
real Node started with --params-file) as the oracle on generated files, C's strtoll/strtod as the
oracle of the number rules, and hostile files refused with a ValueError naming the file."""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mecanum_ros_common.params_file import (
    MAX_BYTES,
    MAX_DEPTH,
    _strtod,
    _strtoll,
    _typed,
    entry_matches,
    fully_qualified,
    parameters_for,
    read_entries,
)

SETTINGS = settings(derandomize=True, deadline=None, max_examples=200)

FILE = """\
/**:
  ros__parameters:
    rate: 50
    gains: {kp: 0.5, ki: 0.1}
sim_node:
  ros__parameters:
    rate: 100
    names: [a, 'b']
/robot1:
  '*':
    ros__parameters:
      rate: 20
other_node:
  ros__parameters:
    rate: 1
/**/sim_node:
  ros__parameters:
    gains.kp: 0.7
"""


def test_the_matching_entries_apply_in_file_order_nested_names_flattened_with_dots():
    read = parameters_for(FILE, '/sim_node')
    assert read.parameters == {'rate': 100, 'gains.kp': 0.7, 'gains.ki': 0.1, 'names': ['a', 'b']}
    assert read.applied == ('/**', 'sim_node', '/**/sim_node')
    assert read.ignored == ('/robot1/*', 'other_node')
    robot1 = parameters_for(FILE, '/robot1/sim_node')
    assert robot1.parameters['rate'] == 20 and robot1.applied == ('/**', '/robot1/*', '/**/sim_node')


def test_a_wildcard_below_a_node_entry_overrides_it_as_in_rcl():
    text = 'sim_node:\n  ros__parameters: {rate: 100}\n/**:\n  ros__parameters: {rate: 50}\n'
    assert parameters_for(text, '/sim_node').parameters == {'rate': 50}


@pytest.mark.parametrize(('entry', 'node', 'matches'), [
    ('/**', '/a/b/n', True), ('/*', '/n', True), ('/*', '/a/n', False), ('n', '/n', True),
    ('n', '/a/n', False), ('/a/*', '/a/n', True), ('/a/*', '/a/b/n', False), ('/a/**', '/a/b/n', True),
    ('/**/n', '/n', True), ('/**/n', '/a/b/n', True), ('/**/n', '/a/m', False), ('a/n', '/a/n', True),
    ('/a/*/n', '/a/b/n', True), ('/a/*/n', '/a/n', False), ('/n', '/nn', False)])
def test_entry_names_match_as_in_rclpy_and_rclcpp(entry, node, matches):
    assert entry_matches(entry, node) is matches


def test_a_fully_qualified_name_from_name_and_namespace():
    assert fully_qualified('sim_node') == fully_qualified('sim_node', '') == '/sim_node'
    assert fully_qualified('sim_node', '/robot1/') == fully_qualified('sim_node', 'robot1') \
        == '/robot1/sim_node'


@pytest.mark.parametrize(('text', 'value'), [
    ('1', 1), ('-0x1F', -31), ('017', 15), ('08', 8.0), ('1e3', 1000.0), ('.5', 0.5), ('-.inf', -math.inf),
    ('yes', True), ('Off', False), ('y', True), ('~', '~'), ('null', 'null'), ('1_000', '1_000'),
    ('9223372036854775807', 2**63 - 1), ('9223372036854775808', 9.223372036854776e18), ('1e999', '1e999'),
    ('5e-324', '5e-324'), ('0.0e-999', 0.0), ('0x1.8p1', 3.0), ('0x', '0x'), ('abc', 'abc')])
def test_plain_scalars_are_typed_as_rcl_types_them(text, value):
    assert _typed(text) == value and type(_typed(text)) is type(value)


def test_quoted_or_str_tagged_scalars_are_strings():
    text = "n:\n  ros__parameters: {a: '1', b: \"yes\", c: !!str 2.5, d: ['1', '2']}\n"
    assert parameters_for(text, '/n').parameters == {'a': '1', 'b': 'yes', 'c': '2.5', 'd': ['1', '2']}


HOSTILE = {
    'not YAML': ('{', 'not YAML'),
    'not a mapping': ('[1, 2]', 'not a params file'),
    'empty': ('', 'empty'),
    'a value above ros__parameters': ('sim_node: 5', 'a value above'),
    'no ros__parameters': ('sim_node: {rate: 5}', "entry 'sim_node' has no ros__parameters"),
    'misspelt': ('sim_node: {ros__parametersX: {rate: 5}}', "'ros__parametersX' is not"),
    'ros__parameters not a mapping': ('sim_node: {ros__parameters: [1]}', 'not a mapping of parameters'),
    'mixed list': ('n: {ros__parameters: {a: [1, 2.5]}}', "parameter 'a' mixes types"),
    'empty list': ('n: {ros__parameters: {a: []}}', 'empty list'),
    'list of lists': ('n: {ros__parameters: {a: [[1]]}}', 'holds a list'),
    'no value': ('n: {ros__parameters: {a: }}', "parameter 'a' has no value"),
    'alias': ('n: {ros__parameters: {a: &x 1, b: *x}}', 'alias'),
    'numeric key': ('n: {ros__parameters: {1: 2}}', "key '1' is a number"),
    'list key': ('n: {ros__parameters: {[a]: 2}}', 'list or mapping'),
    'twice': ('n: {ros__parameters: {a: 1, a: 2}}', "key 'a' twice"),
    'bad node name': ('1n: {ros__parameters: {a: 1}}', 'not a node name'),
    'bad namespace': ('/a//n: {ros__parameters: {a: 1}}', 'repeated /'),
    'two documents': ('n: {ros__parameters: {a: 1}}\n---\nm: {ros__parameters: {a: 1}}', 'more than one'),
    'deep': ('n: {ros__parameters: ' + '{a: ' * (MAX_DEPTH + 2) + '1' + '}' * (MAX_DEPTH + 3),
             'nested deeper'),
}


@pytest.mark.parametrize('case', sorted(HOSTILE))
def test_a_hostile_file_is_a_value_error_naming_the_file_and_what(tmp_path, case):
    text, what = HOSTILE[case]
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=r'bad\.yaml') as refused:
        parameters_for(path, '/n')
    assert what in str(refused.value) and '\n' not in str(refused.value)


def test_a_huge_a_binary_or_a_missing_file_is_a_value_error(tmp_path):
    huge = tmp_path / 'huge.yaml'
    huge.write_text('n:\n  ros__parameters:\n' + '    # padding\n' * (MAX_BYTES // 12 + 1))
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'n: {ros__parameters: {a: \xff}}')
    for path, what in ((huge, 'over'), (binary, 'UTF-8'), (tmp_path / 'missing.yaml', 'FileNotFoundError'),
                       (tmp_path, 'IsADirectoryError')):
        with pytest.raises(ValueError, match=what):
            parameters_for(path, '/n')


YAMLISH = st.text(alphabet=' \n\t:-,[]{}\'"&*!#|>?%@`~ab01.e/_', max_size=80)


@SETTINGS
@given(st.one_of(YAMLISH, st.binary(max_size=60).map(lambda b: b.decode('latin-1')),
                 st.builds(lambda a, b: a + 'ros__parameters:' + b, YAMLISH, YAMLISH)))
def test_any_text_gives_parameters_or_one_value_error_never_another_exception(text):
    try:
        read = parameters_for(text, '/n', label='fuzz.yaml')
    except ValueError as exc:
        assert str(exc).startswith('fuzz.yaml: ')
    else:
        assert all(isinstance(name, str) for name in read.parameters)


# The oracle: rcl's own parser and rclpy's matching, in a Node started with --params-file.

NODES = ['/sim_node', '/ns/sim_node', '/a/b/sim_node', '/ns/other']
ENTRY_NAMES = ['/**', '/*', 'sim_node', '/sim_node', '/ns/sim_node', 'ns/sim_node', '/ns/*', '/ns/**',
               '/**/sim_node', '/a/*/sim_node', '/a/**', '/*/other', 'other', '/a/b/sim_node']
PLAIN = ['1', '-7', '0x1F', '017', '08', '1e3', '2.5', '-0.0', '.inf', '-.Inf', '.nan', 'nan', '1e999',
         '5e-324', '99999999999999999999', 'yes', 'off', 'Y', 'TRUE', '~', 'null', 'text', 'a.b', '1_0',
         '+3', '0x1p3', '.5', '5.']
SCALAR = st.one_of(
    st.sampled_from(PLAIN),
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=False, width=64).map(repr),
    st.sampled_from([*PLAIN, '', ' x ', 'it is']).map(lambda s: "'" + s + "'"))
PARAM_NAME = st.sampled_from(['rate', 'mass', 'y', 'on', 'gains', 'names'])


def _values(depth: int):
    leaf = st.one_of(SCALAR, st.lists(SCALAR, min_size=1, max_size=4).map(lambda v: '[' + ', '.join(v) + ']'))
    if depth == 0:
        return leaf
    nested = st.dictionaries(PARAM_NAME, _values(depth - 1), min_size=1, max_size=3)
    return st.one_of(leaf, nested)


def _yaml(mapping: dict, indent: int) -> str:
    lines = []
    for key, value in mapping.items():
        if isinstance(value, dict):
            lines.append(' ' * indent + f'{key}:')
            lines.append(_yaml(value, indent + 2))
        else:
            lines.append(' ' * indent + f'{key}: {value}')
    return '\n'.join(lines)


@st.composite
def params_files(draw) -> str:
    """A file of a few entries (some nested as ns: {node: ...}), overlapping names, rcl's value forms."""
    names = draw(st.lists(st.sampled_from(ENTRY_NAMES), min_size=1, max_size=5, unique=True))
    text = []
    for name in names:
        parameters = draw(st.dictionaries(PARAM_NAME, _values(2), min_size=1, max_size=4))
        key = f"'{name}'" if name.startswith('*') or '*' in name else name
        body = '  ros__parameters:\n' + _yaml(parameters, 4)
        text.append(f'{key}:\n{body}')
    if draw(st.booleans()):  # one nested entry: ns -> sim_node, rcl's joined name ns/sim_node
        parameters = draw(st.dictionaries(PARAM_NAME, _values(1), min_size=1, max_size=3))
        text.append("/ns_nested:\n  sim_node:\n    ros__parameters:\n" + _yaml(parameters, 6))
    return '\n'.join(text) + '\n'


@pytest.fixture(scope='module')
def rcl_context():
    rclpy = pytest.importorskip('rclpy')
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    yield context
    context.try_shutdown()


def rcl_parameters(context, text: str, node: str):
    """The overrides rcl gives the node ``node`` for ``text``, or None when rcl refuses the file."""
    from rclpy.node import Node

    namespace, _, name = node.rpartition('/')
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False) as stream:
        stream.write(text)
    try:
        ros_node = Node(name, namespace=namespace or '/', context=context, use_global_arguments=False,
                        cli_args=['--ros-args', '--params-file', stream.name],
                        start_parameter_services=False, enable_rosout=False)
    except Exception as exc:  # rclpy's RCLInvalidROSArgsError: rcl's parser refused the file
        assert 'params file' in str(exc), exc
        return None
    finally:
        os.unlink(stream.name)
    try:
        return {p: list(v.value) if isinstance(v.value, (list, tuple)) or type(v.value).__name__ == 'array'
                else v.value for p, v in ros_node._parameter_overrides.items()}
    finally:
        ros_node.destroy_node()


def _comparable(value):
    """Type and value, NaN equal to NaN (rcl keeps NaN)."""
    if isinstance(value, list):
        return [_comparable(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return ('float', 'nan')
    return (type(value).__name__, value)


@pytest.mark.ros
@settings(derandomize=True, deadline=None, max_examples=150)
@given(params_files(), st.sampled_from(NODES))
def test_the_reader_gives_every_node_what_rcl_gives_it(rcl_context, text, node):
    expected = rcl_parameters(rcl_context, text, node)
    try:
        got = parameters_for(text, node).parameters
    except ValueError as exc:
        # refused where rcl refuses; the generator makes none of the files only this reader refuses
        assert expected is None, f'refused what rcl takes: {exc}\n{text}'
        return
    assert expected is not None, f'took what rcl refuses:\n{text}'
    assert {k: _comparable(v) for k, v in got.items()} == {k: _comparable(v) for k, v in expected.items()}


# The number rules against C's own strtoll and strtod (rcl calls them).

LIBC = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True) if ctypes.util.find_library('c') else None
NUMBERISH = st.text(alphabet='0123456789+-.eExXpPabcfinINFtyAN _()', min_size=1, max_size=24)


def _c_number(function: str, text: str):
    """What libc's function reads from ``text`` when it reads all of it without ERANGE, else None."""
    raw = text.encode()
    end = ctypes.c_char_p()
    ctypes.set_errno(0)
    if function == 'strtoll':
        LIBC.strtoll.restype = ctypes.c_longlong
        LIBC.strtoll.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p), ctypes.c_int]
        value = LIBC.strtoll(raw, ctypes.byref(end), 0)
    else:
        LIBC.strtod.restype = ctypes.c_double
        LIBC.strtod.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
        value = LIBC.strtod(raw, ctypes.byref(end))
    consumed = len(raw) - len(end.value or b'')
    return value if ctypes.get_errno() == 0 and consumed == len(raw) and raw else None


@pytest.mark.skipif(LIBC is None, reason='no C library to compare with')
@SETTINGS
@given(st.one_of(NUMBERISH, st.floats().map(repr), st.integers(-(2**66), 2**66).map(hex),
                 st.sampled_from(['0x', '08', '1e', '5e-324', '1e-310', '2.2250738585072014e-308', 'nan(12)',
                                  'infinity', '0x1p-1074', '0x.8', '1.', ' 5', '0.0e-999', '-0'])))
def test_integers_and_floats_are_read_as_strtoll_and_strtod_read_them(text):
    assume('\x00' not in text)
    assert _strtoll(text) == _c_number('strtoll', text)
    c_value, value = _c_number('strtod', text), _strtod(text)
    assert (c_value is None) == (value is None), (text, c_value, value)
    if value is not None:
        assert (math.isnan(c_value) and math.isnan(value)) or c_value == value, (text, c_value, value)


def test_read_entries_keeps_an_entry_met_twice_at_its_first_place():
    text = ('/ns/n:\n  ros__parameters: {a: 1}\nother:\n  ros__parameters: {a: 2}\n'
            '/ns:\n  n:\n    ros__parameters: {b: 3}\n')
    assert read_entries(text) == {'/ns/n': {'a': 1, 'b': 3}, 'other': {'a': 2}}


def test_a_bare_mapping_is_every_nodes_parameters_only_when_asked(tmp_path):
    path = tmp_path / 'flat.yaml'
    path.write_text('body_names: [a, b]\nrate: 5\n')
    assert parameters_for(path, '/x', bare_mapping=True).parameters == {'body_names': ['a', 'b'], 'rate': 5}
    with pytest.raises(ValueError, match='a value above ros__parameters'):
        parameters_for(path, '/x')
    assert Path(path).exists()
