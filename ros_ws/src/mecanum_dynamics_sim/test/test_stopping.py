"""The stop of the simulated vehicle: kinematics_node's profile through the speed PIDs, motors and
dynamics, for the 20 kg platform and with a 100 kg rider. Before the PID's integral was kept from
pushing against its set point, a step to zero from 0.47 m/s reversed to -0.23 m/s (2 cm back) and
with a rider even the profile reversed 4 cm."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim.stopping import measure_stop, rider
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
