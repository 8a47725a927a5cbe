"""Stamps to seconds and back; a diagnostics array from a status and its values."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_ros_common.diagnostics import WARN, diagnostic_array
from mecanum_ros_common.stamps import stamp_from_seconds, stamp_seconds


@settings(derandomize=True, deadline=None, max_examples=300)
@given(st.floats(0.0, 1e9))
def test_seconds_to_a_stamp_and_back(seconds):
    stamp = stamp_from_seconds(seconds)
    assert 0 <= stamp.nanosec <= 999_999_999  # never a full second in the nanoseconds
    assert abs(stamp_seconds(stamp) - seconds) <= 1e-9 + seconds * 1e-15


def test_the_array_holds_one_status_with_string_values():
    array = diagnostic_array(stamp_from_seconds(2.5), '/n: what', 'hw', WARN, 'careful', {'a': 1, 'b': 'x'})
    assert (array.header.stamp.sec, array.header.stamp.nanosec) == (2, 500_000_000)
    [status] = array.status
    assert (status.name, status.hardware_id, status.message) == ('/n: what', 'hw', 'careful')
    assert status.level == WARN
    assert [(v.key, v.value) for v in status.values] == [('a', '1'), ('b', 'x')]
