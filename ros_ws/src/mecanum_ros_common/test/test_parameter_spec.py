"""ParameterSpec: a value is refused by name unless its range and check take it; the README table
has one row per spec with its default."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_ros_common.parameter_spec import (
    ParameterSpec,
    check_values,
    defaults,
    distinct_names,
    markdown_table,
    one_of,
    positive,
    replaced,
    signs,
    variances,
)
from mecanum_ros_common.ranges import Range

SETTINGS = settings(derandomize=True, deadline=None, max_examples=200)
RATE = ParameterSpec('rate', 50.0, 'a rate (Hz)', Range(1.0, 1000.0, 'Hz'))
ANGLES = ParameterSpec('angles', [0.5] * 4, 'per element', Range(0.1, 3.0, 'rad', per_element=True))
SPECS = [RATE, ANGLES, ParameterSpec('names', ['a', 'b'], 'names', check=distinct_names(2)),
         ParameterSpec('mode', 'x', 'x or y', read_only=True, check=one_of('x', 'y'))]


@SETTINGS
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_a_value_outside_the_range_is_refused_by_name_inside_taken(value):
    if math.isfinite(value) and 1.0 <= value <= 1000.0:
        RATE.validate(value)
    else:
        with pytest.raises(ValueError, match='rate'):
            RATE.validate(value)


@SETTINGS
@given(st.lists(st.floats(0.1, 3.0), min_size=4, max_size=4), st.integers(0, 3),
       st.one_of(st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not 0.1 <= v <= 3.0),
                 st.text(), st.none()))
def test_one_bad_element_refuses_a_ranged_list(values, index, bad):
    ANGLES.validate(values)
    values[index] = bad
    with pytest.raises(ValueError, match='angles'):
        ANGLES.validate(values)


@SETTINGS
@given(st.lists(st.sampled_from(['a', 'b', 'c']), max_size=4))
def test_names_must_be_distinct_and_counted(names):
    if len(names) == 2 and len(set(names)) == 2:
        check_values(SPECS, {'names': names})
    else:
        with pytest.raises(ValueError, match='names'):
            check_values(SPECS, {'names': names})


@SETTINGS
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7))
def test_variances_are_six_finite_non_negative_values(values):
    good = len(values) == 6 and all(math.isfinite(v) and v >= 0 for v in values)
    if good:
        variances(6)('cov', values)
    else:
        with pytest.raises(ValueError, match='cov'):
            variances(6)('cov', values)


@SETTINGS
@given(st.lists(st.integers(-3, 3), max_size=5))
def test_signs_are_four_plus_or_minus_ones(values):
    if len(values) == 4 and all(v in (-1, 1) for v in values):
        signs(4)('wheel_signs', values)
    else:
        with pytest.raises(ValueError, match='wheel_signs'):
            signs(4)('wheel_signs', values)


def test_positive_one_of_and_names_without_a_spec():
    with pytest.raises(ValueError, match='cmd_timeout'):
        positive('cmd_timeout', 0.0)
    with pytest.raises(ValueError, match="'x', 'y'"):
        check_values(SPECS, {'mode': 'z'})
    check_values(SPECS, {'use_sim_time': True})  # not a spec of these: not judged here


def test_the_table_has_one_row_per_spec_with_its_default_and_range():
    rows = markdown_table(SPECS).splitlines()
    assert len(rows) == 2 + len(SPECS)
    assert rows[2] == '| `rate` | float | `50.0` | 1 .. 1000 Hz |  | a rate (Hz) |'
    assert rows[4].startswith("| `names` | str[] | `['a', 'b']` |")
    assert '| yes |' in rows[5]


def test_replaced_changes_named_fields_only():
    changed = replaced(SPECS, rate={'read_only': True})
    assert changed[0].read_only and not SPECS[0].read_only
    assert changed[1:] == SPECS[1:]
    assert defaults(changed) == defaults(SPECS)
