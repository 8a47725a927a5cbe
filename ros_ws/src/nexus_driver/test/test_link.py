"""The driver's pure link core: handshake, safety rules, scheduling, counters, backoff, garbage."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from nexus_driver.link import CountUnwrapper, Link, LinkConfig, LinkState
from nexus_driver.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Feedback,
    FrameDecoder,
    Hello,
    Nak,
    NakError,
    SetStream,
    SetWheelSpeeds,
    StatusFlag,
    Version,
    encode_frame,
)

VERSION = Version((1, 0, 0), PROTOCOL_VERSION, 768)


def decode(frames: list[bytes]) -> list:
    decoder = FrameDecoder()
    return [f.message for data in frames for f in decoder.feed(data)]


def feedback(t_ms: int, counts=(0, 0, 0, 0), status=StatusFlag.NONE) -> Feedback:
    return Feedback(t_ms, counts, (0.0, 0.0, 0.0, 0.0), 12300, status)


def ready_link(now: float = 0.0, **config) -> tuple[Link, list]:
    link = Link(LinkConfig(**config))
    sent = decode(link.connected(now))
    sent += decode(link.receive(encode_frame(VERSION, 0), now))
    assert link.state is LinkState.READY
    return link, sent


def test_nothing_but_hello_before_the_version_check():
    link = Link()
    assert link.connect_due(0.0)
    link.set_command([5.0] * 4, 0.0)
    sent = decode(link.connected(0.0))
    for k in range(1, 100):  # a board that never answers
        sent += decode(link.poll(k * 0.01))
    assert sent and all(isinstance(m, Hello) for m in sent)
    assert link.state is LinkState.HANDSHAKE
    assert len(sent) == 1 + math.floor(0.99 / link.config.hello_interval)  # retried at its interval


def test_handshake_asks_for_the_stream_and_the_first_command_is_zero():
    link = Link(LinkConfig(feedback_period_ms=10))
    link.connected(0.0)
    link.set_command([5.0, 5.0, 5.0, 5.0], 0.0)
    sent = decode(link.receive(encode_frame(VERSION, 0), 0.001))
    assert sent == [SetStream(10), SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))]
    sent = decode(link.poll(0.001 + link.config.command_period))
    assert sent == [SetWheelSpeeds((5.0, 5.0, 5.0, 5.0))]
    assert link.board_version == VERSION


def test_wrong_protocol_version_latches_an_error_and_never_moves():
    link = Link()
    link.connected(0.0)
    link.set_command([5.0] * 4, 0.0)
    other = Version((9, 0, 0), PROTOCOL_VERSION + 1, 768)
    sent = decode(link.receive(encode_frame(other, 0, version=PROTOCOL_VERSION + 1), 0.01))
    assert link.state is LinkState.VERSION_MISMATCH
    assert link.board_version == other  # read from the foreign frame: HELLO/VERSION never change
    for k in range(2, 1000):
        now = k * 0.01
        link.set_command([5.0] * 4, now)
        sent += decode(link.poll(now))
        sent += decode(link.receive(encode_frame(feedback(k), k % 256, version=PROTOCOL_VERSION + 1), now))
    assert all(isinstance(m, Hello) for m in sent)  # slow HELLOs only, in case it gets reflashed
    assert link.counters.version_mismatches == 1 and link.counters.commands_sent == 0
    assert any(level == 'error' and 'protocol version' in text for level, text in link.events)


def test_version_field_mismatch_inside_a_frame_of_our_version_is_refused_too():
    link = Link()
    link.connected(0.0)
    link.receive(encode_frame(Version((1, 0, 0), PROTOCOL_VERSION + 2, 768), 0), 0.0)
    assert link.state is LinkState.VERSION_MISMATCH
    link.receive(encode_frame(VERSION, 1), 0.0)  # a later "right" answer does not unlatch it
    assert link.state is LinkState.VERSION_MISMATCH


def test_a_board_without_counts_per_turn_is_latched_counted_once_and_never_driven():
    link = Link()
    link.connected(0.0)
    link.set_command([5.0] * 4, 0.0)
    sent = decode(link.receive(encode_frame(Version((1, 0, 0), PROTOCOL_VERSION, 0), 0), 0.01))
    assert link.state is LinkState.VERSION_MISMATCH
    for k in range(2, 300):
        now = k * 0.01
        link.set_command([5.0] * 4, now)
        sent += decode(link.poll(now))
        sent += decode(link.receive(encode_frame(Version((1, 0, 0), PROTOCOL_VERSION, 0), k % 256), now))
    assert all(isinstance(m, Hello) for m in sent)
    assert link.counters.version_mismatches == 1 and link.counters.commands_sent == 0
    assert any(level == 'error' and 'counts per turn' in text for level, text in link.events)


def test_stale_nan_and_shutdown_commands_go_out_as_zero():
    link, _ = ready_link(cmd_timeout=0.1, command_period=0.02, feedback_timeout=10.0)
    t = 0.02
    link.set_command([1.0, 2.0, 3.0, 4.0], t)
    assert decode(link.poll(t)) == [SetWheelSpeeds((1.0, 2.0, 3.0, 4.0))]
    assert decode(link.poll(t + 0.09)) == [SetWheelSpeeds((1.0, 2.0, 3.0, 4.0))]
    assert decode(link.poll(t + 0.12)) == [SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))]  # stale
    assert link.counters.stale_commands == 1
    assert not link.set_command([1.0, math.nan, 0.0, 0.0], t + 0.13)
    assert not link.set_command([1.0, 2.0], t + 0.13)
    assert decode(link.poll(t + 0.14)) == [SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))]
    assert link.counters.rejected_commands == 2
    link.set_command([1.0, 1.0, 1.0, 1.0], t + 0.15)
    assert decode(link.shutdown(t + 0.15)) == [SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))]


def test_commands_keep_a_fixed_rate_with_increasing_sequence_numbers():
    link = Link(LinkConfig(command_period=0.01, feedback_timeout=10.0))
    decoder = FrameDecoder()
    frames = [f for d in link.connected(0.0) for f in decoder.feed(d)]
    frames += [f for d in link.receive(encode_frame(VERSION, 0), 0.0) for f in decoder.feed(d)]
    for k in range(1, 1001):  # 1 s polled at 1 kHz
        frames += [f for d in link.poll(k * 0.001) for f in decoder.feed(d)]
    commands = [f for f in frames if isinstance(f.message, SetWheelSpeeds)]
    assert 100 <= len(commands) <= 101
    seqs = [f.seq for f in frames]
    assert seqs == [k % 256 for k in range(len(seqs))]
    # After a stall, missed ticks are skipped, not sent in a burst.
    assert len(decode(link.poll(5.0))) == 1


def test_a_silent_board_is_handshaken_again_and_the_next_command_is_zero():
    link, _ = ready_link(feedback_timeout=0.3)
    link.set_command([2.0] * 4, 0.0)
    sent = []
    for k in range(1, 40):
        link.set_command([2.0] * 4, k * 0.01)
        sent += decode(link.poll(k * 0.01))
    assert Hello() in sent and link.state is LinkState.HANDSHAKE
    assert link.counters.feedback_timeouts == 1
    sent = decode(link.receive(encode_frame(VERSION, 1), 0.5))
    assert sent[-1] == SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))


def test_booted_flag_means_the_board_rebooted_and_triggers_a_new_handshake():
    link, _ = ready_link()
    link.receive(encode_frame(feedback(100, (50, 50, 50, 50)), 1), 0.1)
    sent = decode(link.receive(encode_frame(feedback(5, status=StatusFlag.BOOTED | StatusFlag.WATCHDOG), 0),
                               0.2))
    assert sent == [Hello()] and link.state is LinkState.HANDSHAKE
    assert link.counters.board_reboots == 1
    link.receive(encode_frame(VERSION, 1), 0.25)
    link.receive(encode_frame(feedback(30, (3, 3, 3, 3)), 2), 0.3)
    link.receive(encode_frame(feedback(40, (7, 7, 7, 7)), 3), 0.31)
    # Positions continue across the reboot instead of jumping back to the board's new zero.
    assert link.last_feedback.counts == (54, 54, 54, 54)


def test_nak_not_ready_means_the_board_rebooted_and_triggers_a_new_handshake():
    link, _ = ready_link()
    sent = decode(link.receive(encode_frame(Nak(7, NakError.NOT_READY), 1), 0.1))
    assert sent == [Hello()] and link.state is LinkState.HANDSHAKE
    assert link.counters.board_reboots == 1
    sent = decode(link.receive(encode_frame(VERSION, 2), 0.2))
    assert sent[-1] == SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))


def test_counters_for_acks_naks_watchdog_trips_and_dropped_frames():
    link, _ = ready_link()
    link.receive(encode_frame(Ack(3), 1), 0.01)
    link.receive(encode_frame(Nak(4, NakError.VALUE_OUT_OF_RANGE), 2), 0.01)
    link.receive(encode_frame(feedback(10), 3), 0.02)
    link.receive(encode_frame(feedback(20, status=StatusFlag.WATCHDOG), 7), 0.03)  # 3 frames lost
    link.receive(encode_frame(feedback(30, status=StatusFlag.WATCHDOG), 8), 0.04)
    link.receive(encode_frame(feedback(40), 9), 0.05)
    link.receive(encode_frame(feedback(50, status=StatusFlag.WATCHDOG), 10), 0.06)
    c = link.counters
    assert (c.acks, c.naks, c.dropped_frames, c.watchdog_trips) == (1, 1, 3, 2)


def test_against_the_emulated_board_no_frame_counts_as_dropped():
    """ACKs and FEEDBACKs share the board's sequence numbers: a clean link drops nothing."""
    from nexus_driver.emulator import Board, make_vehicle

    board, link = Board(make_vehicle()), Link(LinkConfig())
    out = link.connected(0.0)
    for k in range(2000):  # 2 s of board time, 1 ms steps
        t = k * 0.001
        link.set_command([1.0] * 4, t)
        replies = (board.receive(b''.join(out), t) if out else []) + board.advance(t)
        out = [frame for reply in replies for frame in link.receive(reply, t)] + link.poll(t)
    assert link.state is LinkState.READY
    assert link.counters.acks > 50 and len(link.feedback) > 50
    assert link.counters.dropped_frames == 0


def test_after_a_silence_the_counts_go_on_unless_the_board_restarted_them():
    link, _ = ready_link()  # 768 counts per turn: at most ~2750 counts/s at 15 rad/s
    link.receive(encode_frame(feedback(10, counts=(5000, -5000, 5000, 2**32 - 5)), 1), 0.1)
    assert link.last_feedback.counts == (5000, -5000, 5000, -5)
    link.poll(0.5)  # 0.4 s without a frame (> feedback_timeout): HELLO again
    assert link.state is LinkState.HANDSHAKE
    link.receive(encode_frame(VERSION, 2), 0.55)
    link.receive(encode_frame(feedback(20, counts=(5400, -5400, 5000, 20)), 3), 0.6)
    assert link.last_feedback.counts == (5400, -5400, 5000, 20)  # turns made while silent are kept
    assert link.last_feedback.board_time == 0.02  # the board clock goes on too
    assert link.counters.board_reboots == 0
    # a second silence after which the board counts from zero: a reboot nobody saw, no jump
    link.poll(1.0)
    link.receive(encode_frame(VERSION, 0), 1.05)
    link.receive(encode_frame(feedback(5, counts=(3, 0, 0, 0)), 1), 1.1)
    assert link.last_feedback.counts == (5400, -5400, 5000, 20)
    link.receive(encode_frame(feedback(15, counts=(13, -10, 0, 0)), 2), 1.12)
    assert link.last_feedback.counts == (5410, -5410, 5000, 20)
    assert link.counters.board_reboots == 1


def test_reconnect_backoff_doubles_up_to_its_cap_and_resets_on_success():
    link = Link(LinkConfig(backoff_initial=0.1, backoff_max=0.5))
    now, waits = 0.0, []
    for _ in range(6):
        assert link.connect_due(now)
        link.connect_failed(now)
        due = link.next_deadline(now)
        assert not link.connect_due(due - 1e-6)
        waits.append(round(due - now, 9))
        now = due
    assert waits == [0.1, 0.2, 0.4, 0.5, 0.5, 0.5]
    link.connected(now)
    link.receive(encode_frame(VERSION, 0), now)
    link.disconnected(now + 1.0, 'unplugged')
    assert link.state is LinkState.DISCONNECTED and link.next_deadline(now + 1.0) == pytest.approx(now + 1.1)
    assert link.counters.disconnects == 1
    assert link.shutdown(now + 1.0) == []  # no board to talk to


@given(st.lists(st.integers(-(2**31), 2**31 - 1), min_size=1, max_size=50),
       st.integers(-(2**31), 2**31 - 1))
def test_count_unwrapper_follows_any_path_of_small_steps(steps, start):
    unwrapper = CountUnwrapper()
    true = start
    unwrapper.update(start)
    base = unwrapper.total
    for step in steps:
        step = step % (2**30) - 2**29  # steps smaller than half the range
        true += step
        raw = ((true + 2**31) % 2**32) - 2**31  # what the int32 field carries
        assert unwrapper.update(raw) - base == true - start


def test_one_mib_of_garbage_into_the_driver_decoder():
    rng = random.Random(4)
    link, _ = ready_link(feedback_timeout=1e9)
    stream = bytearray()
    good = 0
    while len(stream) < 1 << 20:
        chunk = rng.randbytes(rng.randrange(1, 400))
        if FrameDecoder().feed(chunk + b'\x00'):
            continue  # a CRC-valid frame by chance (about 1 in 65536 blocks)
        stream += chunk + b'\x00' + encode_frame(feedback(good % 65536, (good, 0, 0, 0)), good % 256)
        good += 1
    replies = []
    for start in range(0, len(stream), 997):  # odd-sized reads split frames everywhere
        replies += link.receive(bytes(stream[start:start + 997]), 1.0)
    assert replies == []  # the driver never answers board frames, garbage or not
    samples = list(link.feedback)
    assert len(samples) == min(good, link.feedback.maxlen)
    assert link.last_feedback.counts[0] == good - 1
    errors = link.decoder_counters()
    assert errors['crc_errors'] + errors['framing_errors'] + errors['oversize'] > 1000
    assert errors['resyncs'] == good
    assert link.counters.dropped_frames == 0
