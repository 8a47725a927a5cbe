"""The board as a pure, sans-IO model: frames in -> frames out + state, board time as an argument.

The firmware's behaviour (docs/protocol.md): HELLO -> VERSION handshake before anything else is
accepted, ACK/NAK, FEEDBACK streaming at the period set by SET_STREAM, the 250 ms command watchdog
(status flag, then the set points ramp to zero along the firmware's stop profile and the motors
stop), ESTOP/CLEAR, SET_PWM, SET_PID. The wheel side is ``nexus_driver.firmware_model`` (encoder
phase, x4 decode, speed PID with its no-overshoot rule and its bumpless take-over from SET_PWM,
runaway guard, the watchdog's stop) behind the firmware's set-point ramp between two
SET_WHEEL_SPEEDS (``SetpointRamp``, main.c ``ramp_command``); the motors and
vehicle are any object with ``advance(dt)``, ``set_duty(duty)`` and ``state``
(``plant.make_vehicle``), so this module needs no simulator.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nexus_driver.firmware_model import (
    CONTROL_PERIOD_S,
    COUNTS_PER_TURN,
    QuadratureDecoder,
    SetpointRamp,
    SpeedLoop,
    WatchdogStop,
)
from nexus_driver.protocol import (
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

# COUNTS_PER_TURN: the firmware's x4 decoding of both encoder channels, as the emulator by default.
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
        self.mode = 'stopped'  # 'speed', 'pwm', 'stopping' (the watchdog's stop) or 'stopped'
        self._stop: WatchdogStop | None = None
        self.runaway = np.zeros(4, dtype=bool)  # latched until CLEAR
        self._seq = 0
        self._actions: deque[tuple[float, Callable[[], None]]] = deque()
        self._now = 0.0
        self._ramp = SetpointRamp()  # the last SET_WHEEL_SPEEDS (target) and the PID's set points
        self._output = np.zeros(4)  # the firmware's last controller output per wheel
        self._loop_closed = False  # the speed PIDs run, at the physics' instant (mode is at the frames')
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

    @property
    def watchdog_deadline(self) -> float:
        """Board time at which the command watchdog trips (inf when no motion command is running)."""
        return self.last_command + WATCHDOG_S if self.mode in ('speed', 'pwm') else math.inf

    def measured_speeds(self, window: float = SPEED_WINDOW_S) -> np.ndarray:
        """rad/s from the count difference over the last ``window`` (what the firmware can know):
        its 40 ms speed, or over one control period the counts its braking judges by."""
        t_now, c_now = self._history[-1]
        t_old, c_old = self._history[0]
        for t_h, c_h in self._history:
            if t_now - t_h >= window - 1e-9:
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
        if self.mode != 'stopped' and (np.any(np.abs(self._output) >= MAX_DUTY - 1e-9) or (
                self._loop_closed and np.any(self.loop.pegged != 0))):  # full duty or the current limit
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
            deadline = self.watchdog_deadline
            if deadline < target:
                target = max(deadline, self.t)
            self._simulate_to(target)
            if self.t >= self.next_control - 1e-9:
                self._control()
                self.next_control += CONTROL_PERIOD_S
            if self.t >= deadline - 1e-9:
                self.watchdog = True  # the stop begins exactly WATCHDOG_S after the last command
                self.stats.watchdog_trips += 1
                self._begin_stop()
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

    def _begin_stop(self) -> None:
        """The watchdog's stop from the set points (speed mode) or the duties (PWM mode)."""
        pwm = self.mode == 'pwm'
        self._stop = WatchdogStop(self._output if pwm else self._ramp.setpoint, pwm)
        if self._stop.done:  # nothing turning: off at once
            self.mode = 'stopped'
            self._motors_off()
        else:
            self.mode = 'stopping'
            self._loop_closed = not pwm

    def _speed_loop_on(self) -> bool:
        """The speed PIDs run: speed mode or the watchdog's stop from it (main.c speed_loop_on)."""
        return self.mode == 'speed' or (self.mode == 'stopping' and self._stop is not None
                                        and not self._stop.pwm)

    def _open_loop_on(self) -> bool:
        """The SET_PWM duties drive: PWM mode or the watchdog's stop from it (main.c open_loop_on)."""
        return self.mode == 'pwm' or (self.mode == 'stopping' and self._stop is not None and self._stop.pwm)

    def _close_loop(self, from_duty: bool, now: float) -> None:
        """The speed PIDs take over; from open loop their integrals start at the duty in force
        (main.c take_over_from_duty), else from zero; their set points start at the measured speeds
        (main.c ramp_start)."""
        self.loop.reset(self._output if from_duty else None)
        self._ramp.start(np.clip(self.measured_speeds(), -MAX_WHEEL_SPEED, MAX_WHEEL_SPEED), now)
        self._loop_closed = True

    def _command_speeds(self, speeds: np.ndarray, now: float) -> None:
        """SET_WHEEL_SPEEDS arrived at ``now``: the targets, towards which the set points ramp."""
        self._ramp.command(speeds, now)

    def _open_loop(self, duty: np.ndarray) -> None:
        self._loop_closed = False
        self._drive(duty)

    def _motors_off(self) -> None:
        """Targets zero, PWM 0, integrators reset (the H-bridges then brake on the back-EMF)."""
        self._stop = None
        self._loop_closed = False
        self._ramp.hold(np.zeros(4))
        self._output = np.zeros(4)
        self.loop.reset()
        self.vehicle.set_duty(np.zeros(4))

    def _drive(self, output: np.ndarray) -> None:
        """The firmware's output per wheel (+ = forward, clamped to +-1) through config.h and the kit."""
        self._output = np.asarray(output, dtype=float)
        self.vehicle.set_duty(self._duty_sign * np.clip(self._output, -MAX_DUTY, MAX_DUTY))

    def _control(self) -> None:
        """The firmware's 10 ms control step: the watchdog's stop (or the set-point ramp), speed PID
        on the measured speeds, runaway guard."""
        if self.mode == 'stopping' and self._stop is not None:
            values = self._stop.step()
            if values is None:  # the end of the profile: motors off
                self.mode = 'stopped'
                self._motors_off()
            elif self._stop.pwm:
                self._drive(values)
            else:
                self._ramp.hold(values)  # the stop's set points are stepped every period already
        if not self._loop_closed:
            return
        setpoints = self._ramp.step(CONTROL_PERIOD_S)
        output, tripped = self.loop.update(setpoints, self.measured_speeds(),
                                           self.measured_speeds(CONTROL_PERIOD_S))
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
        if self.next_feedback <= t or self.watchdog_deadline <= t:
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
            now = self._now
            if not self._speed_loop_on():
                from_duty = self._open_loop_on()
                self._defer(lambda: self._close_loop(from_duty, now))
            self._motion_command('speed')
            self._defer(lambda: self._command_speeds(speeds, now))
            return [self._ack(seq)]
        if isinstance(message, SetPwm):
            duty = np.asarray(message.duty, dtype=float)
            if not np.all(np.abs(duty) <= MAX_DUTY):
                return [self._nak(seq, NakError.VALUE_OUT_OF_RANGE)]
            if self.estop:
                return [self._nak(seq, NakError.ESTOP_ACTIVE)]
            self.executed_pwm.append((seq, tuple(float(v) for v in duty), self._now))
            self._motion_command('pwm')
            self._defer(lambda: self._open_loop(duty))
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
        """ESTOP (the host's frame or the button): motors off at once (the fastest stop, the
        H-bridges brake, nothing can reverse), motion refused until CLEAR."""
        self.estop = True
        self.mode = 'stopped'
        self._stop = None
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
            # the vehicle's true body twist (vx, vy m/s, wz rad/s): ground truth beside the pose
            'twist': [float(state.vx), float(state.vy), float(state.wz)],
        }

