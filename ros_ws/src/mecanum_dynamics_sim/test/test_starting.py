"""The start and every change of speed of the simulated vehicle: kinematics_node's approach to a
command through the speed PIDs, motors and dynamics. Before the approach was jerk-limited, the PIDs
lagged the linear ramp and caught up faster than its limit: 1.14 m/s^2 for the 1.0 limit here (1.28
on sim_stack with a held teleop key), and passed the target by 10 mm/s."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.control import RIDER_GAINS, RIDER_GAINS_FROM, PidGains, payload_gains
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.starting import measure_start
from mecanum_dynamics_sim.stopping import rider
from mecanum_kinematics.command import CommandLimits
from mecanum_kinematics.geometry import MecanumGeometry

LIMITS = CommandLimits()
GEOMETRY = MecanumGeometry()
IN_REACH = 11.0  # rad/s: the wheels of every twist drawn, below the 12.6 rad/s limit (0.55 m/s ahead)
OVERSHOOT = (3e-3, 0.01)  # m/s, rad/s: how far the 20 kg vehicle may pass its target


@st.composite
def twists(draw):
    """A twist (vx, vy, wz) whose fastest wheel turns at most IN_REACH."""
    twist = draw(st.tuples(st.floats(-0.55, 0.55), st.floats(-0.55, 0.55), st.floats(-1.5, 1.5)))
    peak = max(abs(w) for w in GEOMETRY.inverse(*twist))
    scale = min(1.0, IN_REACH / peak) if peak > 0.0 else 1.0
    return tuple(v * scale for v in twist)


def command_time(change: float, accel: float, jerk: float) -> float:
    """How long the jerk-limited approach takes for a change of ``change``."""
    if change >= accel * accel / jerk:
        return change / accel + accel / jerk
    return 2.0 * math.sqrt(change / jerk)


@settings(derandomize=True, deadline=None, max_examples=20)
@given(twists(), twists(), st.booleans())
def test_no_start_or_change_of_speed_accelerates_beyond_the_limit_nor_passes_the_target(
        start, target, from_rest):
    start = (0.0, 0.0, 0.0) if from_rest else start
    result = measure_start(target, start, settle=2.5, after=3.0)
    assert result.peak_linear_accel <= LIMITS.max_linear_accel * 1.1
    assert result.peak_angular_accel <= LIMITS.max_angular_accel * 1.1
    assert result.overshoot_linear <= OVERSHOOT[0] and result.overshoot_angular <= OVERSHOOT[1]
    # and promptly: as long as the command takes, and at most 0.3 s of the PIDs' lag
    taken = max(command_time(math.hypot(target[0] - start[0], target[1] - start[1]),
                             LIMITS.max_linear_accel, LIMITS.max_linear_jerk),
                command_time(abs(target[2] - start[2]), LIMITS.max_angular_accel, LIMITS.max_angular_jerk))
    assert result.rise_time <= taken + 0.3


@settings(derandomize=True, deadline=None, max_examples=10)
@given(twists(), twists(), st.booleans(), st.floats(50.0, 100.0))
def test_with_a_rider_no_start_accelerates_beyond_the_limit(start, target, from_rest, mass):
    start = (0.0, 0.0, 0.0) if from_rest else start
    result = measure_start(target, start, rider(mass), settle=3.0, after=3.0)
    assert result.peak_linear_accel <= LIMITS.max_linear_accel * 1.1
    assert result.peak_angular_accel <= LIMITS.max_angular_accel * 1.1


@settings(derandomize=True, deadline=None, max_examples=12)
@given(twists(), twists(), st.booleans(), st.floats(0.0, 120.0))
def test_no_start_asks_a_motor_beyond_its_current_limit(start, target, from_rest, mass):
    """The speed PIDs clip their duties to the current limit at the measured speeds: whatever the
    rider (none to 120 kg) and the change, no duty asks a motor for more than the driver's 0.9 N m
    along its wheel's motion (it asked up to 3.6 N m, the stall moment, before)."""
    start = (0.0, 0.0, 0.0) if from_rest else start
    result = measure_start(target, start, rider(mass) if mass > 0.0 else None, settle=2.5, after=2.5)
    assert result.peak_drive_torque <= MotorParams().max_torque * 1.02  # the speed moves within 10 ms


@settings(derandomize=True, deadline=None, max_examples=12)
@given(twists(), st.floats(0.0, 120.0))
def test_with_any_rider_the_start_does_not_pass_the_target(target, mass):
    """The gains scheduled by the payload (``control.payload_gains``): with a rider the vendor's
    gains are under-damped and a start from rest passed 0.5 m/s by 26-33 mm/s; now no rider (none
    to 120 kg) and no target is passed by more than the empty vehicle may."""
    result = measure_start(target, payload=rider(mass) if mass > 0.0 else None, after=3.0)
    assert result.overshoot_linear <= OVERSHOOT[0] and result.overshoot_angular <= OVERSHOOT[1]


def test_with_a_100_kg_rider_the_start_to_half_a_metre_per_second_does_not_pass_it():
    result = measure_start((0.5, 0.0, 0.0), payload=rider())
    assert result.overshoot_linear <= OVERSHOOT[0]


def test_the_gains_move_from_the_vehicles_own_to_the_riders_with_the_payload():
    empty = PidGains.from_vendor()
    assert payload_gains(empty, 0.0) == empty
    assert payload_gains(empty, RIDER_GAINS_FROM) == payload_gains(empty, 120.0) == RIDER_GAINS
    half = payload_gains(empty, RIDER_GAINS_FROM / 2.0)
    assert half.kp == pytest.approx((empty.kp + RIDER_GAINS.kp) / 2.0)
    assert half.ki == pytest.approx((empty.ki + RIDER_GAINS.ki) / 2.0)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            payload_gains(empty, bad)


def test_with_gains_for_a_rider_the_start_reaches_the_target_from_below():
    """What the current limit in the PID does with gains damped for the rider's inertia: the start
    reaches 0.5 m/s from below (without the limit the integral winds up at it: 4 mm/s at 120 kg)."""
    gains = RIDER_GAINS
    for mass, twist in ((100.0, (0.5, 0.0, 0.0)), (120.0, (0.2, 0.0, 0.8)), (120.0, (0.0, 0.55, 0.0))):
        result = measure_start(twist, payload=rider(mass), gains=gains)
        assert result.overshoot_linear <= OVERSHOOT[0] and result.overshoot_angular <= OVERSHOOT[1]
        assert result.peak_drive_torque <= MotorParams().max_torque * 1.02
