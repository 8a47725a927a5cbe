"""The stop of the simulated vehicle: kinematics_node's profile through the speed PIDs, motors and
dynamics, for the 20 kg platform and with a 100 kg rider. Before the PID's integral was kept from
pushing against its set point, a step to zero from 0.47 m/s reversed to -0.23 m/s (2 cm back) and
with a rider even the profile reversed 4 cm."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.stopping import measure_stop, rider, stop_figures
from mecanum_kinematics.command import CommandLimits

FULL = 4.0 * math.pi * 0.05  # m/s: 120 rpm wheels
LIMIT = {'profile': CommandLimits().stop.linear_decel, 'e_stop': CommandLimits().e_stop.linear_decel}


@pytest.mark.parametrize('speed', [0.5, FULL])
@pytest.mark.parametrize('payload', [None, rider()], ids=['20kg', 'rider100kg'])
@pytest.mark.parametrize('kind', ['profile', 'e_stop', 'step'])
def test_a_stop_never_reverses_and_brakes_within_the_limit(speed, payload, kind):
    result = measure_stop(speed, kind, payload)
    assert result.speed == pytest.approx(speed, abs=0.01)
    assert result.reverse_travel <= 1e-3
    if kind in LIMIT:
        assert result.peak_decel <= LIMIT[kind] * 1.1
    assert 0.0 < result.distance < 1.0 and result.duration < 3.0


@settings(derandomize=True, deadline=None, max_examples=8)
@given(st.floats(0.05, FULL), st.floats(0.0, 100.0), st.sampled_from(['profile', 'e_stop', 'step']))
def test_no_stop_reverses_whatever_the_speed_and_load(speed, mass, kind):
    result = measure_stop(speed, kind, rider(mass) if mass > 0.0 else None, settle=2.0, after=3.5)
    assert result.reverse_travel <= 1e-3


@settings(derandomize=True, deadline=None, max_examples=40)
@given(st.floats(0.1, 1.0), st.floats(0.3, 3.0), st.one_of(st.just(0.0), st.floats(-0.05, 0.0)),
       st.lists(st.floats(0.001, 0.05), min_size=20, max_size=400))
def test_stop_figures_from_samples_of_any_spacing(speed, decel, end_speed, gaps):
    """A stop at constant deceleration to ``end_speed`` (< 0: then it rolls back at that speed),
    sampled at uneven instants as the emulator's control socket is polled: the figures are those of
    the motion as far as the samples show it (a turn-around between two samples nets out), the
    deceleration a mean over at least 20 ms, so never above the true one."""
    t = np.concatenate(([0.0], np.cumsum(gaps)))
    t_end = (speed - end_speed) / decel
    v = np.where(t < t_end, speed - decel * t, end_speed)
    braking = np.minimum(t, t_end)
    x = speed * braking - decel * braking**2 / 2.0 + end_speed * np.maximum(t - t_end, 0.0)
    result = stop_figures(t, x, v)
    forward = speed**2 / (2.0 * decel)
    assert result.speed == speed
    assert result.peak_decel <= decel * (1.0 + 1e-9)
    assert result.distance - result.reverse_travel == pytest.approx(x[-1], abs=1e-12)
    assert result.distance <= forward + 1e-12 and result.reverse_travel >= 0.0
    if end_speed == 0.0 and t[-1] > t_end:  # the whole stop sampled, no reversal
        assert result.distance == pytest.approx(forward, rel=1e-9) and result.reverse_travel == 0.0
    if t[-1] > t_end + 0.1 and end_speed < -0.001:  # a lasting roll-back is seen, however sparse
        assert result.reverse_travel >= -end_speed * (t[-1] - t_end - 0.05)
    assert result.peak_jerk >= 0.0
