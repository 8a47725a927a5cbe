"""The host side of the serial link as a pure state machine (no rclpy, no serial port).

The caller owns the port and the clock: it reports ``connected``/``disconnected``, hands in the
bytes it read (``receive``) and asks ``poll`` what to write; every method takes ``now`` (monotonic
seconds) and returns the frames to send. That keeps handshake, sequence numbers, command
scheduling, counters and reconnect backoff testable without a device and without sleeping.

Safety rules enforced here, not in the node:
- no motion command leaves before the handshake succeeded (VERSION with our protocol version);
- a protocol-version mismatch is a latched error: nothing but HELLO is ever sent to that board;
- a board whose VERSION changes after the first handshake (protocol, firmware, counts per turn:
  it was rebooted into other firmware) is latched the same way, until the driver restarts;
- only frames a board of our version sends to a ready host (FEEDBACK, ACK, NAK) are signs of
  life; any other frame (another protocol version, an unknown type, a host command echoed) means
  the board is not the one we checked: handshake again, and a ``fault`` (ERROR) until a motion
  command is ACKed again;
- re-handshakes and reconnects back off, doubling up to ``backoff_max``, until a motion command is
  ACKed (a board that refuses everything is not hammered with handshakes);
- FEEDBACK counts that moved more than the wheels can turn in the elapsed board time are dropped
  and counted (``count_jumps``); the wheel goes on from its next count without the jump;
- the first command after every (re)connection or board reboot is zero (a stop in progress ends:
  it never speeds the wheels up again after the board stopped them);
- a command older than ``cmd_timeout``, a rejected (NaN/inf) command and ``close`` (shutdown) stop
  the wheels along the stop profile (``StopConfig``: mecanum_kinematics' ``WheelStop``, the limits
  in body terms), never at once: zero set points from speed would brake as hard as the motors can;
- a duty command (open loop) goes out as SET_PWM; its stop is speed set points from the measured
  wheel speeds down to zero (zero duty would coast, zero speed would lurch);
- each SET_PWM the board ACKs is reported (``duty_acked``) with when it was sent, so a record can
  say when a duty acted (the board obeys it on arrival), not when it was asked for;
- ``shutdown`` yields a final zero command.

Command scheduling: a fresh valid command goes out at the next ``poll`` (the caller's next wake-up),
not at the next tick, so set points reach the board at the instants they were made (a profile's
steps one per frame, not two in one now and then); never sooner than ``min_command_spacing`` after
the previous command frame (the link budget): one arriving within it replaces the pending one
(coalesced, counted), never queued. The ``command_period`` tick only re-sends the last command when
nothing new came (the board's 250 ms watchdog wants a refresh) and paces the link's own stop steps.

One module over 450 lines: ``Link`` is one state machine whose rules above share its state; its
value helpers are ``feedback`` (count unwrapping, WheelFeedback) and ``throttle`` (log lines).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Literal

from mecanum_kinematics.command import StopLimits, WheelStop
from mecanum_kinematics.geometry import MecanumGeometry

from .feedback import CountUnwrapper, WheelFeedback, runaway_names
from .protocol import (
    DELIMITER,
    MAX_PID_GAIN,
    MAX_WHEEL_SPEED,
    PROTOCOL_VERSION,
    Ack,
    BoardTimeUnwrapper,
    Feedback,
    FrameDecoder,
    Hello,
    Invalid,
    MsgType,
    Nak,
    NakError,
    SetPid,
    SetPwm,
    SetStream,
    SetWheelSpeeds,
    StatusFlag,
    Version,
    decode_payload,
    encode_frame,
)
from .throttle import EventThrottle as EventThrottle  # the node's log throttle, importable from here

CommandKind = Literal['speed', 'duty']
SEQ_MODULO = 256  # the frame's sequence number is one byte
CLOCK_TIE_S = 1e-10  # s: two instants closer than this are one (float rounding of sums of periods)


class LinkState(str, Enum):
    DISCONNECTED = 'disconnected'  # no port open; reconnect attempts with backoff
    HANDSHAKE = 'handshake'  # port open, HELLO sent, waiting for VERSION
    READY = 'ready'  # version checked, commands flowing, feedback streaming
    VERSION_MISMATCH = 'version_mismatch'  # latched error: the board speaks another protocol


@dataclass
class StopConfig:
    """How the link stops the wheels on its own: along the stop profile of this vehicle, the board's
    wheels turned into the vehicle's by the signs (+1/-1 per wheel FL FR RL RR)."""

    geometry: MecanumGeometry = field(default_factory=MecanumGeometry)
    limits: StopLimits = field(default_factory=StopLimits)
    wheel_signs: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)    # board motor direction of a forward wheel
    encoder_signs: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)  # board count direction of a forward wheel


@dataclass
class LinkConfig:
    command_period: float = 0.02  # s: refresh of the last command when none came (50 Hz); stop steps
    min_command_spacing: float = 0.005  # s: a fresh command waits this long after the last (200 Hz)
    cmd_timeout: float = 0.5  # s: a command older than this starts the stop
    feedback_period_ms: int = 20  # asked of the board with SET_STREAM after the handshake
    hello_interval: float = 0.25  # s between HELLO retries while waiting for VERSION
    mismatch_hello_interval: float = 2.0  # s between HELLOs to a board of the wrong version
    feedback_timeout: float = 0.3  # s without any frame from a READY board: handshake again
    backoff_initial: float = 0.1  # s before the first reconnect attempt or repeated re-handshake
    backoff_max: float = 0.5  # s, cap of the doubling backoff
    stop: StopConfig = field(default_factory=StopConfig)
    # kp, ki, kd sent with SET_PID after every handshake (None: the board keeps its own), e.g. the
    # gains scheduled by the payload (mecanum_kinematics.gains): a reset board starts from its own
    pid_gains: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.pid_gains is not None and not (
                len(self.pid_gains) == 3
                and all(math.isfinite(g) and 0.0 <= g <= MAX_PID_GAIN for g in self.pid_gains)):
            raise ValueError(f'pid_gains must be three gains in 0..{MAX_PID_GAIN:g}, got {self.pid_gains!r}')
        for name in ('command_period', 'min_command_spacing', 'cmd_timeout', 'hello_interval',
                     'mismatch_hello_interval', 'feedback_timeout', 'backoff_initial', 'backoff_max'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a positive number of seconds, got {value!r}')
        if self.min_command_spacing > self.command_period:
            raise ValueError(f'min_command_spacing ({self.min_command_spacing} s) must not exceed '
                             f'command_period ({self.command_period} s)')
        if not 1 <= int(self.feedback_period_ms) <= 65535:
            raise ValueError(f'feedback_period_ms must be 1..65535, got {self.feedback_period_ms!r}')


@dataclass
class LinkCounters:
    tx_frames: int = 0
    tx_bytes: int = 0
    rx_frames: int = 0
    rx_bytes: int = 0
    commands_sent: int = 0
    zero_commands_sent: int = 0  # of those, all zero (the first after connect, the end of a stop)
    stop_commands_sent: int = 0  # of those, set points of a stop (timeout, rejected, shutdown)
    fresh_commands_sent: int = 0  # of those, a new command sent on arrival (not a refresh tick)
    coalesced_commands: int = 0  # new commands replaced by a newer one before they could be sent
    stops: int = 0  # stops begun
    rejected_commands: int = 0  # NaN/inf/wrong-length commands from the host side
    stale_commands: int = 0  # command ticks where the last command was older than cmd_timeout
    acks: int = 0
    naks: int = 0
    dropped_frames: int = 0  # gaps in the board's sequence numbers
    unexpected_frames: int = 0  # valid frames of a type the host does not expect
    watchdog_trips: int = 0  # rising edges of the board's watchdog flag
    handshakes: int = 0  # successful handshakes
    connects: int = 0
    disconnects: int = 0
    feedback_timeouts: int = 0
    version_mismatches: int = 0
    board_reboots: int = 0  # BOOTED flag or NAK NOT_READY while the link was ready
    count_jumps: int = 0  # FEEDBACKs dropped: counts moved further than the wheels can turn


@dataclass(frozen=True)
class SentDuty:
    """A SET_PWM frame the board ACKed: the duty it obeys from ``sent`` (the caller's clock, when
    the frame was made) plus the time the frame's ``frame_bytes`` take on the wire."""

    seq: int
    duty: tuple[float, ...]
    sent: float
    frame_bytes: int


class Link:
    """Handshake, sequence numbers, command scheduling, counters and reconnect backoff."""

    def __init__(self, config: LinkConfig | None = None) -> None:
        self.config = config or LinkConfig()
        self.counters = LinkCounters()
        self.state = LinkState.DISCONNECTED
        self.board_version: Version | None = None
        self.events: deque[tuple[str, str]] = deque(maxlen=100)  # (level, text) for the node to log
        self.feedback: deque[WheelFeedback] = deque(maxlen=1000)  # drained by the node
        self.last_feedback: WheelFeedback | None = None
        self._decoder = FrameDecoder()
        self._seq = 0
        self._command: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._command_kind: CommandKind = 'speed'  # 'duty': sent as SET_PWM (open loop)
        self._command_stamp = -math.inf
        self._fresh = False  # a new command waits to be sent (at once, or after the minimum spacing)
        self._stop: WheelStop | None = None  # the stop in progress, None while following commands
        self._stop_signs: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)  # its wheels <-> board's, both ways
        self._sent: tuple[CommandKind, tuple[float, ...]] = ('speed', (0.0, 0.0, 0.0, 0.0))  # last sent
        self._last_command_frame: float | None = None
        self.closing = False  # shutting down: the stop plays out, no command is followed
        self._force_zero = True
        self._next_command = 0.0
        self._next_hello = 0.0
        self._last_rx = 0.0
        self._board_seq: int | None = None
        # after a silence (no reboot seen) the counts may continue: since when, to judge them by
        self._silent_since: float | None = None
        self._board_time = BoardTimeUnwrapper()
        self._counts = [CountUnwrapper() for _ in range(4)]
        self._watchdog_flag = False
        self._backoff = self.config.backoff_initial
        self._next_connect = 0.0
        self._retry_at = -math.inf  # earliest time of the next re-handshake (backoff)
        self.fault = ''  # why the link does not drive, for an ERROR in diagnostics; '' when none
        self._first_version: Version | None = None  # what the board said at this run's first handshake
        self._command_seqs: deque[int] = deque(maxlen=16)  # recent motion commands, to match ACKs
        self._duty_sent: deque[SentDuty] = deque(maxlen=16)  # recent SET_PWM frames, to match ACKs
        self.duty_acked: deque[SentDuty] = deque(maxlen=1000)  # SET_PWMs the board ACKed, for the node
        self._session_acked = False  # the board ACKed a motion command since the last HELLO
        self._hello_waiting = False  # a re-handshake waits for its backoff: no HELLO of it sent yet

    # ---------------------------------------------------------------- connection management
    def connect_due(self, now: float) -> bool:
        """True when a DISCONNECTED link should try to open the port now."""
        return self.state is LinkState.DISCONNECTED and now >= self._next_connect

    def connect_failed(self, now: float) -> None:
        """An attempt to open the port failed: wait longer (doubling, capped) before the next."""
        self._schedule_reconnect(now)

    def _schedule_reconnect(self, now: float) -> None:
        self._next_connect = now + self._backoff
        self._backoff = min(self._backoff * 2.0, self.config.backoff_max)

    def connected(self, now: float) -> list[bytes]:
        """The port is open: flush the board's receiver (a lone 0x00), forget partial frames, HELLO."""
        self.counters.connects += 1
        self._decoder.reset()  # (the backoff is reset by an ACKed command, not by an open port)
        self.state = LinkState.HANDSHAKE
        self.counters.tx_bytes += len(DELIMITER)
        return [DELIMITER, *self._start_handshake(now)]

    def disconnected(self, now: float, reason: str = '') -> None:
        """The port is gone (unplugged, EIO): schedule a reconnect; no command survives it."""
        if self.state is not LinkState.DISCONNECTED:
            self.counters.disconnects += 1
            self._event('warn', f'serial link lost{": " + reason if reason else ""}; reconnecting')
        self.state = LinkState.DISCONNECTED
        self.board_version = None
        self._force_zero = True
        self._schedule_reconnect(now)

    def io_failed(self, now: float, reason: str) -> None:
        """The caller's I/O failed in a way no unplugged port explains (an exception in its serial
        thread): handled as a disconnect (reconnect after the backoff), and a fault until the board
        ACKs a motion command again."""
        self.disconnected(now, reason)
        self.fault = f'serial I/O failed: {reason}'

    def _start_handshake(self, now: float, silent_since: float | None = None,
                         hello_at: float | None = None) -> list[bytes]:
        """HELLO again (at ``hello_at`` if later than now). ``silent_since``: the board only went
        quiet (no reboot seen), so its counts may go on where they were; the first FEEDBACK decides
        (_continue_counts)."""
        if self.state is not LinkState.VERSION_MISMATCH:
            self.state = LinkState.HANDSHAKE
        self.board_version = None
        self._force_zero = True
        self._board_seq = None
        self._command_seqs.clear()
        self._duty_sent.clear()
        self._session_acked = False
        self._silent_since = silent_since
        if silent_since is None:  # a (possible) reboot: the board's clock and counts start again
            self._board_time.reset()
            for counter in self._counts:
                counter.rebase()
        self._last_rx = now
        self._hello_waiting = hello_at is not None and hello_at > now
        if self._hello_waiting:
            self._next_hello = hello_at
            return []
        self._next_hello = now + self.config.hello_interval
        return [self._frame(Hello())]

    def _handshake_again(self, now: float, silent_since: float | None = None) -> list[bytes]:
        """The link left READY: HELLO at once the first time after a working session, each further
        time only after the backoff (doubling up to its cap) until a motion command is ACKed."""
        hello_at = max(now, self._retry_at)
        self._retry_at = hello_at + self._backoff
        self._backoff = min(self._backoff * 2.0, self.config.backoff_max)
        return self._start_handshake(now, silent_since, hello_at)

    # ---------------------------------------------------------------- commands
    def set_command(self, speeds: Sequence[float], now: float, kind: CommandKind = 'speed') -> bool:
        """Store the latest wheel command (rad/s, board order; or duty fractions for ``kind``
        'duty', sent as SET_PWM); a bad one starts the stop. True if used (ends a stop)."""
        try:
            values = tuple(float(v) for v in speeds)
        except (TypeError, ValueError):
            values = ()
        if len(values) != 4 or not all(math.isfinite(v) for v in values):
            self.reject_command(now)
            return False
        if self.closing:
            return False
        self.counters.coalesced_commands += int(self._fresh and self.state is LinkState.READY)
        self._fresh = True
        self._command = values  # type: ignore[assignment]
        self._command_kind = kind
        self._command_stamp = now
        self._stop = None  # follow the command from wherever the stop had got to
        return True

    def reject_command(self, now: float) -> None:
        """A bad command arrived: counted, and the wheels stop along the profile (never the previous
        command, never zero at once)."""
        self.counters.rejected_commands += 1
        self._begin_stop()

    def close(self) -> None:
        """Shutting down: stop along the profile and follow no further command (see ``stopping``)."""
        self.closing = True
        self._begin_stop()

    @property
    def stopping(self) -> bool:
        """A stop is in progress (its set points still go out)."""
        return self._stop is not None

    def stop_duration(self) -> float:
        """An upper bound (s) on how long the stop in progress still takes."""
        if self._stop is None:
            return 0.0
        return self._stop.profile.duration_bound(self.config.stop.limits, self.config.command_period)

    def _begin_stop(self) -> None:
        """Stop from the board's wheel speeds of now (a stop in progress goes on): the set points
        last sent, or after a duty the measured speeds (the board's speed loop closes on its own
        counts, so these are set points in its terms). The profile judges them as the vehicle's
        wheels (the signs); the command is zero from here on."""
        self._command, self._command_kind = (0.0, 0.0, 0.0, 0.0), 'speed'
        self._fresh = False  # the stop's own steps go at the tick
        if self._stop is not None:
            return
        stop = self.config.stop
        kind, board = self._sent
        signs = stop.wheel_signs
        if kind == 'duty':  # open loop: from where the wheels are (zero when nothing was measured)
            feedback = self.last_feedback
            board = feedback.speeds if feedback is not None else (0.0, 0.0, 0.0, 0.0)
            signs = stop.encoder_signs
        self._stop = WheelStop(stop.geometry, [v * s for v, s in zip(board, signs, strict=True)])
        self._stop_signs = signs
        self.counters.stops += 1

    # ---------------------------------------------------------------- periodic work
    def poll(self, now: float) -> list[bytes]:
        """Frames due at ``now``: HELLO retries, the periodic command; detects a silent board."""
        out: list[bytes] = []
        if self.state is LinkState.HANDSHAKE and now >= self._next_hello:
            self._next_hello = now + self.config.hello_interval
            self._hello_waiting = False
            out.append(self._frame(Hello()))
        elif self.state is LinkState.VERSION_MISMATCH and now >= self._next_hello:
            self._next_hello = now + self.config.mismatch_hello_interval
            out.append(self._frame(Hello()))
        elif self.state is LinkState.READY:
            if now - self._last_rx > self.config.feedback_timeout:
                self.counters.feedback_timeouts += 1
                self._event('warn', f'no frame from the board for {self.config.feedback_timeout} s; '
                                    'handshaking again')
                return self._handshake_again(now, silent_since=self._last_rx)
            if self._fresh and now >= self._fresh_due():
                # A new command at once; the refresh follows one period after it if nothing comes.
                self._next_command = now + self.config.command_period
                self.counters.fresh_commands_sent += 1
                out.append(self._command_frame(now))
            elif now >= self._next_command:
                # Fixed rate without drift; after a stall skip the missed ticks instead of bursting.
                self._next_command = max(self._next_command + self.config.command_period,
                                         now + 0.5 * self.config.command_period)
                out.append(self._command_frame(now))
        return out

    def _fresh_due(self) -> float:
        """When a new command may go out: the minimum spacing after the last command frame."""
        last = self._last_command_frame
        # less a rounding's worth: a command arriving the instant it may go (a float tie with the
        # refresh just before it) goes then, not coalesced with the next into a doubled step
        return -math.inf if last is None else last + self.config.min_command_spacing - CLOCK_TIE_S

    def next_deadline(self, now: float) -> float:
        """Monotonic time of the next thing ``poll`` will do (for the caller's select timeout)."""
        if self.state is LinkState.READY:
            command = min(self._next_command, self._fresh_due()) if self._fresh else self._next_command
            return min(command, self._last_rx + self.config.feedback_timeout)
        if self.state is LinkState.DISCONNECTED:
            return self._next_connect
        return self._next_hello

    def shutdown(self, now: float) -> list[bytes]:
        """Frames to send before closing the port: a zero command when the board is ours (the end
        of the stop ``close`` began, or zero at once when that was cut short)."""
        self.closing = True
        if self.state is not LinkState.READY:
            return []
        self._command, self._command_stamp = (0.0, 0.0, 0.0, 0.0), now
        self._command_kind = 'speed'
        self._force_zero = True
        return [self._command_frame(now)]

    def _command_frame(self, now: float) -> bytes:
        # the step of a stop: the time since the last command (at most two periods: a stall of the
        # caller is no licence for one big jump)
        period = self.config.command_period
        last, self._last_command_frame = self._last_command_frame, now
        dt = period if last is None else min(max(now - last, 0.0), 2.0 * period)
        if now - self._command_stamp > self.config.cmd_timeout:
            self.counters.stale_commands += int(math.isfinite(self._command_stamp))
            if self._command != (0.0, 0.0, 0.0, 0.0) or self._command_kind == 'duty':
                self._begin_stop()
        speeds, kind = self._command, self._command_kind
        if self._force_zero:  # the first of a session: the board's own watchdog stopped the wheels
            speeds, kind = (0.0, 0.0, 0.0, 0.0), 'speed'
            self._stop = None  # (its command is zero already)
            self._force_zero = False
        elif self._stop is not None:
            wheels = self._stop.advance(dt, self.config.stop.limits)
            speeds, kind = tuple(w * s for w, s in zip(wheels, self._stop_signs, strict=True)), 'speed'
            self.counters.stop_commands_sent += 1
            if self._stop.done:
                self._stop = None
        self._fresh = False  # sent, or superseded by the zero of a new session
        self.counters.commands_sent += 1
        self.counters.zero_commands_sent += int(not any(speeds))
        self._command_seqs.append(self._seq)
        self._sent = (kind, speeds)  # type: ignore[assignment]
        if kind == 'duty':
            frame = self._frame(SetPwm(duty=speeds))
            self._duty_sent.append(SentDuty(self._command_seqs[-1], tuple(speeds), now, len(frame)))
            return frame
        self._duty_sent.clear()  # the duty stream ended: no later ACK may be taken for one of it
        return self._frame(SetWheelSpeeds(speeds=speeds))

    # ---------------------------------------------------------------- receiving
    def receive(self, data: bytes, now: float) -> list[bytes]:
        """Bytes read from the port; returns the frames to send in reply."""
        self.counters.rx_bytes += len(data)
        out: list[bytes] = []
        for frame in self._decoder.feed(data):
            self.counters.rx_frames += 1
            out.extend(self._handle(frame.seq, frame.message, frame.version, now))
        return out

    def _handle(self, seq: int, message: object, version: int, now: float) -> list[bytes]:
        if isinstance(message, Invalid):
            if message.error is NakError.BAD_VERSION and message.msg_type == MsgType.VERSION:
                # A board of another protocol version answering our HELLO: HELLO/VERSION keep
                # their layout across versions, so read it to say what the board is.
                other = decode_payload(MsgType.VERSION, message.payload)
                return self._on_version(other if isinstance(other, Version) else None, version, now)
            what = (f'a frame of protocol version {version}' if version != PROTOCOL_VERSION
                    else f'a frame of type 0x{message.msg_type:02x} ({message.error.name})')
            return self._unexpected(now, what)
        if isinstance(message, Version):
            return self._on_version(message, version, now)
        if self.state is not LinkState.READY:
            return []  # a board still streaming or answering from an earlier session: wait for VERSION
        if not isinstance(message, (Feedback, Ack, Nak)):
            return self._unexpected(now, f'a {type(message).__name__} frame')
        self._last_rx = now  # a sign of life: only frames the session expects count
        self._track_board_seq(seq)
        if isinstance(message, Feedback):
            return self._on_feedback(seq, message, now)
        if isinstance(message, Ack):
            self.counters.acks += 1
            if message.seq in self._command_seqs:
                self._command_acked()
            self._take_duty_ack(message.seq)
            return []
        self.counters.naks += 1
        self._event('warn', f'board refused frame {message.seq}: {_nak_name(message.error)}')
        if message.error == NakError.NOT_READY:
            # The board was reset since our HELLO and refuses to move until we check it again.
            self.counters.board_reboots += 1
            if not self._session_acked:  # ... or it refuses us whatever we do: a broken board
                self.fault = 'the board refuses to move right after the handshake (NAK NOT_READY)'
                self._event('error', f'{self.fault}; handshaking again with a backoff')
            return self._handshake_again(now)
        return []

    def _take_duty_ack(self, seq: int) -> None:
        """An ACK of a SET_PWM: that duty acts on the board. The board answers in order, so the
        SET_PWMs sent before it and not ACKed were lost or refused: they are forgotten."""
        if not any(d.seq == seq for d in self._duty_sent):
            return
        while (sent := self._duty_sent.popleft()).seq != seq:
            pass
        self.duty_acked.append(sent)

    def _unexpected(self, now: float, what: str) -> list[bytes]:
        """A frame no board of our version sends to a host. To a READY host it means the board is
        not the one we checked (rebooted into other firmware, a loop-back, another device): stop
        driving and handshake again; the VERSION it answers decides."""
        self.counters.unexpected_frames += 1
        if self.state is not LinkState.READY:
            return []
        self.fault = f'the board sent {what}, which a board of protocol {PROTOCOL_VERSION} never sends'
        self._event('error', f'{self.fault}: NOT driving; handshaking again')
        return self._handshake_again(now)

    def _command_acked(self) -> None:
        """The board obeys us: the link works, so the backoff and any fault are over."""
        self._session_acked = True
        self.fault = ''
        self._backoff = self.config.backoff_initial
        self._retry_at = -math.inf

    def _on_version(self, message: Version | None, frame_version: int, now: float) -> list[bytes]:
        claimed = message.protocol_version if message is not None else frame_version
        if frame_version != PROTOCOL_VERSION or claimed != PROTOCOL_VERSION:
            firmware = '.'.join(map(str, message.firmware_version)) if message else 'unknown'
            self._latch(now, f'board speaks protocol version {claimed}, this driver speaks '
                             f'{PROTOCOL_VERSION} (firmware {firmware}): NOT driving. Flash '
                             'matching firmware (firmware/README.md).')
            self.board_version = message
            return []
        assert message is not None
        if self.state in (LinkState.READY, LinkState.VERSION_MISMATCH) or self._hello_waiting:
            return []  # a duplicate answer to a retried (or earlier) HELLO; a mismatch stays latched
        if int(message.counts_per_turn) <= 0:  # (the state is not VERSION_MISMATCH here: see above)
            self._latch(now, f'board reports {message.counts_per_turn} counts per turn: NOT driving')
            return []
        if self._first_version is not None and message != self._first_version:
            # Rebooted into other firmware: odometry and every checked assumption belong to the old.
            self._latch(now, f'the board changed from {_describe(self._first_version)} to '
                             f'{_describe(message)} since the driver started: NOT driving; restart '
                             'the driver to accept the new board')
            return []
        self._first_version = message
        self.state = LinkState.READY
        self.board_version = message
        self.counters.handshakes += 1
        self._force_zero = True
        self._watchdog_flag = False
        self._event('info', f'board ready: firmware {".".join(map(str, message.firmware_version))}, '
                            f'protocol {message.protocol_version}, {message.counts_per_turn} counts per turn')
        gains = self.config.pid_gains
        out = [] if gains is None else [self._frame(SetPid(*gains))]
        out.append(self._frame(SetStream(period_ms=int(self.config.feedback_period_ms))))
        out.append(self._command_frame(now))  # zero, the first command of every session
        self._next_command = now + self.config.command_period
        return out

    def _latch(self, now: float, text: str) -> None:
        """A board this driver must not drive: counted and logged once, then slow HELLOs only."""
        if self.state is not LinkState.VERSION_MISMATCH:
            self.counters.version_mismatches += 1
            self._event('error', text)
            self.fault = text
        self.state = LinkState.VERSION_MISMATCH
        self._next_hello = now + self.config.mismatch_hello_interval

    def _track_board_seq(self, seq: int) -> None:
        """The board numbers every frame it sends (FEEDBACK, ACK, NAK): a gap is frames lost."""
        if self._board_seq is not None:
            gap = (seq - self._board_seq - 1) % SEQ_MODULO
            if gap < SEQ_MODULO // 2:
                self.counters.dropped_frames += gap
        self._board_seq = seq

    def _on_feedback(self, seq: int, message: Feedback, now: float) -> list[bytes]:
        status = int(message.status)
        if status & int(StatusFlag.BOOTED):
            # The board was reset since our HELLO (power dip, hardware watchdog, reflash).
            self.counters.board_reboots += 1
            self._event('warn', 'the board rebooted (BOOTED flag); handshaking again')
            return self._handshake_again(now)
        if self._silent_since is not None:
            self._continue_counts(message.counts, now)
        elif not self._plausible(message):
            return []
        watchdog = bool(status & int(StatusFlag.WATCHDOG))
        if watchdog and not self._watchdog_flag:
            self.counters.watchdog_trips += 1
            self._event('warn', 'board watchdog tripped (no valid command for 250 ms): wheels stopped')
        self._watchdog_flag = watchdog
        sample = WheelFeedback(
            board_time=self._board_time.update(int(message.board_time_ms)) / 1000.0,
            counts=tuple(c.update(int(raw)) for c, raw in zip(self._counts, message.counts, strict=True)),
            speeds=tuple(float(s) for s in message.speeds),
            battery_mv=int(message.battery_mv),
            status=status,
            runaway=tuple(bool(r) for r in message.runaway),
        )
        if any(sample.runaway) and not (self.last_feedback and any(self.last_feedback.runaway)):
            self._event('error', f'board runaway guard stopped all wheels (wheel '
                                 f'{runaway_names(sample.runaway)} at full duty moved away from its set '
                                 'point): wrong wheel or encoder sign? run nexus_bringup; CLEAR releases it')
        self.last_feedback = sample
        self.feedback.append(sample)
        return []

    def _continue_counts(self, raw_counts: Sequence[int], now: float) -> None:
        """First FEEDBACK after a silence: the counts go on where they were (the wheels' turns during
        the silence kept) when every change is one the wheels could have made in that time, at
        most MAX_WHEEL_SPEED; otherwise the board restarted its counts (a reboot nobody saw)."""
        reach = self._reach(now - self._silent_since)
        self._silent_since = None
        if all(abs(c.step(raw)) <= reach for c, raw in zip(self._counts, raw_counts, strict=True)):
            return
        self.counters.board_reboots += 1
        self._event('warn', 'the board restarted its counts during the silence; odometry goes on from here')
        self._board_time.reset()
        for counter in self._counts:
            counter.rebase()

    def _plausible(self, message: Feedback) -> bool:
        """Counts that moved further than the wheels can turn in the board time since the previous
        FEEDBACK are a corrupted frame or counter, not motion: the frame is dropped and counted, and
        a wheel that jumped goes on from its next count without the jump (whether it jumps back or
        stays)."""
        elapsed = self._board_time.step(int(message.board_time_ms)) / 1000.0
        reach = self._reach(elapsed)
        jumped = [c for c, raw in zip(self._counts, message.counts, strict=True) if abs(c.step(raw)) > reach]
        if not jumped:
            return True
        self.counters.count_jumps += 1
        self._event('warn', f'FEEDBACK counts jumped further than the wheels can turn in {elapsed:.3f} s '
                            'of board time: frame dropped, odometry goes on without the jump')
        for counter in jumped:
            counter.rebase()
        return False

    def _reach(self, elapsed: float) -> float:
        """Counts a wheel can turn in ``elapsed`` s: 1.5 x the board's speed limit (a pushed or
        coasting wheel may outrun its motor), the ms rounding of the board time and quantisation."""
        counts_per_turn = self.board_version.counts_per_turn if self.board_version else 0
        return 1.5 * MAX_WHEEL_SPEED / (2.0 * math.pi) * counts_per_turn * (max(elapsed, 0.0) + 0.002) + 8

    # ---------------------------------------------------------------- helpers
    def _frame(self, message: object) -> bytes:
        frame = encode_frame(message, self._seq)
        self._seq = (self._seq + 1) % SEQ_MODULO
        self.counters.tx_frames += 1
        self.counters.tx_bytes += len(frame)
        return frame

    def _event(self, level: str, text: str) -> None:
        self.events.append((level, text))

    def decoder_counters(self) -> dict[str, int]:
        """CRC errors, framing errors, resynchronisations, ... over every connection of this link."""
        return self._decoder.counters()


def _describe(version: Version) -> str:
    return (f'firmware {".".join(map(str, version.firmware_version))}, protocol '
            f'{version.protocol_version}, {version.counts_per_turn} counts per turn')


def _nak_name(error: object) -> str:
    try:
        return NakError(int(error)).name  # type: ignore[arg-type]
    except (ValueError, TypeError):
        return f'error {error!r}'
