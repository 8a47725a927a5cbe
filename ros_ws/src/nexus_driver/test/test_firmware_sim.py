"""The compiled firmware itself, run on simavr's ATmega328P with UART0 on a pseudo-terminal
(firmware/sim/nexus_sim.c), spoken to with pyserial: handshake, streaming, NAKs, e-stop and the
250 ms command watchdog, all judged on the board's own clock; and the speed PID closing the loop
over the harness's simulated motors and quadrature encoders (mirrored right side included, encoder
phase as the vendor's hardware: B leads A with DIR HIGH), the runaway guard on a firmware built with
wrong signs, the encoder interrupts' cycles and the PWM frequency measured in the simulator.
Needs simavr, libsimavr-dev, libelf-dev and gcc-avr (system-packages.txt); NEXUS_SKIP_FIRMWARE=1
skips on a machine without."""

from __future__ import annotations

import itertools
import os
import shutil
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import serial

from nexus_driver import protocol as p

FIRMWARE = Path(__file__).resolve().parents[1] / 'firmware'
WAIT_S = 20.0  # generous wall-clock bound: the simulation may run slower than real time on a busy CPU


@pytest.fixture(scope='module')
def sim_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    missing = [tool for tool in ('avr-gcc', 'make', 'gcc') if shutil.which(tool) is None]
    if not Path('/usr/include/simavr/sim_avr.h').exists():
        missing.append('libsimavr-dev')
    if missing:
        if os.environ.get('NEXUS_SKIP_FIRMWARE') == '1':
            pytest.skip(f'missing {missing} and NEXUS_SKIP_FIRMWARE=1')
        pytest.fail(f'missing {missing}: apt-get install gcc-avr avr-libc simavr libsimavr-dev libelf-dev')
    build = tmp_path_factory.mktemp('fw')
    result = subprocess.run(['make', '-C', str(FIRMWARE), f'BUILD={build}', 'sim'],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    return build


def build_firmware(sim_build: Path, folder: Path, cflags: str) -> Path:
    """The firmware ELF built with other config.h values (``-DNAME=value ...``), next to sim_build's."""
    elf = folder / 'nexus_firmware.elf'
    args = ['make', '-C', str(FIRMWARE), f'BUILD={folder}', f'CFLAGS_EXTRA={cflags}', str(elf)]
    result = subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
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


@pytest.fixture
def board(sim_build: Path, tmp_path: Path) -> Iterator[SimBoard]:
    sim = SimBoard(sim_build, tmp_path / 'wheels.txt')
    yield sim
    sim.close()


def _feedback(frame: p.Frame) -> bool:
    return isinstance(frame.message, p.Feedback)


def test_hello_gets_version_and_stream_gets_feedback(board: SimBoard) -> None:
    seq = board.send(p.SetWheelSpeeds((1.0, 0.0, 0.0, 0.0)))
    assert board.reply_to(seq) == p.Nak(seq, p.NakError.NOT_READY)  # no motion before the handshake
    seq = board.send(p.SetStream(20))
    assert board.reply_to(seq) == p.Ack(seq)
    first = board.wait_for(_feedback, 'FEEDBACK').message
    assert first.status & p.StatusFlag.BOOTED and first.status & p.StatusFlag.WATCHDOG
    board.send_raw(b'\x00')
    board.send(p.Hello())
    version = board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION').message
    assert version == p.Version((2, 0, 0), p.PROTOCOL_VERSION, 3072)
    after = board.wait_for(lambda f: _feedback(f) and not f.message.status & p.StatusFlag.BOOTED,
                           'FEEDBACK without BOOTED')
    assert after.message.counts == (0, 0, 0, 0) and after.message.battery_mv == 0
    times = []
    while len(times) < 10:
        times.append(board.wait_for(_feedback, 'FEEDBACK').message.board_time_ms)
    periods = {(b - a) % 65536 for a, b in itertools.pairwise(times)}
    assert periods == {20}, periods  # on the board's clock
    assert board.decoder.crc_errors == board.decoder.framing_errors == 0


def test_naks_and_estop(board: SimBoard) -> None:
    board.send(p.Hello())
    board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION')
    cases = [
        (p.SetWheelSpeeds((15.001, 0.0, 0.0, 0.0)), p.NakError.VALUE_OUT_OF_RANGE),
        (p.SetPwm((0.0, 1.5, 0.0, 0.0)), p.NakError.VALUE_OUT_OF_RANGE),
        (p.SetPid(float('nan'), 0.0, 0.0), p.NakError.VALUE_OUT_OF_RANGE),
        (p.SetStream(5), p.NakError.VALUE_OUT_OF_RANGE),
        (p.Feedback(0, (0, 0, 0, 0), (0.0,) * 4, 0, p.StatusFlag.NONE), p.NakError.NOT_A_COMMAND),
    ]
    for message, error in cases:
        seq = board.send(message)
        assert board.reply_to(seq) == p.Nak(seq, error), message
    seq = board.send(p.SetStream(20), version=p.PROTOCOL_VERSION + 1)
    assert board.reply_to(seq) == p.Nak(seq, p.NakError.BAD_VERSION)
    board.send_raw(p.encode_raw(p.PROTOCOL_VERSION, 0x1D, 77, b''))
    assert board.reply_to(77) == p.Nak(77, p.NakError.UNKNOWN_TYPE)
    board.send_raw(p.encode_raw(p.PROTOCOL_VERSION, p.MsgType.SET_STREAM, 78, b'\x14'))
    assert board.reply_to(78) == p.Nak(78, p.NakError.BAD_LENGTH)
    bad = bytearray(p.encode_frame(p.SetStream(20), 79))
    bad[3] ^= 0x40
    board.send_raw(bytes(bad))  # bad CRC: never answered
    seq = board.send(p.SetPid(0.05, 0.5, 0.0))
    assert board.reply_to(seq) == p.Ack(seq)
    assert not any(isinstance(f.message, (p.Ack, p.Nak)) and f.message.seq == 79 for f in board.frames)
    seq = board.send(p.SetStream(10))
    assert board.reply_to(seq) == p.Ack(seq)
    rx_error = board.wait_for(_feedback, 'FEEDBACK').message
    assert rx_error.status & p.StatusFlag.RX_ERROR  # the bad-CRC frame was noticed
    seq = board.send(p.Estop())
    assert board.reply_to(seq) == p.Ack(seq)
    seq = board.send(p.SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)))
    assert board.reply_to(seq) == p.Nak(seq, p.NakError.ESTOP_ACTIVE)
    board.wait_for(lambda f: _feedback(f) and f.message.status & p.StatusFlag.ESTOP, 'ESTOP flag')
    seq = board.send(p.Clear())
    assert board.reply_to(seq) == p.Ack(seq)
    seq = board.send(p.SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)))
    assert board.reply_to(seq) == p.Ack(seq)


def test_command_watchdog_stops_after_250_ms_of_board_time(board: SimBoard) -> None:
    board.send(p.Hello())
    board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION')
    seq = board.send(p.SetStream(10))
    assert board.reply_to(seq) == p.Ack(seq)
    board.wait_for(_feedback, 'FEEDBACK')
    seq = board.send(p.SetPwm((0.2, 0.2, 0.2, 0.2)))
    assert board.reply_to(seq) == p.Ack(seq)
    ack_at = board.cursor - 1
    # the FEEDBACKs just before and just after the ACK bracket the command's board time
    before = next(f.message for f in reversed(board.frames[:ack_at]) if _feedback(f))
    running = board.wait_for(_feedback, 'FEEDBACK after the ACK').message
    assert not running.status & p.StatusFlag.WATCHDOG and running.status & p.StatusFlag.PWM_MODE
    assert before.status & p.StatusFlag.WATCHDOG
    tripped = board.wait_for(lambda f: _feedback(f) and f.message.status & p.StatusFlag.WATCHDOG,
                             'WATCHDOG flag').message
    assert not tripped.status & p.StatusFlag.PWM_MODE
    # command at t in [before, running]; motors stop at t + 250 ms, seen by the next 10 ms FEEDBACK
    assert (tripped.board_time_ms - before.board_time_ms) % 65536 >= 250
    assert (tripped.board_time_ms - running.board_time_ms) % 65536 <= 250 + 10


def _handshake(board: SimBoard, stream_ms: int = 20) -> None:
    board.send(p.Hello())
    board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION')
    seq = board.send(p.SetStream(stream_ms))
    assert board.reply_to(seq) == p.Ack(seq)


def _settle(board: SimBoard, targets: tuple[float, ...],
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
            if _feedback(frame):
                settled = [*settled, frame.message] if on_target(frame.message) else []
                if seen is not None:
                    seen.append(frame.message)
        board.cursor = len(board.frames)
    assert len(settled) >= 5, f'never settled at {targets}: {board.frames[-3:]}'
    return settled


def test_speed_pid_tracks_set_points_on_simulated_motors(board: SimBoard) -> None:
    """With the vendor's encoder phase on the pins (B leads A for DIR HIGH): a firmware decoding the
    other phase measures every wheel backwards and runs away instead of settling."""
    _handshake(board)
    targets = (4.0, -3.0, 2.0, 5.0)  # FL, FR, RL, RR in rad/s, + = forward
    seq = board.send(p.SetWheelSpeeds(targets))
    assert board.reply_to(seq) == p.Ack(seq)
    start = board.wait_for(_feedback, 'FEEDBACK').message.board_time_ms
    seen: list[p.Feedback] = []
    settled = _settle(board, targets, seen)
    settle_ms = (settled[0].board_time_ms - start) % 65536
    print(f'settled within {settle_ms} ms of board time; speeds {settled[-1].speeds}')
    last = settled[-1]
    truth = board.wheels()
    t_truth = min(truth, key=lambda t: abs(t - last.board_time_ms))
    angles, pin_counts = truth[t_truth]
    dt = (last.board_time_ms - t_truth) / 1000.0
    for w, target in enumerate(targets):
        # the firmware's counts (sign-corrected) follow the physical wheel, forward positive
        reported_angle = last.counts[w] * 2 * 3.141592653589793 / 3072
        assert reported_angle == pytest.approx(angles[w] + target * dt, abs=0.05), (w, reported_angle, angles)
        assert (angles[w] > 0) == (target > 0) and abs(angles[w]) > 0.2
    # the right-side encoders count backwards on the pins (mirrored motors); the firmware's signs undo it
    assert pin_counts[1] > 0 > last.counts[1] and pin_counts[3] < 0 < last.counts[3]
    assert pin_counts[0] > 0 and pin_counts[2] > 0
    # a full reversal at full duty is no runaway: the error shrinks all the way
    _settle(board, tuple(-t for t in targets), seen)
    # nor is a step that a stiff gain pegs at once (the pegged run starts at the step's error)
    seq = board.send(p.SetPid(0.3, 2.0, 0.0))
    assert board.reply_to(seq) == p.Ack(seq)
    stiff: list[p.Feedback] = []
    deadline = time.monotonic() + 3 * WAIT_S
    while len(stiff) < 50 and time.monotonic() < deadline:  # 1 s of board time
        board.send(p.SetWheelSpeeds(targets))
        time.sleep(0.05)
        stiff += [f.message for f in board.pump() if _feedback(f)]
    seen += stiff
    assert len(stiff) >= 50 and any(fb.status & p.StatusFlag.SATURATED for fb in stiff)
    assert not any(any(fb.runaway) for fb in seen), [fb for fb in seen if any(fb.runaway)][:2]


@pytest.mark.parametrize(('cflags', 'wrong'), [
    ('-DENCODER_SIGN_RL=-1 -DMOTOR_SIGN_FR=1', (False, True, True, False)),  # one count sign, one motor sign
    ('-DENCODER_SIGN_FL=-1 -DENCODER_SIGN_FR=1 -DENCODER_SIGN_RL=-1 -DENCODER_SIGN_RR=1', (True,) * 4),
])
def test_runaway_guard_stops_a_wheel_measured_with_the_wrong_sign(
        sim_build: Path, tmp_path: Path, cflags: str, wrong: tuple[bool, ...]) -> None:
    """A firmware whose sign of a wheel's motor or encoder is wrong measures that wheel moving away from
    its set point at full duty (positive feedback): the board stops all motors, latches the wheel's
    RUNAWAY bit in FEEDBACK, NAKs SET_WHEEL_SPEEDS with RUNAWAY until CLEAR, and still obeys SET_PWM."""
    elf = build_firmware(sim_build, tmp_path / 'fw', cflags)
    board = SimBoard(sim_build, tmp_path / 'wheels.txt', elf=elf)
    try:
        _handshake(board, stream_ms=10)
        targets = (2.0, 2.0, 2.0, 2.0)
        tripped = None
        deadline = time.monotonic() + 3 * WAIT_S
        while tripped is None and time.monotonic() < deadline:
            board.send(p.SetWheelSpeeds(targets))  # keep commanding while judging
            time.sleep(0.05)
            tripped = next((f.message for f in board.pump()
                            if _feedback(f) and any(f.message.runaway)), None)
        assert tripped is not None, f'no runaway flagged: {board.frames[-3:]}'
        board.cursor = len(board.frames)
        # all four stop at the first wheel that trips; only wrong wheels ever trip
        stopped = board.wait_for(lambda f: _feedback(f) and all(abs(v) < 0.1 for v in f.message.speeds),
                                 'all wheels stopped').message
        assert any(stopped.runaway) and all(w for r, w in zip(stopped.runaway, wrong, strict=True) if r)
        seq = board.send(p.SetWheelSpeeds(targets))
        assert board.reply_to(seq) == p.Nak(seq, p.NakError.RUNAWAY)
        seq = board.send(p.SetPwm((0.1, 0.1, 0.1, 0.1)))  # open loop stays allowed: how to diagnose it
        assert board.reply_to(seq) == p.Ack(seq)
        seq = board.send(p.Clear())
        assert board.reply_to(seq) == p.Ack(seq)
        board.wait_for(lambda f: _feedback(f) and not any(f.message.runaway), 'runaway cleared by CLEAR')
    finally:
        board.close()


def test_encoder_interrupt_cycles_and_pwm_frequency_measured(board: SimBoard, summary_line) -> None:
    """All wheels at full duty (about 13 rad/s): simavr counts each encoder interrupt's cycles; the
    README's CPU share is this measurement. Timer1 and Timer2 run the PWM at 31.4 kHz (the vendor's
    prescaler 1)."""
    _handshake(board, stream_ms=50)
    fast: list[p.Feedback] = []
    deadline = time.monotonic() + 3 * WAIT_S
    while len(fast) < 20 and time.monotonic() < deadline:  # 1 s of board time at full speed
        board.send(p.SetPwm((1.0, 1.0, 1.0, 1.0)))
        time.sleep(0.05)
        fast += [f.message for f in board.pump() if _feedback(f) and min(f.message.speeds) > 12.0]
    assert len(fast) >= 20, board.frames[-3:]
    board.close()
    stats = board.stats()
    pc1, pc2 = stats['PCINT1'], stats['PCINT2']
    assert pc2['count'] > 5000 and pc1['count'] > 5000, stats
    response = 4  # cycles of the interrupt response before the vector (datasheet)
    # worst case: every edge its own interrupt (edges of different wheels never coincide), 15 rad/s
    edges = 15.0 / (2 * 3.141592653589793) * 3072
    one_wheel = (edges * (pc2['max'] + response) + 3 * edges * (pc1['min'] + response)) / 16e6
    all_three = (edges * (pc2['max'] + response) + 3 * edges * (pc1['max'] + response)) / 16e6
    busy = pc1['cycles'] + pc2['cycles'] + response * (pc1['count'] + pc2['count'])
    measured = busy / stats['cycles']['total']
    summary_line(f'firmware encoder ISRs (simavr, -Os): PCINT1 {pc1["min"]:.0f}-{pc1["max"]:.0f} cycles '
                 f'(1-3 wheels), PCINT2 {pc2["max"]:.0f}, +{response} response; CPU at 15 rad/s on all '
                 f'wheels {100 * one_wheel:.0f} % ({100 * all_three:.0f} % if every PCINT1 served three '
                 f'wheels); measured over the run {100 * measured:.0f} %')
    assert pc2['max'] <= 110 and pc1['max'] <= 170, stats  # was 215 and 442 before inlining
    assert one_wheel < 0.25 and all_three < 0.30
    pwm_hz = pytest.approx(16e6 / 510, abs=1)  # 8-bit phase correct, prescaler 1
    assert stats['pwm'] == {'timer1': pwm_hz, 'timer2': pwm_hz}


@pytest.mark.ros
def test_driver_node_drives_the_simulated_firmware(sim_build: Path, tmp_path: Path, processes,
                                                   ros_probe) -> None:
    """The stretch goal: driver_node (unchanged, default parameters) on the firmware in simavr."""
    from sensor_msgs.msg import JointState

    from mecanum_kinematics.joint_commands import JOINT_NAMES

    link = tmp_path / 'nexus-sim'
    sim = SimBoard(sim_build, tmp_path / 'wheels.txt', link=link)
    try:
        processes.start('driver_node', '--ros-args', '-r', '__ns:=/hil', '-p', f'port:={link}')
        joints = ros_probe.collect(JointState, '/hil/joint_states')
        ros_probe.wait_for(lambda: len(joints) > 3, timeout=60.0, what='joint_states from the driver')
        pub = ros_probe.node.create_publisher(JointState, '/hil/wheel_commands', 10)
        ros_probe.wait_for_subscribers(pub)
        target = [3.0, -2.0, 2.5, 1.5]
        command = JointState()
        command.name = list(JOINT_NAMES)
        command.velocity = target
        on_target = 0
        deadline = time.monotonic() + 60.0
        while on_target < 10 and time.monotonic() < deadline:  # 10 joint_states in a row at the set points
            pub.publish(command)
            time.sleep(0.05)
            with ros_probe.lock:
                last = joints[-1]
            on_target = on_target + 1 if np.allclose(last.velocity, target, atol=0.3) else 0
        assert on_target >= 10, f'joint_states velocities {list(last.velocity)} never settled at {target}'
        # no more commands: after cmd_timeout the driver's stop ramps the set points to zero
        ros_probe.wait_for(lambda: np.allclose(joints[-1].velocity, 0.0, atol=0.1), timeout=60.0,
                           what='standstill after the commands stop')
        # Standing still, the reported positions are the physical wheel angles. (Compared while the
        # wheels turn, the simulator's log and the message could be a loaded machine's 0.3 s apart.)
        settled = len(joints)
        ros_probe.wait_for(lambda: len(joints) > settled + 5, timeout=30.0, what='joint_states at rest')
        truth = sim.wheels()
        angles = truth[max(truth)][0]
        with ros_probe.lock:
            last = joints[-1]
        np.testing.assert_allclose(last.position, angles, atol=0.05)
        assert all((a > 0) == (t > 0) for a, t in zip(angles, target, strict=True))
    finally:
        sim.close()
