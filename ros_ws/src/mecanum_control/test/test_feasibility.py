"""Feasibility: the whole trajectory against the wheel speed and the motor's moment, before it starts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_control.evaluation import OFF_CENTRE_RIDER, drive_of
from mecanum_control.feasibility import Limits, check
from mecanum_control.trajectories import BUILTIN, builtin
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics
from mecanum_dynamics_sim.params import VehicleParams

LIMITS = Limits.of_motor()
EMPTY = InverseDynamics(VehicleParams())
HEAVY = InverseDynamics(VehicleParams(payload=OFF_CENTRE_RIDER))


@pytest.mark.parametrize('name', BUILTIN)
def test_every_builtin_is_feasible_at_its_own_speed_even_with_the_heavy_rider(name):
    report = check(builtin(name), HEAVY, LIMITS)
    assert report.ok, report.message()


def test_a_too_fast_circle_is_refused_naming_the_wheel_time_and_excess():
    report = check(builtin('circle', 1.6), EMPTY, LIMITS)
    assert not report.ok
    text = report.message()
    assert text.startswith('infeasible: wheel speed') and ' on ' in text and 'at t = ' in text and '%' in text


def test_a_fast_heavy_start_is_refused_for_its_moment_while_the_empty_vehicle_may_go():
    fast = builtin('lateral_arc', 1.8)
    assert check(fast, EMPTY, LIMITS).ok
    report = check(fast, HEAVY, LIMITS)
    assert [v.quantity for v in report.violations] == ['wheel moment'], report.message()


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.sampled_from(BUILTIN), st.floats(0.3, 3.0))
def test_speed_verdict_follows_the_peak_wheel_speed(name, speed):
    report = check(builtin(name, speed), EMPTY, LIMITS)
    speed_refused = any(v.quantity == 'wheel speed' for v in report.violations)
    assert speed_refused == (report.peak_wheel_speed > LIMITS.max_wheel_speed)
    # the peak grows with the speed factor: a slower run of the same trajectory needs less
    assert check(builtin(name, speed / 2), EMPTY, LIMITS).peak_wheel_speed < report.peak_wheel_speed


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(0.05, 100.0), st.floats(0.01, 10.0))
def test_the_limits_are_those_of_the_motor_the_follower_declares(stall_torque, damping):
    """trajectory_follower checked every run against the kit's motor whatever motor_stall_torque and
    motor_damping said: a weaker drive was sent what it cannot follow."""
    values = {'pid_kp': 0.02, 'pid_ki': 2.0, 'motor_stall_torque': stall_torque, 'motor_damping': damping}
    limits, loop = drive_of(values)
    assert limits.max_wheel_speed == pytest.approx(0.9 * stall_torque / damping, rel=1e-9)
    at_rest = limits.available_moments(np.ones(4), np.zeros(4))
    np.testing.assert_allclose(at_rest, min(stall_torque, limits.motor.max_torque), rtol=1e-9)
    assert (loop.kp, loop.ki) == (0.02, 2.0)
    assert (loop.stall_torque, loop.damping) == pytest.approx((stall_torque, damping), rel=1e-9)
