"""nexus_bringup: pulse each wheel open-loop and tell which sign to set (no ROS; before driver_node).

    nexus_bringup /dev/ttyUSB0 [--duty 0.2] [--pulse 0.5] [--turned FR=backward,RR=backward]

Jack the vehicle up first: every wheel in turn gets ``--duty`` (SET_PWM, the board's speed loop off)
for ``--pulse`` seconds. Per wheel it reports how far the board's counts moved and whether they
moved the way the duty drives (positive = forward on both). Two things can be wrong, and they are
fixed in different places:

- counts against the duty: the board's speed loop would push that wheel the wrong way (positive
  feedback; the firmware's runaway guard stops it). Only the firmware can fix that: rebuild with the
  wheel's ``ENCODER_SIGN_xx`` flipped if the wheel turned forward, its ``MOTOR_SIGN_xx`` if it turned
  backward (``firmware/src/config.h``; ``make CFLAGS_EXTRA=-DENCODER_SIGN_FR=1``).
- counts with the duty, but the wheel turned backward (the board's "forward" is the wheel's
  backward: motor and encoder both wired the other way): driver_node's ``wheel_signs`` and
  ``encoder_signs`` of that wheel -1.

Which way a wheel turned only the user can see: say it with ``--turned`` (or answer the prompt
with ``--ask``); without it the report gives both options. Exit status 0 when every wheel agrees,
1 when something is to be fixed, 2 when it cannot start.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import serial

from .protocol import (
    PROTOCOL_VERSION,
    Feedback,
    FrameDecoder,
    Hello,
    SetPwm,
    SetStream,
    Version,
    encode_frame,
)

WHEELS = ('FL', 'FR', 'RL', 'RR')
MIN_TURN = 0.05  # of a wheel turn: less is "did not move"


@dataclass(frozen=True)
class WheelVerdict:
    """What one pulse of one wheel showed."""

    wheel: str
    counts: int  # moved during its own pulse, board's sign (+ = forward)
    turns: float  # the same in wheel turns
    moved: bool
    agrees: bool  # counts moved the way the duty drives
    other: str | None  # another wheel whose counts moved more than this one's (crossed wiring)
    turned: str | None  # 'forward' / 'backward' as the user saw it, None if not told


def judge(duty: float, deltas: Sequence[Sequence[int]], counts_per_turn: int,
          turned: dict[str, str] | None = None) -> list[WheelVerdict]:
    """``deltas[i][j]``: counts of wheel j during the pulse of wheel i at ``duty`` (non-zero)."""
    turned = turned or {}
    verdicts = []
    for i, wheel in enumerate(WHEELS):
        own = int(deltas[i][i])
        biggest = max(range(4), key=lambda j: abs(deltas[i][j]))
        moved = abs(own) >= MIN_TURN * counts_per_turn
        crossed = biggest != i and abs(deltas[i][biggest]) >= MIN_TURN * counts_per_turn
        verdicts.append(WheelVerdict(
            wheel=wheel, counts=own, turns=own / counts_per_turn, moved=moved,
            agrees=moved and (own > 0) == (duty > 0), other=WHEELS[biggest] if crossed else None,
            turned=turned.get(wheel)))
    return verdicts


def advice(verdict: WheelVerdict) -> str:
    """One line: what to set for this wheel, or that it is fine."""
    w = verdict.wheel
    if verdict.other is not None:
        return (f"{w}: its pulse moved {verdict.other}'s counts: encoder cables of {w} and "
                f'{verdict.other} swapped')
    if not verdict.moved:
        return f'{w}: counts did not move: encoder unplugged, motor not turning, or duty too low'
    if not verdict.agrees:
        if verdict.turned == 'forward':
            return f'{w}: counts run against the wheel: rebuild the firmware with ENCODER_SIGN_{w} flipped'
        if verdict.turned == 'backward':
            return f'{w}: the motor runs against the board: rebuild the firmware with MOTOR_SIGN_{w} flipped'
        return (f'{w}: counts run against the duty (the speed loop would run away): rebuild the firmware '
                f'with ENCODER_SIGN_{w} flipped if the wheel turned forward, MOTOR_SIGN_{w} if backward')
    if verdict.turned == 'backward':
        return f'{w}: board and wheel disagree: driver_node wheel_signs and encoder_signs of {w} -1'
    if verdict.turned == 'forward':
        return f'{w}: ok'
    return f'{w}: counts agree with the duty (ok if the wheel turned forward; else both driver signs -1)'


def suggested_signs(verdicts: Sequence[WheelVerdict]) -> list[int] | None:
    """driver_node's wheel_signs = encoder_signs when the board itself is right and every wheel seen."""
    if not all(v.agrees and v.other is None and v.turned for v in verdicts):
        return None
    return [-1 if v.turned == 'backward' else 1 for v in verdicts]


def report(verdicts: Sequence[WheelVerdict]) -> str:
    lines = [f'{"wheel":6}{"counts":>8}{"turns":>8}  counts vs duty']
    for v in verdicts:
        state = 'agree' if v.agrees else ('none' if not v.moved else 'AGAINST')
        lines.append(f'{v.wheel:6}{v.counts:>8d}{v.turns:>8.2f}  {state}')
    lines += [advice(v) for v in verdicts]
    signs = suggested_signs(verdicts)
    if signs is not None:
        lines.append(f'driver_node: -p wheel_signs:="{signs}" -p encoder_signs:="{signs}"')
    return '\n'.join(lines)


# ------------------------------------------------------------------------------------ the board


class Board:
    """Just enough of the host side for the check: HELLO, SET_STREAM, SET_PWM, counts from FEEDBACK."""

    def __init__(self, port, clock: Callable[[], float] = time.monotonic) -> None:
        self.port = port
        self.clock = clock
        self.decoder = FrameDecoder()
        self.seq = 0
        self.counts: tuple[int, ...] | None = None
        self.runaway: tuple[bool, ...] = (False,) * 4

    def send(self, message) -> None:
        self.port.write(encode_frame(message, self.seq))
        self.seq = (self.seq + 1) % 256

    def read(self, seconds: float) -> list:
        frames, end = [], self.clock() + seconds
        while self.clock() < end:
            for frame in self.decoder.feed(self.port.read(256)):
                frames.append(frame)
                if isinstance(frame.message, Feedback):
                    self.counts = frame.message.counts
                    self.runaway = frame.message.runaway
        return frames

    def handshake(self, attempts: int = 10):
        self.port.write(b'\x00')
        for _ in range(attempts):
            self.send(Hello())
            versions = [f.message for f in self.read(0.3) if isinstance(f.message, Version)]
            if versions:
                if versions[0].protocol_version != PROTOCOL_VERSION:
                    raise RuntimeError(f'board speaks protocol {versions[0].protocol_version}, '
                                       f'this tool {PROTOCOL_VERSION}: flash matching firmware')
                self.send(SetStream(20))
                self.read(0.2)
                return versions[0]
        raise RuntimeError('no VERSION answer to HELLO')

    def pulse(self, duty: tuple[float, ...], seconds: float, settle: float) -> tuple[int, ...]:
        """Counts moved by ``duty`` held for ``seconds`` (repeated against the board's watchdog),
        then duty 0 and ``settle`` seconds to stop."""
        before = self._counts_now()
        end = self.clock() + seconds
        while self.clock() < end:
            self.send(SetPwm(duty))
            self.read(0.05)
        self.send(SetPwm((0.0,) * 4))
        self.read(settle)
        after = self._counts_now()
        return tuple(int(a - b) for a, b in zip(after, before, strict=True))

    def _counts_now(self) -> tuple[int, ...]:
        self.counts = None
        self.read(0.1)
        if self.counts is None:
            raise RuntimeError('no FEEDBACK from the board')
        return self.counts


def _turned(text: str) -> dict[str, str]:
    seen = {}
    for item in filter(None, text.split(',')):
        wheel, _, way = item.partition('=')
        if wheel.upper() not in WHEELS or way not in ('forward', 'backward'):
            raise argparse.ArgumentTypeError('WHEEL=forward|backward, e.g. FR=backward,RR=forward')
        seen[wheel.upper()] = way
    return seen


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='nexus_bringup', description=__doc__.split('\n\n')[0])
    parser.add_argument('port', help='serial device of the board (or the emulator/simulator pty)')
    parser.add_argument('--baud', type=int, default=115200)
    parser.add_argument('--duty', type=float, default=0.2,
                        help='open-loop duty of each pulse, 0 < |d| <= 0.5')
    parser.add_argument('--pulse', type=float, default=0.5, help='seconds per wheel')
    parser.add_argument('--turned', type=_turned, default={},
                        help='what you saw: FL=forward,FR=backward,...')
    parser.add_argument('--ask', action='store_true',
                        help='ask after each pulse which way the wheel turned')
    args = parser.parse_args(argv)
    if not (0.0 < abs(args.duty) <= 0.5):
        parser.error('--duty must be non-zero and at most 0.5 (the vehicle is jacked up, not driven)')
    if not (0.1 <= args.pulse <= 5.0):
        parser.error('--pulse must be 0.1..5 s')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        port = serial.Serial(args.port, args.baud, timeout=0.02)
    except (OSError, serial.SerialException) as error:
        print(f'cannot start: {error}', file=sys.stderr)
        return 2
    board = Board(port)
    turned = dict(args.turned)
    try:
        version = board.handshake()
        print(f'board firmware {".".join(map(str, version.firmware_version))}, '
              f'{version.counts_per_turn} counts per turn; pulsing each wheel at duty {args.duty:+.2f}')
        deltas = []
        for i, wheel in enumerate(WHEELS):
            duty = tuple(args.duty if j == i else 0.0 for j in range(4))
            deltas.append(board.pulse(duty, args.pulse, settle=0.4))
            if args.ask and wheel not in turned:
                answer = input(f'{wheel} turned forward or backward? [f/b/enter: not seen] ')
                answer = answer.strip().lower()
                if answer[:1] in ('f', 'b'):
                    turned[wheel] = 'forward' if answer[0] == 'f' else 'backward'
    except RuntimeError as error:
        print(f'cannot start: {error}', file=sys.stderr)
        return 2
    finally:
        port.close()
    verdicts = judge(args.duty, deltas, version.counts_per_turn, turned)
    print(report(verdicts))
    return 0 if all(v.agrees and v.other is None and v.turned != 'backward' for v in verdicts) else 1


if __name__ == '__main__':
    sys.exit(main())
