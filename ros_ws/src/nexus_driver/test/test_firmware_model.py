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


def _run_loop(targets: np.ndarray, sign: np.ndarray, seconds: float, start: np.ndarray | None = None,
              gains: tuple[float, float, float] = fm.DEFAULT_GAINS) -> tuple[np.ndarray, np.ndarray]:
    """The loop on four first-order motors (13 rad/s at full duty, 50 ms) measured through ``sign``
    (-1: a wheel measured backwards), speeds quantised as counts over 40 ms: final speeds, tripped."""
    loop = fm.SpeedLoop(*gains)
    speed = np.zeros(4) if start is None else start.copy()
    window: list[np.ndarray] = [np.zeros(4)] * 4
    angle = np.zeros(4)
    tripped = np.zeros(4, dtype=bool)
    for _ in range(round(seconds / fm.CONTROL_PERIOD_S)):
        counts = np.floor(sign * angle * fm.COUNTS_PER_TURN / (2 * math.pi))
        measured = (counts - window[0]) * (2 * math.pi / fm.COUNTS_PER_TURN) / 0.04
        window = [*window[1:], counts]
        duty, trips = loop.update(targets, measured)
        tripped |= trips
        if trips.any():
            break
        for _ in range(10):  # 1 ms motor steps
            speed += (np.clip(duty, -1, 1) * 13.0 - speed) * 0.001 / 0.05
            angle += speed * 0.001
    return speed, tripped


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
