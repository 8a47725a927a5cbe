"""Serial link benchmark: a control loop at 100 Hz and 200 Hz against the board emulator on a pty.

Measures, per rate: command -> reply latency (SET_WHEEL_SPEEDS written until its ACK is decoded,
p50/p99; the target's measure), command -> next FEEDBACK (until the board's next streamed state
arrives: bounded by the stream period by design, printed for information) and the link use each
way at 115200 baud computed from the bytes on the wire (8N1: 10 bit times per byte), with
FEEDBACK streamed at min(rate, 100 Hz) as the driver asks for it. Baseline
measured in the same run: a raw pty echo (a process that writes back every byte it reads) driven by
the same loop with frames of the same size, so the ratio is the cost of the emulator's firmware
behaviour and physics on top of the pty itself. A pty has no baud rate: the time the bytes would
need on a real 115200 baud wire (docs/protocol.md section 5) is printed separately.

    ./dev bench            (or: .venv/bin/python bench/bench_serial_link.py [--seconds 5])
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import serial

from nexus_driver.protocol import (
    Ack,
    Feedback,
    FrameDecoder,
    Hello,
    SetStream,
    SetWheelSpeeds,
    Version,
    encode_frame,
)

BAUD = 115200
BYTES_PER_S = BAUD / 10.0  # 8N1

ECHO = r'''
import os, sys, tty, select
master, slave = os.openpty()
tty.setraw(slave)
print(os.ttyname(slave), flush=True)
while True:
    select.select([master], [], [])
    os.write(master, os.read(master, 4096))
'''


def start(argv: list[str]) -> tuple[subprocess.Popen, str]:
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    path = process.stdout.readline().strip()
    if not path.startswith('/dev/'):
        process.kill()
        raise RuntimeError(f'{argv[0]} did not print a pty path (got {path!r})')
    return process, path


def control_loop(port: serial.Serial, rate: float, seconds: float, echo: bool) -> dict[str, float]:
    """Commands at ``rate`` Hz for ``seconds``; returns latency percentiles (ms) and link use."""
    decoder = FrameDecoder()
    fd = port.fileno()
    sent_at: dict[int, float] = {}
    latencies: list[float] = []
    to_feedback: list[float] = []
    waiting_feedback: list[float] = []  # send times of commands not yet followed by a FEEDBACK
    tx = rx = feedback = 0
    period = 1.0 / rate
    speeds = (1.0, 1.0, 1.0, 1.0)
    start = time.perf_counter()
    next_tick = start
    seq = 0
    while True:
        now = time.perf_counter()
        if now >= start + seconds:
            break
        if now >= next_tick:
            frame = encode_frame(SetWheelSpeeds(speeds), seq)
            port.write(frame)
            sent_at[seq] = time.perf_counter()
            waiting_feedback.append(sent_at[seq])
            tx += len(frame)
            seq = (seq + 1) % 256
            next_tick += period
        readable, _, _ = select.select([fd], [], [], max(0.0, next_tick - time.perf_counter()))
        if not readable:
            continue
        data = os.read(fd, 4096)
        t_rx = time.perf_counter()
        rx += len(data)
        for frame in decoder.feed(data):
            # The echo returns our own SET_WHEEL_SPEEDS; the board answers it with ACK(seq).
            answered = frame.seq if echo and isinstance(frame.message, SetWheelSpeeds) else (
                frame.message.seq if isinstance(frame.message, Ack) else None)
            if isinstance(frame.message, Feedback):
                feedback += 1
                to_feedback.extend((t_rx - t) * 1000.0 for t in waiting_feedback)
                waiting_feedback.clear()
            if answered is not None and answered in sent_at:
                latencies.append((t_rx - sent_at.pop(answered)) * 1000.0)
    elapsed = time.perf_counter() - start
    lat = np.array(latencies)
    return {
        'p50_ms': float(np.percentile(lat, 50)), 'p99_ms': float(np.percentile(lat, 99)),
        'max_ms': float(lat.max()), 'answered': len(lat), 'sent': round(elapsed * rate),
        'tx_use': tx / elapsed / BYTES_PER_S, 'rx_use': rx / elapsed / BYTES_PER_S,
        'feedback_hz': feedback / elapsed,
        'fb_p50_ms': float(np.percentile(to_feedback, 50)) if to_feedback else float('nan'),
        'fb_p99_ms': float(np.percentile(to_feedback, 99)) if to_feedback else float('nan'),
    }


def handshake(port: serial.Serial, stream_ms: int) -> None:
    decoder = FrameDecoder()
    port.write(b'\x00' + encode_frame(Hello(), 250))
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        if any(isinstance(f.message, Version) for f in decoder.feed(port.read(64))):
            port.write(encode_frame(SetStream(stream_ms), 251))
            time.sleep(0.05)
            port.reset_input_buffer()
            return
    raise RuntimeError('the emulator did not answer HELLO')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=5.0, help='duration of each loop')
    args = parser.parse_args()
    bindir = Path(sys.executable).parent
    emulator_exe = bindir / 'nexus_emulator'
    echo_proc, echo_path = start([sys.executable, '-c', ECHO])
    emu_proc, emu_path = start([str(emulator_exe)])
    try:
        results = {}
        for rate in (100.0, 200.0):
            with serial.Serial(echo_path, BAUD, timeout=0.05) as port:
                base = control_loop(port, rate, args.seconds, echo=True)
            with serial.Serial(emu_path, BAUD, timeout=0.05) as port:
                handshake(port, stream_ms=max(10, round(1000.0 / min(rate, 100.0))))
                board = control_loop(port, rate, args.seconds, echo=False)
                port.write(encode_frame(SetStream(0), 252))
            results[rate] = (base, board)
    finally:
        for process in (emu_proc, echo_proc):
            process.terminate()
            process.wait(5)
    wire_ms = (14 + 7) * 10.0 / BAUD * 1000.0  # SET_WHEEL_SPEEDS out + ACK back on a real wire
    load = os.getloadavg()[0]
    print(f'serial link over a pty, {args.seconds:.0f} s per loop; baseline = raw pty echo, same loop; '
          f'load average {load:.1f} on {os.cpu_count()} CPUs (p99 on a pty is the scheduler\'s under load)')
    for rate, (base, board) in results.items():
        print(f'  {rate:5.0f} Hz  command->ACK p50 {board["p50_ms"]:.3f} ms  p99 {board["p99_ms"]:.3f} ms  '
              f'max {board["max_ms"]:.2f} ms  ({board["answered"]}/{board["sent"]} answered)')
        if not np.isnan(board['fb_p50_ms']):
            print(f'           command->next FEEDBACK p50 {board["fb_p50_ms"]:.3f} ms  '
                  f'p99 {board["fb_p99_ms"]:.3f} ms (bounded by the {1000.0 / board["feedback_hz"]:.0f} ms '
                  'stream period; information)')
        print(f'           echo baseline p50 {base["p50_ms"]:.3f} ms  p99 {base["p99_ms"]:.3f} ms  ->  '
              f'ratio p50 {board["p50_ms"] / base["p50_ms"]:.1f}x  '
              f'p99 {board["p99_ms"] / base["p99_ms"]:.1f}x')
        print(f'           link use at {BAUD} baud: host->board {board["tx_use"]:.1%}  '
              f'board->host {board["rx_use"]:.1%} (FEEDBACK {board["feedback_hz"]:.0f} Hz); '
              f'+{wire_ms:.2f} ms on a real wire')
        ok = board['p99_ms'] <= 5.0 and (rate != 100.0 or max(board['tx_use'], board['rx_use']) <= 0.5)
        print(f'           targets (p99 <= 5 ms{", link <= 50 %" if rate == 100.0 else ""}): '
              f'{"met" if ok else "MISSED"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
