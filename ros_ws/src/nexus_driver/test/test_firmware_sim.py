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
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from nexus_driver import protocol as p
from nexus_driver.firmware_harness import (
    WAIT_S,
    SimBoard,
    at_speed,
    build_firmware,
    command_until,
    handshake,
    is_feedback,
    make_sim,
    settle,
    stop_run,
    tools_problem,
)
from nexus_driver.firmware_model import COUNTS_PER_TURN, FIRMWARE_VERSION


@pytest.fixture(scope='module')
def sim_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    problem = tools_problem()
    if problem:
        (pytest.skip if problem[1] else pytest.fail)(problem[0])
    return make_sim(tmp_path_factory.mktemp('fw'))


@pytest.fixture
def board(sim_build: Path, tmp_path: Path) -> Iterator[SimBoard]:
    sim = SimBoard(sim_build, tmp_path / 'wheels.txt')
    yield sim
    sim.close()


def test_hello_gets_version_and_stream_gets_feedback(board: SimBoard) -> None:
    seq = board.send(p.SetWheelSpeeds((1.0, 0.0, 0.0, 0.0)))
    assert board.reply_to(seq) == p.Nak(seq, p.NakError.NOT_READY)  # no motion before the handshake
    seq = board.send(p.SetStream(20))
    assert board.reply_to(seq) == p.Ack(seq)
    first = board.wait_for(is_feedback, 'FEEDBACK').message
    assert first.status & p.StatusFlag.BOOTED and first.status & p.StatusFlag.WATCHDOG
    board.send_raw(b'\x00')
    board.send(p.Hello())
    version = board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION').message
    assert version == p.Version(FIRMWARE_VERSION, p.PROTOCOL_VERSION, COUNTS_PER_TURN)
    after = board.wait_for(lambda f: is_feedback(f) and not f.message.status & p.StatusFlag.BOOTED,
                           'FEEDBACK without BOOTED')
    assert after.message.counts == (0, 0, 0, 0) and after.message.battery_mv == 0
    times = []
    while len(times) < 10:
        times.append(board.wait_for(is_feedback, 'FEEDBACK').message.board_time_ms)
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
    rx_error = board.wait_for(is_feedback, 'FEEDBACK').message
    assert rx_error.status & p.StatusFlag.RX_ERROR  # the bad-CRC frame was noticed
    seq = board.send(p.Estop())
    assert board.reply_to(seq) == p.Ack(seq)
    seq = board.send(p.SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)))
    assert board.reply_to(seq) == p.Nak(seq, p.NakError.ESTOP_ACTIVE)
    board.wait_for(lambda f: is_feedback(f) and f.message.status & p.StatusFlag.ESTOP, 'ESTOP flag')
    seq = board.send(p.Clear())
    assert board.reply_to(seq) == p.Ack(seq)
    seq = board.send(p.SetWheelSpeeds((1.0, 1.0, 1.0, 1.0)))
    assert board.reply_to(seq) == p.Ack(seq)


def test_command_watchdog_stops_after_250_ms_of_board_time(board: SimBoard) -> None:
    board.send(p.Hello())
    board.wait_for(lambda f: isinstance(f.message, p.Version), 'VERSION')
    seq = board.send(p.SetStream(10))
    assert board.reply_to(seq) == p.Ack(seq)
    board.wait_for(is_feedback, 'FEEDBACK')
    seq = board.send(p.SetPwm((0.2, 0.2, 0.2, 0.2)))
    assert board.reply_to(seq) == p.Ack(seq)
    ack_at = board.cursor - 1
    # the FEEDBACKs just before and just after the ACK bracket the command's board time
    before = next(f.message for f in reversed(board.frames[:ack_at]) if is_feedback(f))
    running = board.wait_for(is_feedback, 'FEEDBACK after the ACK').message
    assert not running.status & p.StatusFlag.WATCHDOG and running.status & p.StatusFlag.PWM_MODE
    assert before.status & p.StatusFlag.WATCHDOG
    tripped = board.wait_for(lambda f: is_feedback(f) and f.message.status & p.StatusFlag.WATCHDOG,
                             'WATCHDOG flag').message
    assert not tripped.status & p.StatusFlag.PWM_MODE
    # command at t in [before, running]; motors stop at t + 250 ms, seen by the next 10 ms FEEDBACK
    assert (tripped.board_time_ms - before.board_time_ms) % 65536 >= 250
    assert (tripped.board_time_ms - running.board_time_ms) % 65536 <= 250 + 10


def test_speed_pid_tracks_set_points_on_simulated_motors(board: SimBoard) -> None:
    """With the vendor's encoder phase on the pins (B leads A for DIR HIGH): a firmware decoding the
    other phase measures every wheel backwards and runs away instead of settling."""
    handshake(board)
    targets = (4.0, -3.0, 2.0, 5.0)  # FL, FR, RL, RR in rad/s, + = forward
    seq = board.send(p.SetWheelSpeeds(targets))
    assert board.reply_to(seq) == p.Ack(seq)
    start = board.wait_for(is_feedback, 'FEEDBACK').message.board_time_ms
    seen: list[p.Feedback] = []
    settled = settle(board, targets, seen)
    settle_ms = (settled[0].board_time_ms - start) % 65536
    print(f'settled within {settle_ms} ms of board time; speeds {settled[-1].speeds}')
    last = settled[-1]
    truth = board.wheels()
    t_truth = min(truth, key=lambda t: abs(t - last.board_time_ms))
    angles, pin_counts = truth[t_truth]
    dt = (last.board_time_ms - t_truth) / 1000.0
    for w, target in enumerate(targets):
        # the firmware's counts (sign-corrected) follow the physical wheel, forward positive
        reported_angle = last.counts[w] * 2 * 3.141592653589793 / COUNTS_PER_TURN
        assert reported_angle == pytest.approx(angles[w] + target * dt, abs=0.05), (w, reported_angle, angles)
        assert (angles[w] > 0) == (target > 0) and abs(angles[w]) > 0.2
    # the right-side encoders count backwards on the pins (mirrored motors); the firmware's signs undo it
    assert pin_counts[1] > 0 > last.counts[1] and pin_counts[3] < 0 < last.counts[3]
    assert pin_counts[0] > 0 and pin_counts[2] > 0
    # a full reversal at full duty is no runaway: the error shrinks all the way
    settle(board, tuple(-t for t in targets), seen)
    # nor is a step that a stiff gain pegs at once (the pegged run starts at the step's error)
    seq = board.send(p.SetPid(0.3, 2.0, 0.0))
    assert board.reply_to(seq) == p.Ack(seq)
    stiff: list[p.Feedback] = []
    deadline = time.monotonic() + 3 * WAIT_S
    while len(stiff) < 50 and time.monotonic() < deadline:  # 1 s of board time
        board.send(p.SetWheelSpeeds(targets))
        time.sleep(0.05)
        stiff += [f.message for f in board.pump() if is_feedback(f)]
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
    elf = build_firmware(tmp_path / 'fw', cflags)
    board = SimBoard(sim_build, tmp_path / 'wheels.txt', elf=elf)
    try:
        handshake(board, stream_ms=10)
        targets = (2.0, 2.0, 2.0, 2.0)
        tripped = None
        deadline = time.monotonic() + 3 * WAIT_S
        while tripped is None and time.monotonic() < deadline:
            board.send(p.SetWheelSpeeds(targets))  # keep commanding while judging
            time.sleep(0.05)
            tripped = next((f.message for f in board.pump()
                            if is_feedback(f) and any(f.message.runaway)), None)
        assert tripped is not None, f'no runaway flagged: {board.frames[-3:]}'
        board.cursor = len(board.frames)
        # all four stop at the first wheel that trips; only wrong wheels ever trip
        stopped = board.wait_for(lambda f: is_feedback(f) and all(abs(v) < 0.1 for v in f.message.speeds),
                                 'all wheels stopped').message
        assert any(stopped.runaway) and all(w for r, w in zip(stopped.runaway, wrong, strict=True) if r)
        seq = board.send(p.SetWheelSpeeds(targets))
        assert board.reply_to(seq) == p.Nak(seq, p.NakError.RUNAWAY)
        seq = board.send(p.SetPwm((0.1, 0.1, 0.1, 0.1)))  # open loop stays allowed: how to diagnose it
        assert board.reply_to(seq) == p.Ack(seq)
        seq = board.send(p.Clear())
        assert board.reply_to(seq) == p.Ack(seq)
        board.wait_for(lambda f: is_feedback(f) and not any(f.message.runaway), 'runaway cleared by CLEAR')
    finally:
        board.close()


def test_encoder_interrupt_cycles_and_pwm_frequency_measured(board: SimBoard, summary_line) -> None:
    """All wheels at full duty (about 13 rad/s): simavr counts each encoder interrupt's cycles; the
    README's CPU share is this measurement. Timer1 and Timer2 run the PWM at 31.4 kHz (the vendor's
    prescaler 1)."""
    handshake(board, stream_ms=50)
    fast: list[p.Feedback] = []
    deadline = time.monotonic() + 3 * WAIT_S
    while len(fast) < 20 and time.monotonic() < deadline:  # 1 s of board time at full speed
        board.send(p.SetPwm((1.0, 1.0, 1.0, 1.0)))
        time.sleep(0.05)
        fast += [f.message for f in board.pump() if is_feedback(f) and min(f.message.speeds) > 12.0]
    assert len(fast) >= 20, board.frames[-3:]
    board.close()
    stats = board.stats()
    pc1, pc2 = stats['PCINT1'], stats['PCINT2']
    assert pc2['count'] > 5000 and pc1['count'] > 5000, stats
    response = 4  # cycles of the interrupt response before the vector (datasheet)
    # worst case: every edge its own interrupt (edges of different wheels never coincide), 15 rad/s
    edges = 15.0 / (2 * 3.141592653589793) * COUNTS_PER_TURN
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


# ------------------------------------------------------------------------------ stopping
WHEEL_RADIUS = 0.05  # m, Table 4.2: what a wheel angle means at the rim
REVERSE_BOUND = 9  # counts: 1 mm at the rim of a 50 mm wheel is 9.8 counts (3072 per turn)
STOP_DECEL, STOP_JERK = 20.0, 40.0  # rad/s^2, rad/s^3: config.h (kinematics_node's 1 m/s^2, 2 m/s^3)
INTEGRAL_HEAVY = (0.1, 5.0, 0.0)  # a tuning whose integral winds up in a stop: what the rule is for


def _reverse_counts(feedbacks: list[p.Feedback], senses: tuple[float, ...]) -> int:
    """The most counts any wheel went back from its furthest point along its sense (0: never)."""
    worst = 0
    for w, sense in enumerate(senses):
        along = [int(np.sign(sense)) * fb.counts[w] for fb in feedbacks]
        furthest = np.maximum.accumulate(along)
        worst = max(worst, int(np.max(furthest - along)))
    return worst


def _ramp(targets: tuple[float, ...], decel: float) -> Callable[[float], p.Message]:
    """Set points shrinking by one factor, the fastest wheel at ``decel`` rad/s^2, to zero."""
    peak = max(abs(t) for t in targets)
    return lambda t: p.SetWheelSpeeds(tuple(v * max(0.0, 1.0 - decel * t / peak) for v in targets))


@pytest.mark.parametrize('gains', [p.SetPid(0.05, 1.0, 0.0), p.SetPid(*INTEGRAL_HEAVY),
                                   p.SetPid(0.3, 2.0, 0.0)],
                         ids=['default gains', 'integral-heavy gains', 'stiff P gain'])
@pytest.mark.parametrize('how', ['step', 'ramp'])
@pytest.mark.parametrize('speed', [4.0, 8.0, 12.0])
def test_a_wheel_commanded_to_zero_never_turns_backwards(board: SimBoard, speed: float, how: str,
                                                         gains: p.SetPid) -> None:
    """The firmware's PID at a stop (set point 0 or a ramp to it): P brakes the wheel, an integral
    that pushes on is dropped, and no wheel goes back more than REVERSE_BOUND counts (1 mm at the rim)
    from its furthest point. Both senses of both motor mountings; an integral-heavy tuning too,
    whose integral, wound up by the braking, used to drive the wheels through zero on a ramp; and a
    P gain so stiff (kp 0.3) that its brake would cross zero within a period, but for the current
    limit."""
    targets = (speed, -speed, speed / 2, -speed / 2)
    start = at_speed(board, targets, (gains.kp, gains.ki, gains.kd))
    command = (lambda t: p.SetWheelSpeeds((0.0,) * 4)) if how == 'step' else _ramp(targets, 100.0)
    seen = command_until(board, command, 1.0, start)
    assert all(abs(v) < 0.1 for v in seen[-1].speeds), seen[-1]
    back = _reverse_counts(seen, targets)
    print(f'{how} from {speed} rad/s, gains {gains}: back {back} counts')
    assert back <= REVERSE_BOUND, back


def _stop_figures(board: SimBoard, since_ms: int) -> tuple[np.ndarray, np.ndarray, float]:
    """From the harness's wheel log (true angles every 20 ms) after board ms ``since_ms``: the
    wheels' speeds (rad/s) and their rates of change (rad/s^2) per interval, and the travel (rad) of
    the fastest wheel to its standstill."""
    truth = board.wheels()
    kept = sorted(t for t in truth if t >= since_ms)
    times = np.array(kept, dtype=float) / 1000.0
    angles = np.array([truth[t][0] for t in kept])
    speeds = np.diff(angles, axis=0) / np.diff(times)[:, None]
    accels = np.diff(speeds, axis=0) / np.diff(times)[1:, None]
    fastest = int(np.argmax(np.abs(speeds[0])))
    travel = abs(angles[-1, fastest] - angles[0, fastest])
    return speeds, accels, travel


@pytest.mark.parametrize(('mode', 'level'), [('speed', 10.0), ('pwm', 1.0)],
                         ids=['10 rad/s (0.5 m/s) in speed mode', 'full duty in PWM mode'])
def test_command_watchdog_stops_along_a_bounded_profile(board: SimBoard, mode: str, level: float,
                                                       summary_line) -> None:
    """No command for 250 ms: WATCHDOG at once, then the set points (or duties) shrink by one factor
    with the fastest wheel within 20 rad/s^2 and 40 rad/s^3 (config.h), no wheel reverses, and the
    motors are off at the end. Figures measured on the harness's true wheel angles."""
    senses = (1.0, -0.6, 0.4, -1.0)  # a diagonal motion with a turn: every wheel its own speed
    if mode == 'speed':
        start = at_speed(board, tuple(level * s for s in senses), (0.05, 1.0, 0.0))
    else:
        handshake(board, stream_ms=10)
        duty = p.SetPwm(tuple(level * s for s in senses))
        start = command_until(board, lambda t: duty, 0.6, board.wait_for(is_feedback, 'FEEDBACK').message)[-1]
    seen, since = stop_run(board, start, 'silence')
    speeds, accels, travel = _stop_figures(board, since)
    fastest = int(np.argmax(np.abs(speeds[0])))
    along = speeds * np.sign(senses)
    decel = float(np.max(-accels[:, fastest] * np.sign(senses[fastest])))
    jerk = float(np.max(np.abs(np.diff(accels[:, fastest]) / 0.02)))
    stopped = next(i for i, v in enumerate(np.abs(speeds[:, fastest])) if v < 0.05)
    summary_line(f'firmware watchdog stop ({mode} mode, simavr) from {abs(speeds[0, fastest]):.1f} rad/s: '
                 f'{travel:.2f} rad = {1000 * travel * WHEEL_RADIUS:.0f} mm at the 50 mm rim in '
                 f'{0.02 * stopped:.2f} s, peak deceleration {decel:.1f} rad/s^2 '
                 f'({decel * WHEEL_RADIUS:.2f} m/s^2), peak jerk {jerk:.0f} rad/s^3, back '
                 f'{_reverse_counts(seen, senses)} counts')
    assert decel <= 1.1 * STOP_DECEL
    assert jerk <= 2.5 * STOP_JERK  # the set points' is 40 (by construction); the PID's response adds to it
    assert np.all(along >= -0.05)  # no wheel turns against its sense
    assert _reverse_counts(seen, senses) <= REVERSE_BOUND
    # one common factor: every wheel at the same fraction of its start while it slows down
    fraction = speeds[: stopped] / speeds[0]
    assert np.all(np.ptp(fraction, axis=1) <= 0.1), fraction
    last = seen[-1]
    assert last.status & p.StatusFlag.WATCHDOG and not last.status & p.StatusFlag.PWM_MODE
    assert all(v == 0.0 for v in last.speeds) and seen[-10].counts == last.counts  # motors off


def test_estop_is_the_fastest_stop_and_never_reverses(board: SimBoard, summary_line) -> None:
    """ESTOP cuts the PWM at once (the H-bridges brake on the back-EMF, whatever the signs): faster
    than the watchdog's profile, and no wheel turns back."""
    senses = (1.0, -0.6, 0.4, -1.0)
    start = at_speed(board, tuple(10.0 * s for s in senses), (0.05, 1.0, 0.0))
    seen, since = stop_run(board, start, 'estop')
    speeds, accels, travel = _stop_figures(board, since)
    back = _reverse_counts(seen, senses)
    fastest = int(np.argmax(np.abs(speeds[0])))
    stopped = next(i for i, v in enumerate(np.abs(speeds[:, fastest])) if v < 0.05)
    decel = float(np.max(np.abs(accels[:, fastest])))
    summary_line(f'firmware ESTOP (simavr) from {abs(speeds[0, fastest]):.1f} rad/s: {travel:.2f} rad = '
                 f'{1000 * travel * WHEEL_RADIUS:.0f} mm at the rim in {0.02 * stopped:.2f} s, peak '
                 f'deceleration {decel:.0f} rad/s^2, back {back} counts')
    assert back <= REVERSE_BOUND
    assert np.all(speeds * np.sign(senses) >= -0.05)
    assert travel < 10.0 * (10.0 / STOP_DECEL) / 2  # shorter than the profile's stop even without jerk



# rad/s: how far a wheel may move off its speed at the hand-over (2.5 cm/s at the rim; measured up to
# 0.35; a PID from a zero integral lost 3.5-5.2 and braked at 93-172 rad/s^2)
HAND_OVER_DRIFT = 0.5


def _true_speeds(board: SimBoard, since: p.Feedback) -> np.ndarray:
    """The harness's true wheel speeds (rad/s, every 20 ms) from the board time of ``since``."""
    unwrapped = max(board.wheels())  # the harness's full board ms, to place the 16-bit FEEDBACK time
    since_ms = unwrapped - (unwrapped - since.board_time_ms) % 65536
    return _stop_figures(board, since_ms)[0]


@pytest.mark.parametrize('duty', [(1.0, -1.0, 1.0, -1.0), (0.6, -0.3, 0.2, -0.6)],
                         ids=['full duty', 'a diagonal with a turn'])
@pytest.mark.parametrize('when', ['during SET_PWM', "during the watchdog's stop from it"])
def test_speed_set_points_at_the_measured_speeds_take_over_from_duty_without_a_jump(
        board: SimBoard, duty: tuple[float, ...], when: str) -> None:
    """driver_node ends a duty run by SET_WHEEL_SPEEDS from the measured speeds down to zero. The
    PID takes over from the duty in force (its integral starts there): set points at the measured
    speeds keep the wheels within HAND_OVER_DRIFT of their speed, and during the watchdog's stop no
    wheel slows down faster than the stop itself (STOP_DECEL). A PID starting from a zero integral
    dropped the duty to about 0 and braked the wheels on their back-EMF (~150 rad/s^2)."""
    handshake(board, stream_ms=10)
    run = p.SetPwm(duty)
    start = command_until(board, lambda t: run, 0.6, board.wait_for(is_feedback, 'FEEDBACK').message)[-1]
    if when == 'during SET_PWM':
        assert start.status & p.StatusFlag.PWM_MODE and not start.status & p.StatusFlag.WATCHDOG
    else:  # silence: the watchdog's stop from the duties runs for about 0.15 s
        start = command_until(board, lambda t: None, 0.4, start)[-1]
        assert start.status & p.StatusFlag.WATCHDOG and not start.status & p.StatusFlag.PWM_MODE
    hold = p.SetWheelSpeeds(start.speeds)
    seen = command_until(board, lambda t: hold, 0.5, start)
    assert all(not fb.status & p.StatusFlag.PWM_MODE for fb in seen[-40:])  # the speed loop has it
    speeds = _true_speeds(board, start)
    senses = np.sign(duty)
    decel = float(np.max(-np.diff(speeds, axis=0) * senses / 0.02))
    drift = float(np.max(np.abs(speeds - speeds[0])))
    print(f'hand-over {when} from duty {duty}: peak deceleration {decel:.1f} rad/s^2, drift {drift:.2f}')
    assert decel <= 1.1 * STOP_DECEL
    if when == 'during SET_PWM':
        assert drift <= HAND_OVER_DRIFT
