"""Board emulator: the Nexus 10011 firmware's behaviour on a pseudo-terminal.

``nexus_emulator [--link PATH] [fault switches]`` opens a pty, prints the slave's path on stdout (and
optionally symlinks it), then behaves like the firmware (docs/protocol.md): HELLO -> VERSION
handshake before anything else is accepted, ACK/NAK, FEEDBACK streaming at the period set by
SET_STREAM, the 250 ms command watchdog (motors stop, status flag), ESTOP/CLEAR, SET_PWM, SET_PID.
The four motors and the vehicle are ``mecanum_dynamics_sim.drive.DrivenVehicle`` driven by duty;
the board's side is ``firmware_model``: each wheel's encoder shows the vendor's A/B phase for its
motor's rotation (B leads A in the DIR-HIGH sense; the right-side motors mounted mirrored, as on the
kit), the firmware's x4 table decodes it edge by edge (3072 counts per turn, the 12 CPR encoders
behind the 64:1 gearbox, docs/design.md#nexus-10011-kit;
``--counts-per-turn 768`` for single-edge counting), config.h's signs turn
motor sense into wheel sense, and the firmware's own speed PID and runaway guard run every 10 ms on
the speeds measured from those counts. So a sign error anywhere in that chain runs away here as it
would on the kit; ``--motor-signs``/``--encoder-signs`` wire a kit's motor leads or encoder channels
the other way round.

Only protocol bytes (``protocol.encode_frame``) are ever written to the pty; logs go to stderr.

Fault injection (CLI flags at start, or at run time through ``--control SOCKET``, one text command per
connection, answered with one JSON line): ``drop P``, ``corrupt P`` (per byte, both directions unless
``direction tx|rx|both``), ``delay MS`` (board -> host), ``silent on|off`` (the board answers nothing
and streams nothing, but keeps running), ``reboot`` (counts and board time reset, HELLO required
again), ``version N`` (claim protocol version N), ``stats``, ``executed`` (the commands the board
actually obeyed), ``executed_pwm`` (the SET_PWM duties it obeyed), ``estop`` (the e-stop
button: as the host's ESTOP), ``state`` (board time, wheel speeds, counts). SIGUSR1 reboots,
SIGUSR2 toggles silence.
``--never-ready`` (start only): a broken board that answers HELLO, then NAKs NOT_READY to everything.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import json
import math
import os
import random
import select
import signal
import socket
import sys
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .firmware_model import CONTROL_PERIOD_S, QuadratureDecoder, SpeedLoop
from .protocol import (
    COMMAND_TIMEOUT_MS,
    HOST_TO_BOARD,
    MAX_DUTY,
    MAX_PID_GAIN,
    MAX_STREAM_PERIOD_MS,
    MAX_WHEEL_SPEED,
    MESSAGE_TYPES,
    MIN_STREAM_PERIOD_MS,
    PROTOCOL_VERSION,
    Ack,
    Clear,
    Estop,
    Feedback,
    FrameDecoder,
    Hello,
    Invalid,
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

# 12 CPR encoders before the 64:1 gearbox (docs/design.md#nexus-10011-kit) are 768 edges of one
# channel per wheel turn;
# the firmware decodes both channels on both edges (x4), as does the emulator by default.
COUNTS_PER_TURN = 4 * 12 * 64
WATCHDOG_S = COMMAND_TIMEOUT_MS / 1000.0  # no valid motion command for 250 ms -> motors stop
# the emulator's own "firmware" version, apart from the real firmware's 2.0.0 (config.h), so the
# driver's 'board ready: firmware ...' line tells an emulated board from a flashed one
FIRMWARE_VERSION = (0, 2, 0)
# The vendor's kit: the right-side motors are mounted mirrored (their DIR-HIGH sense drives the wheel
# backwards), and config.h's motor and encoder signs undo exactly that.
MOUNT_SIGNS = (1, -1, 1, -1)
CONFIG_SIGNS = (1, -1, 1, -1)
SPEED_WINDOW_S = 0.04  # measured speed: counts over the last 4 control periods (firmware config.h)
LOW_BATTERY_MV = 10500
PHYSICS_SLICE_S = 0.002  # board time simulated between two looks at the pty
STALL_S = 0.02  # a loop iteration this much longer than planned is a stall of the emulator process
# Bytes held for a host that reads too slowly (a USB-serial adapter plus the host's tty buffers,
# Linux keeps up to 64 KiB); frames beyond that are lost, as on a wire.
TX_BUFFER_BYTES = 64 * 1024


@dataclass
class Faults:
    """Byte-level fault injection; ``rng`` is seeded so a test run is reproducible."""

    drop: float = 0.0  # probability per byte
    corrupt: float = 0.0  # probability per byte (one random bit flipped)
    delay_ms: float = 0.0  # board -> host latency added to every written chunk
    direction: str = 'both'  # which way drop/corrupt apply: tx (board -> host), rx or both
    silent: bool = False  # the board writes nothing at all
    rng: random.Random = field(default_factory=lambda: random.Random(1))

    def mangle(self, data: bytes, way: str) -> bytes:
        if self.direction not in (way, 'both') or (self.drop <= 0.0 and self.corrupt <= 0.0):
            return data
        out = bytearray()
        for byte in data:
            if self.drop > 0.0 and self.rng.random() < self.drop:
                continue
            if self.corrupt > 0.0 and self.rng.random() < self.corrupt:
                byte ^= 1 << self.rng.randrange(8)
            out.append(byte)
        return bytes(out)


@dataclass
class BoardStats:
    rx_bytes: int = 0
    tx_bytes: int = 0
    rx_frames: int = 0
    tx_frames: int = 0
    commands: int = 0  # SET_WHEEL_SPEEDS obeyed
    naks: int = 0
    watchdog_trips: int = 0
    reboots: int = 0
    feedback_frames: int = 0
    tx_lost_bytes: int = 0  # written while the host had TX_BUFFER_BYTES unread
    decoder: dict[str, int] = field(default_factory=dict)


class Board:
    """The firmware's behaviour around a DrivenVehicle; time is board time in seconds since boot.

    Pure (no I/O): ``receive(bytes, t)`` and ``advance(t)`` return the frames the board writes.
    """

    never_ready = False  # fault: answers HELLO, then NAKs NOT_READY to everything (a broken board)

    def __init__(self, vehicle: Any, *, protocol_version: int = PROTOCOL_VERSION,
                 counts_per_turn: int = COUNTS_PER_TURN, motor_signs=(1, 1, 1, 1),
                 encoder_signs=(1, 1, 1, 1), battery_mv: int = 12300,
                 config_motor_signs=CONFIG_SIGNS, config_encoder_signs=CONFIG_SIGNS) -> None:
        """``motor_signs``/``encoder_signs``: the kit's wiring against the vendor's (-1: that motor's
        leads, or that encoder's A and B, swapped); ``config_*``: the firmware's config.h signs."""
        self.vehicle = vehicle
        self.protocol_version = int(protocol_version)
        self.counts_per_turn = int(counts_per_turn)
        mount = np.asarray(MOUNT_SIGNS, dtype=float)
        # firmware output u (+ = forward) -> the wheel's duty (+ = forward)
        self._duty_sign = (mount * np.asarray(motor_signs, dtype=float)
                           * np.asarray(config_motor_signs, dtype=float))
        # wheel angle -> pin count in the motor's sense; decoded count -> reported count
        self._pin_sign = mount * np.asarray(encoder_signs, dtype=float)
        self._count_sign = np.asarray(config_encoder_signs, dtype=np.int64)
        self.loop = SpeedLoop()
        self.battery_mv = int(battery_mv)
        self.stats = BoardStats()
        self.executed: deque[tuple[int, tuple[float, ...], float]] = deque(maxlen=20000)  # seq, speeds, t
        self.executed_pwm: deque[tuple[int, tuple[float, ...], float]] = deque(maxlen=20000)  # seq, duty, t
        self._decoder = FrameDecoder()
        self._discarded_seen = 0
        self._boot(0.0)

    # ------------------------------------------------------------------ state
    def _boot(self, t_sim: float) -> None:
        """Power-on: no handshake, streaming off, motors off, counts zero at the current angles."""
        self.t = 0.0  # board time, s since boot
        self._t_offset = t_sim  # vehicle time at boot
        self.booted = True  # until the first HELLO
        self.ready = False  # HELLO received since reset: motion commands are refused before
        self.stream_period = 0.0  # stream off after reset
        self.next_feedback = math.inf
        self.estop = False
        self.watchdog = True  # set after reset until the first motion command
        self.last_command = -math.inf
        self.mode = 'stopped'  # 'speed', 'pwm' or 'stopped'
        self.runaway = np.zeros(4, dtype=bool)  # latched until CLEAR
        self._seq = 0
        self._actions: deque[tuple[float, Callable[[], None]]] = deque()
        self._now = 0.0
        self._targets = np.zeros(4)
        self._output = np.zeros(4)  # the firmware's last controller output per wheel
        self.next_control = CONTROL_PERIOD_S
        self._motors_off()
        self._decoders = [QuadratureDecoder(pins=p) for p in self._pins()]
        self._history: deque[tuple[float, np.ndarray]] = deque()
        self._history.append((0.0, self.counts()))

    def reboot(self) -> None:
        self.stats.reboots += 1
        self._boot(self._t_offset + self.t)
        self._decoder = FrameDecoder()

    def _pins(self) -> list[int]:
        """Each encoder's pin count (edges in its motor's sense), quantised from the wheel angle."""
        angles = self._pin_sign * np.asarray(self.vehicle.state.wheel_angles, dtype=float)
        return [int(c) for c in np.floor(angles * self.counts_per_turn / (2.0 * math.pi))]

    def counts(self) -> np.ndarray:
        """Encoder counts (int) since boot as the firmware reports them: decoded, config.h's signs."""
        decoded = np.array([d.count for d in self._decoders], dtype=np.int64)
        return self._count_sign * decoded

    def measured_speeds(self) -> np.ndarray:
        """rad/s from the count difference over the last SPEED_WINDOW_S (what the firmware can know)."""
        t_now, c_now = self._history[-1]
        t_old, c_old = self._history[0]
        for t_h, c_h in self._history:
            if t_now - t_h >= SPEED_WINDOW_S - 1e-9:
                t_old, c_old = t_h, c_h
        if t_now - t_old <= 0.0:
            return np.zeros(4)
        return (c_now - c_old) * (2.0 * math.pi / self.counts_per_turn) / (t_now - t_old)

    def status(self) -> StatusFlag:
        flags = StatusFlag.NONE
        if self.watchdog:
            flags |= StatusFlag.WATCHDOG
        if self.estop:
            flags |= StatusFlag.ESTOP
        if self.mode == 'pwm':
            flags |= StatusFlag.PWM_MODE
        if self.mode != 'stopped' and np.any(np.abs(self._output) >= MAX_DUTY - 1e-9):
            flags |= StatusFlag.SATURATED
        if 0 < self.battery_mv < LOW_BATTERY_MV:
            flags |= StatusFlag.LOW_BATTERY
        discarded = self._decoder.bytes_discarded
        if discarded != self._discarded_seen:
            flags |= StatusFlag.RX_ERROR
            self._discarded_seen = discarded
        if self.booted:
            flags |= StatusFlag.BOOTED
        return flags

    # ------------------------------------------------------------------ time
    # The board's logic (flags, modes, watchdog deadline, replies) runs at once when a frame arrives,
    # as the firmware answers from its RX ring at once; the motor inputs it sets are queued with their
    # board time and applied when the physics, which lags behind, reaches that instant.
    def advance(self, t: float) -> list[bytes]:
        """Run the motors and vehicle up to board time ``t``: watchdog and feedback on their instants."""
        out: list[bytes] = []
        while True:
            while self._actions and self._actions[0][0] <= self.t + 1e-9:
                self._actions.popleft()[1]()
            if self.t >= t - 1e-9:
                break
            target = min(t, self.next_feedback, self.next_control)
            if self._actions:
                target = min(target, self._actions[0][0])
            deadline = self.last_command + WATCHDOG_S
            if self.mode != 'stopped' and deadline < target:
                target = max(deadline, self.t)
            self._simulate_to(target)
            if self.t >= self.next_control - 1e-9:
                self._control()
                self.next_control += CONTROL_PERIOD_S
            if self.mode != 'stopped' and self.t >= deadline - 1e-9:
                self.watchdog = True  # motors stop exactly WATCHDOG_S after the last command
                self.stats.watchdog_trips += 1
                self.mode = 'stopped'
                self._motors_off()
            if self.t >= self.next_feedback - 1e-9:
                out.append(self._feedback())
                self.next_feedback += self.stream_period
                if self.next_feedback <= self.t:
                    self.next_feedback = self.t + self.stream_period
        return out

    def _simulate_to(self, t: float) -> None:
        if t > self.t:
            self.vehicle.advance(t - self.t)
            self.t = t
            for decoder, pins in zip(self._decoders, self._pins(), strict=True):
                decoder.follow(pins)
            self._history.append((self.t, self.counts()))
            while len(self._history) > 2 and self.t - self._history[1][0] >= SPEED_WINDOW_S:
                self._history.popleft()

    def _motors_off(self) -> None:
        """Targets zero, PWM 0, integrators reset (the H-bridges then brake on the back-EMF)."""
        self._targets = np.zeros(4)
        self._output = np.zeros(4)
        self.loop.reset()
        self.vehicle.set_duty(np.zeros(4))

    def _drive(self, output: np.ndarray) -> None:
        """The firmware's output per wheel (+ = forward, clamped to +-1) through config.h and the kit."""
        self._output = np.asarray(output, dtype=float)
        self.vehicle.set_duty(self._duty_sign * np.clip(self._output, -MAX_DUTY, MAX_DUTY))

    def _control(self) -> None:
        """The firmware's 10 ms control step: speed PID on the measured speeds, runaway guard."""
        if self.mode != 'speed':
            return
        output, tripped = self.loop.update(self._targets, self.measured_speeds())
        self._drive(output)
        if np.any(tripped):  # all four stop: the vehicle must not go on with three wheels
            self.runaway |= tripped
            self.mode = 'stopped'
            self._motors_off()

    def _defer(self, action: Callable[[], None]) -> None:
        """Apply a motor input when the physics reaches the board time of the frame being handled."""
        self._actions.append((self._now, action))

    def _feedback(self) -> bytes:
        self.stats.feedback_frames += 1
        counts = tuple(int(c) for c in self.counts())  # encode_payload wraps them to int32
        speeds = tuple(float(s) for s in self.measured_speeds())
        message = Feedback(board_time_ms=math.floor(self.t * 1000.0 + 1e-6), counts=counts,
                           speeds=speeds, battery_mv=self.battery_mv, status=self.status(),
                           runaway=tuple(bool(r) for r in self.runaway))
        return self._frame(message)

    # ------------------------------------------------------------------ frames
    def receive(self, data: bytes, t: float) -> list[bytes]:
        """Bytes from the host at board time ``t``; returns the frames written in reply."""
        t = max(t, self.t)
        out: list[bytes] = []
        if self.next_feedback <= t or (self.mode != 'stopped' and self.last_command + WATCHDOG_S <= t):
            out = self.advance(t)  # a FEEDBACK or the watchdog is due first: keep their order exact
        self._now = t
        self.stats.rx_bytes += len(data)
        for frame in self._decoder.feed(data):
            self.stats.rx_frames += 1
            out.extend(self._handle(frame))
        self.stats.decoder = self._decoder.counters()
        return out

    def _handle(self, frame: Any) -> list[bytes]:
        message, seq = frame.message, frame.seq
        if isinstance(message, Hello) or (isinstance(message, Invalid) and message.msg_type == 0x01
                                          and message.error is NakError.BAD_VERSION
                                          and not message.payload):
            self.booted = False  # HELLO of any version is answered with VERSION
            self.ready = not self.never_ready
            return [self._frame(Version(firmware_version=FIRMWARE_VERSION,
                                        protocol_version=self.protocol_version,
                                        counts_per_turn=self.counts_per_turn))]
        if self.never_ready:
            return [self._nak(seq, NakError.NOT_READY)]
        if frame.version != self.protocol_version:
            return [self._nak(seq, NakError.BAD_VERSION)]
        if isinstance(message, Invalid):
            return [self._nak(seq, message.error)]
        if MESSAGE_TYPES[type(message)] not in HOST_TO_BOARD:
            return [self._nak(seq, NakError.NOT_A_COMMAND)]
        if isinstance(message, (SetWheelSpeeds, SetPwm)) and not self.ready:
            return [self._nak(seq, NakError.NOT_READY)]  # a rebooted board waits for the host's HELLO
        if isinstance(message, SetWheelSpeeds):
            speeds = np.asarray(message.speeds, dtype=float)
            if not np.all(np.abs(speeds) <= MAX_WHEEL_SPEED):
                return [self._nak(seq, NakError.VALUE_OUT_OF_RANGE)]
            if self.estop:
                return [self._nak(seq, NakError.ESTOP_ACTIVE)]
            if np.any(self.runaway):
                return [self._nak(seq, NakError.RUNAWAY)]  # open-loop SET_PWM stays allowed
            self.stats.commands += 1
            self.executed.append((seq, tuple(float(v) for v in speeds), self._now))
            if self.mode != 'speed':
                self._defer(self.loop.reset)
            self._motion_command('speed')
            self._defer(lambda: setattr(self, '_targets', speeds))
            return [self._ack(seq)]
        if isinstance(message, SetPwm):
            duty = np.asarray(message.duty, dtype=float)
            if not np.all(np.abs(duty) <= MAX_DUTY):
                return [self._nak(seq, NakError.VALUE_OUT_OF_RANGE)]
            if self.estop:
                return [self._nak(seq, NakError.ESTOP_ACTIVE)]
            self.executed_pwm.append((seq, tuple(float(v) for v in duty), self._now))
            self._motion_command('pwm')
            self._defer(lambda: self._drive(duty))
            return [self._ack(seq)]
        if isinstance(message, SetPid):
            gains = (float(message.kp), float(message.ki), float(message.kd))
            if not all(math.isfinite(g) and 0.0 <= g <= MAX_PID_GAIN for g in gains):
                return [self._nak(seq, NakError.VALUE_OUT_OF_RANGE)]
            self._defer(lambda: self.loop.set_gains(*gains))  # resets the integrators
            return [self._ack(seq)]
        if isinstance(message, SetStream):
            period = int(message.period_ms)
            if period != 0 and not MIN_STREAM_PERIOD_MS <= period <= MAX_STREAM_PERIOD_MS:
                return [self._nak(seq, NakError.VALUE_OUT_OF_RANGE)]
            self.stream_period = period / 1000.0
            self.next_feedback = self._now + self.stream_period if period else math.inf
            return [self._ack(seq)]
        if isinstance(message, Estop):
            self.press_estop()
            return [self._ack(seq)]
        if isinstance(message, Clear):
            self.estop = False  # the motors stay stopped until the next motion command
            self.runaway[:] = False
            return [self._ack(seq)]
        return [self._nak(seq, NakError.UNKNOWN_TYPE)]

    def press_estop(self) -> None:
        """ESTOP (the host's frame or the button): motors off, motion refused until CLEAR."""
        self.estop = True
        self.mode = 'stopped'
        self._defer(self._motors_off)

    def _motion_command(self, mode: str) -> None:
        """A valid motion command: feeds the watchdog, clears WATCHDOG (and PWM_MODE by mode)."""
        self.last_command = self._now
        self.watchdog = False
        self.mode = mode

    def _ack(self, seq: int) -> bytes:
        return self._frame(Ack(seq=seq))

    def _nak(self, seq: int, error: NakError) -> bytes:
        self.stats.naks += 1
        return self._frame(Nak(seq=seq, error=error))

    def _frame(self, message: Any) -> bytes:
        frame = encode_frame(message, self._seq, version=self.protocol_version)
        self._seq = (self._seq + 1) % 256
        self.stats.tx_frames += 1
        return frame

    def snapshot(self) -> dict[str, Any]:
        state = self.vehicle.state
        return {
            'board_time': self.t, 'booted': self.booted, 'ready': self.ready, 'watchdog': self.watchdog,
            'estop': self.estop, 'runaway': [bool(r) for r in self.runaway],
            'mode': self.mode, 'stream_period': self.stream_period,
            'counts': [int(c) for c in self.counts()],
            'wheel_speeds': [float(w) for w in state.wheel_speeds],
            'pose': [float(state.x), float(state.y), float(state.psi)],
        }


def make_vehicle(physics_dt: float = 1e-3, model: str = 'suggested') -> Any:
    """The dynamics package's driven vehicle (motors + vehicle model), driven by the board's duty."""
    from mecanum_dynamics_sim.drive import DrivenVehicle
    from mecanum_dynamics_sim.params import VehicleParams

    vehicle = DrivenVehicle(vehicle=VehicleParams(), model=model, physics_dt=physics_dt,
                            control_period=0.01)
    vehicle.advance(0.02)  # compile/warm the model's fast path now, not on the first command
    vehicle.reset()
    return vehicle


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
        self.control: socket.socket | None = None
        if control is not None:
            with contextlib.suppress(FileNotFoundError):
                control.unlink()
            self.control = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.control.bind(str(control))
            self.control.listen(4)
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
            # skips such stalls, so bytes the host sent in time are not read "late" by the watchdog.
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
            if self.board.mode != 'stopped':
                wake = min(wake, self.board.last_command + WATCHDOG_S - self.board_time())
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
                self._serve_control()
            self._flush()

    def _serve_control(self) -> None:
        assert self.control is not None
        conn, _ = self.control.accept()
        with conn:
            conn.settimeout(1.0)
            try:
                request = conn.recv(4096).decode('utf-8', 'replace').strip()
                reply = self.command(request)
            except (OSError, ValueError) as exc:
                reply = {'ok': False, 'error': str(exc)}
            with contextlib.suppress(OSError):
                conn.sendall((json.dumps(reply) + '\n').encode())

    def command(self, request: str) -> dict[str, Any]:
        """One control command (the text protocol of ``--control``)."""
        words = request.split()
        if not words:
            return {'ok': False, 'error': 'empty command'}
        name, args = words[0].lower(), words[1:]
        if name in ('drop', 'corrupt', 'delay'):
            value = float(args[0])
            if not math.isfinite(value) or value < 0.0 or (name != 'delay' and value > 1.0):
                raise ValueError(f'bad value for {name}: {value}')
            setattr(self.faults, 'delay_ms' if name == 'delay' else name, value)
        elif name == 'direction':
            if args[0] not in ('tx', 'rx', 'both'):
                raise ValueError('direction is tx, rx or both')
            self.faults.direction = args[0]
        elif name == 'silent':
            self.faults.silent = args[0].lower() in ('on', '1', 'true', 'yes')
        elif name == 'reboot':
            self.reboot()
        elif name == 'version':
            self.board.protocol_version = int(args[0])
        elif name == 'stats':
            return {'ok': True, **asdict(self.board.stats), 'stalls': self.stalls}
        elif name == 'executed':
            return {'ok': True, 'executed': [[s, list(v), t] for s, v, t in self.board.executed]}
        elif name == 'executed_pwm':
            return {'ok': True, 'executed': [[s, list(v), t] for s, v, t in self.board.executed_pwm]}
        elif name == 'estop':  # the board's e-stop button: as the host's ESTOP
            self.board.press_estop()
        elif name == 'state':
            self.send(self.board.advance(self.board_time()))
            return {'ok': True, **self.board.snapshot()}
        else:
            return {'ok': False, 'error': f'unknown command {name!r}'}
        return {'ok': True}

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


def control_request(path: str | Path, request: str, timeout: float = 5.0) -> dict[str, Any]:
    """Send one command to a running emulator's control socket and return its JSON answer."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        sock.connect(str(path))
        sock.sendall(request.encode())
        chunks = []
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            chunks.append(chunk)
    return json.loads(b''.join(chunks))


def _signs(text: str) -> tuple[int, ...]:
    values = tuple(int(v) for v in text.split(','))
    if len(values) != 4 or any(v not in (-1, 1) for v in values):
        raise argparse.ArgumentTypeError('four comma-separated signs, e.g. 1,-1,1,-1')
    return values


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError('a probability in [0, 1]')
    return value


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='nexus_emulator', description=__doc__.split('\n\n')[0])
    parser.add_argument('--link', type=Path, help='place a symlink to the pty here (e.g. /tmp/nexus)')
    parser.add_argument('--control', type=Path, help='UNIX socket for run-time fault commands')
    parser.add_argument('--drop', type=_probability, default=0.0, help='probability to drop a byte')
    parser.add_argument('--corrupt', type=_probability, default=0.0,
                        help='probability to flip a bit of a byte')
    parser.add_argument('--delay-ms', type=float, default=0.0, help='delay of every board->host write')
    parser.add_argument('--direction', choices=('tx', 'rx', 'both'), default='both',
                        help='which direction drop/corrupt affect (tx = board to host)')
    parser.add_argument('--silent', action='store_true', help='start silent (answers nothing)')
    parser.add_argument('--protocol-version', type=int, default=PROTOCOL_VERSION,
                        help='protocol version the board claims (a wrong one tests the driver)')
    parser.add_argument('--counts-per-turn', type=int, default=COUNTS_PER_TURN)
    parser.add_argument('--never-ready', action='store_true',
                        help='fault: answer HELLO, then NAK NOT_READY to every other frame')
    parser.add_argument('--motor-signs', type=_signs, default=(1, 1, 1, 1),
                        help="motor leads per wheel FL,FR,RL,RR against the vendor's wiring (-1: swapped)")
    parser.add_argument('--encoder-signs', type=_signs, default=(1, 1, 1, 1),
                        help="encoder channels per wheel FL,FR,RL,RR against the vendor's (-1: A, B swapped)")
    parser.add_argument('--battery-mv', type=int, default=12300)
    parser.add_argument('--physics-dt', type=float, default=1e-3, help='vehicle model step, s')
    parser.add_argument('--model', default='suggested', help='mecanum_dynamics_sim model name')
    parser.add_argument('--seed', type=int, default=1, help='seed of the fault injection')
    args = parser.parse_args(argv)
    if not math.isfinite(args.delay_ms) or args.delay_ms < 0.0:
        parser.error('--delay-ms must be >= 0')
    if args.counts_per_turn <= 0:
        parser.error('--counts-per-turn must be positive')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    vehicle = make_vehicle(args.physics_dt, args.model)
    board = Board(vehicle, protocol_version=args.protocol_version, counts_per_turn=args.counts_per_turn,
                  motor_signs=args.motor_signs, encoder_signs=args.encoder_signs,
                  battery_mv=args.battery_mv)
    board.never_ready = args.never_ready
    faults = Faults(drop=args.drop, corrupt=args.corrupt, delay_ms=args.delay_ms,
                    direction=args.direction, silent=args.silent, rng=random.Random(args.seed))
    emulator = Emulator(board, faults, link=args.link, control=args.control)

    def stop(_signum: int, _frame: object) -> None:
        emulator.running = False

    def reboot(_signum: int, _frame: object) -> None:
        emulator.reboot_requested = True

    def toggle_silent(_signum: int, _frame: object) -> None:
        emulator.toggle_silent_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGUSR1, reboot)
    signal.signal(signal.SIGUSR2, toggle_silent)
    print(emulator.path, flush=True)
    print(f'nexus_emulator: board on {emulator.path}'
          f'{" (link " + str(args.link) + ")" if args.link else ""}, protocol {args.protocol_version}, '
          f'{args.counts_per_turn} counts/turn', file=sys.stderr, flush=True)
    try:
        emulator.run()
    finally:
        emulator.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
