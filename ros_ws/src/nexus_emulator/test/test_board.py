"""The pure board (board.py) against the driver's link core (nexus_driver.link), in process; and
against the compiled firmware in simavr (nexus_driver.firmware_harness) on the same inputs."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.drive import DrivenVehicle
from mecanum_dynamics_sim.params import Body, VehicleParams
from mecanum_kinematics.gains import RIDER_GAINS
from nexus_driver import protocol as p
from nexus_driver.firmware_harness import (
    SimBoard,
    at_speed,
    command_until,
    handshake,
    is_feedback,
    make_sim,
    stop_run,
    tools_problem,
)
from nexus_driver.link import Link, LinkConfig, LinkState
from nexus_emulator.board import Board
from nexus_emulator.plant import make_vehicle


def test_against_the_emulated_board_no_frame_counts_as_dropped():
    """ACKs and FEEDBACKs share the board's sequence numbers: a clean link drops nothing."""
    board, link = Board(make_vehicle()), Link(LinkConfig())
    out = link.connected(0.0)
    for k in range(2000):  # 2 s of board time, 1 ms steps
        t = k * 0.001
        link.set_command([1.0] * 4, t)
        replies = (board.receive(b''.join(out), t) if out else []) + board.advance(t)
        out = [frame for reply in replies for frame in link.receive(reply, t)] + link.poll(t)
    assert link.state is LinkState.READY
    assert link.counters.acks > 50 and len(link.feedback) > 50
    assert link.counters.dropped_frames == 0


@pytest.fixture
def sim(tmp_path: Path) -> Iterator[SimBoard]:
    """The compiled firmware in simavr on a pty."""
    problem = tools_problem()
    if problem:
        (pytest.skip if problem[1] else pytest.fail)(problem[0])
    build = make_sim(tmp_path / 'fw')
    board = SimBoard(build, tmp_path / 'wheels.txt')
    yield board
    board.close()


class HarnessMotors:
    """The simavr harness's four motors (sim/nexus_sim.c: 13 rad/s at full duty, 50 ms, 50 us steps)
    as the emulator board's plant: duty in (+ = forward), physical wheel angles out."""

    def __init__(self) -> None:
        self.duty = np.zeros(4)
        self.speed = np.zeros(4)
        self.wheel_angles = np.zeros(4)

    @property
    def state(self) -> HarnessMotors:
        return self

    def set_duty(self, duty: np.ndarray) -> None:
        self.duty = np.clip(np.asarray(duty, dtype=float), -1.0, 1.0)

    def advance(self, dt: float) -> None:
        steps = max(1, round(dt / 50e-6))
        h = dt / steps
        for _ in range(steps):
            self.speed += (self.duty * 13.0 - self.speed) * h / 0.05
            self.wheel_angles = self.wheel_angles + self.speed * h


def _emulated_watchdog_stop(targets: tuple[float, ...]) -> list[p.Feedback]:
    """The emulator's board model (nexus_emulator.board) on the harness's motors: commanded at 50 Hz
    for 1.5 s, then silence for 2.5 s; its FEEDBACKs (10 ms)."""
    board, decoder, frames = Board(HarnessMotors()), p.FrameDecoder(), []
    frames += board.receive(p.encode_frame(p.Hello(), 0) + p.encode_frame(p.SetStream(10), 1), 0.0)
    for k in range(75):
        frames += board.advance(0.02 * k)
        frames += board.receive(p.encode_frame(p.SetWheelSpeeds(targets), (2 + k) % 256), 0.02 * k)
    frames += board.advance(4.0)
    return [f.message for f in decoder.feed(b''.join(frames)) if is_feedback(f)]


def test_the_emulated_board_stops_as_the_firmware(sim: SimBoard) -> None:
    """Same inputs (the set points, then silence), same plant (the harness's motors): the emulator's
    board model and the compiled firmware go through the watchdog's stop alike, FEEDBACK by FEEDBACK
    from the first one flagged WATCHDOG (one stream period of alignment: 0.2 rad/s at 20 rad/s^2)."""
    targets = tuple(10.0 * s for s in (1.0, -0.6, 0.4, -1.0))
    seen, _ = stop_run(sim, at_speed(sim, targets, (0.05, 1.0, 0.0)), 'silence')
    emulated = _emulated_watchdog_stop(targets)

    def from_trip(feedbacks: list[p.Feedback]) -> tuple[np.ndarray, np.ndarray]:
        first = next(i for i, fb in enumerate(feedbacks) if fb.status & p.StatusFlag.WATCHDOG)
        run = feedbacks[first:first + 130]  # 1.3 s: the profile from 10 rad/s takes 1.0 s
        return np.array([fb.speeds for fb in run]), np.array([fb.counts for fb in run])

    (fw_speeds, fw_counts), (em_speeds, em_counts) = from_trip(seen), from_trip(emulated)
    assert len(fw_speeds) == len(em_speeds) == 130
    worst = float(np.max(np.abs(fw_speeds - em_speeds)))
    travel_fw, travel_em = fw_counts[-1] - fw_counts[0], em_counts[-1] - em_counts[0]
    print(f'firmware vs emulator through the watchdog stop: speeds within {worst:.2f} rad/s, travel '
          f'{travel_fw} vs {travel_em} counts')
    assert worst <= 0.4
    np.testing.assert_allclose(travel_em, travel_fw, rtol=0.05, atol=60)
    assert np.all(np.abs(fw_speeds[-5:]) <= 0.1) and np.all(np.abs(em_speeds[-5:]) <= 0.1)  # at rest


WHEEL_RADIUS = 0.05  # m, Table 4.2
REVERSE_BOUND = 9  # counts: 1 mm at the rim (3072 counts per turn)


@pytest.mark.parametrize('payload', [None, Body(100.0, x=0.05, y=0.03, yaw_inertia=8.0)],
                         ids=['20 kg', 'with an off-centre 100 kg rider'])
@pytest.mark.parametrize('how', ['silence', 'estop'])
def test_the_emulated_vehicle_stops_from_half_a_metre_per_second_without_reversing(
        payload, how, summary_line) -> None:
    """The board on the simulated vehicle (the emulator's plant) at 0.5 m/s forward: the host falls
    silent (the watchdog's stop: within 20 rad/s^2 + 10 % in wheel terms) or sends ESTOP (the
    fastest stop); no wheel turns back more than 1 mm at the rim. Figures on the true wheel speeds."""
    vehicle = DrivenVehicle(vehicle=VehicleParams(payload=payload), physics_dt=1e-3, control_period=0.01)
    board, seq = Board(vehicle), itertools.count()
    board.receive(p.encode_frame(p.Hello(), next(seq)), 0.0)
    for k in range(100):  # 2 s at 10 rad/s on every wheel
        board.advance(0.02 * k)
        board.receive(p.encode_frame(p.SetWheelSpeeds((10.0,) * 4), next(seq)), 0.02 * k)
    t = 0.02 * 99
    if how == 'estop':
        board.receive(p.encode_frame(p.Estop(), next(seq)), t)
    speeds, angles = [], []
    for k in range(1, 300):  # 3 s, 10 ms samples
        board.advance(t + 0.01 * k)
        speeds.append(np.array(vehicle.state.wheel_speeds, dtype=float))
        angles.append(np.array(vehicle.state.wheel_angles, dtype=float))
    speed, angle = np.array(speeds), np.array(angles)
    decel = float(np.max(-np.diff(speed, axis=0)) / 0.01)
    back = float(np.max(np.maximum.accumulate(angle, axis=0) - angle)) * 3072 / (2 * math.pi)
    stopped = next(i for i, v in enumerate(np.max(np.abs(speed), axis=1)) if v < 0.05)
    travel = float(np.mean(angle[-1] - angle[0]))
    load = '20 kg' if payload is None else '20 kg + 100 kg rider'
    summary_line(f'emulator ({load}) {how} stop from 0.5 m/s: {1000 * travel * WHEEL_RADIUS:.0f} mm in '
                 f'{0.01 * stopped:.2f} s, peak wheel deceleration {decel:.1f} rad/s^2 '
                 f'({decel * WHEEL_RADIUS:.2f} m/s^2), back {back:.1f} counts')
    assert back <= REVERSE_BOUND
    assert np.all(np.abs(speed[-10:]) < 0.05)
    if how == 'silence':
        assert decel <= 1.1 * 20.0


HAND_OVER_DUTY = (0.6, -0.3, 0.2, -0.6)  # a diagonal with a turn: every wheel its own duty


def _emulated_hand_over(duty: tuple[float, ...], lag: float = 0.0) -> tuple[list[p.Feedback], np.ndarray]:
    """The emulator's board on the harness's motors: SET_PWM ``duty`` at 50 Hz for 0.6 s, then
    SET_WHEEL_SPEEDS at the last FEEDBACK's speeds at 50 Hz for 0.5 s, each frame received with the
    physics ``lag`` s behind (as pty_io's slices leave it); its FEEDBACKs (10 ms) from that last one
    and the motors' true speeds every 10 ms after it."""
    motors = HarnessMotors()
    board, decoder, seq = Board(motors), p.FrameDecoder(), itertools.count()
    board.receive(p.encode_frame(p.Hello(), next(seq)) + p.encode_frame(p.SetStream(10), next(seq)), 0.0)
    feedbacks: list[p.Feedback] = []

    def run(message: Callable[[], p.Message], start: float, seconds: float) -> list[np.ndarray]:
        true = []
        for k in range(round(seconds / 0.01)):
            t = start + 0.01 * k
            frames = board.advance(t - lag if k % 2 == 0 else t)
            if k % 2 == 0:
                frames += board.receive(p.encode_frame(message(), next(seq) % 256), t)
            feedbacks.extend(f.message for f in decoder.feed(b''.join(frames)) if is_feedback(f))
            true.append(motors.speed.copy())
        return true

    run(lambda: p.SetPwm(duty), 0.0, 0.6)
    at = len(feedbacks) - 1
    hold = p.SetWheelSpeeds(feedbacks[at].speeds)
    true = run(lambda: hold, 0.6, 0.5)
    return feedbacks[at:], np.array(true)


def test_the_emulated_board_takes_over_from_duty_as_the_firmware(sim: SimBoard) -> None:
    """driver_node ends a duty run by SET_WHEEL_SPEEDS from the measured speeds: the emulator's board
    takes over from the duty in force as the firmware does (main.c take_over_from_duty). Its wheels
    stay within 0.5 rad/s of their speed (a PID from a zero integral lost about 4 rad/s, braking on
    the back-EMF), and its FEEDBACKs match the firmware's in simavr on the same inputs (0.4 rad/s)."""
    emulated, true = _emulated_hand_over(HAND_OVER_DUTY)
    assert np.all(np.abs(true - true[0]) <= 0.5), np.max(np.abs(true - true[0]))
    handshake(sim, stream_ms=10)
    run = p.SetPwm(HAND_OVER_DUTY)
    start = command_until(sim, lambda t: run, 0.6, sim.wait_for(is_feedback, 'FEEDBACK').message)[-1]
    hold = p.SetWheelSpeeds(start.speeds)
    firmware = command_until(sim, lambda t: hold, 0.5, start)
    fw_speeds = np.array([fb.speeds for fb in firmware[:45]])
    em_speeds = np.array([fb.speeds for fb in emulated[:45]])
    assert len(fw_speeds) == len(em_speeds) == 45
    worst = float(np.max(np.abs(fw_speeds - em_speeds)))
    print(f'firmware vs emulator through the PWM -> speed hand-over: speeds within {worst:.2f} rad/s')
    assert worst <= 0.4


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.tuples(*[st.floats(-1.0, 1.0)] * 4), st.floats(0.0, 0.01))
def test_the_emulated_board_takes_over_from_any_duty_with_the_physics_behind(duty, lag) -> None:
    """The hand-over from any duty, the frame handled while the physics lags by up to a control
    period: a control step in that lag still runs open loop (the switch happens at the frame's
    instant), so the PID takes over from the duty in force and no wheel moves more than 0.5 rad/s."""
    _, true = _emulated_hand_over(duty, lag)
    assert np.all(np.abs(true - true[0]) <= 0.5), np.max(np.abs(true - true[0]))


RAMP_FROM = tuple(8.0 * s for s in (1.0, -0.6, 0.4, -1.0))


def _step_and_ramp(t: float) -> tuple[float, ...]:
    """The set points ``t`` s into the run: RAMP_FROM for 2 s (the board's period estimate settles
    on 50 Hz), a step to 3/4 of it held for 0.3 s, then a ramp to 0 at 10 rad/s^2 on the fastest
    wheel."""
    factor = 1.0 if t < 2.0 else 0.75 if t < 2.3 else max(0.0, 0.75 - 10.0 * (t - 2.3) / 8.0)
    return tuple(v * factor for v in RAMP_FROM)


def _emulated_ramp(sent: list[tuple[float, p.SetWheelSpeeds]]) -> list[p.Feedback]:
    """The emulator's board on the harness's motors: at RAMP_FROM (20 Hz for 1 s, as the harness's
    settle), then the commands ``sent`` each 5 ms after the board time it was sent at (counted from
    a FEEDBACK, as the firmware's were: after the FEEDBACK of that time came); its FEEDBACKs (10 ms)
    from that one on."""
    board, decoder, seq = Board(HarnessMotors()), p.FrameDecoder(), itertools.count()
    hello = p.encode_frame(p.Hello(), next(seq)) + p.encode_frame(p.SetStream(10), next(seq))
    frames = board.receive(hello, 0.0)
    for k in range(20):
        frames += board.advance(0.05 * k)
        frames += board.receive(p.encode_frame(p.SetWheelSpeeds(RAMP_FROM), next(seq) % 256), 0.05 * k)
    start = math.ceil(board.next_feedback * 1000.0 - 1e-6) / 1000.0  # the next FEEDBACK's board time
    frames += board.advance(start - 0.005)
    decoder.feed(b''.join(frames))  # the FEEDBACKs before that one
    frames = []
    for t, message in sent:
        frames += board.advance(start + t + 0.005)
        frames += board.receive(p.encode_frame(message, next(seq) % 256), start + t + 0.005)
    frames += board.advance(start + 3.5)
    return [f.message for f in decoder.feed(b''.join(frames)) if is_feedback(f)]


def test_the_emulated_board_ramps_its_set_points_as_the_firmware(sim: SimBoard) -> None:
    """A step and a ramp down commanded at 50 Hz from the host's clock (so they arrive as a loaded
    host sends them): the firmware's set-point ramp (main.c ramp_command) and the emulator's
    (SetpointRamp) on the same commands at about the same board times (each arrives 0-10 ms after
    the FEEDBACK it was computed from, taken as 5 ms) agree FEEDBACK by FEEDBACK within 0.45 rad/s
    from just before the step on: 0.22-0.36 measured, where a firmware taking each command as a
    step was 0.58 off (0.3-0.4 all along the ramp, which it leads by a few periods)."""
    start = at_speed(sim, RAMP_FROM, (0.05, 1.0, 0.0))
    sent: list[tuple[float, p.SetWheelSpeeds]] = []

    def command(t: float) -> p.SetWheelSpeeds | None:
        if sent and int(t / 0.02) <= int(sent[-1][0] / 0.02):
            return None  # 50 Hz on the board's clock
        sent.append((t, p.SetWheelSpeeds(_step_and_ramp(t))))
        return sent[-1][1]

    firmware = command_until(sim, command, 3.4, start)
    emulated = _emulated_ramp(sent)
    fw_speeds = np.array([fb.speeds for fb in firmware[190:330]])
    em_speeds = np.array([fb.speeds for fb in emulated[190:330]])
    assert len(fw_speeds) == len(em_speeds) == 140
    off = np.max(np.abs(fw_speeds - em_speeds), axis=1)
    print(f'firmware vs emulator through a step and a commanded ramp: speeds within {np.max(off):.2f} rad/s')
    assert np.max(off) <= 0.45
    assert np.all(np.abs(fw_speeds[-5:]) <= 0.1) and np.all(np.abs(em_speeds[-5:]) <= 0.1)


@settings(max_examples=5, deadline=None, derandomize=True)
@given(st.floats(90.0, 120.0), st.floats(0.58, 0.62), st.sampled_from(['forward', 'strafe', 'diagonal']))
def test_a_loaded_start_on_the_default_ramp_never_trips_the_runaway_guard(mass, speed, way) -> None:
    """A rider's start along kinematics_node's default ramp (1 m/s^2, jerk-limited) to near full
    speed: the current limit leaves the wheels behind their set points at full duty, their errors
    grow, but they still speed up toward them: no runaway trip, and the vehicle gets there."""
    from mecanum_kinematics.command import CommandCore
    from mecanum_kinematics.geometry import MecanumGeometry
    twist = {'forward': (speed, 0.0), 'strafe': (0.0, speed),
             'diagonal': (speed / 2.0, speed / 2.0)}[way]  # as fast wheels as the others
    vehicle = DrivenVehicle(vehicle=VehicleParams(payload=Body(mass, x=0.05, y=0.03, yaw_inertia=8.0)),
                            physics_dt=1e-3, control_period=0.01)
    board, seq, core = Board(vehicle), itertools.count(), CommandCore(MecanumGeometry())
    board.receive(p.encode_frame(p.Hello(), next(seq)), 0.0)
    for k in range(175):  # 3.5 s at 50 Hz
        t = 0.02 * k
        board.advance(t)
        core.command((*twist, 0.0, 0.0, 0.0, 0.0), t)
        board.receive(p.encode_frame(p.SetWheelSpeeds(tuple(core.step(t, 0.02))), next(seq) % 256), t)
        assert not board.runaway.any(), f'runaway guard tripped at {t:.2f} s: {board.runaway}'
    assert math.hypot(vehicle.state.vx, vehicle.state.vy) >= 0.9 * math.hypot(*twist)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(st.floats(0.0, 120.0), st.sampled_from([(0.5, 0.0, 0.0), (0.0, 0.55, 0.0), (0.2, 0.0, 0.8),
                                                (0.0, 0.0, 1.5), (-0.3, 0.2, -0.6)]))
def test_with_the_gains_for_its_payload_no_start_through_the_board_passes_the_target(mass, twist):
    """driver_node's SET_PID for its payload (``board_gains``): on the firmware's own gains a 100 kg
    rider's start to 0.5 m/s passed it by 33 mm/s; with any rider (none to 120 kg) no start along
    kinematics_node's default ramp passes its target by more than 3 mm/s or 0.01 rad/s."""
    from mecanum_kinematics.command import CommandCore
    from mecanum_kinematics.geometry import MecanumGeometry
    from nexus_driver.node import board_gains
    payload = Body(mass, yaw_inertia=mass * 2 * 0.45**2 / 12.0) if mass > 0.0 else None
    vehicle = DrivenVehicle(vehicle=VehicleParams(payload=payload), physics_dt=1e-3, control_period=0.01)
    board, seq, core = Board(vehicle), itertools.count(), CommandCore(MecanumGeometry())
    board.receive(p.encode_frame(p.Hello(), next(seq)), 0.0)
    gains = board_gains(mass)
    if gains is not None:
        board.receive(p.encode_frame(p.SetPid(*gains), next(seq)), 0.0)
    twists = []
    for k in range(200):  # 4 s at 50 Hz
        t = 0.02 * k
        board.advance(t)
        core.command((twist[0], twist[1], 0.0, 0.0, 0.0, twist[2]), t)
        board.receive(p.encode_frame(p.SetWheelSpeeds(tuple(core.step(t, 0.02))), next(seq) % 256), t)
        twists.append((vehicle.state.vx, vehicle.state.vy, vehicle.state.wz))
    beyond = (np.array(twists) - twist) * np.sign(twist)  # past the target along the change
    assert np.max(beyond[:, :2]) <= 3e-3 and np.max(beyond[:, 2]) <= 0.01
    assert not board.runaway.any()

START_TARGETS = (9.0, -6.0, 4.0, -9.0)  # rad/s from rest: every wheel held at its current limit


def _emulated_start(targets: tuple[float, ...], gains: tuple[float, float, float] | None = None
                    ) -> list[p.Feedback]:
    """The emulator's board on the harness's motors (with SET_PID ``gains``, or its own):
    SET_WHEEL_SPEEDS ``targets`` from rest at 50 Hz for 0.6 s; its FEEDBACKs (10 ms)."""
    board, decoder, frames = Board(HarnessMotors()), p.FrameDecoder(), []
    frames += board.receive(p.encode_frame(p.Hello(), 0) + p.encode_frame(p.SetStream(10), 1), 0.0)
    if gains is not None:
        frames += board.receive(p.encode_frame(p.SetPid(*gains), 2), 0.0)
    for k in range(30):
        frames += board.advance(0.02 * k)
        frames += board.receive(p.encode_frame(p.SetWheelSpeeds(targets), (2 + k) % 256), 0.02 * k)
    frames += board.advance(0.6)
    return [f.message for f in decoder.feed(b''.join(frames)) if is_feedback(f)]


def _from_motion(feedbacks: list[p.Feedback], n: int) -> np.ndarray:
    """The speeds of ``n`` FEEDBACKs from the one before the first that shows motion."""
    first = next(i for i, fb in enumerate(feedbacks) if any(abs(v) > 0.0 for v in fb.speeds))
    return np.array([fb.speeds for fb in feedbacks[max(0, first - 1):][:n]])


def _shifted(speeds: np.ndarray, shift: float) -> np.ndarray:
    """Samples 1..len-2 of ``speeds`` moved by ``shift`` samples (-1..1), linearly interpolated."""
    k = np.arange(1, len(speeds) - 1)
    step = 1 if shift >= 0.0 else -1
    return (1.0 - abs(shift)) * speeds[k] + abs(shift) * speeds[k + step]


@pytest.mark.parametrize('gains', [None, RIDER_GAINS], ids=["the board's own gains", "a rider's"])
def test_the_emulated_board_starts_at_the_current_limit_as_the_firmware(sim: SimBoard, gains) -> None:
    """A start from rest that the current limit holds back (the harness's motors reach it at a
    quarter duty from rest): the emulator's board and the compiled firmware clip alike, FEEDBACK by
    FEEDBACK within 0.4 rad/s once aligned within one stream period (the two start their streams at
    different instants), and both flag SATURATED while it holds; on the board's own gains and on
    the rider's that driver_node sends for a payload (``board_gains``)."""
    emulated = _emulated_start(START_TARGETS, gains)
    handshake(sim, stream_ms=10)
    if gains is not None:
        seq = sim.send(p.SetPid(*gains))
        assert sim.reply_to(seq) == p.Ack(seq)
    command = p.SetWheelSpeeds(START_TARGETS)
    firmware = command_until(sim, lambda t: command, 0.6, sim.wait_for(is_feedback, 'FEEDBACK').message)
    em, fw = _from_motion(emulated, 40), _from_motion(firmware, 40)
    assert len(em) == len(fw) == 40
    worst = min(float(np.max(np.abs(fw[1:39] - _shifted(em, s)))) for s in np.linspace(-1.0, 1.0, 21))
    print(f'firmware vs emulator through a start at the current limit: speeds within {worst:.2f} rad/s')
    assert worst <= 0.4
    for feedbacks in (emulated, firmware):
        assert any(fb.status & p.StatusFlag.SATURATED for fb in feedbacks[:20])
        assert not any(any(fb.runaway) for fb in feedbacks)
    if gains is None:  # (the rider's smaller ki closes the rest later on the harness's light motors)
        np.testing.assert_allclose(fw[-1], START_TARGETS, atol=0.3)
