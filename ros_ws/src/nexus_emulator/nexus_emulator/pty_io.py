"""The emulator's I/O: a Board on a pseudo-terminal in real time, plus its control socket.

Only protocol bytes (``protocol.encode_frame``) are ever written to the pty; logs go to stderr.
Board time follows the monotonic clock: a short stall of this process (a loaded host deschedules
it) is caught up, as a real board never stops; only a long one (beyond STALL_S) is skipped.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import select
import time
import tty
from collections.abc import Callable
from pathlib import Path

from .board import Board
from .control import listen, serve_one
from .faults import Faults

PHYSICS_SLICE_S = 0.002  # board time simulated between two looks at the pty
# A loop iteration this much longer than planned is a stall of the emulator process, skipped in board
# time. Shorter ones are caught up: skipping every one beyond 20 ms made the board's time (and its
# vehicle) run up to a third slower than the host's on a loaded machine (over a hundred stalls beyond
# 0.1 s in 100 s were counted there). Bytes the host sent during a caught-up stall are read late by at
# most this, inside the 250 ms watchdog (the host's last command came just before the stall).
STALL_S = 0.2
# Bytes held for a host that reads too slowly (a USB-serial adapter plus the host's tty buffers,
# Linux keeps up to 64 KiB); frames beyond that are lost, as on a wire.
TX_BUFFER_BYTES = 64 * 1024


class Emulator:
    """Runs a Board on a pty in real time (board time = monotonic time since boot)."""

    def __init__(self, board: Board, faults: Faults, link: Path | None = None,
                 control: Path | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.board = board
        self.faults = faults
        self.clock = clock
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.link = link
        if link is not None:
            tmp = link.with_name(link.name + f'.tmp{os.getpid()}')
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.path)
            tmp.replace(link)  # atomic: a reader never sees a half-made link
        self.control_path = control
        self.control = listen(control) if control is not None else None
        self.boot_time = clock()
        self.stalls = 0  # times the board clock was held because this process was not running
        self.pending: list[tuple[float, int, bytes]] = []  # delayed writes (due, order, bytes)
        self.outgoing = bytearray()  # due, not yet taken by the pty (a slow reader)
        self._master_poll = select.poll()
        self._master_poll.register(self.master, select.POLLHUP)
        self._order = 0
        self.running = True
        self.reboot_requested = False
        self.toggle_silent_requested = False

    def board_time(self) -> float:
        return self.clock() - self.boot_time

    def reboot(self) -> None:
        self.board.reboot()
        self.boot_time = self.clock()
        self.pending.clear()
        self.outgoing.clear()

    def send(self, frames: list[bytes]) -> None:
        if not frames or self.faults.silent:
            return
        data = self.faults.mangle(b''.join(frames), 'tx')
        due = self.clock() + self.faults.delay_ms / 1000.0
        self._order += 1
        heapq.heappush(self.pending, (due, self._order, data))
        self._flush()

    def _hung_up(self) -> bool:
        return any(events & select.POLLHUP for _, events in self._master_poll.poll(0))

    def _flush(self) -> None:
        now = self.clock()
        while self.pending and self.pending[0][0] <= now:
            _, _, data = heapq.heappop(self.pending)
            self.board.stats.tx_bytes += len(data)
            # whole frames or nothing, as the firmware's uart_send (a cut frame would spoil the next)
            if len(self.outgoing) + len(data) <= TX_BUFFER_BYTES:
                self.outgoing += data
            else:
                self.board.stats.tx_lost_bytes += len(data)
        if self.outgoing and self._hung_up():
            # no host has the port open: its bytes go nowhere (a pty, like a closed tty, drops them)
            self.outgoing.clear()
        while self.outgoing:
            try:
                written = os.write(self.master, self.outgoing)
            except (BlockingIOError, InterruptedError):
                return  # the pty is full: the rest waits for the host to read
            except OSError:  # EIO: nobody has the slave open; nothing to deliver to
                self.outgoing.clear()
                return
            del self.outgoing[:written]

    def run(self) -> None:
        os.set_blocking(self.master, False)
        last_top, last_timeout = self.clock(), 0.0
        readers = [self.master] + ([self.control] if self.control is not None else [])
        while self.running:
            # A real board never stalls; this process can (descheduled on a loaded machine). Board time
            # skips a long stall, so bytes the host sent in time are not read "late" by the watchdog.
            top = self.clock()
            overrun = top - last_top - last_timeout
            if overrun > STALL_S:
                self.boot_time += overrun
                self.stalls += 1
            last_top = top
            if self.reboot_requested:
                self.reboot_requested = False
                self.reboot()
            if self.toggle_silent_requested:
                self.toggle_silent_requested = False
                self.faults.silent = not self.faults.silent
            # Physics in small slices, so a frame arriving meanwhile is answered within one slice.
            now_board = self.board_time()
            self.send(self.board.advance(min(now_board, self.board.t + PHYSICS_SLICE_S)))
            behind = self.board.t < now_board - 1e-6
            wake = 0.0 if behind else self.board.next_feedback - self.board_time()
            wake = min(wake, self.board.watchdog_deadline - self.board_time())
            if self.pending:
                wake = min(wake, self.pending[0][0] - self.clock())
            timeout = min(max(wake, 0.0), 0.05)
            last_timeout = timeout
            try:
                ready, _, _ = select.select(readers, [self.master] if self.outgoing else [], [], timeout)
            except InterruptedError:
                continue
            if self.master in ready:
                try:
                    data = os.read(self.master, 65536)
                except (BlockingIOError, InterruptedError):
                    data = b''
                except OSError:  # EIO: nobody has the slave open right now; the board keeps running
                    data = b''
                    time.sleep(0.005)
                if data:
                    data = self.faults.mangle(data, 'rx')
                    self.send(self.board.receive(data, self.board_time()))
            if self.control is not None and self.control in ready:
                serve_one(self.control, self)
            self._flush()

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.link is not None and self.link.is_symlink() and os.readlink(self.link) == self.path:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()
        if self.control is not None:
            self.control.close()
            with contextlib.suppress(FileNotFoundError):
                assert self.control_path is not None
                self.control_path.unlink()

