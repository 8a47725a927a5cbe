"""The driver's pure link core: handshake, safety rules, scheduling, counters, backoff, garbage."""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mecanum_kinematics.command import StopLimits
from mecanum_kinematics.gains import payload_gains
from mecanum_kinematics.geometry import MecanumGeometry
from nexus_driver.firmware_model import COUNTS_PER_TURN, DEFAULT_GAINS, FIRMWARE_VERSION
from nexus_driver.link import CountUnwrapper, Link, LinkConfig, LinkState, StopConfig
from nexus_driver.node import board_gains
from nexus_driver.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Feedback,
    FrameDecoder,
    Hello,
    Nak,
    NakError,
    SetPid,
    SetPwm,
    SetStream,
    SetWheelSpeeds,
    StatusFlag,
    Version,
    encode_frame,
)

VERSION = Version(FIRMWARE_VERSION, PROTOCOL_VERSION, COUNTS_PER_TURN)  # the real firmware's answer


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
    other = replace(VERSION, firmware_version=(9, 0, 0), protocol_version=PROTOCOL_VERSION + 1)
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
    link.receive(encode_frame(replace(VERSION, protocol_version=PROTOCOL_VERSION + 2), 0), 0.0)
    assert link.state is LinkState.VERSION_MISMATCH
    link.receive(encode_frame(VERSION, 1), 0.0)  # a later "right" answer does not unlatch it
    assert link.state is LinkState.VERSION_MISMATCH


def test_a_board_without_counts_per_turn_is_latched_counted_once_and_never_driven():
    link = Link()
    link.connected(0.0)
    link.set_command([5.0] * 4, 0.0)
    sent = decode(link.receive(encode_frame(replace(VERSION, counts_per_turn=0), 0), 0.01))
    assert link.state is LinkState.VERSION_MISMATCH
    for k in range(2, 300):
        now = k * 0.01
        link.set_command([5.0] * 4, now)
        sent += decode(link.poll(now))
        sent += decode(link.receive(encode_frame(replace(VERSION, counts_per_turn=0), k % 256), now))
    assert all(isinstance(m, Hello) for m in sent)
    assert link.counters.version_mismatches == 1 and link.counters.commands_sent == 0
    assert any(level == 'error' and 'counts per turn' in text for level, text in link.events)


ZERO = SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))
duties = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 4)
GEOMETRY = MecanumGeometry()
PERIOD = 0.02
wheel_speeds = st.tuples(*[st.floats(-12.0, 12.0, allow_nan=False)] * 4)
STOP_REASONS = ('stale', 'nan', 'wrong length', 'rejected', 'close')


def start_stop(link: Link, how: str, t: float) -> float:
    """Make the link stop as ``how`` says; returns the time of the first poll after."""
    if how == 'stale':
        return t + link.config.cmd_timeout + 0.001
    if how == 'nan':
        assert not link.set_command([1.0, math.nan, 0.0, 0.0], t)
    elif how == 'wrong length':
        assert not link.set_command([1.0, 2.0], t)
    elif how == 'rejected':
        link.reject_command(t)
    else:
        link.close()
    return t + PERIOD


def poll_stop(link: Link, t: float, seconds: float = 8.0) -> list:
    """Everything the link sends, polled every period from ``t`` on, for ``seconds``."""
    sent = []
    for k in range(round(seconds / PERIOD)):
        sent += decode(link.poll(t + k * PERIOD))
    return sent


def check_wheel_stop(start, set_points, limits: StopLimits, signs=(1, 1, 1, 1)) -> None:
    """Speed set points of a stop from ``start`` (rad/s, board order): no wheel reverses or speeds
    up, the body twist they make decelerates within the limits (mrad/s on the wire), and they end
    at zero."""
    wheels = np.array([start, *set_points]) * np.asarray(signs, dtype=float)
    assert np.all(wheels * np.sign(wheels[0]) >= 0.0), 'a wheel reversed'
    assert np.all(np.diff(np.abs(wheels), axis=0) <= 1e-12), 'a wheel sped up'
    assert np.all(wheels[-1] == 0.0)
    twists = GEOMETRY.forward(wheels)
    change = np.diff(twists, axis=0)
    quantum = GEOMETRY.wheel_radius * 2e-3  # two wheels' rounding to 1 mrad/s
    assert np.all(np.hypot(change[:, 0], change[:, 1]) <= limits.linear_decel * PERIOD + quantum)
    assert np.all(np.abs(change[:, 2]) <= limits.angular_decel * PERIOD + 4 * quantum / GEOMETRY.half_track)


@settings(derandomize=True, deadline=None, max_examples=60)
@given(wheel_speeds, st.sampled_from(STOP_REASONS))
def test_a_timeout_a_rejected_command_or_closing_stops_along_the_profile_never_at_once(speeds, how):
    """From any speed command: the set points ramp each wheel down by one factor within the stop
    limits (in body terms), never a step to zero from speed, never the old command again."""
    link, _ = ready_link(cmd_timeout=0.1, command_period=PERIOD, feedback_timeout=100.0)
    t = 0.02
    assert link.set_command(speeds, t)
    sent = decode(link.poll(t))
    assert sent == decode([encode_frame(SetWheelSpeeds(speeds), 0)])  # mrad/s on the wire
    start = sent[0].speeds
    t = start_stop(link, how, t)
    sent = poll_stop(link, t)
    assert all(isinstance(m, SetWheelSpeeds) for m in sent)
    set_points = [m.speeds for m in sent]
    check_wheel_stop(start, set_points, link.config.stop.limits)
    if max(abs(v) for v in start) > 0.5:  # from speed: the first set point is close to it
        assert max(abs(v) for v in set_points[0]) > 0.9 * max(abs(v) for v in start)
        assert link.counters.stops == 1 and link.counters.stop_commands_sent > 10
    assert not link.stopping and set_points[-1] == (0.0, 0.0, 0.0, 0.0)
    assert (link.counters.rejected_commands == 1) == (how in ('nan', 'wrong length', 'rejected'))


def test_a_fresh_command_ends_the_stop_and_a_reconnect_never_resumes_one():
    link, _ = ready_link(cmd_timeout=0.1, command_period=PERIOD, feedback_timeout=100.0)
    link.set_command([4.0] * 4, 0.02)
    link.poll(0.02)
    link.reject_command(0.03)
    (first,) = decode(link.poll(0.04))
    assert link.stopping and 3.9 < first.speeds[0] < 4.0
    assert link.set_command([2.0] * 4, 0.05) and not link.stopping  # a valid command: followed again
    assert decode(link.poll(0.06)) == [SetWheelSpeeds((2.0,) * 4)]
    link.reject_command(0.07)
    decode(link.poll(0.08))
    link.disconnected(0.09, 'unplugged')  # the board went away mid-stop: a new session
    sent = decode(link.connected(0.1))
    sent += decode(link.receive(encode_frame(VERSION, 0), 0.11))
    sent += poll_stop(link, 0.12, 1.0)
    assert all(m == ZERO for m in sent if isinstance(m, SetWheelSpeeds))  # the stop is not picked up again
    assert not link.stopping


def test_closing_follows_no_further_command_and_shutdown_ends_with_zero():
    link, _ = ready_link(cmd_timeout=0.1, command_period=PERIOD, feedback_timeout=100.0)
    link.set_command([1.0, 2.0, 3.0, 4.0], 0.02)
    link.poll(0.02)
    link.close()
    assert link.stopping and link.stop_duration() > 0.5
    assert not link.set_command([5.0] * 4, 0.03)
    (first,) = decode(link.poll(0.04))
    assert 0.0 < first.speeds[3] < 4.0
    assert decode(link.shutdown(0.05)) == [ZERO]  # cut short: the final zero


@settings(derandomize=True, deadline=None, max_examples=40)
@given(duties, wheel_speeds, st.sampled_from(STOP_REASONS))
def test_a_duty_stops_as_speed_set_points_from_the_measured_speeds(duty, measured, how):
    """Open-loop duty (calibration runs) under the speed commands' rules: sent as SET_PWM while
    fresh; stale, rejected or closing: SET_WHEEL_SPEEDS from the measured wheel speeds (in the
    board's terms: its speed loop closes on its own counts; the encoder signs make them the
    vehicle's for the limits) ramped to zero, never the last duty, never zero duty (it would coast)."""
    link, _ = ready_link(cmd_timeout=0.1, command_period=PERIOD, feedback_timeout=100.0)
    link.config.stop = StopConfig(wheel_signs=(1.0, -1.0, 1.0, 1.0), encoder_signs=(1.0, 1.0, -1.0, 1.0))
    t = 0.02
    assert link.set_command(duty, t, kind='duty')
    assert decode(link.poll(t)) == decode([encode_frame(SetPwm(duty), 0)])  # 1/1000 on the wire
    link.receive(encode_frame(Feedback(20, (0, 0, 0, 0), measured, 12300, StatusFlag.NONE), 1), t)
    board = np.asarray(link.last_feedback.speeds)  # as the wire carries them (0.02 rad/s)
    t = start_stop(link, how, t)
    sent = poll_stop(link, t)
    assert sent and all(isinstance(m, SetWheelSpeeds) for m in sent)
    check_wheel_stop(board, [m.speeds for m in sent], link.config.stop.limits, signs=(1.0, 1.0, -1.0, 1.0))
    if np.max(np.abs(board)) > 2.0:  # from speed: the first set point is close to it
        np.testing.assert_allclose(sent[0].speeds, board, rtol=0.1, atol=0.02)


def test_a_speed_command_after_a_duty_replaces_it():
    link, _ = ready_link(cmd_timeout=0.1, command_period=PERIOD, feedback_timeout=100.0)
    link.set_command([0.3] * 4, 0.02, kind='duty')
    link.poll(0.02)
    link.set_command([0.0] * 4, 0.03)
    assert decode(link.poll(0.04)) == [ZERO]


def test_a_duty_stored_before_the_handshake_never_goes_out_first():
    link = Link(LinkConfig(feedback_period_ms=10))
    link.connected(0.0)
    link.set_command([0.5] * 4, 0.0, kind='duty')
    sent = decode(link.receive(encode_frame(VERSION, 0), 0.001))
    assert sent == [SetStream(10), ZERO]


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


SPACING = 0.005  # the link's minimum spacing of command frames (its default)


def run_arrivals(link: Link, arrivals: list[float], end: float) -> list[tuple[float, tuple]]:
    """The node's serial loop, sans-IO: a command arriving wakes it (set_command, then poll), else
    it wakes at the link's next deadline. Command ``i`` is ``0.1 + 0.01 i`` rad/s on every wheel
    (distinct on the wire). Returns (instant, speeds) of every command frame."""
    sent: list[tuple[float, tuple]] = []
    pending = list(arrivals)
    t = 0.0
    index = 0
    while t <= end:
        if pending and pending[0] <= link.next_deadline(t):
            t = pending.pop(0)
            assert link.set_command([0.1 + 0.01 * index] * 4, t)
            index += 1
        else:
            t = link.next_deadline(t)
        sent += [(t, m.speeds) for m in decode(link.poll(t)) if isinstance(m, SetWheelSpeeds)]
    return sent


def arrival_times(gaps: list[float]) -> list[float]:
    return list(itertools.accumulate(gaps, initial=0.05))[1:]


@settings(derandomize=True, deadline=None, max_examples=80)
@given(st.lists(st.floats(0.0, 0.06), min_size=1, max_size=60))
def test_every_new_command_goes_out_within_the_spacing_unless_superseded(gaps):
    """At any arrival pattern: each new command is sent (as a new set point, in arrival order) no
    later than the minimum spacing after it came, unless a newer one came before it could go
    (coalesced, never queued); command frames are never closer than the spacing (the link budget)
    and never further apart than one period (the board's watchdog is refreshed)."""
    link, _ = ready_link(command_period=PERIOD, cmd_timeout=100.0, feedback_timeout=100.0)
    arrivals = arrival_times(gaps)
    sent = run_arrivals(link, arrivals, arrivals[-1] + 0.1)
    speeds = [round(0.1 + 0.01 * i, 3) for i in range(len(arrivals))]
    first_sent = {}
    for t, values in sent:
        first_sent.setdefault(values[0], t)
    for i, arrival in enumerate(arrivals):
        superseded = i + 1 < len(arrivals) and arrivals[i + 1] <= first_sent.get(speeds[i], math.inf)
        assert superseded or speeds[i] in first_sent, f'command {i} of {arrival:.4f} never sent'
        if speeds[i] in first_sent:
            assert arrival <= first_sent[speeds[i]] <= arrival + SPACING + 1e-9
    order = [v[0] for _, v in sent if v[0] in speeds]
    assert order == sorted(order), 'an older command went out after a newer one'
    instants = np.array([t for t, _ in sent])
    assert np.all(np.diff(instants) >= SPACING - 1e-9), 'command frames closer than the spacing'
    assert np.all(np.diff(instants) <= PERIOD + 1e-9), 'the refresh missed a period'
    commands_sent = len(first_sent.keys() & set(speeds))
    assert link.counters.fresh_commands_sent == commands_sent
    assert link.counters.coalesced_commands == len(arrivals) - commands_sent


@settings(derandomize=True, deadline=None, max_examples=60)
@given(st.lists(st.floats(SPACING, 0.04), min_size=2, max_size=60), st.floats(0.0, PERIOD))
@example(gaps=[0.01, 0.005], phase=0.0)  # the second arrives the instant the first may go (a tie)
def test_a_profile_published_on_another_timer_reaches_the_board_one_step_per_frame(gaps, phase):
    """A stop profile from kinematics_node's own 50 Hz timer (jittered, any phase against the
    link's tick): every step goes out, once, at its own instant or within the spacing of it, so no
    frame carries two steps (the board's PID would follow the doubled step)."""
    link, _ = ready_link(phase, command_period=PERIOD, cmd_timeout=100.0, feedback_timeout=100.0)
    arrivals = arrival_times(gaps)
    sent = run_arrivals(link, arrivals, arrivals[-1] + 0.01)
    new = [(t, v[0]) for k, (t, v) in enumerate(sent) if k == 0 or v != sent[k - 1][1]]
    new = [(t, v) for t, v in new if v != 0.0]
    assert [v for _, v in new] == [round(0.1 + 0.01 * i, 3) for i in range(len(arrivals))]
    lags = np.array([t for t, _ in new]) - np.array(arrivals)
    assert np.all((lags >= 0.0) & (lags <= SPACING + 1e-9))


def test_the_spacing_may_not_exceed_the_period():
    with pytest.raises(ValueError, match='min_command_spacing'):
        LinkConfig(command_period=0.002)
    LinkConfig(command_period=0.002, min_command_spacing=0.002)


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


def test_gains_for_the_payload_go_to_the_board_first_after_every_handshake_a_reset_included():
    """A reset board starts from its own gains (under-damped with a rider): the link sends the
    payload's with SET_PID before the stream and the first command of every session."""
    gains = payload_gains(DEFAULT_GAINS, 100.0)
    link, sent = ready_link(feedback_period_ms=10, pid_gains=gains)
    assert sent[2:4] == [SetStream(10), SetWheelSpeeds((0.0, 0.0, 0.0, 0.0))]
    assert (sent[1].kp, sent[1].ki, sent[1].kd) == pytest.approx(gains)  # (float32 on the wire)
    link.receive(encode_frame(feedback(5, status=StatusFlag.BOOTED), 1), 0.1)
    again = decode(link.receive(encode_frame(VERSION, 0), 0.15))[0]
    assert isinstance(again, SetPid) and (again.kp, again.ki, again.kd) == pytest.approx(gains)
    assert board_gains(0.0) is None and board_gains(100.0) == gains
    _, sent = ready_link()  # none aboard: the board keeps its own
    assert not any(isinstance(m, SetPid) for m in sent)
    for bad in ((1.0, math.nan, 0.0), (-0.1, 1.0, 0.0), (1.0, 2e3, 0.0), (1.0, 1.0)):
        with pytest.raises(ValueError, match='pid_gains'):
            LinkConfig(pid_gains=bad)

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


def test_after_a_silence_the_counts_go_on_unless_the_board_restarted_them():
    link, _ = ready_link()  # 3072 counts per turn: at most ~7300 counts/s at 15 rad/s
    link.receive(encode_frame(feedback(10, counts=(20000, -20000, 20000, 2**32 - 5)), 1), 0.1)
    assert link.last_feedback.counts == (20000, -20000, 20000, -5)
    link.poll(0.5)  # 0.4 s without a frame (> feedback_timeout): HELLO again
    assert link.state is LinkState.HANDSHAKE
    link.receive(encode_frame(VERSION, 2), 0.55)
    link.receive(encode_frame(feedback(20, counts=(21600, -21600, 20000, 20)), 3), 0.6)
    assert link.last_feedback.counts == (21600, -21600, 20000, 20)  # turns made while silent are kept
    assert link.last_feedback.board_time == 0.02  # the board clock goes on too
    assert link.counters.board_reboots == 0
    # a second silence after which the board counts from zero: a reboot nobody saw, no jump
    link.poll(1.0)
    link.receive(encode_frame(VERSION, 0), 1.05)
    link.receive(encode_frame(feedback(5, counts=(3, 0, 0, 0)), 1), 1.1)
    assert link.last_feedback.counts == (21600, -21600, 20000, 20)
    link.receive(encode_frame(feedback(15, counts=(13, -10, 0, 0)), 2), 1.12)
    assert link.last_feedback.counts == (21610, -21610, 20000, 20)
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
    link.receive(encode_frame(VERSION, 0), now)  # a handshake alone is no success yet ...
    link.receive(encode_frame(Ack(2), 1), now)  # ... the board ACKing a motion command is (seq 2)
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


# ---------------------------------------------------------------- a board that changes under us
def driving_link(now: float = 0.0, **config) -> Link:
    """A READY link whose board has ACKed its first (zero) motion command: a working session."""
    link, _ = ready_link(now, **config)
    link.receive(encode_frame(Ack(2), 1), now)  # HELLO 0, SET_STREAM 1, the zero command 2
    assert link.fault == '' and link._session_acked
    return link


BOARD_REPLIES = st.sampled_from([Ack(5), Nak(5, NakError.BAD_VERSION), Nak(5, NakError.NOT_READY),
                                 feedback(40, (9, 9, 9, 9))])


@given(st.sampled_from([v for v in range(8) if v != PROTOCOL_VERSION]), BOARD_REPLIES)
def test_any_frame_of_another_protocol_version_stops_a_ready_link_and_it_never_drives_again(
        other, reply):
    """A board rebooted into another protocol version answers our commands in its own framing:
    that is no sign of life but the end of the session; its VERSION then latches the mismatch."""
    link = driving_link(feedback_timeout=10.0)
    link.set_command([3.0] * 4, 0.01)
    sent = decode(link.receive(encode_frame(reply, 2, version=other), 0.02))
    assert sent == [Hello()] and link.state is LinkState.HANDSHAKE
    assert link.fault and link.counters.unexpected_frames == 1
    foreign = replace(VERSION, protocol_version=other)
    sent = decode(link.receive(encode_frame(foreign, 3, version=other), 0.03))
    assert link.state is LinkState.VERSION_MISMATCH and link.fault
    for k in range(4, 400):
        now = k * 0.01
        link.set_command([3.0] * 4, now)
        sent += decode(link.poll(now))
        sent += decode(link.receive(encode_frame(reply, k % 256, version=other), now))
    assert all(isinstance(m, Hello) for m in sent)


@given(st.sampled_from([Hello(), SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)), SetStream(20)]))
def test_host_frames_from_the_board_side_end_the_session(echo):
    """A loop-back or another host on the line: no board of our version sends these."""
    link = driving_link(feedback_timeout=10.0)
    sent = decode(link.receive(encode_frame(echo, 9), 0.02))
    assert sent == [Hello()] and link.state is LinkState.HANDSHAKE and link.fault


def test_unknown_types_and_bad_lengths_of_our_version_end_the_session_too():
    from nexus_driver.protocol import encode_raw

    for raw in (encode_raw(PROTOCOL_VERSION, 0x1F, 3, b''), encode_raw(PROTOCOL_VERSION, 0x12, 3, b'\x01')):
        link = driving_link(feedback_timeout=10.0)
        assert decode(link.receive(raw, 0.02)) == [Hello()] and link.state is LinkState.HANDSHAKE


def test_only_frames_the_session_expects_keep_a_ready_link_alive():
    """The silence timer: FEEDBACK, ACK and NAK of our version reset it; a duplicate VERSION (the
    answer to a retried HELLO) does not."""
    for frame, times_out in ((VERSION, True), (Ack(0), False), (feedback(50), False)):
        link = driving_link(feedback_timeout=0.3)
        for k in range(1, 4):
            link.receive(encode_frame(frame, k), k * 0.1)
        link.poll(0.35)
        assert link.counters.feedback_timeouts == int(times_out), frame


@given(st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)),
       st.integers(1, 65535))
def test_a_board_whose_version_changed_after_a_reboot_is_latched_and_never_driven(firmware, counts):
    """Rebooted into other firmware (or counts per turn): odometry and every checked assumption
    belong to the old board; refuse until the driver is restarted."""
    new = Version(firmware, PROTOCOL_VERSION, counts)
    link = driving_link(feedback_timeout=10.0)
    link.receive(encode_frame(Nak(9, NakError.NOT_READY), 2), 0.1)  # the reboot
    sent = decode(link.receive(encode_frame(new, 3), 0.11))
    if new == VERSION:
        assert link.state is LinkState.READY
        return
    assert link.state is LinkState.VERSION_MISMATCH and 'changed' in link.fault
    for k in range(12, 300):
        now = k * 0.01
        link.set_command([3.0] * 4, now)
        sent += decode(link.poll(now))
        sent += decode(link.receive(encode_frame(new, k % 256), now))
    assert all(isinstance(m, Hello) for m in sent)
    assert link.counters.version_mismatches == 1


def refusing_board(frames: list[bytes], seq: int) -> tuple[list[bytes], int]:
    """A board that answers HELLO with VERSION and NAKs NOT_READY to everything else."""
    out = []
    for frame in FrameDecoder().feed(b''.join(frames)):
        reply = VERSION if isinstance(frame.message, Hello) else Nak(frame.seq, NakError.NOT_READY)
        out.append(encode_frame(reply, seq))
        seq = (seq + 1) % 256
    return out, seq


def test_a_board_that_refuses_everything_gets_backed_off_handshakes_and_a_fault():
    link = Link(LinkConfig(backoff_initial=0.1, backoff_max=0.5))
    out, board_seq, hellos = link.connected(0.0), 0, []
    for k in range(10000):  # 10 s, 1 ms steps, every reply at once
        now = k * 0.001
        link.set_command([2.0] * 4, now)
        hellos += [now for m in decode(out) if isinstance(m, Hello)]
        replies, board_seq = refusing_board(out, board_seq)
        out = [f for r in replies for f in link.receive(r, now)] + link.poll(now)
    gaps = [b - a for a, b in itertools.pairwise(hellos)]
    assert len(hellos) <= 1 + 10.0 / 0.5 + 3  # was one per round trip: thousands
    assert gaps[-5:] == pytest.approx([0.5] * 5, abs=0.002)  # the cap
    assert link.fault and 'NOT_READY' in link.fault
    assert sum(level == 'error' for level, _ in link.events) >= 1


def test_the_backoff_ends_when_the_board_obeys_again():
    link = driving_link()
    # two refusals right after each other: the first re-handshake at once, the second backed off
    assert decode(link.receive(encode_frame(Nak(2, NakError.NOT_READY), 2), 0.1)) == [Hello()]
    link.receive(encode_frame(VERSION, 3), 0.101)
    assert decode(link.receive(encode_frame(Nak(6, NakError.NOT_READY), 4), 0.102)) == []
    # a late VERSION (the answer to an earlier HELLO) while the next HELLO waits: no session from it
    assert decode(link.receive(encode_frame(VERSION, 5), 0.15)) == [] and link.state is LinkState.HANDSHAKE
    assert Hello() in decode(link.poll(0.2 + 1e-6)) and link.fault
    link.receive(encode_frame(VERSION, 6), 0.21)
    link.receive(encode_frame(Ack(8), 7), 0.211)  # the session's zero command (seq 8) obeyed
    assert link.fault == ''
    assert decode(link.receive(encode_frame(Nak(9, NakError.NOT_READY), 8), 0.3)) == [Hello()]


# ---------------------------------------------------------------- impossible encoder motion
def streaming_link(counts=(1000, -1000, 0, 5)) -> Link:
    link, _ = ready_link(feedback_timeout=1e9)  # VERSION's counts per turn
    link.receive(encode_frame(feedback(100, counts), 1), 0.1)
    return link


def reach_counts(elapsed_s: float) -> float:
    return 1.5 * 15.0 / (2 * math.pi) * COUNTS_PER_TURN * (elapsed_s + 0.002) + 8


@given(st.integers(10, 10000), st.integers(0, 3), st.integers(1, 2**31 - 1), st.booleans(),
       st.booleans())
def test_a_count_jump_beyond_what_the_wheels_can_turn_is_dropped_counted_and_leaves_no_jump(
        elapsed_ms, wheel, size, negative, jumps_back):
    start = (1000, -1000, 0, 5)
    jump = max(size, math.floor(reach_counts(elapsed_ms / 1000.0)) + 1) * (-1 if negative else 1)
    link = streaming_link(start)
    counts = list(start)
    counts[wheel] += jump
    t_ms = 100 + elapsed_ms
    link.receive(encode_frame(feedback(t_ms % 65536, [c % 2**32 for c in counts]), 2), 0.2)
    assert link.counters.count_jumps == 1
    assert link.last_feedback.counts == start and len(link.feedback) == 1  # the frame dropped
    # the wheel goes on from its next count, whether it jumped back or stayed jumped: no jump
    after = list(start if jumps_back else counts)
    after[wheel] += 7
    link.receive(encode_frame(feedback((t_ms + 20) % 65536, [c % 2**32 for c in after]), 3), 0.3)
    expected = list(start)
    if jumps_back:
        expected[wheel] += 0  # rebased at the jump: 7 counts of one step are not known, not a jump
    assert link.last_feedback.counts == tuple(expected)
    link.receive(encode_frame(feedback((t_ms + 40) % 65536, [c % 2**32 for c in after]), 4), 0.4)
    assert link.counters.count_jumps == 1


@given(st.integers(10, 10000), st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4))
def test_any_motion_the_wheels_can_make_is_kept(elapsed_ms, fractions):
    """Up to 15 rad/s (the board's limit) over the elapsed board time: every count arrives."""
    start = (1000, -1000, 0, 5)
    link = streaming_link(start)
    steps = [math.floor(f * 15.0 / (2 * math.pi) * COUNTS_PER_TURN * elapsed_ms / 1000.0) for f in fractions]
    counts = [c + s for c, s in zip(start, steps, strict=True)]
    link.receive(encode_frame(feedback((100 + elapsed_ms) % 65536, [c % 2**32 for c in counts]), 2), 0.2)
    assert link.counters.count_jumps == 0 and link.last_feedback.counts == tuple(counts)


def test_random_counts_never_move_the_wheels_by_more_than_they_can_turn():
    rng = random.Random(7)
    link = streaming_link()
    previous = link.last_feedback
    for k in range(1, 500):
        counts = [rng.randrange(2**32) for _ in range(4)]
        link.receive(encode_frame(feedback((100 + 20 * k) % 65536, counts), (k + 1) % 256), 0.1 + 0.02 * k)
        sample = link.last_feedback
        if sample is not previous:
            elapsed = sample.board_time - previous.board_time
            assert all(abs(a - b) <= reach_counts(elapsed)
                       for a, b in zip(sample.counts, previous.counts, strict=True))
            previous = sample
    # a jumped wheel takes its next count as where it is (no check, no jump): every other frame
    assert link.counters.count_jumps >= 240


# ---------------------------------------------------------------- what the node logs
@given(st.lists(st.tuples(st.sampled_from(['warn', 'error']), st.integers(0, 3), st.integers(0, 10**6),
                          st.floats(0.0, 0.05)), min_size=1, max_size=300))
def test_each_kind_of_log_line_passes_at_most_once_per_period_and_none_is_lost_silently(events):
    """A flood of one kind (numbers in it vary) never logs more than once per period, never hides
    another kind, and the held-back count says how many were not shown."""
    from nexus_driver.link import EventThrottle

    throttle, now, shown = EventThrottle(5.0), 0.0, {}
    offered = {}
    for level, kind, number, step in events:
        now += step
        key = (level, kind)
        offered[key] = offered.get(key, 0) + 1
        line = throttle.admit(level, f'kind {"abcd"[kind]}: frame {number} refused', now)
        if line is not None:
            shown.setdefault(key, []).append((now, line))
    for key, lines in shown.items():
        times = [t for t, _ in lines]
        assert all(b - a >= 5.0 for a, b in itertools.pairwise(times))
        held = sum(int(line.split('[')[1].split()[0]) for _, line in lines if '[' in line)
        assert len(lines) + held <= offered[key]
    assert set(shown) == set(offered)  # the first of every kind always shows


def test_an_io_failure_is_a_fault_until_a_command_is_acked_and_reconnects_back_off():
    link = driving_link()
    link.io_failed(1.0, 'RuntimeError: boom')
    assert link.state is LinkState.DISCONNECTED and 'boom' in link.fault
    now = 1.0
    waits = []
    for _ in range(5):  # the failure repeats right after every open
        due = link.next_deadline(now)
        waits.append(round(due - now, 9))
        now = due
        link.connected(now)
        link.io_failed(now, 'RuntimeError: boom')
    assert waits == [0.1, 0.2, 0.4, 0.5, 0.5]
    link.connected(now)
    link.receive(encode_frame(VERSION, 0), now)
    assert link.fault  # READY again, but not proven until the board obeys
    link.receive(encode_frame(Ack(link._command_seqs[-1]), 1), now)
    assert link.fault == ''


def sent_frames(frames: list[bytes]) -> list:
    decoder = FrameDecoder()
    return [f for data in frames for f in decoder.feed(data)]


@given(st.lists(st.tuples(st.sampled_from(['duty', 'speed']), duties,
                          st.sampled_from(['ack', 'nak', 'lost'])), min_size=1, max_size=40))
def test_only_the_set_pwms_the_board_acked_are_reported_with_when_they_were_sent(steps):
    """The record of an open-loop run says what the board obeyed and when: each SET_PWM it ACKed,
    with the duty and the time it was sent; never one it refused or never got, nor a speed command."""
    link, _ = ready_link(cmd_timeout=10.0, command_period=0.02, feedback_timeout=100.0)
    board_seq, expected = 1, []
    for k, (kind, values, answer) in enumerate(steps):
        t = 0.02 * (k + 1) + 0.005  # just after each command tick
        link.set_command(values, t, kind=kind)
        (frame,) = sent_frames(link.poll(t))
        if answer == 'lost':
            continue
        reply = Ack(seq=frame.seq) if answer == 'ack' else Nak(seq=frame.seq, error=NakError.ESTOP_ACTIVE)
        link.receive(encode_frame(reply, board_seq), t + 0.005)
        board_seq += 1
        if answer == 'ack' and isinstance(frame.message, SetPwm):
            expected.append((tuple(values), t))
    assert [(d.duty, d.sent) for d in link.duty_acked] == expected
    assert all(d.frame_bytes > 0 for d in link.duty_acked)
