"""Reading a run from a bag: unusable messages are left out and counted, never used."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from calibration_runs import JOINTS, START_NS, joint_message
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from mecanum_calibration.bag_input import BagMessage, read_recording, write_bag

BAD_KINDS = ('nan', 'inf', 'joint missing', 'too few values', 'duty beyond 1', 'stamp repeated')


def _message(topic: str, t: float, field: str, values, names=JOINTS) -> BagMessage:
    stamp = START_NS + round(t * 1e9)
    return BagMessage(topic, 'sensor_msgs/msg/JointState', stamp,
                      serialize_message(joint_message(START_NS / 1e9 + t, field, values, names)))


def _bad(kind: str, t: float) -> tuple[str, BagMessage]:
    """A bad message of ``kind`` at ``t`` and the topic it should be counted on."""
    if kind in ('nan', 'inf'):
        return 'joint_states', _message('/joint_states', t, 'position', [0.0, float(kind), 0.0, 0.0])
    if kind == 'joint missing':
        return 'joint_states', _message('/joint_states', t, 'position', [0.0] * 3, JOINTS[:3])
    if kind == 'too few values':
        return 'wheel_duty', _message('/wheel_duty', t, 'effort', [0.1] * 3)
    if kind == 'duty beyond 1':
        return 'wheel_duty', _message('/wheel_duty', t, 'effort', [0.1, -1.5, 0.0, 0.0])
    return 'joint_states', _message('/joint_states', 0.0, 'position', [9.0] * 4)  # stamp repeated


@settings(max_examples=10)
@given(st.lists(st.tuples(st.sampled_from(BAD_KINDS), st.integers(1, 48)), max_size=8))
def test_bad_messages_are_counted_and_never_used(bad):
    good = []
    for k in range(50):
        good.append(_message('/joint_states', k * 0.01, 'position', [0.01 * k] * 4))
        good.append(_message('/wheel_duty', k * 0.01, 'effort', [0.2] * 4))
    expected: dict[str, int] = {}
    extra = []
    for kind, k in bad:
        topic, message = _bad(kind, k * 0.01 + 0.005)  # between the good samples
        expected[topic] = expected.get(topic, 0) + 1
        extra.append(message)
    with tempfile.TemporaryDirectory() as folder:
        path = write_bag(Path(folder) / 'bag', sorted(good + extra, key=lambda m: m.stamp_ns))
        recording = read_recording(path)
    counted: dict[str, int] = {}
    for (topic, _), count in recording.rejected.items():
        counted[topic] = counted.get(topic, 0) + count
    assert counted == expected
    assert len(recording.t) == 50 and np.all(np.isfinite(recording.angles))
    np.testing.assert_allclose(recording.angles[:, 0], 0.01 * np.arange(50))
    assert np.all(np.abs(recording.commands) <= 1.0) and recording.commands.shape == (50, 4)
    assert math.isclose(recording.t[-1], 0.49, abs_tol=1e-6)  # header stamps as float seconds


def test_a_run_stamped_from_a_clock_that_starts_at_zero_keeps_its_first_sample_and_all_after():
    """sim_node's first joint_states is stamped 0 (its clock starts there): that zero is a time,
    not 'unstamped' (taking the receive time for it rejected every later sample as earlier)."""
    messages = []
    for k in range(50):
        for topic, field, values in (('/joint_states', 'position', [0.01 * k] * 4),
                                     ('/wheel_duty', 'effort', [0.2] * 4)):
            msg = joint_message(k * 0.01, field, values, JOINTS)
            messages.append(BagMessage(topic, 'sensor_msgs/msg/JointState', START_NS + k * 10_000_000,
                                       serialize_message(msg)))
    with tempfile.TemporaryDirectory() as folder:
        recording = read_recording(write_bag(Path(folder) / 'bag', messages))
    assert not recording.rejected
    assert len(recording.t) == 50
    np.testing.assert_allclose(recording.t, 0.01 * np.arange(50), atol=1e-9)


@settings(max_examples=10)
@given(st.floats(0.0, 2.0), st.lists(st.floats(-0.5, 0.5), min_size=20, max_size=20))
def test_the_duty_the_board_acked_is_the_input_not_the_one_asked_for(lag, duties):
    """Against the board the requested wheel_duty acts later than its stamp (driver_node's command
    tick, the link, a loaded host: up to seconds); driver_node's wheel_duty_applied says what the
    board obeyed and when. Where the bag holds it, it is the input, whatever the lag."""
    messages = []
    for k in range(60):
        messages.append(_message('/joint_states', k * 0.02, 'position', [0.01 * k] * 4))
    for k, duty in enumerate(duties):
        messages.append(_message('/wheel_duty', k * 0.05, 'effort', [duty] * 4))
        messages.append(_message('/wheel_duty_applied', k * 0.05 + lag + 0.001, 'effort',
                                 [duty, -duty, duty, 0.0]))
    messages.sort(key=lambda m: m.stamp_ns)
    with tempfile.TemporaryDirectory() as folder:
        recording = read_recording(write_bag(Path(folder) / 'bag', messages))
    np.testing.assert_allclose(recording.command_t, 0.05 * np.arange(20) + lag + 0.001, atol=1e-6)
    np.testing.assert_allclose(recording.commands, [[d, -d, d, 0.0] for d in duties])
