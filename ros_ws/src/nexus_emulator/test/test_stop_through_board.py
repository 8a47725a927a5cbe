"""kinematics_node's stop profile through the board (the firmware's 10 ms speed PID, the motors and
the vehicle), offline and exact: the pure Board takes the command core's wheel speeds as
SET_WHEEL_SPEEDS frames at the instants they are sent, the 20 kg platform from 0.5 m/s and from
full speed (0.63 m/s, the wheels at their 4 pi rad/s limit).

On time (every 20 ms) the stop keeps to the profile's 1 m/s^2. On the stack the commands come
unevenly: load delays kinematics_node's ticks (each command is then the profile at its own uneven
instant, a larger step after a longer wait) and DDS delivery bunches commands sent evenly. A board
that took each SET_WHEEL_SPEEDS as a step followed that uneven staircase step by step, and the
20 ms mean deceleration peaked 10-20 % above the limit now and then (1.16-1.21 m/s^2 below;
bench_stopping measured up to 1.34 m/s^2 through the stack). The firmware ramps its set point from
one command to the next (main.c ``ramp_command``, ``mecanum_kinematics.setpoint``) at the lesser of
the step over the command period and the target's mean rate over four commands: both ways of
jitter below stay within the limit + 10 %.

With a 100 kg rider a pause of the command stream mid-stop reversed the vehicle (12-22 mm) while the
firmware's integral, wound up braking, could push against a held set point; the firmware's PID now
clamps it to the set point's direction (the no-overshoot rule) and the test below holds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum_dynamics_sim.stopping import StopResult, stop_figures
from mecanum_kinematics.command import CommandCore, CommandLimits
from mecanum_kinematics.geometry import MecanumGeometry
from nexus_driver.protocol import Hello, SetWheelSpeeds, encode_frame
from nexus_emulator.board import Board
from nexus_emulator.plant import make_vehicle

FULL = 4.0 * math.pi * MecanumGeometry().wheel_radius
PERIOD = 0.02  # s: kinematics_node's 50 Hz
LIMIT = CommandLimits().stop.linear_decel


def stop_through_board(speed: float, jitter: float = 0.0, seed: int = 0, settle: float = 2.5,
                       rider: float = 0.0, pause_at: float | None = None, pause: float = 0.0,
                       delivery: float = 0.0) -> StopResult:
    """Drive at ``speed``, then zero commands (the stop profile); each send ``jitter`` s early/late;
    each frame arriving up to ``delivery`` s after it was sent (in order); ``rider`` kg at base_link
    (kinematics_node's default ramp); ``pause`` s without a command ``pause_at`` s into the stop
    (the board holds the last set point)."""
    rng = np.random.default_rng(seed)
    payload = {'payload_mass': rider, 'payload_yaw_inertia': rider * 2 * 0.45**2 / 12.0}
    board = Board(make_vehicle(parameters=payload if rider else None))
    board.receive(encode_frame(Hello(), 0), 0.0)
    core = CommandCore(MecanumGeometry())
    t, seq, samples, arrival = 0.0, 1, [], 0.0

    def run_to(end: float) -> None:
        while board.t < end - 1e-9:
            board.advance(min(end, board.t + 1e-3))
            if board.t >= settle:
                state = board.vehicle.state
                samples.append((board.t, state.x, state.vx))

    while t < settle + 3.5:
        core.command((speed if t < settle else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), t)
        frame = encode_frame(SetWheelSpeeds(tuple(core.step(t, PERIOD))), seq & 0xFF)
        arrival = max(arrival, t + (rng.uniform(0.0, delivery) if delivery else 0.0))
        run_to(arrival)
        board.receive(frame, arrival)
        seq += 1
        end = t + PERIOD + (rng.uniform(-jitter, jitter) if jitter else 0.0)
        if pause_at is not None and t >= settle + pause_at:
            end, pause_at = t + pause, None
        run_to(end)
        t = end
    rows = np.array(samples)
    return stop_figures(rows[:, 0], rows[:, 1], rows[:, 2])


@pytest.mark.parametrize('speed', [0.5, FULL])
def test_the_stop_on_time_keeps_the_profile(speed):
    result = stop_through_board(speed)
    assert result.speed == pytest.approx(speed, abs=0.01)
    assert result.reverse_travel <= 1e-3
    assert result.peak_decel <= LIMIT * 1.1


def test_uneven_send_instants_stay_within_the_limit():
    """kinematics_node's ticks +-15 ms off (each command the profile at its own instant): a board
    stepping its set point peaked at 1.16 m/s^2 (limit 1.0 + 10 %); ramped, 1.00."""
    results = [stop_through_board(speed, 0.015, seed) for speed in (0.5, FULL) for seed in range(4)]
    assert all(r.reverse_travel <= 1e-3 for r in results)
    assert max(r.peak_decel for r in results) <= LIMIT * 1.1


def test_commands_sent_evenly_and_delivered_unevenly_stay_within_the_limit():
    """Sent every 20 ms, each delivered 0-30 ms late (in order; bunched as DDS and a busy reader
    bunch them): a board stepping its set point peaked at 1.21 m/s^2; ramped, 1.01."""
    results = [stop_through_board(speed, seed=seed, delivery=0.03)
               for speed in (0.5, FULL) for seed in range(4)]
    assert all(r.reverse_travel <= 1e-3 for r in results)
    assert max(r.peak_decel for r in results) <= LIMIT * 1.1


def test_a_pause_of_the_commands_mid_stop_never_reverses_the_loaded_vehicle():
    """A 100 kg rider, the stream paused for 0.2 s (below the board's 250 ms watchdog) somewhere in
    the stop: the wheel, braking at the current limit with its integral at -1, passes below the
    held set point and the integral keeps braking it, through zero and backwards (12-22 mm here;
    bench_stopping saw 5 mm once through the real link) before the firmware's PID clamped its
    integral to a non-zero set point's direction, as mecanum_dynamics_sim's does."""
    for pause_at in (0.4, 0.6, 0.8, 1.0):
        result = stop_through_board(0.5, settle=3.0, rider=100.0, pause_at=pause_at, pause=0.2)
        back = result.reverse_travel
        assert back <= 1e-3, f'paused at {pause_at} s: {back * 1e3:.1f} mm back'
