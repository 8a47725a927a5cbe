"""Limits keep the direction of motion; odometry is exact for a constant twist."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_kinematics import (
    MecanumGeometry,
    WheelOdometry,
    limit_body_acceleration,
    limit_wheel_speeds,
)
from mecanum_kinematics.limits import CurrentLimit

twists = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-10, 10))


@given(twists)
def test_wheel_limit_keeps_the_direction_of_the_twist(twist):
    geometry = MecanumGeometry()
    wheels = geometry.inverse(*twist)
    limited = limit_wheel_speeds(wheels, 12.0)
    assert np.max(np.abs(limited)) <= 12.0 + 1e-9
    before, after = geometry.forward(wheels), geometry.forward(limited)
    # Parallel twists: the cross products between them vanish.
    np.testing.assert_allclose(np.cross(before, after), 0.0, atol=1e-9)
    assert np.dot(before, after) >= 0.0
    if np.max(np.abs(wheels)) <= 12.0:
        np.testing.assert_allclose(limited, wheels)


def test_wheel_limit_differs_from_per_wheel_clamping():
    geometry = MecanumGeometry()
    wheels = geometry.inverse(0.6, 0.3, 0.0)  # 18, 6, 6, 18 rad/s
    clamped = np.clip(wheels, -12.0, 12.0)
    scaled = limit_wheel_speeds(wheels, 12.0)
    ratio = geometry.forward(scaled)[1] / geometry.forward(scaled)[0]
    assert ratio == pytest.approx(0.5)
    assert geometry.forward(clamped)[1] / geometry.forward(clamped)[0] != pytest.approx(0.5)


def test_wheel_limit_works_row_wise_and_refuses_bad_limits():
    rows = np.array([[1.0, 2.0, 3.0, 4.0], [10.0, -20.0, 5.0, 0.0]])
    np.testing.assert_allclose(limit_wheel_speeds(rows, 10.0), [[1, 2, 3, 4], [5, -10, 2.5, 0]])
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            limit_wheel_speeds(rows, bad)


def test_acceleration_limit_scales_the_change_by_one_factor():
    out = limit_body_acceleration([1.0, 1.0, 0.0], [0.0, 0.0, 0.0], 0.1, 1.0, 2.0)
    np.testing.assert_allclose(out, [0.1 / math.sqrt(2), 0.1 / math.sqrt(2), 0.0])
    out = limit_body_acceleration([0.0, 0.0, 2.0], [0.0, 0.0, 0.0], 0.1, 1.0, 2.0)
    np.testing.assert_allclose(out, [0.0, 0.0, 0.2])
    out = limit_body_acceleration([0.05, 0.0, 0.1], [0.0, 0.0, 0.0], 0.1, 1.0, 2.0)
    np.testing.assert_allclose(out, [0.05, 0.0, 0.1])  # within the limits: reached at once
    out = limit_body_acceleration([1.0, 0.0, 1.0], [0.0, 0.0, 0.0], 0.1, 0.0, 0.0)
    np.testing.assert_allclose(out, [1.0, 0.0, 1.0])  # zero means no limit
    out = limit_body_acceleration([1.0, 0.0, 1.0], [0.2, 0.0, 0.0], 0.0, 1.0, 1.0)
    np.testing.assert_allclose(out, [0.2, 0.0, 0.0])  # no time, no change


def drive(odometry, geometry, twist, duration, steps, start=0.0, positions=None):
    wheels = geometry.inverse(*twist)
    positions = np.zeros(4) if positions is None else positions
    state = None
    for k in range(steps + 1):
        t = start + duration * k / steps
        state = odometry.update(positions + wheels * (t - start), t)
    return state


@pytest.mark.parametrize('steps', [4, 50])
def test_odometry_closes_a_circle_at_constant_twist(steps):
    geometry = MecanumGeometry(rho_front=0.15, rho_rear=0.25)
    odometry = WheelOdometry(geometry)
    wz = 0.5
    duration = 2 * math.pi / wz
    state = drive(odometry, geometry, (0.4, 0.1, wz), duration, steps)
    # Exact SE(2) integration: even 4 steps per turn land back on the start.
    assert abs(state.x) < 1e-9 and abs(state.y) < 1e-9
    assert abs(math.remainder(state.yaw, 2 * math.pi)) < 1e-9
    assert (state.vx, state.vy, state.wz) == pytest.approx((0.4, 0.1, wz))


def test_odometry_quarter_circle_lands_where_geometry_says():
    geometry = MecanumGeometry()
    odometry = WheelOdometry(geometry)
    v, wz = 0.5, 0.5  # radius 1 m
    state = drive(odometry, geometry, (v, 0.0, wz), math.pi / 2 / wz, 3)
    assert (state.x, state.y, state.yaw) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-9)


def test_odometry_rejects_bad_samples_and_keeps_the_pose():
    geometry = MecanumGeometry()
    odometry = WheelOdometry(geometry)
    assert odometry.update(np.zeros(4), 0.0) is not None
    assert odometry.update(np.full(4, 1.0), 1.0).x == pytest.approx(0.05)
    assert odometry.update([math.nan, 0, 0, 0], 2.0) is None
    assert odometry.update(np.full(4, 2.0), math.inf) is None
    assert odometry.update(np.zeros(3), 2.0) is None
    assert odometry.rejected == 3
    assert odometry.update(np.full(4, 5.0), 1.0) is None  # repeated stamp: ignored, not counted
    assert odometry.rejected == 3
    assert odometry.update(np.full(4, 9.0), 0.5) is None  # time backwards: re-anchored, counted
    assert odometry.rejected == 4
    assert odometry.state.x == pytest.approx(0.05)
    state = odometry.update(np.full(4, 10.0), 1.5)  # one more rad from the re-anchored sample
    assert state.x == pytest.approx(0.10)


def test_odometry_reset_puts_the_pose_and_forgets_the_last_sample():
    geometry = MecanumGeometry()
    odometry = WheelOdometry(geometry)
    drive(odometry, geometry, (0.3, 0.0, 0.0), 1.0, 5)
    odometry.reset(1.0, 2.0, math.pi / 2)
    assert odometry.update(np.full(4, 100.0), 5.0).x == 1.0  # first sample after a reset: no jump
    state = odometry.update(np.full(4, 101.0), 6.0)
    assert (state.x, state.y, state.yaw) == pytest.approx((1.0, 2.05, math.pi / 2))


@given(twists, twists, st.sampled_from([0.0, -1.0, math.nan]))
def test_without_limits_the_target_is_taken_whatever_the_step(target, current, dt):
    """Two commands in one instant of a clock standing still (sim time) are followed too."""
    np.testing.assert_array_equal(limit_body_acceleration(target, current, dt, 0.0, 0.0), target)


STALL, DAMPING, LIMIT = 3.6, 3.6 / (4.0 * math.pi), 0.9  # the Table 4.2 drive at the wheel


@settings(derandomize=True, deadline=None, max_examples=300)
@given(st.floats(-16.0, 16.0), st.floats(-2.0, 2.0), st.floats(0.5, 2.0), st.floats(0.5, 2.0))
def test_the_current_limit_only_brings_a_duty_nearer_to_zero_even_with_constants_set_wrong(
        speed, duty, stall_factor, damping_factor):
    """Clipped into the current limit's duties a speed loop's duty keeps its sign and never grows,
    with the constants right or set anywhere from half to twice the true ones; with them right, a
    duty it had to clip asks exactly the limit of the motor (or it is 0 or full duty)."""
    limit = CurrentLimit(STALL * stall_factor, DAMPING * damping_factor, LIMIT)
    low, high = limit.duty_interval(speed)
    clipped = float(np.clip(duty, low, high))
    assert low <= 0.0 <= high and low >= -1.0 and high <= 1.0
    assert abs(clipped) <= abs(duty) and clipped * duty >= 0.0
    low, high = CurrentLimit(STALL, DAMPING, LIMIT).duty_interval(speed)
    clipped = float(np.clip(duty, low, high))
    if clipped != duty and clipped not in (0.0, -1.0, 1.0):
        assert abs(STALL * clipped - DAMPING * speed) == pytest.approx(LIMIT)
    # beyond the limit only at duty 0: the back-EMF brake of a wheel turning faster the other way
    assert STALL * high - DAMPING * speed <= LIMIT + 1e-9 or high == 0.0
    assert STALL * low - DAMPING * speed >= -LIMIT - 1e-9 or low == 0.0


def test_bad_motor_constants_are_refused_by_name():
    for name, values in (('stall_torque', (0.0, 1.0, 1.0)), ('damping', (1.0, math.nan, 1.0)),
                         ('max_torque', (1.0, 1.0, -0.9))):
        with pytest.raises(ValueError, match=name):
            CurrentLimit(*values)
