"""The emulator's model of the board's wheel side (firmware_model) against the vendor's encoder phase
and against the firmware's own source: the decode table, the gains and the runaway constants are read
from main.c / config.h, so the emulator cannot drift from the firmware it stands in for."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_kinematics import setpoint
from nexus_driver import firmware_model as fm
from nexus_driver.signcheck import WHEELS, judge, suggested_signs

SRC = Path(__file__).resolve().parents[1] / 'firmware' / 'src'


def _c_define(name: str) -> float:
    match = re.search(rf'#define {name} \(?(-?[0-9.]+)[uf]?\)?', (SRC / 'config.h').read_text())
    assert match, name
    return float(match[1])


def test_model_is_the_firmware_source() -> None:
    table = re.search(r'quad_step\[16\] = \{([^}]*)\}', (SRC / 'main.c').read_text())
    assert table and tuple(int(v) for v in table[1].split(',')) == fm.QUAD_STEP
    assert (_c_define('PID_KP'), _c_define('PID_KI'), _c_define('PID_KD')) == fm.DEFAULT_GAINS
    assert _c_define('RUNAWAY_PERIODS') == fm.RUNAWAY_PERIODS
    assert _c_define('RUNAWAY_RISE_RAD_S') == fm.RUNAWAY_RISE
    assert _c_define('CONTROL_PERIOD_MS') / 1000.0 == fm.CONTROL_PERIOD_S
    assert _c_define('COUNTS_PER_TURN') == fm.COUNTS_PER_TURN
    version = tuple(_c_define(f'FIRMWARE_VERSION_{part}') for part in ('MAJOR', 'MINOR', 'PATCH'))
    assert version == fm.FIRMWARE_VERSION
    assert _c_define('STOP_DECEL_RAD_S2') == fm.STOP_DECEL and _c_define('STOP_JERK_RAD_S3') == fm.STOP_JERK
    assert _c_define('MOTOR_FULL_DUTY_RAD_S') == fm.MOTOR_FULL_DUTY_SPEED
    ramp_ms = ('RAMP_START_PERIOD_MS', 'RAMP_MIN_PERIOD_MS', 'RAMP_MAX_PERIOD_MS', 'RAMP_CATCH_UP_MS')
    ramp = (setpoint.START_PERIOD, setpoint.MIN_PERIOD, setpoint.MAX_PERIOD, setpoint.CATCH_UP)
    assert tuple(_c_define(name) / 1000.0 for name in ramp_ms) == ramp
    assert _c_define('RAMP_PERIOD_WEIGHT') == setpoint.PERIOD_WEIGHT
    assert _c_define('RAMP_WINDOW') == setpoint.WINDOW
    limit = fm.MOTOR_CURRENT_LIMIT
    assert (_c_define('MOTOR_STALL_TORQUE_NM'), _c_define('MOTOR_DAMPING_NMS'),
            _c_define('MOTOR_TORQUE_LIMIT_NM')) == (limit.stall_torque, limit.damping, limit.max_torque)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(-10_000, 10_000), st.integers(1, 40))
def test_vendor_phase_b_is_high_at_every_rising_edge_of_a_going_forward(start: int, edges: int) -> None:
    """The vendor's ISR reads B at A's rising edge and calls B high "advance" (its DIR HIGH sense)."""
    levels = [fm.VENDOR_PHASE[c % 4] for c in range(start, start + edges + 1)]
    for (a0, _), (a1, b1) in itertools.pairwise(levels):
        if a0 == 0 and a1 == 1:
            assert b1 == 1
        if a0 == 1 and a1 == 0:
            assert b1 == 0  # and B is low when A falls: B leads A by a quarter period


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.integers(-1000, 1000), st.lists(st.integers(-50, 50), max_size=30))
def test_decoder_counts_every_path_of_the_pins_as_the_motor_turned(start: int, moves: list[int]) -> None:
    """Never counts a motor backwards: any path of pin counts, decoded edge by edge, ends at its net."""
    decoder = fm.QuadratureDecoder(pins=start)
    pins = start
    for move in moves:
        pins += move
        decoder.follow(pins)
        assert decoder.count == pins - start


class Motors:
    """Four first-order motors (13 rad/s at full duty, 50 ms: the simavr harness's), 1 ms steps,
    measured through ``sign`` (-1: a wheel measured backwards) as the firmware measures: counts
    over the last 40 ms and over the last 10 ms period."""

    def __init__(self, sign: np.ndarray, start: np.ndarray | None = None) -> None:
        self.sign = sign
        self.speed = np.zeros(4) if start is None else start.copy()
        self.angle = np.zeros(4)
        # the counts of the last 40 ms as if already turning at ``start`` (the firmware's window runs
        # on: a window from zero would show a wheel speeding away from its reversed set point)
        rad = 2 * math.pi / fm.COUNTS_PER_TURN
        self.window: list[np.ndarray] = [np.floor(self.sign * self.speed * -0.01 * k / rad)
                                         for k in (4, 3, 2, 1)]

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        counts = np.floor(self.sign * self.angle * fm.COUNTS_PER_TURN / (2 * math.pi))
        rad = 2 * math.pi / fm.COUNTS_PER_TURN
        measured, recent = (counts - self.window[0]) * rad / 0.04, (counts - self.window[-1]) * rad / 0.01
        self.window = [*self.window[1:], counts]
        return measured, recent

    def run(self, duty: np.ndarray) -> None:
        for _ in range(10):  # one control period
            self.speed += (np.clip(duty, -1, 1) * 13.0 - self.speed) * 0.001 / 0.05
            self.angle += self.speed * 0.001


def _run_loop(targets: np.ndarray, sign: np.ndarray, seconds: float, start: np.ndarray | None = None,
              gains: tuple[float, float, float] = fm.DEFAULT_GAINS) -> tuple[np.ndarray, np.ndarray]:
    """The loop on Motors measured through ``sign``: final speeds, tripped."""
    loop = fm.SpeedLoop(*gains)
    motors = Motors(sign, start)
    tripped = np.zeros(4, dtype=bool)
    for _ in range(round(seconds / fm.CONTROL_PERIOD_S)):
        duty, trips = loop.update(targets, *motors.measure())
        tripped |= trips
        if trips.any():
            break
        motors.run(duty)
    return motors.speed, tripped


speeds = st.floats(-12.0, 12.0).filter(lambda v: abs(v) >= 0.5)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.tuples(speeds, speeds, speeds, speeds), st.tuples(speeds, speeds, speeds, speeds),
       st.sampled_from([fm.DEFAULT_GAINS, (0.3, 2.0, 0.0)]))
def test_runaway_guard_never_trips_a_right_wheel_even_on_full_reversals(first, second, gains) -> None:
    """Steps from standstill and from any speed to any other (reversals at full duty included), also
    with a stiff proportional gain that pegs the output at the step itself."""
    right = np.ones(4)
    speed, tripped = _run_loop(np.array(first), right, 0.6, gains=gains)
    assert not tripped.any()
    speed, tripped = _run_loop(np.array(second), right, 0.8, start=speed, gains=gains)
    assert not tripped.any()
    assert np.allclose(speed, second, atol=0.5)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.tuples(speeds, speeds, speeds, speeds), st.lists(st.booleans(), min_size=4, max_size=4))
def test_runaway_guard_trips_on_a_wheel_measured_backwards(targets, wrong) -> None:
    if not any(wrong):
        wrong[0] = True
    sign = np.where(wrong, -1.0, 1.0)
    speed, tripped = _run_loop(np.array(targets), sign, 2.0)
    assert tripped.any() and not (tripped & ~np.array(wrong)).any()
    assert np.all(np.abs(speed) <= 13.0)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.sampled_from([1, -1]), min_size=4, max_size=4),
       st.lists(st.sampled_from([1, -1]), min_size=4, max_size=4),
       st.sampled_from([0.2, -0.3]))
def test_bringup_judges_every_wiring(motor, encoder, duty) -> None:
    """For every wiring of motors (wheel turns with the duty or against it) and encoders (counts with
    the wheel or against it): counts against the duty exactly where the two differ, and the driver
    signs it suggests are the motor signs when the board's loop is right everywhere."""
    cpt = fm.COUNTS_PER_TURN
    deltas = [[0] * 4 for _ in range(4)]
    for w in range(4):
        deltas[w][w] = int(encoder[w] * motor[w] * np.sign(duty) * 500)
    seen = {name: ('forward' if motor[w] * duty > 0 else 'backward') for w, name in enumerate(WHEELS)}
    verdicts = judge(duty, deltas, cpt, seen)
    assert [v.agrees for v in verdicts] == [m == e for m, e in zip(motor, encoder, strict=True)]
    signs = suggested_signs(verdicts)
    if motor == encoder:
        assert signs == [m if duty > 0 else -m for m in motor]
    else:
        assert signs is None


REVERSE_BOUND = 9  # counts: 1 mm at the rim of a 50 mm wheel (3072 counts per turn)
INTEGRAL_HEAVY = (0.1, 5.0, 0.0)
STIFF = (0.3, 2.0, 0.0)  # a P brake that crosses zero within one period, but for the current limit


def _furthest_back(angles: list[np.ndarray], senses: np.ndarray) -> float:
    """The most any wheel went back (counts) from its furthest point along its sense."""
    along = np.array(angles) * np.sign(senses) * fm.COUNTS_PER_TURN / (2 * math.pi)
    return float(np.max(np.maximum.accumulate(along, axis=0) - along))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.tuples(speeds, speeds, speeds, speeds), st.sampled_from(['step', 'ramp']),
       st.floats(20.0, 300.0), st.sampled_from([fm.DEFAULT_GAINS, INTEGRAL_HEAVY, STIFF]))
def test_a_stop_never_drives_a_wheel_through_zero(targets, how, decel, gains) -> None:
    """The rule (main.c braking/integrated): from any speeds, a step or a ramp of set points to zero
    (one factor, the fastest wheel at ``decel`` rad/s^2) never turns a wheel back more than 1 mm at
    the rim, with the default tuning, with one whose integral winds up and with a P gain so stiff
    (kp 0.3) that its brake would cross zero within one 10 ms period: the current limit holds the
    brake's duty to what stops the wheel within it (it went back 1.2 mm before); the wheels come to
    rest."""
    target = np.array(targets)
    loop = fm.SpeedLoop(*gains)
    motors = Motors(np.ones(4))
    for _ in range(80):  # 0.8 s at the set points
        motors.run(loop.update(target, *motors.measure())[0])
    angles = [motors.angle.copy()]
    peak = np.max(np.abs(target))
    for k in range(120):
        factor = 0.0 if how == 'step' else max(0.0, 1.0 - decel * k * fm.CONTROL_PERIOD_S / peak)
        duty, tripped = loop.update(target * factor, *motors.measure())
        assert not tripped.any()
        motors.run(duty)
        angles.append(motors.angle.copy())
    assert _furthest_back(angles, target) <= REVERSE_BOUND
    assert np.all(np.abs(motors.speed) < 0.1)


def _profile(base: np.ndarray, pwm: bool) -> np.ndarray:
    stop = fm.WatchdogStop(base, pwm)
    values = [base]
    while (step := stop.step()) is not None:
        values.append(step)
        assert len(values) < 1000
    return np.array([*values, np.zeros(4)])


wheel_speeds = st.floats(-15.0, 15.0)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.tuples(wheel_speeds, wheel_speeds, wheel_speeds, wheel_speeds), st.booleans())
def test_watchdog_stop_is_one_shrinking_factor_within_the_limits(base, pwm) -> None:
    """From any set points (or duties): every wheel goes monotonically to zero and never across it,
    all at one factor of their start (to the firmware's 1/1000 steps), the fastest wheel within
    STOP_DECEL and (but for those steps) STOP_JERK, in wheel terms."""
    start = np.array(base) / (15.0 if pwm else 1.0)
    values = _profile(start, pwm)
    assert np.all(values * np.sign(start) >= 0.0) and np.all(np.diff(np.abs(values), axis=0) <= 1e-12)
    scale = fm.MOTOR_FULL_DUTY_SPEED if pwm else 1.0
    fastest = int(np.argmax(np.abs(start)))
    factor = values[:, fastest] / start[fastest] if start[fastest] else np.zeros(len(values))
    assert np.all(np.abs(values - factor[:, None] * start) <= 1e-3 + 1e-9)
    speed = np.abs(values[:, fastest]) * scale
    decel = -np.diff(speed) / fm.CONTROL_PERIOD_S
    step = 1e-3 * scale / fm.CONTROL_PERIOD_S  # one 1/1000 step within a period, rad/s^2
    assert np.all(decel <= fm.STOP_DECEL * (1 + 1e-6) + step)
    assert np.all(np.abs(np.diff(decel)) / fm.CONTROL_PERIOD_S <= fm.STOP_JERK * (1 + 1e-6) + 2 * step / 0.01)


duties = st.floats(-1.0, 1.0)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.tuples(duties, duties, duties, duties), st.sampled_from([fm.DEFAULT_GAINS, INTEGRAL_HEAVY]))
def test_the_speed_loop_takes_over_from_any_duty_without_a_jump(duty, gains) -> None:
    """main.c take_over_from_duty: after a duty run, set points at the measured speeds (driver_node's
    stop after SET_PWM starts there) keep every wheel's duty within 0.05 of the run's and its speed
    within 0.5 rad/s; from a zero integral the duty fell to about 0 (the motors brake)."""
    run = np.array(duty)
    motors = Motors(np.ones(4))
    for _ in range(60):  # 0.6 s of open loop: at the duty's speed
        motors.measure()
        motors.run(run)
    before = motors.speed.copy()
    measured, recent = motors.measure()
    targets = measured.copy()  # held for 0.3 s
    loop = fm.SpeedLoop(*gains)
    loop.reset(run)
    for _ in range(30):
        out, tripped = loop.update(targets, measured, recent)
        assert not tripped.any()
        assert np.all(np.abs(np.clip(out, -1.0, 1.0) - run) <= 0.05), (out, run)
        motors.run(out)
        measured, recent = motors.measure()
    assert np.all(np.abs(motors.speed - before) <= 0.5)


def test_without_ki_the_take_over_starts_from_zero() -> None:
    """With ki = 0 no integral can hold the duty (it would stay a fixed offset): P alone takes over."""
    loop = fm.SpeedLoop(0.05, 0.0, 0.0)
    loop.reset(np.array([0.5, -0.5, 1.0, 0.0]))
    assert np.all(loop.integral == 0.0)
