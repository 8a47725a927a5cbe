"""nexus_emulator as a separate process on a real pty, driven with real pyserial and the codec."""

from __future__ import annotations

import math
import os
import random
import signal
import time

import numpy as np
import pytest

from mecanum_kinematics import MecanumGeometry
from nexus_driver.firmware_model import COUNTS_PER_TURN
from nexus_driver.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Clear,
    Feedback,
    FrameDecoder,
    Hello,
    Nak,
    NakError,
    SetPwm,
    SetStream,
    SetWheelSpeeds,
    StatusFlag,
    Version,
    encode_frame,
)


def handshake(host) -> Version:
    """HELLO until VERSION (a HELLO or its answer may be lost to injected faults)."""
    for _ in range(50):
        host.send(Hello())
        for frame in host.pump(0.2):
            if isinstance(frame.message, Version):
                return frame.message
    raise AssertionError('no VERSION after 50 HELLOs')


def feedbacks(host):
    return [f.message for f in host.frames if isinstance(f.message, Feedback)]


def test_handshake_then_command_gives_consistent_feedback(emulator, host_on):
    board = emulator()
    host = host_on(board.link)
    version = handshake(host)
    assert version.protocol_version == PROTOCOL_VERSION
    assert version.counts_per_turn == COUNTS_PER_TURN  # 12 CPR x 64:1, x4 decoding (as the firmware)
    cpt = version.counts_per_turn
    seq = host.send(SetStream(period_ms=20))
    host.wait_for(lambda f: f.message == Ack(seq), what='ACK of SET_STREAM')
    first = host.wait_for(lambda f: isinstance(f.message, Feedback), what='first FEEDBACK').message
    assert first.status & StatusFlag.WATCHDOG  # after reset until the first motion command
    assert not first.status & StatusFlag.BOOTED  # cleared by HELLO
    target = tuple(MecanumGeometry().inverse(0.1, 0.0, -0.5))  # forward while turning right
    for _ in range(50):  # 1 s at 50 Hz
        seq = host.send(SetWheelSpeeds(target))
        host.pump(0.02)
    assert any(f.message == Ack(seq) for f in host.frames)
    last = feedbacks(host)[-1]
    assert not last.status & StatusFlag.WATCHDOG
    np.testing.assert_allclose(last.speeds, target, atol=0.35)  # the PID has settled
    state = board.control('state')
    # Counts are the simulated wheel angles quantised at COUNTS_PER_TURN (floor of the edge count).
    angles_turns = np.array(state['counts']) / cpt
    assert np.all(np.abs(np.array(state['counts'])) > 200)
    assert np.all(np.sign(angles_turns) == np.sign(target))
    # ... and consistent with the reported speeds: counts grow by speed x time between FEEDBACKs.
    fb = feedbacks(host)[-11:]
    dt = (fb[-1].board_time_ms - fb[0].board_time_ms) / 1000.0
    rates = (np.array(fb[-1].counts) - np.array(fb[0].counts)) * 2 * math.pi / cpt / dt
    np.testing.assert_allclose(rates, target, atol=0.3)
    assert state['pose'][0] > 0.02 and state['pose'][2] < -0.1  # forward, turning clockwise
    # the true body twist beside it: the commanded one, as far as the PID has settled
    assert state['twist'] == pytest.approx([0.1, 0.0, -0.5], abs=0.05)


def drive_for_half_a_second(host, speed: float, stream_ms: int) -> None:
    """FEEDBACK every ``stream_ms``, then all four wheels commanded to ``speed`` every 20 ms for 0.5 s."""
    host.send(SetStream(period_ms=stream_ms))
    for _ in range(25):
        host.send(SetWheelSpeeds((speed,) * 4))
        host.pump(0.02)


def test_host_silence_stops_the_wheels_within_250_ms_of_board_time(emulator, host_on):
    board = emulator()
    host = host_on(board.link)
    handshake(host)
    drive_for_half_a_second(host, 4.0, stream_ms=10)
    host.pump(1.5)  # silence
    executed = board.control('executed')['executed']
    last_command_time = executed[-1][2]
    after = [m for m in feedbacks(host) if m.board_time_ms / 1000.0 > last_command_time]
    tripped = [m for m in after if m.status & StatusFlag.WATCHDOG]
    assert tripped, 'the watchdog never tripped'
    trip_time = tripped[0].board_time_ms / 1000.0
    # Board time is exact in the emulator: the flag shows in the first FEEDBACK at or after the
    # 250 ms deadline, so within one stream period (10 ms) of it.
    assert 0.250 - 1e-3 <= trip_time - last_command_time <= 0.250 + 0.010 + 1e-3
    untripped = [m for m in after if not m.status & StatusFlag.WATCHDOG]
    assert all(m.board_time_ms / 1000.0 < last_command_time + 0.250 for m in untripped)
    # From the trip on the set points shrink along the firmware's stop profile (20 rad/s^2 at most,
    # nexus_driver.firmware_model), no wheel turns back, then the motors are off and the counts freeze.
    assert max(abs(s) for s in tripped[0].speeds) > 1.0  # still turning at the trip instant
    times = np.array([m.board_time_ms for m in tripped[::4]]) / 1000.0
    speeds = np.array([m.speeds for m in tripped[::4]])
    quantum = 2 * math.pi / 3072 / 0.04  # one count in the 40 ms speed window, rad/s
    assert np.all(-np.diff(speeds, axis=0) <= (20.0 * 1.1) * np.diff(times)[:, None] + 2 * quantum)
    assert np.all(np.diff([m.counts for m in after], axis=0) >= 0)  # every wheel forward or still
    assert all(s == 0.0 for s in tripped[-1].speeds)
    assert np.all(np.abs(np.subtract(tripped[-1].counts, tripped[-5].counts)) <= 1)
    assert board.control('stats')['watchdog_trips'] == 1


def _garbage(rng: random.Random, size: int) -> bytes:
    """Random bytes that do not happen to hold a CRC-valid frame (a 1-in-65536 event per block)."""
    while True:
        chunk = rng.randbytes(size)
        if not FrameDecoder().feed(chunk + b'\x00'):
            return chunk


def test_one_mib_of_garbage_executes_exactly_the_valid_commands(emulator, host_on):
    board = emulator()
    host = host_on(board.link)
    handshake(host)
    rng = random.Random(20261212)
    sent = []
    stream = bytearray()
    seq = 0
    while len(stream) < 1 << 20:
        stream += _garbage(rng, rng.randrange(1, 600))
        speeds = tuple(round(rng.uniform(-14.0, 14.0), 3) for _ in range(4))
        # A 0x00 in front: garbage right before a frame would merge with it (docs/protocol.md 1).
        stream += b'\x00' + encode_frame(SetWheelSpeeds(speeds), seq)
        sent.append((seq, speeds))
        seq = (seq + 1) % 256
    for start in range(0, len(stream), 4096):
        host.write(bytes(stream[start:start + 4096]))
        host.pump(0.0)
    host.wait_for(lambda f: f.message == Ack(sent[-1][0]) and len(host.frames) >= len(sent),
                  timeout=60.0, what='ACK of the last valid command')
    executed = [(s, tuple(v)) for s, v, _ in board.control('executed')['executed']]
    assert executed == [(s, tuple(np.round(v, 3))) for s, v in sent]
    stats = board.control('stats')
    decoder = stats['decoder']
    assert decoder['crc_errors'] + decoder['framing_errors'] + decoder['oversize'] > 1000
    assert decoder['bytes_discarded'] > (1 << 20) * 0.9
    assert decoder['frames_ok'] == len(sent) + 1  # + the HELLO
    acks = [f.message.seq for f in host.frames if isinstance(f.message, Ack)]
    assert acks == [s for s, _ in sent]
    assert stats['tx_lost_bytes'] == 0  # the host read late, but within the board side's buffer


def test_a_host_that_stops_reading_loses_whole_frames_and_is_answered_again(emulator, host_on):
    from nexus_emulator.pty_io import TX_BUFFER_BYTES

    board = emulator()
    host = host_on(board.link)
    handshake(host)
    # About 7 bytes of ACK per command: far more than the pty and the board side's buffer hold.
    commands = 3 * TX_BUFFER_BYTES // 7
    frames = b''.join(encode_frame(SetWheelSpeeds((0.5, 0.5, 0.5, 0.5)), k % 256) for k in range(commands))
    host.write(frames)
    host.port.flush()
    wait_for_stats = time.monotonic() + 60.0
    while board.control('stats')['commands'] < commands and time.monotonic() < wait_for_stats:
        time.sleep(0.05)
    stats = board.control('stats')
    assert stats['commands'] == commands  # every command obeyed, though its answer had no room
    assert stats['tx_lost_bytes'] > 0
    host.pump(1.0)
    acks = [f.message.seq for f in host.frames if isinstance(f.message, Ack)]
    # what arrives are whole frames in order (the oldest answers, then whatever found room): no
    # frame is cut, so every byte that arrived decodes
    assert len(acks) >= TX_BUFFER_BYTES // 7
    assert acks[:TX_BUFFER_BYTES // 7] == [k % 256 for k in range(TX_BUFFER_BYTES // 7)]
    expected = iter(k % 256 for k in range(commands))
    assert all(any(seq == k for k in expected) for seq in acks)  # a subsequence of the answers
    assert host.decoder.crc_errors == 0 and host.decoder.framing_errors == 0
    host.send(SetWheelSpeeds((0.0, 0.0, 0.0, 0.0)), seq=200)
    host.wait_for(lambda f: f.message == Ack(200), what='the answer once the host reads again')


def test_truncated_frames_are_dropped_and_the_next_frame_is_obeyed(emulator, host_on):
    board = emulator()
    host = host_on(board.link)
    handshake(host)
    whole = encode_frame(SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)), 10)
    for cut in range(1, len(whole) - 1):
        host.write(whole[:cut] + b'\x00')  # cut short, then the delimiter
    host.write(encode_frame(SetWheelSpeeds((2.0, 2.0, 2.0, 2.0)), 11))
    host.write(whole[:7])  # cut short and directly followed by a frame: that one is lost
    host.write(encode_frame(SetWheelSpeeds((3.0, 3.0, 3.0, 3.0)), 12))
    host.write(encode_frame(SetWheelSpeeds((4.0, 4.0, 4.0, 4.0)), 13))
    host.wait_for(lambda f: f.message == Ack(13), what='ACK of the frame after the truncated ones')
    executed = [(s, v) for s, v, _ in board.control('executed')['executed']]
    assert executed == [(11, [2.0] * 4), (13, [4.0] * 4)]
    assert not any(isinstance(f.message, Nak) for f in host.frames)  # a bad CRC is never answered
    decoder = board.control('stats')['decoder']
    assert decoder['crc_errors'] + decoder['framing_errors'] == len(whole) - 2 + 1


def test_wrong_version_board_names_its_version_and_refuses_our_frames(emulator, host_on):
    board = emulator('--protocol-version', str(PROTOCOL_VERSION + 1))
    host = host_on(board.link)
    host.send(Hello())
    frame = host.wait_for(lambda f: f.message is not None and f.version != PROTOCOL_VERSION,
                          what='VERSION of the other protocol')
    assert frame.version == PROTOCOL_VERSION + 1
    seq = host.send(SetWheelSpeeds((5.0, 5.0, 5.0, 5.0)))
    nak = host.wait_for(lambda f: f.version != PROTOCOL_VERSION and f.message.payload[:1] == bytes([seq]),
                        what='NAK of the command')
    assert nak.message.payload == bytes([seq, NakError.BAD_VERSION])
    assert board.control('stats')['commands'] == 0
    assert board.control('state')['wheel_speeds'] == [0.0] * 4


@pytest.mark.parametrize('how', ['signal', 'control'])
def test_reboot_resets_counts_stops_the_stream_and_flags_booted(emulator, host_on, how):
    board = emulator()
    host = host_on(board.link)
    handshake(host)
    drive_for_half_a_second(host, 5.0, stream_ms=20)
    assert feedbacks(host)[-1].counts[0] > 400
    if how == 'signal':
        os.kill(board.process.pid, signal.SIGUSR1)
    else:
        assert board.control('reboot')['ok']
    host.pump(0.3)
    host.frames.clear()
    assert not host.pump(0.3), 'a rebooted board has its stream off'
    seq = host.send(SetWheelSpeeds((5.0, 5.0, 5.0, 5.0)))  # ... and refuses to move before a HELLO
    nak = host.wait_for(lambda f: isinstance(f.message, Nak), what='NAK').message
    assert nak == Nak(seq, NakError.NOT_READY)
    handshake(host)
    host.send(SetStream(period_ms=20))
    fb = host.wait_for(lambda f: isinstance(f.message, Feedback), what='FEEDBACK after reboot').message
    assert fb.board_time_ms < 5000 and all(abs(c) < 400 for c in fb.counts)  # both restarted
    assert fb.status & StatusFlag.WATCHDOG and not fb.status & StatusFlag.BOOTED
    assert board.control('stats')['reboots'] == 1


def test_fault_switches_drop_corrupt_and_silence(emulator, host_on):
    board = emulator('--corrupt', '0.02', '--direction', 'tx', '--seed', '7')
    host = host_on(board.link)
    handshake(host)
    host.send(SetStream(period_ms=10))
    host.pump(1.0)
    good = len(feedbacks(host))
    assert 20 < good < 95  # about 1 - 0.98**32 = 48 % of the 32-byte FEEDBACKs are hit
    assert host.decoder.crc_errors + host.decoder.framing_errors > 5
    assert board.control('silent on')['ok']
    host.pump(0.1)
    assert not host.pump(0.5)
    assert board.control('silent off')['ok'] and board.control('corrupt 0')['ok']
    assert board.control('drop 1')['ok']
    host.pump(0.1)
    assert not host.pump(0.3)
    assert board.control('drop 0')['ok'] and board.control('delay 200')['ok']
    assert host.pump(0.5)
    # delay 200: an answer never comes sooner than 200 ms after its command (a lower bound, which a
    # loaded machine can only lengthen)
    host.send(SetStream(period_ms=0), seq=77)
    sent_at = time.monotonic()
    host.wait_for(lambda f: f.message == Ack(77), what='the delayed ACK')
    assert time.monotonic() - sent_at >= 0.2
    assert not board.control('bogus')['ok']


def test_a_lone_wrong_motor_sign_runs_away_and_the_board_stops(emulator, host_on):
    """Only FR driven (on the ground its three rigidly coupled neighbours would hold it near its set
    point): the firmware's loop on the decoded counts pushes it the wrong way, the guard trips."""
    board = emulator('--motor-signs', '1,-1,1,1')  # FR's motor leads swapped, its encoder not
    host = host_on(board.link)
    handshake(host)
    host.send(SetStream(period_ms=10))
    deadline = time.monotonic() + 20.0
    tripped = None
    while tripped is None and time.monotonic() < deadline:  # keep commanding while judging
        host.send(SetWheelSpeeds((0.0, 2.0, 0.0, 0.0)))
        tripped = next((f.message for f in host.pump(0.05)
                        if isinstance(f.message, Feedback) and any(f.message.runaway)), None)
    assert tripped is not None and tripped.runaway == (False, True, False, False)
    assert board.control('state')['mode'] == 'stopped'
    seq = host.send(SetWheelSpeeds((2.0, 2.0, 2.0, 2.0)))
    host.wait_for(lambda f: f.message == Nak(seq, NakError.RUNAWAY), what='NAK RUNAWAY')
    host.wait_for(lambda f: isinstance(f.message, Feedback) and max(map(abs, f.message.speeds)) < 0.1,
                  what='all wheels stopped')
    seq = host.send(SetPwm((0.1, 0.0, 0.0, 0.0)))  # open loop still allowed (diagnostics)
    host.wait_for(lambda f: getattr(f.message, 'seq', None) == seq and not isinstance(f.message, Nak),
                  what='ACK of SET_PWM')
    host.send(Clear())
    host.wait_for(lambda f: isinstance(f.message, Feedback) and not any(f.message.runaway),
                  what='runaway cleared')


def test_short_stalls_of_the_emulator_process_cost_the_board_no_time(emulator):
    """A loaded host deschedules the emulator for tens of ms at a time; a real board keeps running
    meanwhile, so the board's time (and its vehicle's) must keep the host's: short stalls are caught
    up, not skipped (skipping them made the emulated vehicle run up to a third slower than the host
    under load). Six stops of 60 ms, each one a stall the emulator must catch up."""
    board = emulator()
    start = board.control('state')['board_time'], time.monotonic()
    for _ in range(6):
        os.kill(board.process.pid, signal.SIGSTOP)
        time.sleep(0.06)
        os.kill(board.process.pid, signal.SIGCONT)
        time.sleep(0.1)
    end = board.control('state')['board_time'], time.monotonic()
    lost = (end[1] - start[1]) - (end[0] - start[0])
    assert lost < 0.15, f'board time lost {lost:.3f} s over six 60 ms stalls'
