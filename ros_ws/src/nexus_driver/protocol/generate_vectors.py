#!/usr/bin/env python3
"""Writes test_vectors.txt (the protocol contract shared by the Python and the C codec tests).

Good frames are described from the message that was encoded (not from the decoder's output); for
bad input the expected events are stated here and checked against the Python decoder before
writing. Run: ./dev exec python ros_ws/src/nexus_driver/protocol/generate_vectors.py
"""

from __future__ import annotations

from pathlib import Path

from nexus_driver.firmware_model import COUNTS_PER_TURN
from nexus_driver.protocol import (
    MAX_FRAME_BYTES,
    PROTOCOL_VERSION,
    Ack,
    Clear,
    Estop,
    Feedback,
    Frame,
    Hello,
    MsgType,
    Nak,
    NakError,
    SetPid,
    SetPwm,
    SetStream,
    SetWheelSpeeds,
    StatusFlag,
    Version,
    encode_frame,
    encode_raw,
    quantize,
)
from nexus_driver.vectors import decode_events, describe

GOOD = [
    ('ok_hello', Hello(), 0),
    ('ok_hello_seq255', Hello(), 255),
    ('ok_version', Version((1, 2, 3), PROTOCOL_VERSION, COUNTS_PER_TURN), 1),  # 1.2.3: byte order seen
    ('ok_set_wheel_speeds', SetWheelSpeeds((1.0, -1.0, 0.0, 15.0)), 2),
    ('ok_set_wheel_speeds_fine', SetWheelSpeeds((0.001, -0.009, 12.345, -14.999)), 3),
    ('ok_set_wheel_speeds_too_fast', SetWheelSpeeds((32.767, -32.768, 15.001, 0.0)), 4),
    ('ok_set_pwm', SetPwm((0.5, -0.25, 1.0, -1.0)), 5),
    ('ok_set_pid', SetPid(0.0625, 0.5, 0.0), 6),
    ('ok_set_pid_big', SetPid(12.25, 1000.0, 3.5), 7),
    ('ok_set_stream', SetStream(20), 8),
    ('ok_set_stream_off', SetStream(0), 9),
    ('ok_estop', Estop(), 10),
    ('ok_clear', Clear(), 11),
    ('ok_ack', Ack(2), 12),
    ('ok_nak', Nak(4, NakError.VALUE_OUT_OF_RANGE), 13),
    ('ok_nak_estop', Nak(0, NakError.ESTOP_ACTIVE), 0),
    ('ok_feedback_zero', Feedback(0, (0, 0, 0, 0), (0.0, 0.0, 0.0, 0.0), 0, StatusFlag.NONE), 0),
    ('ok_feedback', Feedback(4464, (1, -2, 3072, -3073), (1.23, -4.56, 12.0, -0.01), 12300,
                             StatusFlag.WATCHDOG | StatusFlag.BOOTED), 77),
    ('ok_feedback_extremes', Feedback(65535, (2**31 - 1, -(2**31), 0x00FF00FF, -256),
                                      (20.47, -20.48, 0.0, 0.07), 25500, StatusFlag(0xFF)), 255),
    ('ok_feedback_runaway', Feedback(100, (5, -6, 7, -8), (-20.46, 20.46, -0.02, 0.0), 12000,
                                     StatusFlag.SATURATED, (False, True, False, True)), 3),
    ('ok_feedback_runaway_all', Feedback(200, (0, 0, 0, 0), (-1.0, -0.5, 0.5, 1.0), 0, StatusFlag.NONE,
                                         (True, True, True, True)), 4),
    ('ok_nak_runaway', Nak(9, NakError.RUNAWAY), 5),
]


def frame_text(message, seq: int, version: int = PROTOCOL_VERSION) -> str:
    return describe(Frame(seq, quantize(message), version))


def line(name: str, data: bytes, events: list[str]) -> str:
    got = decode_events(data)
    if got != events:
        raise SystemExit(f'{name}: the Python decoder says {got}, the vector says {events}')
    if name.startswith('ok_') and len(data) > MAX_FRAME_BYTES:
        raise SystemExit(f'{name}: {len(data)} bytes, over {MAX_FRAME_BYTES}')
    return f'{name} | {data.hex(" ")} | {" ; ".join(events)}'


def main() -> None:
    lines = [
        '# Protocol v1 test vectors, shared by test/test_protocol.py and firmware/test/host_test.c.',
        '# Written by generate_vectors.py; format: see nexus_driver/vectors.py and docs/protocol.md.',
        '# name | wire bytes (hex) | expected decoder events in order, ";"-separated',
    ]
    frames, texts = {}, {}
    for name, message, seq in GOOD:
        frames[name], texts[name] = encode_frame(message, seq), frame_text(message, seq)
        lines.append(line(name, frames[name], [texts[name]]))

    speeds = frames['ok_set_wheel_speeds']
    hello_text, speeds_text = texts['ok_hello'], texts['ok_set_wheel_speeds']
    flipped = bytearray(speeds)
    flipped[5] ^= 0x01  # a payload byte: COBS stays valid, the CRC does not
    lines.append(line('bad_crc_payload_bit', bytes(flipped), ['crc_error']))
    flipped = bytearray(speeds)
    flipped[-2] ^= 0x80  # the CRC's high byte
    lines.append(line('bad_crc_in_crc', bytes(flipped), ['crc_error']))
    swapped = bytearray(speeds)
    swapped[3], swapped[4] = swapped[4], swapped[3]
    lines.append(line('bad_crc_swapped_bytes', bytes(swapped), ['crc_error']))
    lines.append(line('bad_truncated_then_delimiter', speeds[:7] + b'\x00', ['crc_error']))
    lines.append(line('bad_truncated_header_only', bytes.fromhex('03 21 05 00'), ['framing_error']))
    lines.append(line('bad_empty_cobs_block', bytes.fromhex('01 00'), ['framing_error']))
    lines.append(line('bad_one_byte', bytes.fromhex('02 21 00'), ['framing_error']))
    lines.append(line('bad_cobs_code_past_end', bytes.fromhex('07 21 00 11 00'),
                      ['framing_error', 'framing_error']))
    lines.append(line('bad_oversize', bytes(range(1, 41)) + b'\x00', ['oversize']))
    lines.append(line('bad_oversize_exactly_32', bytes([0x55] * 32) + b'\x00', ['oversize']))
    lines.append(line('bad_version_1', encode_frame(Hello(), 3, version=1),
                      [f'invalid v=1 seq=3 type={int(MsgType.HELLO)} error={int(NakError.BAD_VERSION)}']))
    lines.append(line('bad_version_0_speeds', encode_frame(SetWheelSpeeds((1, 1, 1, 1)), 9, version=0),
                      [f'invalid v=0 seq=9 type={int(MsgType.SET_WHEEL_SPEEDS)} '
                       f'error={int(NakError.BAD_VERSION)}']))
    lines.append(line('bad_unknown_type', encode_raw(PROTOCOL_VERSION, 0x1F, 4, b'\x01\x02'),
                      [f'invalid v={PROTOCOL_VERSION} seq=4 type=31 error={int(NakError.UNKNOWN_TYPE)}']))
    lines.append(line('bad_unknown_type_zero', encode_raw(PROTOCOL_VERSION, 0x00, 5, b''),
                      [f'invalid v={PROTOCOL_VERSION} seq=5 type=0 error={int(NakError.UNKNOWN_TYPE)}']))
    lines.append(line('bad_length_stream',
                      encode_raw(PROTOCOL_VERSION, MsgType.SET_STREAM, 6, b'\x14\x00\x00'),
                      [f'invalid v={PROTOCOL_VERSION} seq=6 type={int(MsgType.SET_STREAM)} '
                       f'error={int(NakError.BAD_LENGTH)}']))
    lines.append(line('bad_length_hello', encode_raw(PROTOCOL_VERSION, MsgType.HELLO, 7, b'\x00'),
                      [f'invalid v={PROTOCOL_VERSION} seq=7 type={int(MsgType.HELLO)} '
                       f'error={int(NakError.BAD_LENGTH)}']))
    lines.append(line('bad_length_speeds_short',
                      encode_raw(PROTOCOL_VERSION, MsgType.SET_WHEEL_SPEEDS, 8, bytes(6)),
                      [f'invalid v={PROTOCOL_VERSION} seq=8 type={int(MsgType.SET_WHEEL_SPEEDS)} '
                       f'error={int(NakError.BAD_LENGTH)}']))
    lines.append(line('stream_two_frames', frames['ok_hello'] + speeds, [hello_text, speeds_text]))
    lines.append(line('stream_extra_delimiters', b'\x00\x00' + frames['ok_hello'] + b'\x00\x00\x00' + speeds,
                      [hello_text, speeds_text]))
    lines.append(line('stream_garbage_then_frame', bytes.fromhex('ff 13 37 00') + speeds,
                      ['framing_error', speeds_text]))
    lines.append(line('stream_garbage_glued_to_frame', bytes.fromhex('aa aa aa') + speeds, ['framing_error']))
    lines.append(line('stream_oversize_then_frame', bytes([0x42] * 50) + b'\x00' + frames['ok_hello'],
                      ['oversize', hello_text]))
    lines.append(line('stream_truncated_then_frame', speeds[:7] + b'\x00' + frames['ok_hello'],
                      ['crc_error', hello_text]))
    lines.append(line('stream_partial_tail', frames['ok_hello'] + speeds[:-1], [hello_text]))
    path = Path(__file__).with_name('test_vectors.txt')
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    print(f'wrote {len(lines) - 3} vectors to {path}')


if __name__ == '__main__':
    main()
