"""Ramps: gravity on an inclined plane for the four-wheeled models and the wheelchair.

Oracles: the work of the wheel moments equals the change of kinetic plus potential energy (losses
off), the least-norm holding moments keep the vehicle still, and the closed form m g sin(a) R / 4 per
wheel for a vehicle facing uphill with its centre of mass in the middle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mecanum_dynamics_sim import VehicleParams, WheelchairParams, simulate, thesis_ramp
from mecanum_dynamics_sim.motor import MotorParams
from mecanum_dynamics_sim.params import GRAVITY, Body, MassProperties, Slope
from mecanum_dynamics_sim.ramp import THESIS_RIDER, holding_moments, ramp_report, steepest_holdable_deg
from mecanum_dynamics_sim.scenarios import SCENARIOS
from mecanum_dynamics_sim.state import VehicleState

random_mass = st.builds(
    MassProperties, mass=st.floats(5.0, 150.0), yaw_inertia=st.floats(0.1, 20.0),
    wheel_inertia=st.floats(1e-4, 1e-2), com_x=st.floats(-0.2, 0.2), com_y=st.floats(-0.2, 0.2))
random_slope = st.builds(Slope, angle=st.floats(0.02, 0.4), direction=st.floats(-math.pi, math.pi))
moments4 = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)


def energy_gap(traj) -> float:
    """|work - (T + V - T0 - V0)| over the run, relative to the largest of the three terms."""
    change = traj.kinetic_energy + traj.potential_energy
    change = change - change[0]
    lifted = traj.potential_energy - traj.potential_energy[0]
    scale = max(np.max(np.abs(traj.work)), np.max(np.abs(lifted)), 1.0)
    return float(np.max(np.abs(change - traj.work)) / scale)


@pytest.mark.parametrize(('model', 'method'), [('suggested', 'rk4'), ('suggested', 'adaptive'),
                                               ('suggested_kkt', 'rk4'), ('approximation_rotated', 'rk4')])
@settings(max_examples=3, suppress_health_check=[HealthCheck.too_slow])
@given(mass=random_mass, slope=random_slope, moments=moments4)
def test_work_of_the_moments_is_the_change_of_kinetic_plus_potential_energy(model, method, mass, slope,
                                                                            moments):
    traj = simulate(VehicleParams(), thesis_ramp(moments, 0.5), 2.0, model=model, method=method,
                    mass_properties=mass, slope=slope)
    assert np.ptp(traj.potential_energy) > 1e-3  # the slope matters in this run
    assert energy_gap(traj) <= 1e-9


@settings(max_examples=8)
@given(slope=random_slope, moments=st.lists(st.floats(-20.0, 20.0), min_size=2, max_size=2),
       rho=st.floats(-0.2, 0.3))
def test_wheelchair_energy_balance_on_a_slope(slope, moments, rho):
    traj = simulate(WheelchairParams(rho=rho), thesis_ramp(moments, 0.5), 2.0, model='wheelchair',
                    slope=slope)
    assert np.ptp(traj.potential_energy) > 1e-3
    assert energy_gap(traj) <= 1e-9


def test_wheelchair_rolls_down_and_the_flat_run_is_unchanged():
    still = simulate(WheelchairParams(), np.zeros((1001, 2)), 1.0, model='wheelchair',
                     slope=Slope.degrees(9.0))
    assert still.x0[-1] < -0.1 and abs(still.psi[-1]) < 1e-12  # facing uphill it rolls straight back
    flat = simulate(WheelchairParams(), thesis_ramp([1.0, 2.0]), 1.0, model='wheelchair')
    assert np.all(flat.potential_energy == 0.0)


@settings(max_examples=10, suppress_health_check=[HealthCheck.too_slow])
@given(mass=random_mass, slope=random_slope, heading=st.floats(-math.pi, math.pi),
       model=st.sampled_from(['suggested', 'suggested_kkt']))
def test_holding_moments_keep_the_vehicle_still(mass, slope, heading, model):
    params = VehicleParams()
    start = VehicleState(psi=slope.direction + heading)
    moments = holding_moments(params, slope, heading, mass)
    held = simulate(params, np.tile(moments, (2001, 1)), 2.0, model=model, initial_state=start,
                    mass_properties=mass, slope=slope)
    assert np.max(np.hypot(held.x, held.y)) <= 1e-9 and np.max(np.abs(held.psi - start.psi)) <= 1e-9
    loose = simulate(params, np.zeros((2001, 4)), 2.0, model=model, initial_state=start, mass_properties=mass,
                     slope=slope)
    assert loose.potential_energy[-1] < -1e-3  # without the moments it rolls down


def test_holding_moments_facing_uphill_are_m_g_sin_a_r_over_4():
    for payload in (None, THESIS_RIDER):
        params = VehicleParams(payload=payload)
        for degrees in (3.0, 9.0, 15.0):
            per_wheel = params.mass * GRAVITY * math.sin(math.radians(degrees)) * params.wheel_radius / 4
            assert holding_moments(params, Slope.degrees(degrees, 0.7), 0.0) == pytest.approx([per_wheel] * 4)
        steepest = steepest_holdable_deg(params, MotorParams())
        assert steepest == pytest.approx(math.degrees(math.asin(
            4 * 0.9 / (params.wheel_radius * params.mass * GRAVITY))))


def test_the_thesis_ramp_with_a_rider_is_beyond_the_motors():
    empty = ramp_report(VehicleParams())
    loaded = ramp_report(VehicleParams(payload=THESIS_RIDER))
    assert all(case.held for case in empty.cases) and not any(case.held for case in loaded.cases)
    assert max(abs(m) for m in loaded.cases[0].moments) == pytest.approx(2.325, abs=1e-3)
    assert empty.cases[0].climb_speed == pytest.approx(0.557, abs=1e-3)
    # without the 0.9 N m current limit the motors (stall 3.6 N m) would climb slowly
    assert loaded.cases[0].unlimited.climb_speed == pytest.approx(0.223, abs=1e-3)
    assert loaded.cases[0].unlimited.wheel_power == pytest.approx(10.3, abs=0.05)
    assert loaded.steepest_deg == pytest.approx(3.47, abs=0.01)
    assert empty.steepest_deg == pytest.approx(20.26, abs=0.01)
    # a rider off the centre line needs unequal moments to keep the vehicle from yawing
    aside = ramp_report(VehicleParams(payload=Body(100.0, -0.05, 0.03)))
    assert np.ptp(aside.cases[0].moments) > 0.1


def test_ramp_scenario_climbs_empty_and_rolls_back_with_a_rider():
    scenario = SCENARIOS['ramp']
    slope = Slope.degrees(scenario.slope_deg)
    torques = thesis_ramp(scenario.moments, scenario.ramp_time)
    empty = simulate(VehicleParams(), torques, 4.0, slope=slope)
    loaded = simulate(VehicleParams(payload=THESIS_RIDER), torques, 4.0, slope=slope)
    assert scenario.slope_deg == 9.0 and empty.x[-1] > 1.0 and loaded.x[-1] < -1.0


@pytest.mark.parametrize('bad', [-0.1, math.pi / 2, 2.0, float('nan'), float('inf'), 'steep', None])
def test_bad_slope_angles_are_refused(bad):
    with pytest.raises(ValueError, match='slope angle'):
        Slope(bad)


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), 'north'])
def test_bad_slope_directions_are_refused(bad):
    with pytest.raises(ValueError, match='slope direction'):
        Slope(0.1, bad)
