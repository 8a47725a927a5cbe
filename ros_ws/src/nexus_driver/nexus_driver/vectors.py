"""The shared protocol test vectors (``protocol/test_vectors.txt``): reading them and describing
decoder output in their canonical text form (the C host test prints the same form).

File format, one vector per line (``#`` starts a comment)::

    name | wire bytes in hex | event ; event ; ...

An event is ``crc_error``, ``framing_error``, ``oversize``, ``invalid v=V seq=S type=T error=E``
(CRC right, content refused; T and E as numbers) or ``frame v=V seq=S type=NAME fields...`` with the
fields in wire units: VERSION ``fw=1.2.3 proto=P cpt=C``; SET_WHEEL_SPEEDS ``mrad=a,b,c,d``; SET_PWM
``permille=a,b,c,d``; SET_PID ``kp=x ki=y kd=z`` (printf %g of the float32); SET_STREAM ``period=P``;
FEEDBACK ``time=T counts=a,b,c,d cspeed=a,b,c,d status=S battery=B runaway=R`` (time: low 16 bits
of ms, cspeed: 0.02 rad/s, status: number, battery: 100 mV units, runaway: bit w = wheel w); ACK
``ack=S``; NAK ``nak=S error=E``.
Vectors named ``ok_*`` hold exactly one frame, which both codecs must re-encode byte for byte.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .protocol import (
    DELIMITER,
    FEEDBACK_SPEED_SCALE,
    MESSAGE_TYPES,
    Ack,
    Feedback,
    Frame,
    FrameDecoder,
    Invalid,
    Nak,
    SetPid,
    SetPwm,
    SetStream,
    SetWheelSpeeds,
    Version,
    encode_payload,
)


def _vectors_path() -> Path:
    """The file next to the sources (editable install, source tree), else the installed share copy."""
    source = Path(__file__).resolve().parents[1] / 'protocol' / 'test_vectors.txt'
    if source.exists():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('nexus_driver')) / 'protocol' / 'test_vectors.txt'
    except (ImportError, LookupError, ValueError):
        return source


VECTORS_PATH = _vectors_path()


@dataclass(frozen=True)
class Vector:
    """One line of the vector file."""

    name: str
    data: bytes
    events: tuple[str, ...]


def load_vectors(path: Path = VECTORS_PATH) -> list[Vector]:
    """Parse the vector file."""
    vectors = []
    for line in path.read_text(encoding='utf-8').splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        name, hex_bytes, events = (part.strip() for part in line.split('|'))
        vectors.append(
            Vector(name, bytes.fromhex(hex_bytes), tuple(e.strip() for e in events.split(';') if e.strip()))
        )
    return vectors


def _ints(values) -> str:
    return ','.join(str(int(v)) for v in values)


def _g(value: float) -> str:
    return f'{value:g}'


def describe(frame: Frame) -> str:
    """The canonical text of one decoded frame."""
    m = frame.message
    head = f'v={frame.version} seq={frame.seq}'
    if isinstance(m, Invalid):
        return f'invalid {head} type={m.msg_type} error={int(m.error)}'
    text = f'frame {head} type={MESSAGE_TYPES[type(m)].name}'
    if isinstance(m, Version):
        text += f' fw={".".join(str(x) for x in m.firmware_version)} proto={m.protocol_version}'
        text += f' cpt={m.counts_per_turn}'
    elif isinstance(m, SetWheelSpeeds):
        text += f' mrad={_ints(round(v * 1000) for v in m.speeds)}'
    elif isinstance(m, SetPwm):
        text += f' permille={_ints(round(v * 1000) for v in m.duty)}'
    elif isinstance(m, SetPid):
        text += f' kp={_g(m.kp)} ki={_g(m.ki)} kd={_g(m.kd)}'
    elif isinstance(m, SetStream):
        text += f' period={m.period_ms}'
    elif isinstance(m, Feedback):
        text += f' time={m.board_time_ms} counts={_ints(m.counts)}'
        text += f' cspeed={_ints(round(v * FEEDBACK_SPEED_SCALE) for v in m.speeds)} status={int(m.status)}'
        text += f' battery={encode_payload(m)[25]}'  # the wire byte, 100 mV units
        text += f' runaway={sum(1 << w for w, flag in enumerate(m.runaway) if flag)}'  # bit w: wheel w
    elif isinstance(m, Ack):
        text += f' ack={m.seq}'
    elif isinstance(m, Nak):
        text += f' nak={m.seq} error={int(m.error)}'
    return text


_ERRORS = (('crc_errors', 'crc_error'), ('framing_errors', 'framing_error'), ('oversize', 'oversize'))


def decode_events(data: bytes, decoder: FrameDecoder | None = None) -> list[str]:
    """Feed ``data`` one delimited chunk at a time and describe what the decoder made of each."""
    decoder = decoder or FrameDecoder()
    events: list[str] = []
    pieces = data.split(DELIMITER)
    for i, piece in enumerate(pieces):
        chunk = piece if i == len(pieces) - 1 else piece + DELIMITER
        before = decoder.counters()
        frames = decoder.feed(chunk)
        after = decoder.counters()
        for counter, name in _ERRORS:
            events.extend([name] * (after[counter] - before[counter]))
        events.extend(describe(f) for f in frames)
    return events
