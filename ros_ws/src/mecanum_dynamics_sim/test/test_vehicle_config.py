"""vehicle_config: sim_node's vehicle parameters (and the emulator's --params-file) as one mapping."""

from __future__ import annotations

import math

import pytest

from mecanum_dynamics_sim import Body, MotorParams, VehicleParams
from mecanum_dynamics_sim.vehicle_config import VEHICLE_DEFAULTS, VEHICLE_RANGES, vehicle_setup


def test_no_parameters_is_the_table_4_2_vehicle_on_flat_ground():
    setup = vehicle_setup({})
    table = VehicleParams().mass_properties
    assert setup.loaded == table
    rated = MotorParams()  # through its wheel constants G_u, G_e: equal to round-off
    motor = (setup.motor.stall_torque, setup.motor.damping)
    assert motor == pytest.approx((rated.stall_torque, rated.damping), rel=1e-12)
    assert setup.slope.angle == 0.0
    assert setup.vehicle.geometry == VehicleParams().geometry


def test_every_default_lies_in_its_range():
    assert set(VEHICLE_DEFAULTS) == set(VEHICLE_RANGES)
    for name, value in VEHICLE_DEFAULTS.items():
        VEHICLE_RANGES[name].check(name, value)


def test_payload_combines_by_the_parallel_axis_theorem():
    rider = Body(80.0, x=0.06, y=-0.04, yaw_inertia=4.0)
    setup = vehicle_setup({'payload_mass': 80.0, 'payload_x': 0.06, 'payload_y': -0.04,
                           'payload_yaw_inertia': 4.0})
    whole = VehicleParams().mass_properties.with_payload(rider)
    assert setup.loaded == whole
    assert whole.mass == pytest.approx(80.0 + VehicleParams().mass_properties.mass)
    assert whole.com_x == pytest.approx(80.0 * 0.06 / whole.mass)


def test_a_mass_property_given_wins_and_one_left_follows_m0_and_m1():
    setup = vehicle_setup({'m0': 40.0, 'com_x': 0.02, 'yaw_inertia': 3.5})
    heavy = VehicleParams(m0=40.0).mass_properties
    assert setup.unloaded.mass == pytest.approx(heavy.mass)  # from m0 + 4 m1, not Table 4.2's 21.2 kg
    assert (setup.unloaded.com_x, setup.unloaded.yaw_inertia) == (0.02, 3.5)


def test_losses_motor_and_slope_reach_the_simulator_values():
    setup = vehicle_setup({'viscous_friction': [0.02], 'dry_friction': [0.03, 0.045, 0.05, 0.035],
                           'motor_stall_torque': 2.5, 'motor_damping': 0.3, 'slope_angle': 9.0})
    assert setup.vehicle.viscous_friction == (0.02,) * 4
    assert setup.vehicle.dry_friction == (0.03, 0.045, 0.05, 0.035)
    assert setup.motor.stall_torque == pytest.approx(2.5) and setup.motor.damping == pytest.approx(0.3)
    assert setup.slope.angle == pytest.approx(math.radians(9.0))


def test_rotor_inertia_stays_in_the_wheel_inertia_with_a_payload():
    setup = vehicle_setup({'payload_mass': 50.0})
    motor = MotorParams(rotor_inertia=1e-6)
    with_rotor = type(setup)(setup.vehicle, motor, setup.unloaded, setup.payload, setup.slope)
    expected = setup.loaded.wheel_inertia + motor.reflected_inertia
    assert with_rotor.loaded.wheel_inertia == pytest.approx(expected)


@pytest.mark.parametrize('values, named', [
    ({'payload_mass': -1.0}, 'payload_mass'), ({'mass': float('nan')}, 'mass'),
    ({'dry_friction': [0.1, 0.1]}, 'dry_friction'), ({'slope_angle': 45.0}, 'slope_angle'),
    ({'viscous_friction': [0.1, -0.1, 0.1, 0.1]}, 'viscous_friction'), ({'m0': 'heavy'}, 'm0'),
])
def test_a_value_out_of_range_is_refused_by_name(values, named):
    with pytest.raises(ValueError, match=named):
        vehicle_setup(values)


def test_names_it_does_not_know_are_left_to_the_caller():
    assert vehicle_setup({'pid_kp': 1.0, 'publish_rate': 50.0}).loaded == VehicleParams().mass_properties
