"""The physical parameter ranges: no value they accept can make a non-finite or over-limit wheel
command (the pure core kinematics_node runs), and every value outside them is refused by name."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mecanum_kinematics import (
    PARAMETER_RANGES,
    MecanumGeometry,
    UncontrollableGeometryError,
    check_ranges,
)
from mecanum_kinematics.command import CommandCore, CommandLimits, StopLimits


def accepted(name):
    """Every value of the parameter's range, its ends included."""
    bounds = PARAMETER_RANGES[name]
    return st.floats(bounds.low, bounds.high) | st.sampled_from([bounds.low, bounds.high])


parameters = st.fixed_dictionaries({
    name: st.lists(accepted(name), min_size=4, max_size=4) if PARAMETER_RANGES[name].per_element
    else accepted(name) for name in PARAMETER_RANGES})


def command(limits, draw):
    """A cmd_vel the node accepts: finite, within max_command_linear and max_command_angular."""
    speed = draw(st.floats(0.0, limits['max_command_linear']))
    heading = draw(st.floats(-math.pi, math.pi))
    yaw_rate = draw(st.floats(-limits['max_command_angular'], limits['max_command_angular']))
    return np.array([speed * math.cos(heading), speed * math.sin(heading), yaw_rate])


@given(parameters, st.data())
def test_no_accepted_parameter_value_makes_a_non_finite_or_over_limit_wheel_command(limits, data):
    check_ranges(limits)  # the strategy only draws what the node accepts
    try:
        geometry = MecanumGeometry(limits['wheel_radius'], limits['half_track'], limits['rho_front'],
                                   limits['rho_rear'], tuple(limits['roller_angles']))
    except UncontrollableGeometryError:
        assume(False)  # refused by the node too (rho_front = rho_rear = 0: wheels on one line)
    stop = StopLimits(*(limits[n] for n in ('stop_decel', 'stop_angular_decel', 'stop_jerk',
                                             'stop_angular_jerk')))
    e_stop = StopLimits(*(limits[n] for n in ('e_stop_decel', 'e_stop_angular_decel', 'e_stop_jerk',
                                               'e_stop_angular_jerk')))
    core = CommandCore(geometry, CommandLimits(
        max_command_linear=limits['max_command_linear'], max_command_angular=limits['max_command_angular'],
        cmd_timeout=limits['cmd_timeout'], max_linear_accel=limits['max_linear_accel'],
        max_angular_accel=limits['max_angular_accel'], max_linear_jerk=limits['max_linear_jerk'],
        max_angular_jerk=limits['max_angular_jerk'], max_wheel_speed=limits['max_wheel_speed'],
        stop=stop, e_stop=e_stop))
    period, now = 1.0 / limits['publish_rate'], 0.0
    for k in range(8):  # a few commands, each step from the twist the previous one gave, then a stop
        now += data.draw(st.floats(0.0, 2.0 * period))  # the core caps a step at two periods
        if k < 5:
            vx, vy, wz = command(limits, data.draw)
            assert core.command((vx, vy, 0.0, 0.0, 0.0, wz), now) is None
        else:
            core.command((0.0,) * 6, now)
        wheels = np.array(core.step(now, period))
        assert np.all(np.isfinite(wheels)) and np.all(np.isfinite(core.current))
        assert np.max(np.abs(wheels)) <= limits['max_wheel_speed'] * (1.0 + 1e-12)


@pytest.mark.parametrize('name', sorted(PARAMETER_RANGES))
@given(data=st.data())
def test_every_value_outside_a_range_is_refused_by_name(name, data):
    bounds = PARAMETER_RANGES[name]
    bad = data.draw(st.sampled_from([math.nan, math.inf, -math.inf, 1e-320, -1e-320, 1e300, -1e300])
                    | st.floats(max_value=bounds.low, exclude_max=True)
                    | st.floats(min_value=bounds.high, exclude_min=True))
    assume(not bounds.low <= bad <= bounds.high)
    value = [0.8, bad, 0.8, 0.8] if bounds.per_element else bad
    with pytest.raises(ValueError, match=name):
        check_ranges({name: value})


@pytest.mark.parametrize('value', ['0.05', True, None, [0.05]])
def test_a_value_that_is_no_number_is_refused(value):
    with pytest.raises(ValueError, match='wheel_radius'):
        check_ranges({'wheel_radius': value})
