"""joint_states stamps from the board's sample times (feedback.SampleClock)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nexus_driver.feedback import SampleClock

PERIOD = 0.02  # s, the board's FEEDBACK stream


def read_times(board: np.ndarray, arrival: float, busy: list[tuple[float, float]]) -> np.ndarray:
    """When a host reads the frames sent at ``board`` times that reach it ``arrival`` s later in
    board-to-host time: a frame arriving while its thread is busy is read when that ends."""
    received = board + arrival
    for start, length in busy:
        inside = (received >= start) & (received < start + length)
        received[inside] = start + length
    return received


@given(st.floats(-1e3, 1e9), st.floats(0.0005, 0.01),
       st.lists(st.tuples(st.floats(0.2, 2.0), st.floats(0.001, 0.3)), min_size=1, max_size=20))
def test_frames_read_late_or_in_bursts_keep_the_boards_spacing(offset, latency, pauses):
    """A host that reads some frames late (its thread descheduled for up to 0.3 s: a gap, then a
    burst of the frames that piled up) stamps every sample board time + offset + the link's
    latency, not the times it read them: the stamps keep the board's even spacing."""
    busy, t = [], offset + latency
    for gap, length in pauses:  # at least 0.2 s of frames read on time before each pause
        busy.append((t + gap, length))
        t += gap + length
    board = np.arange(0.0, t - offset + 0.5, PERIOD)
    received = read_times(board, offset + latency, busy)
    clock = SampleClock()
    stamps = np.array([clock.stamp(b, r) for b, r in zip(board, received, strict=True)])
    assert stamps - board == pytest.approx(np.full(len(board), offset + latency), abs=1e-6)


@given(st.lists(st.tuples(st.floats(0.001, 0.1), st.floats(0.0, 1.0)), min_size=2, max_size=200))
def test_stamps_strictly_increase_whatever_the_latencies(steps):
    clock, board, last, received = SampleClock(), 0.0, None, 0.0
    for period, latency in steps:
        board += period
        received = max(received, board + 5.0 + latency)  # frames are read in order
        stamp = clock.stamp(board, received)
        assert last is None or stamp > last
        assert stamp <= received + 1e-6 * len(steps)  # never after it was read (but the µs nudges)
        last = stamp


def test_a_board_time_that_goes_back_starts_the_mapping_again():
    """A rebooted board counts its time from zero: the new samples map with the new offset."""
    clock = SampleClock()
    for k in range(100):
        clock.stamp(10.0 + k * PERIOD, 1000.0 + k * PERIOD)
    assert clock.stamp(0.0, 1003.0) == pytest.approx(1003.0)
    assert clock.stamp(PERIOD, 1003.0 + PERIOD) == pytest.approx(1003.0 + PERIOD)


@given(st.lists(st.tuples(st.integers(5, 300), st.floats(0.0, 0.5)), min_size=1, max_size=10),
       st.floats(0.0005, 0.01))
def test_a_board_clock_that_skips_stretches_the_stamps_but_never_makes_a_gap(skips, latency):
    """The emulator skips a long stall of its own process: its board time falls behind the host's
    at once. The stamps follow within a moment, their spacing at most doubled, never with a gap
    (the identification refuses a record with one), and never later than the frame was read."""
    board, received, behind, skipped_at = [], [], 0.0, []
    for frames, skip in skips:
        for _ in range(frames):
            board.append(len(board) * PERIOD)
            received.append(board[-1] + 100.0 + latency + behind)
        behind += skip
        skipped_at.append(len(board) * PERIOD)
    clock, stamps, commands = SampleClock(), [], []
    for b, r in zip(board, received, strict=True):
        stamps.append(clock.stamp(b, r))
        # a command that reached the board right at this sample, sent when the host's clock said so
        commands.append(clock.host_stamp(r - latency))
    stamps = np.array(stamps)
    assert np.all(np.diff(stamps) > 0)
    assert np.max(np.diff(stamps)) <= PERIOD * (1.0 + clock.max_rise) + 1e-9
    assert np.all(stamps <= np.array(received) + 1e-9)
    # ... lands on the stamp of that sample (less the link latency the stamps carry), once the
    # clock has seen the skip for now_window
    settled = [not any(0.0 <= b - t < clock.now_window for t in skipped_at) for b in board]
    np.testing.assert_allclose(np.array(commands)[settled], (stamps - latency)[settled], atol=1e-6)
