"""The Python protocol codec: shared test vectors, round trips, resynchronisation, fuzzing."""

from __future__ import annotations

import binascii
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nexus_driver import protocol as p
from nexus_driver.vectors import decode_events, describe, load_vectors

VECTORS = load_vectors()

# ---------------------------------------------------------------------------------------------- strategies

i16_speed = st.integers(-32768, 32767).map(lambda v: v / 1000.0)
four = st.tuples
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)

messages = st.one_of(
    st.just(p.Hello()),
    st.just(p.Estop()),
    st.just(p.Clear()),
    st.builds(
        p.Version,
        st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)),
        st.integers(0, 255),
        st.integers(0, 65535),
    ),
    st.builds(p.SetWheelSpeeds, four(i16_speed, i16_speed, i16_speed, i16_speed)),
    st.builds(p.SetPwm, four(i16_speed, i16_speed, i16_speed, i16_speed)),
    st.builds(p.SetPid, f32, f32, f32),
    st.builds(p.SetStream, st.integers(0, 65535)),
    st.builds(
        p.Feedback,
        st.integers(0, 65535),
        four(*[st.integers(-(2**31), 2**31 - 1)] * 4),
        four(*[st.integers(-1023, 1023).map(lambda v: v / 50.0)] * 4),
        st.integers(0, 255).map(lambda v: v * 100),
        st.integers(0, 255).map(p.StatusFlag),
        four(*[st.booleans()] * 4),
    ),
    st.builds(p.Ack, st.integers(0, 255)),
    st.builds(p.Nak, st.integers(0, 255), st.sampled_from(list(p.NakError))),
)


def _same(a: p.Message, b: p.Message) -> bool:
    """Equal, with floats compared at their wire resolution."""
    if type(a) is not type(b):
        return False
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, tuple) and x and isinstance(x[0], float):
            if not all(math.isclose(u, v, abs_tol=1e-9) for u, v in zip(x, y, strict=True)):
                return False
        elif x != y:
            return False
    return True


# ---------------------------------------------------------------------------------------------- vectors


def test_crc_is_ccitt_false() -> None:
    assert p.crc16_ccitt_false(b'123456789') == 0x29B1  # the catalogue check value
    rng = random.Random(3)
    for _ in range(200):
        data = rng.randbytes(rng.randrange(0, 40))
        assert p.crc16_ccitt_false(data) == binascii.crc_hqx(data, 0xFFFF)  # independent oracle


def test_vector_file_covers_every_message_type_and_error() -> None:
    text = ' '.join(e for v in VECTORS for e in v.events)
    for kind in p.MsgType:
        assert f'type={kind.name}' in text, kind
    for event in ('crc_error', 'framing_error', 'oversize'):
        assert event in text
    for error in (p.NakError.BAD_VERSION, p.NakError.UNKNOWN_TYPE, p.NakError.BAD_LENGTH):
        assert f'error={int(error)}' in text
    assert len(VECTORS) >= 30


@pytest.mark.parametrize('vector', VECTORS, ids=[v.name for v in VECTORS])
def test_vector_decodes_as_stated(vector) -> None:
    assert decode_events(vector.data) == list(vector.events)
    # the same bytes fed one at a time give the same frames
    decoder = p.FrameDecoder()
    frames = [f for b in vector.data for f in decoder.feed(bytes([b]))]
    assert [describe(f) for f in frames] == [e for e in vector.events if e.startswith(('frame', 'invalid'))]


@pytest.mark.parametrize('vector', [v for v in VECTORS if v.name.startswith('ok_')], ids=lambda v: v.name)
def test_good_vectors_reencode_byte_for_byte(vector) -> None:
    (frame,) = p.FrameDecoder().feed(vector.data)
    assert p.encode_frame(frame.message, frame.seq) == vector.data
    assert len(vector.data) <= p.MAX_FRAME_BYTES


def test_feedback_vector_in_physical_units() -> None:
    (vector,) = [v for v in VECTORS if v.name == 'ok_feedback']
    (frame,) = p.FrameDecoder().feed(vector.data)
    fb = frame.message
    assert isinstance(fb, p.Feedback)
    assert fb.counts == (1, -2, 3072, -3073)
    assert fb.speeds == pytest.approx((1.24, -4.56, 12.0, 0.0))  # 0.02 rad/s resolution
    assert fb.battery_mv == 12300
    assert fb.status == p.StatusFlag.WATCHDOG | p.StatusFlag.BOOTED
    assert fb.board_time_ms == 4464


# ---------------------------------------------------------------------------------------------- round trips


@settings(max_examples=300, deadline=None)
@given(messages, st.integers(0, 255))
def test_round_trip_and_size(message, seq) -> None:
    data = p.encode_frame(message, seq)
    assert len(data) <= p.MAX_FRAME_BYTES
    assert data.count(0) == 1 and data.endswith(b'\x00')
    decoder = p.FrameDecoder()
    (frame,) = decoder.feed(data)
    assert frame.seq == seq and frame.version == p.PROTOCOL_VERSION
    assert _same(frame.message, message)
    assert decoder.frames_ok == 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(messages, st.integers(0, 255)), min_size=1, max_size=20), st.data())
def test_stream_split_anywhere(items, data) -> None:
    wire = b''.join(p.encode_frame(m, s) for m, s in items)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=8)))
    decoder = p.FrameDecoder()
    frames = []
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        frames += decoder.feed(wire[a:b])
    assert [f.seq for f in frames] == [s for _, s in items]
    assert all(_same(f.message, m) for f, (m, _) in zip(frames, items, strict=True))
    assert decoder.crc_errors == decoder.framing_errors == decoder.oversize == 0


def test_quantisation_resolution_and_limits() -> None:
    assert p.quantize(p.SetWheelSpeeds((0.0014, -0.0016, 14.9995, 0.0))).speeds == pytest.approx(
        (0.001, -0.002, 15.0, 0.0)
    )
    # resolution better than 0.01 rad/s over +-15 rad/s
    q = p.quantize(p.SetWheelSpeeds((15.0, -15.0, 0.005, -0.005)))
    assert max(abs(a - b) for a, b in zip(q.speeds, (15.0, -15.0, 0.005, -0.005), strict=True)) <= 0.0005
    for bad in (math.nan, math.inf, 33.0, -32.769):
        with pytest.raises(ValueError):
            p.encode_frame(p.SetWheelSpeeds((bad, 0.0, 0.0, 0.0)), 0)
    with pytest.raises(ValueError):
        p.encode_frame(p.SetWheelSpeeds((0.0, 0.0, 0.0)), 0)
    fb = p.quantize(p.Feedback(70000, (2**31, 0, 0, 0), (30.0, -30.0, 0.004, 0.0), 99999, p.StatusFlag.NONE))
    assert fb.board_time_ms == 70000 % 65536
    assert fb.counts[0] == -(2**31)  # wraps like the firmware's int32
    assert fb.speeds[:2] == (20.46, -20.46)  # saturates
    assert fb.battery_mv == 25500
    assert fb.runaway == (False,) * 4


@settings(max_examples=300, deadline=None)
@given(four(*[st.floats(-25.0, 25.0)] * 4), four(*[st.booleans()] * 4))
def test_feedback_runaway_bits_never_touch_the_speeds(speeds, runaway) -> None:
    """Each wheel's runaway bit rides on top of its 11-bit speed: any speed, any flags, both survive."""
    fb = p.quantize(p.Feedback(1, (0, 0, 0, 0), speeds, 0, p.StatusFlag.NONE, runaway))
    assert fb.runaway == runaway
    clear = p.quantize(p.Feedback(1, (0, 0, 0, 0), speeds, 0, p.StatusFlag.NONE))
    assert fb.speeds == clear.speeds
    for got, sent in zip(fb.speeds, speeds, strict=True):
        assert abs(got - max(-20.46, min(20.46, sent))) <= 0.01 + 1e-9


def test_board_time_unwrapper() -> None:
    unwrap = p.BoardTimeUnwrapper()
    times = list(range(60000, 200000, 7919))
    assert [unwrap.update(t % 65536) for t in times] == times
    unwrap.reset()
    assert unwrap.update(5) == 5


# ---------------------------------------------------------------------------------------------- garbage


def test_resync_after_garbage_with_delimiter() -> None:
    decoder = p.FrameDecoder()
    frame = p.encode_frame(p.SetWheelSpeeds((1.0, 2.0, 3.0, 4.0)), 42)
    frames = decoder.feed(bytes([0x13, 0x37, 0x99, 0x00]) + frame)
    assert [f.seq for f in frames] == [42]
    assert decoder.framing_errors + decoder.crc_errors == 1
    assert decoder.resyncs == 1 and decoder.bytes_discarded == 4


def test_long_garbage_is_oversize_and_bounded() -> None:
    decoder = p.FrameDecoder()
    garbage = bytes(random.Random(1).randrange(1, 256) for _ in range(100_000))  # no 0x00 at all
    assert decoder.feed(garbage) == []
    assert len(decoder._pending) <= p.MAX_ENCODED_BYTES  # memory stays bounded
    hello = p.encode_frame(p.Hello(), 1)
    frames = decoder.feed(b'\x00' + hello)
    assert [type(f.message) for f in frames] == [p.Hello]
    assert decoder.oversize == 1 and decoder.bytes_discarded == 100_001


@pytest.mark.parametrize('cut', range(1, 13))  # the frame is 13 bytes + delimiter
def test_truncated_frame_is_never_a_frame(cut) -> None:
    frame = p.encode_frame(p.SetWheelSpeeds((1.0, -1.0, 0.5, 0.25)), 7)
    decoder = p.FrameDecoder()
    assert decoder.feed(frame[:cut] + b'\x00') == []
    assert decoder.crc_errors + decoder.framing_errors == 1
    assert [f.seq for f in decoder.feed(frame)] == [7]


def test_every_single_bit_flip_is_caught() -> None:
    frame = p.encode_frame(p.SetWheelSpeeds((1.0, -1.0, 0.5, 0.25)), 7)
    for i in range(len(frame) - 1):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            frames = p.FrameDecoder().feed(bytes(bad) + b'\x00')
            assert all(isinstance(f.message, p.Invalid) for f in frames) or frames == [], (i, bit)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_fuzz_random_bytes_never_raise_nor_yield_bad_crc(data) -> None:
    decoder = p.FrameDecoder()
    for frame in decoder.feed(data):
        # whatever comes out passed the CRC: re-encoding its fields gives back a CRC-valid frame
        if not isinstance(frame.message, p.Invalid):
            assert p.FrameDecoder().feed(p.encode_frame(frame.message, frame.seq))
    assert len(decoder._pending) <= p.MAX_ENCODED_BYTES


def test_fuzz_megabyte_with_frames_interleaved() -> None:
    rng = random.Random(2026)
    decoder = p.FrameDecoder()
    sent, got, bad = [], [], 0
    for i in range(4000):
        garbage = rng.randbytes(rng.randrange(0, 400))
        seq = i % 256
        frame = p.encode_frame(p.SetWheelSpeeds((i / 1000.0, 0.0, 0.0, 0.0)), seq)
        sent.append(seq)
        for f in decoder.feed(garbage + b'\x00' + frame):
            if isinstance(f.message, p.SetWheelSpeeds) and f.message.speeds[1:] == (0.0, 0.0, 0.0):
                got.append(f.seq)
            else:
                bad += 1
        # every CRC-valid frame has a CRC that matches its bytes (checked by re-encoding)
    assert got == sent  # a delimiter before each frame: all of them survive the garbage
    assert bad <= 2  # CRC-16 lets through ~1 in 65536 random blocks; they are counted, not trusted
    assert decoder.crc_errors + decoder.framing_errors + decoder.oversize > 3000
    assert decoder.resyncs > 3000


def test_decoder_counters_and_reset() -> None:
    decoder = p.FrameDecoder()
    decoder.feed(p.encode_raw(p.PROTOCOL_VERSION + 1, p.MsgType.HELLO, 0, b''))
    decoder.feed(p.encode_raw(p.PROTOCOL_VERSION, 0x1E, 0, b''))
    decoder.feed(p.encode_raw(p.PROTOCOL_VERSION, p.MsgType.SET_STREAM, 0, b'\x01'))
    counters = decoder.counters()
    assert counters['bad_version'] == counters['unknown_type'] == counters['bad_length'] == 1
    assert counters['frames_ok'] == 0
    decoder.feed(b'\x05\x21')
    decoder.reset()
    assert [type(f.message) for f in decoder.feed(p.encode_frame(p.Hello(), 0))] == [p.Hello]


def test_nak_with_unknown_code_still_decodes() -> None:
    (frame,) = p.FrameDecoder().feed(p.encode_raw(p.PROTOCOL_VERSION, p.MsgType.NAK, 3, bytes([9, 200])))
    assert frame.message == p.Nak(9, 200)
