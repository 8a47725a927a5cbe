"""Test harness: the compiled firmware on simavr's ATmega328P (``firmware/sim/nexus_sim.c``) with
UART0 on a pseudo-terminal, spoken to with pyserial and the protocol codec; all time judged on the
board's own clock (FEEDBACK), the wall clock only bounds the waits.

Here, not in a test folder, because this package's simavr tests and nexus_emulator's (which compare
its board model with the firmware on the same inputs) both use it; it imports nothing of
nexus_emulator. Needs the firmware's source tree next to this package (an editable install) and
gcc-avr, simavr, libsimavr-dev, libelf-dev (system-packages.txt).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import serial

from nexus_driver import protocol as p

FIRMWARE = Path(__file__).resolve().parents[1] / 'firmware'
WAIT_S = 20.0  # generous wall-clock bound: the simulation may run slower than real time on a busy CPU


def missing_tools() -> list[str]:
    """What the simavr build needs and this machine lacks."""
    missing = [tool for tool in ('avr-gcc', 'make', 'gcc') if shutil.which(tool) is None]
    if not Path('/usr/include/simavr/sim_avr.h').exists():
        missing.append('libsimavr-dev')
    return missing


def _make(*args: str) -> None:
    result = subprocess.run(['make', '-C', str(FIRMWARE), *args], capture_output=True, text=True,
                            timeout=300, check=False)
    if result.returncode != 0:
        raise RuntimeError(f'make {" ".join(args)} failed:\n{result.stdout}{result.stderr}')


def make_sim(build: Path) -> Path:
    """The firmware ELF and the simavr harness built into ``build``."""
    _make(f'BUILD={build}', 'sim')
    return build


def tools_problem() -> tuple[str, bool] | None:
    """Why the simavr tests cannot run here, and whether to skip them (NEXUS_SKIP_FIRMWARE=1) rather
    than fail; None when they can."""
    missing = missing_tools()
    if not missing:
        return None
    if os.environ.get('NEXUS_SKIP_FIRMWARE') == '1':
        return f'missing {missing} and NEXUS_SKIP_FIRMWARE=1', True
    return f'missing {missing}: apt-get install gcc-avr avr-libc simavr libsimavr-dev libelf-dev', False


def build_firmware(folder: Path, cflags: str) -> Path:
    """The firmware ELF built with other config.h values (``-DNAME=value ...``) into ``folder``."""
    elf = folder / 'nexus_firmware.elf'
    _make(f'BUILD={folder}', f'CFLAGS_EXTRA={cflags}', str(elf))
    return elf


class SimBoard:
    """The simulated board on its pty: send messages, collect decoded frames."""

    def __init__(self, build: Path, wheels_log: Path, link: Path | None = None,
                 elf: Path | None = None) -> None:
        self.wheels_log = wheels_log
        self.stats_path = wheels_log.with_name(wheels_log.stem + '.stats')
        elf = elf if elf is not None else build / 'nexus_firmware.elf'
        args = [str(build / 'nexus_sim'), str(elf), '--wheels', str(wheels_log),
                '--stats', str(self.stats_path)]
        if link is not None:  # someone else (driver_node) talks to the board
            args += ['--link', str(link)]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        path = None
        deadline = time.monotonic() + WAIT_S
        while path is None and time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            if line.startswith('PTY '):
                path = line.split()[1]
        assert path, 'nexus_sim printed no PTY line'
        self.port = serial.Serial(path, 115200, timeout=0.05) if link is None else None
        self.decoder = p.FrameDecoder()
        self.frames: list[p.Frame] = []
        self.cursor = 0  # frames before it were consumed by wait_for: frames are matched in stream order
        self.seq = 0

    def send(self, message: p.Message, version: int = p.PROTOCOL_VERSION) -> int:
        self.seq = (self.seq + 1) % 256
        self.port.write(p.encode_frame(message, self.seq, version))
        return self.seq

    def send_raw(self, data: bytes) -> None:
        self.port.write(data)

    def wait_for(self, cond: Callable[[p.Frame], bool], what: str) -> p.Frame:
        """The next frame after the previously matched one that satisfies ``cond``."""
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            for i in range(self.cursor, len(self.frames)):
                if cond(self.frames[i]):
                    self.cursor = i + 1
                    return self.frames[i]
            self.frames += self.decoder.feed(self.port.read(256))
        raise AssertionError(f'timed out waiting for {what}; got {self.frames[-5:]}')

    def reply_to(self, seq: int) -> p.Message:
        frame = self.wait_for(lambda f: isinstance(f.message, (p.Ack, p.Nak)) and f.message.seq == seq,
                              f'ACK/NAK of seq {seq}')
        return frame.message

    def wheels(self) -> dict[int, tuple[list[float], list[int]]]:
        """The harness's truth by board ms: wheel angles (rad, + = forward), encoder counts on the pins."""
        truth = {}
        for line in self.wheels_log.read_text().splitlines():
            fields = line.split()
            if len(fields) == 9:
                truth[int(fields[0])] = ([float(x) for x in fields[1:5]], [int(x) for x in fields[5:]])
        return truth

    def pump(self) -> list[p.Frame]:
        """Read what has arrived; returns the new frames (all are kept in ``frames``)."""
        new = self.decoder.feed(self.port.read(4096))
        self.frames += new
        return new

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)

    def stats(self) -> dict[str, dict[str, float]]:
        """After close: the harness's --stats (ISR counts/cycles, simulated cycles, PWM frequencies)."""
        stats: dict[str, dict[str, float]] = {}
        for line in self.stats_path.read_text().splitlines():
            words = line.split()
            if words[0] == 'isr':
                stats[words[1]] = {k: float(v) for k, v in zip(words[2::2], words[3::2], strict=True)}
            elif words[0] == 'cycles':
                stats['cycles'] = {'total': float(words[1])}
            elif words[0] == 'pwm':
                stats['pwm'] = {k: float(v) for k, v in zip(words[1::2], words[2::2], strict=True)}
        return stats


def is_feedback(frame: p.Frame) -> bool:
    return isinstance(frame.message, p.Feedback)


def handshake(board: SimBoard, stream_ms: int = 20) -> None:
    board.send(p.Hello())
    board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION')
    seq = board.send(p.SetStream(stream_ms))
    assert board.reply_to(seq) == p.Ack(seq)


def settle(board: SimBoard, targets: tuple[float, ...],
            seen: list[p.Feedback] | None = None) -> list[p.Feedback]:
    """Command ``targets`` until 5 FEEDBACKs in a row are at them (a busy host may starve the command
    stream and trip the board's watchdog once; the loop must then settle again). Every FEEDBACK
    read goes to ``seen``."""

    def on_target(fb: p.Feedback) -> bool:
        return not fb.status & (p.StatusFlag.WATCHDOG | p.StatusFlag.SATURATED) and all(
            abs(m - t) <= 0.3 for m, t in zip(fb.speeds, targets, strict=True))

    settled: list[p.Feedback] = []
    deadline = time.monotonic() + 3 * WAIT_S
    while len(settled) < 5 and time.monotonic() < deadline:
        board.send(p.SetWheelSpeeds(targets))  # keep the command watchdog fed
        time.sleep(0.05)
        board.pump()
        for frame in board.frames[board.cursor:]:
            if is_feedback(frame):
                settled = [*settled, frame.message] if on_target(frame.message) else []
                if seen is not None:
                    seen.append(frame.message)
        board.cursor = len(board.frames)
    assert len(settled) >= 5, f'never settled at {targets}: {board.frames[-3:]}'
    return settled


def board_seconds(fb: p.Feedback, base: p.Feedback) -> float:
    return ((fb.board_time_ms - base.board_time_ms) % 65536) / 1000.0


def command_until(board: SimBoard, command: Callable[[float], p.Message | None], seconds: float,
                   start: p.Feedback) -> list[p.Feedback]:
    """FEEDBACKs for ``seconds`` of board time after ``start``; after each batch ``command`` (given the
    board time since ``start``) says what to send, None for nothing (commanding while judging)."""
    seen: list[p.Feedback] = [start]
    deadline = time.monotonic() + 3 * WAIT_S
    while board_seconds(seen[-1], start) < seconds and time.monotonic() < deadline:
        message = command(board_seconds(seen[-1], start))
        if message is not None:
            board.send(message)
        time.sleep(0.01)
        seen += [f.message for f in board.pump() if is_feedback(f)]
    board.cursor = len(board.frames)
    assert board_seconds(seen[-1], start) >= seconds, f'the board fell silent: {board.frames[-3:]}'
    return seen


def at_speed(board: SimBoard, targets: tuple[float, ...], gains: tuple[float, float, float]) -> p.Feedback:
    handshake(board, stream_ms=10)
    seq = board.send(p.SetPid(*gains))
    assert board.reply_to(seq) == p.Ack(seq)
    return settle(board, targets)[-1]


def stop_run(board: SimBoard, start: p.Feedback, how: str) -> tuple[list[p.Feedback], int]:
    """Stop the wheels by ``how`` ('silence': the command watchdog, 'estop'): the FEEDBACKs of the next
    2.5 s of board time and the board ms of the last FEEDBACK before the stop (flag not yet set)."""
    if how == 'estop':
        seq = board.send(p.Estop())
        assert board.reply_to(seq) == p.Ack(seq)
    flag = p.StatusFlag.WATCHDOG if how == 'silence' else p.StatusFlag.ESTOP
    seen = command_until(board, lambda t: None, 2.5, start)
    first = next(i for i, fb in enumerate(seen) if fb.status & flag)
    assert first > 0 and all(fb.status & flag for fb in seen[first:])
    began = seen[first - 1]
    unwrapped = max(board.wheels())  # the harness's full board ms, to place the 16-bit FEEDBACK time
    since = unwrapped - (unwrapped - began.board_time_ms) % 65536
    return seen, since
