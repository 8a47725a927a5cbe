"""The host <-> Nexus board serial protocol (pure core: no ROS, no I/O).

Wire format (``docs/protocol.md`` has the byte-by-byte tables; the C codec in
``firmware/src/nx_codec.c`` is the same protocol and both are checked against
``protocol/test_vectors.txt``)::

    COBS( header(2) | payload(0..26) | crc16(2) ) | 0x00

    header[0] = version << 5 | type   (version 1..7, type 0..31)
    header[1] = sequence number       (uint8, per sender, wraps)
    crc16     = CRC-16/CCITT-FALSE over header + payload, little endian

Every frame, delimiter included, is at most 32 bytes on the wire. Multi-byte fields are little
endian. The decoder never raises on input bytes: garbage is counted and skipped, and it
resynchronises on the next 0x00.

One module over 450 lines: the vocabulary, payload layouts, COBS/CRC framing and the stream decoder
are one wire contract, mirrored by nx_codec.c and checked as one against test_vectors.txt.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, fields
from enum import IntEnum, IntFlag

PROTOCOL_VERSION = 2  # 2: FEEDBACK carries the runaway latches, NAK RUNAWAY

HEADER_BYTES = 2
CRC_BYTES = 2
MAX_PAYLOAD_BYTES = 26
MAX_FRAME_BYTES = 32  # on the wire: COBS overhead byte + header + payload + CRC + 0x00 delimiter
MAX_RAW_BYTES = HEADER_BYTES + MAX_PAYLOAD_BYTES + CRC_BYTES  # 30, before COBS
MAX_ENCODED_BYTES = MAX_FRAME_BYTES - 1  # 31, COBS block without the delimiter
DELIMITER = b'\x00'

# Board-side limits (the board NAKs VALUE_OUT_OF_RANGE beyond them; the encoder allows the wider
# wire range so that the refusal itself can be tested).
MAX_WHEEL_SPEED = 15.0  # rad/s
MAX_DUTY = 1.0  # SET_PWM, fraction of full PWM
MAX_PID_GAIN = 1000.0
MIN_STREAM_PERIOD_MS = 10
MAX_STREAM_PERIOD_MS = 10000
COMMAND_TIMEOUT_MS = 250  # command watchdog

SPEED_SCALE = 1000.0  # SET_WHEEL_SPEEDS: int16 in mrad/s
DUTY_SCALE = 1000.0  # SET_PWM: int16 in 1/1000 of full duty
FEEDBACK_SPEED_SCALE = 50.0  # FEEDBACK: int11 in 0.02 rad/s (+-20.46 rad/s), bit 11: runaway
FEEDBACK_SPEED_MAX_RAW = 1023
FEEDBACK_RUNAWAY_BIT = 0x800
BATTERY_SCALE_MV = 100  # FEEDBACK: uint8 in 100 mV (0 = not measured)
BOARD_TIME_MODULO = 1 << 16  # FEEDBACK carries the low 16 bits of the board's ms clock


class MsgType(IntEnum):
    """Message types (5 bits). Host -> board below 0x10, board -> host from 0x10."""

    HELLO = 0x01
    SET_WHEEL_SPEEDS = 0x02
    SET_PWM = 0x03
    SET_PID = 0x04
    SET_STREAM = 0x05
    ESTOP = 0x06
    CLEAR = 0x07
    VERSION = 0x11
    FEEDBACK = 0x12
    ACK = 0x13
    NAK = 0x14


class StatusFlag(IntFlag):
    """FEEDBACK status bits."""

    NONE = 0
    WATCHDOG = 0x01  # no valid motion command for COMMAND_TIMEOUT_MS: motors stopped
    ESTOP = 0x02  # e-stop latched (ESTOP received), cleared by CLEAR
    PWM_MODE = 0x04  # open-loop SET_PWM diagnostics active (speed PID off)
    SATURATED = 0x08  # a wheel's output is at its limit: full duty or (speed loop) the current limit
    LOW_BATTERY = 0x10  # battery below the firmware's threshold
    RX_ERROR = 0x20  # the board dropped bad bytes/frames since the previous FEEDBACK
    BOOTED = 0x40  # set from reset until the first HELLO: a reboot shows up here
    WDT_RESET = 0x80  # the last reset was caused by the AVR hardware watchdog


class NakError(IntEnum):
    """NAK error codes. A frame with a bad CRC is never answered (its seq cannot be trusted)."""

    BAD_VERSION = 1
    BAD_LENGTH = 2
    UNKNOWN_TYPE = 3
    VALUE_OUT_OF_RANGE = 4
    ESTOP_ACTIVE = 5
    NOT_A_COMMAND = 6  # a board -> host type sent to the board
    NOT_READY = 7  # a motion command before the first HELLO since reset
    RUNAWAY = 8  # SET_WHEEL_SPEEDS while a runaway is latched (until CLEAR); SET_PWM stays allowed


# ----------------------------------------------------------------------------------------------
# Messages (physical units; the encoder quantises)


@dataclass(frozen=True)
class Hello:
    """Host -> board handshake. Answered with VERSION whatever the frame's protocol version."""


@dataclass(frozen=True)
class Version:
    """Board -> host: firmware version (major, minor, patch), protocol version, counts per wheel turn."""

    firmware_version: tuple[int, int, int]
    protocol_version: int
    counts_per_turn: int


@dataclass(frozen=True)
class SetWheelSpeeds:
    """Four wheel speed set points in rad/s, order FL, FR, RL, RR, positive drives forward."""

    speeds: tuple[float, float, float, float]


@dataclass(frozen=True)
class SetPwm:
    """Open-loop duty per wheel (diagnostics), -1..1, order FL, FR, RL, RR."""

    duty: tuple[float, float, float, float]


@dataclass(frozen=True)
class SetPid:
    """Speed-loop gains for all wheels: duty per rad/s (kp), per rad (ki), per rad/s^2 (kd)."""

    kp: float
    ki: float
    kd: float


@dataclass(frozen=True)
class SetStream:
    """FEEDBACK period in ms; 0 stops the stream."""

    period_ms: int


@dataclass(frozen=True)
class Feedback:
    """Board -> host, streamed.

    ``board_time_ms`` is the low 16 bits of the board's ms clock (use ``BoardTimeUnwrapper``);
    ``counts`` are the signed 32-bit quadrature counts, ``speeds`` the measured wheel speeds in rad/s
    (0.02 rad/s resolution, +-20.46 rad/s), both FL, FR, RL, RR and already sign-corrected so that
    positive means forward; ``battery_mv`` 0 means not measured. ``runaway`` per wheel: the board's
    runaway guard stopped the motors because of that wheel (full duty, speed moving away from the
    set point); latched until CLEAR.
    """

    board_time_ms: int
    counts: tuple[int, int, int, int]
    speeds: tuple[float, float, float, float]
    battery_mv: int
    status: StatusFlag
    runaway: tuple[bool, bool, bool, bool] = (False, False, False, False)


@dataclass(frozen=True)
class Estop:
    """Host -> board: latch the e-stop (motors off, motion commands NAKed) until CLEAR."""


@dataclass(frozen=True)
class Clear:
    """Host -> board: release the e-stop."""


@dataclass(frozen=True)
class Ack:
    """Board -> host: the command with sequence number ``seq`` was accepted."""

    seq: int


@dataclass(frozen=True)
class Nak:
    """Board -> host: the command with sequence number ``seq`` was refused."""

    seq: int
    error: NakError | int


@dataclass(frozen=True)
class Invalid:
    """A frame whose CRC is right but whose content is not a valid message of our version."""

    msg_type: int
    payload: bytes
    error: NakError


Message = (
    Hello | Version | SetWheelSpeeds | SetPwm | SetPid | SetStream | Feedback | Estop | Clear | Ack | Nak
)

MESSAGE_TYPES: dict[type, MsgType] = {
    Hello: MsgType.HELLO,
    Version: MsgType.VERSION,
    SetWheelSpeeds: MsgType.SET_WHEEL_SPEEDS,
    SetPwm: MsgType.SET_PWM,
    SetPid: MsgType.SET_PID,
    SetStream: MsgType.SET_STREAM,
    Feedback: MsgType.FEEDBACK,
    Estop: MsgType.ESTOP,
    Clear: MsgType.CLEAR,
    Ack: MsgType.ACK,
    Nak: MsgType.NAK,
}

HOST_TO_BOARD = frozenset(t for t in MsgType if t < 0x10)

PAYLOAD_LENGTHS: dict[MsgType, int] = {
    MsgType.HELLO: 0,
    MsgType.VERSION: 6,
    MsgType.SET_WHEEL_SPEEDS: 8,
    MsgType.SET_PWM: 8,
    MsgType.SET_PID: 12,
    MsgType.SET_STREAM: 2,
    MsgType.FEEDBACK: 26,
    MsgType.ESTOP: 0,
    MsgType.CLEAR: 0,
    MsgType.ACK: 1,
    MsgType.NAK: 2,
}


@dataclass(frozen=True)
class Frame:
    """One CRC-valid frame: its sequence number, decoded message and protocol version."""

    seq: int
    message: Message | Invalid
    version: int = PROTOCOL_VERSION


# ----------------------------------------------------------------------------------------------
# CRC and COBS


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor (check 0x29B1)."""
    crc = 0xFFFF
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[(crc >> 8) ^ byte]
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result holds no 0x00 (delimiter not appended)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(0xFF)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes | None:
    """Inverse of ``cobs_encode``; None if ``data`` is not a valid COBS block."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        end = i + code
        if code == 0 or end > n:
            return None
        block = data[i + 1 : end]
        if 0 in block:
            return None
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# ----------------------------------------------------------------------------------------------
# Payloads


def _int(value: float, scale: float, lo: int, hi: int, what: str) -> int:
    if not math.isfinite(value):
        raise ValueError(f'{what} must be finite, got {value}')
    raw = round(value * scale)
    if not lo <= raw <= hi:
        raise ValueError(f'{what} {value} is outside the wire range [{lo / scale}, {hi / scale}]')
    return raw


def _four(values: tuple[float, ...], what: str) -> tuple[float, ...]:
    values = tuple(values)
    if len(values) != 4:
        raise ValueError(f'{what} needs 4 values, got {len(values)}')
    return values


def _speed_field(raw: int, runaway: bool) -> int:
    """One 12-bit FEEDBACK speed field: the speed as signed 11 bits, the wheel's runaway bit on top."""
    return (raw & 0x7FF) | (FEEDBACK_RUNAWAY_BIT if runaway else 0)


def _field_speed(field: int) -> tuple[int, bool]:
    raw = field & 0x7FF
    return (raw - 0x800 if raw & 0x400 else raw), bool(field & FEEDBACK_RUNAWAY_BIT)


def _pack12(a: int, b: int) -> bytes:
    word = (a & 0xFFF) | ((b & 0xFFF) << 12)
    return word.to_bytes(3, 'little')


def _unpack12(data: bytes) -> tuple[int, int]:
    word = int.from_bytes(data, 'little')
    return word & 0xFFF, (word >> 12) & 0xFFF


def _wrap_int32(value: int) -> int:
    return ((int(value) + (1 << 31)) % (1 << 32)) - (1 << 31)


def encode_payload(message: Message) -> bytes:
    """The payload bytes of ``message``; ValueError if a value does not fit its wire field."""
    if isinstance(message, (Hello, Estop, Clear)):
        return b''
    if isinstance(message, Version):
        major, minor, patch = message.firmware_version
        return struct.pack('<BBBBH', major, minor, patch, message.protocol_version, message.counts_per_turn)
    if isinstance(message, SetWheelSpeeds):
        speeds = _four(message.speeds, 'speeds')
        return struct.pack('<4h', *(_int(v, SPEED_SCALE, -32768, 32767, 'wheel speed') for v in speeds))
    if isinstance(message, SetPwm):
        duty = _four(message.duty, 'duty')
        return struct.pack('<4h', *(_int(v, DUTY_SCALE, -32768, 32767, 'duty') for v in duty))
    if isinstance(message, SetPid):
        return struct.pack('<3f', message.kp, message.ki, message.kd)
    if isinstance(message, SetStream):
        return struct.pack('<H', message.period_ms)
    if isinstance(message, Feedback):
        raw = []
        for v in _four(message.speeds, 'speeds'):
            if math.isnan(v):
                raise ValueError('feedback speed is NaN')
            r = round(max(-FEEDBACK_SPEED_MAX_RAW, min(FEEDBACK_SPEED_MAX_RAW, v * FEEDBACK_SPEED_SCALE)))
            raw.append(r)
        runaway = _four(message.runaway, 'runaway')
        fields = [_speed_field(r, bool(f)) for r, f in zip(raw, runaway, strict=True)]
        counts = [_wrap_int32(c) for c in _four(message.counts, 'counts')]
        battery = max(0, min(255, round(message.battery_mv / BATTERY_SCALE_MV)))
        return (
            struct.pack('<H4i', message.board_time_ms % BOARD_TIME_MODULO, *counts)
            + _pack12(fields[0], fields[1])
            + _pack12(fields[2], fields[3])
            + struct.pack('<BB', int(message.status) & 0xFF, battery)
        )
    if isinstance(message, Ack):
        return struct.pack('<B', message.seq)
    if isinstance(message, Nak):
        return struct.pack('<BB', message.seq, int(message.error))
    raise TypeError(f'not a protocol message: {message!r}')


def decode_payload(msg_type: int, payload: bytes) -> Message | Invalid:
    """Decode a payload of a known type; ``Invalid`` for an unknown type or a wrong length."""
    try:
        kind = MsgType(msg_type)
    except ValueError:
        return Invalid(msg_type, bytes(payload), NakError.UNKNOWN_TYPE)
    if len(payload) != PAYLOAD_LENGTHS[kind]:
        return Invalid(msg_type, bytes(payload), NakError.BAD_LENGTH)
    if kind is MsgType.HELLO:
        return Hello()
    if kind is MsgType.ESTOP:
        return Estop()
    if kind is MsgType.CLEAR:
        return Clear()
    if kind is MsgType.VERSION:
        major, minor, patch, proto, cpt = struct.unpack('<BBBBH', payload)
        return Version((major, minor, patch), proto, cpt)
    if kind is MsgType.SET_WHEEL_SPEEDS:
        return SetWheelSpeeds(tuple(v / SPEED_SCALE for v in struct.unpack('<4h', payload)))
    if kind is MsgType.SET_PWM:
        return SetPwm(tuple(v / DUTY_SCALE for v in struct.unpack('<4h', payload)))
    if kind is MsgType.SET_PID:
        return SetPid(*struct.unpack('<3f', payload))
    if kind is MsgType.SET_STREAM:
        return SetStream(struct.unpack('<H', payload)[0])
    if kind is MsgType.FEEDBACK:
        time_ms, *counts = struct.unpack_from('<H4i', payload)
        wheels = [_field_speed(f) for f in (*_unpack12(payload[18:21]), *_unpack12(payload[21:24]))]
        speeds = tuple(raw / FEEDBACK_SPEED_SCALE for raw, _ in wheels)
        status, battery = payload[24], payload[25]
        return Feedback(time_ms, tuple(counts), speeds, battery * BATTERY_SCALE_MV, StatusFlag(status),
                        tuple(runaway for _, runaway in wheels))
    if kind is MsgType.ACK:
        return Ack(payload[0])
    seq, error = payload
    try:
        return Nak(seq, NakError(error))
    except ValueError:
        return Nak(seq, error)


# ----------------------------------------------------------------------------------------------
# Frames


def encode_raw(version: int, msg_type: int, seq: int, payload: bytes) -> bytes:
    """Frame arbitrary header values and payload (for tests and fault injection)."""
    if not (0 <= version <= 7 and 0 <= msg_type <= 31 and 0 <= seq <= 255):
        raise ValueError(f'header out of range: version={version} type={msg_type} seq={seq}')
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f'payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}')
    body = bytes(((version << 5) | msg_type, seq)) + bytes(payload)
    body += crc16_ccitt_false(body).to_bytes(2, 'little')
    return cobs_encode(body) + DELIMITER


def encode_frame(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The wire bytes of one frame (COBS block + 0x00), at most ``MAX_FRAME_BYTES``."""
    return encode_raw(version, MESSAGE_TYPES[type(message)], seq & 0xFF, encode_payload(message))


def quantize(message: Message) -> Message:
    """The message as the receiver will see it (wire resolution and ranges applied)."""
    return decode_payload(MESSAGE_TYPES[type(message)], encode_payload(message))


@dataclass
class FrameDecoder:
    """Stream decoder: feed it any bytes, get the CRC-valid frames back; never raises.

    Counters: ``frames_ok`` (valid messages), ``crc_errors``, ``framing_errors`` (bad COBS or
    shorter than header + CRC), ``oversize`` (more than 31 bytes before a delimiter),
    ``bad_version``, ``unknown_type``, ``bad_length`` (CRC right, content not ours: returned as
    ``Invalid``), ``resyncs`` (valid frames that followed discarded bytes) and ``bytes_discarded``.
    """

    frames_ok: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    resyncs: int = 0
    oversize: int = 0
    unknown_type: int = 0
    bad_version: int = 0
    bad_length: int = 0
    bytes_discarded: int = 0
    _pending: bytearray = field(default_factory=bytearray, repr=False)
    _overflow: int = field(default=0, repr=False)  # bytes dropped from the current over-long chunk
    _dirty: bool = field(default=False, repr=False)  # bytes were discarded since the last good frame

    def counters(self) -> dict[str, int]:
        """All counters by name (for diagnostics)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if not f.name.startswith('_')}

    def reset(self) -> None:
        """Drop a partial frame (e.g. after a reconnect); counters are kept."""
        self._pending.clear()
        self._overflow = 0

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames completed by it, in order."""
        frames: list[Frame] = []
        chunks = bytes(data).split(DELIMITER)
        for i, chunk in enumerate(chunks):
            last = i == len(chunks) - 1
            if self._overflow or len(self._pending) + len(chunk) > MAX_ENCODED_BYTES:
                self._overflow += len(self._pending) + len(chunk)
                self._pending.clear()
                if not last:
                    self.oversize += 1
                    self._discard(self._overflow + 1)  # the delimiter too
                    self._overflow = 0
                continue
            self._pending += chunk
            if last:
                break
            block = bytes(self._pending)
            self._pending.clear()
            if block:
                frame = self._decode_block(block)
                if frame is not None:
                    frames.append(frame)
        return frames

    def _discard(self, count: int) -> None:
        self.bytes_discarded += count
        self._dirty = True

    def _decode_block(self, block: bytes) -> Frame | None:
        raw = cobs_decode(block)
        if raw is None or len(raw) < HEADER_BYTES + CRC_BYTES:
            self.framing_errors += 1
            self._discard(len(block) + 1)
            return None
        body, crc = raw[:-CRC_BYTES], int.from_bytes(raw[-CRC_BYTES:], 'little')
        if crc16_ccitt_false(body) != crc:
            self.crc_errors += 1
            self._discard(len(block) + 1)
            return None
        if self._dirty:
            self.resyncs += 1
            self._dirty = False
        version, msg_type, seq = body[0] >> 5, body[0] & 0x1F, body[1]
        payload = body[HEADER_BYTES:]
        if version != PROTOCOL_VERSION:
            self.bad_version += 1
            return Frame(seq, Invalid(msg_type, payload, NakError.BAD_VERSION), version)
        message = decode_payload(msg_type, payload)
        if isinstance(message, Invalid):
            if message.error is NakError.UNKNOWN_TYPE:
                self.unknown_type += 1
            else:
                self.bad_length += 1
        else:
            self.frames_ok += 1
        return Frame(seq, message, version)


class BoardTimeUnwrapper:
    """Turns FEEDBACK's 16-bit board time into a monotonic ms count (valid while frames arrive
    more often than every 65.5 s; the stream period is at most 10 s)."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._total = 0

    def reset(self) -> None:
        """Forget the history (after a board reboot or a reconnect)."""
        self._last = None
        self._total = 0

    def step(self, board_time_ms: int) -> int:
        """The ms a new 16-bit sample would add (0 before the first), without taking it."""
        if self._last is None:
            return 0
        return (int(board_time_ms) - self._last) % BOARD_TIME_MODULO

    def update(self, board_time_ms: int) -> int:
        """Return the unwrapped board time in ms for a new 16-bit sample."""
        raw = int(board_time_ms) % BOARD_TIME_MODULO
        if self._last is None:
            self._total = raw
        else:
            self._total += (raw - self._last) % BOARD_TIME_MODULO
        self._last = raw
        return self._total
