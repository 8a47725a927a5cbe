"""DC motor model: the Table 4.2 ratings and the sec. 4.4 relation as oracles."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mecanum_dynamics_sim.motor import RPM, MotorParams

MOTOR = MotorParams()


def test_defaults_are_the_ratings_derivation():
    assert MotorParams.from_ratings() == MOTOR
    assert MOTOR.gear_ratio == 64.0
    assert MOTOR.voltage == 12.0


def test_no_load_speed_is_120_rpm_at_the_wheel():
    assert MOTOR.no_load_speed == pytest.approx(120 * RPM, rel=1e-12)
    assert MOTOR.torque(1.0, MOTOR.no_load_speed) == pytest.approx(0.0, abs=1e-12)
    # Half the voltage, half the no-load speed (back-EMF linear in speed).
    assert MOTOR.torque(0.5, MOTOR.no_load_speed / 2) == pytest.approx(0.0, abs=1e-12)


def test_maximum_mechanical_power_is_17_w_at_half_speed():
    unlimited = MotorParams(max_torque=1e3)
    speeds = np.linspace(0.0, unlimited.no_load_speed, 2001)
    shaft_power = (unlimited.torque_constant * unlimited.current(1.0, speeds)
                   * unlimited.gear_ratio * speeds)  # k_t i omega_m, before the gearbox
    assert shaft_power.max() == pytest.approx(17.0, rel=1e-6)
    assert speeds[np.argmax(shaft_power)] == pytest.approx(unlimited.no_load_speed / 2, rel=1e-3)


def test_rated_point_matches_section_4_4():
    # At the thesis's largest moment 0.9 N m and full voltage the wheel turns at 90 rpm (the
    # thesis measured "around 90 rev/min") and the motor draws the rated 17 W: not fitted, derived.
    speed = MOTOR.steady_speed(1.0, 0.9)
    assert speed / RPM == pytest.approx(90.0, rel=1e-12)
    assert MOTOR.torque(1.0, speed) == pytest.approx(0.9, rel=1e-12)
    power = float(MOTOR.electric_power(1.0, speed))
    assert power == pytest.approx(17.0, rel=1e-12)
    # rpm = 60/(2 pi) * eta P / M, with eta the overall efficiency M omega / P.
    overall = 0.9 * speed / power
    assert 60 / (2 * math.pi) * overall * power / 0.9 == pytest.approx(90.0, rel=1e-12)
    assert overall == pytest.approx(MOTOR.efficiency * 0.75, rel=1e-12)


def test_torque_saturates_at_the_current_limit():
    assert MOTOR.torque(1.0, 0.0) == pytest.approx(0.9)
    assert MOTOR.torque(-1.0, 0.0) == pytest.approx(-0.9)
    assert MOTOR.stall_torque == pytest.approx(3.6, abs=0.01)
    strong = MotorParams(max_torque=10.0)
    assert strong.torque(1.0, 0.0) == pytest.approx(strong.stall_torque)
    # Duty beyond [-1, 1] is clipped: never more than the supply voltage.
    assert strong.torque(3.0, 0.0) == pytest.approx(strong.stall_torque)


@given(duty=st.floats(-1.0, 1.0), speed=st.floats(-20.0, 20.0))
def test_torque_is_linear_in_duty_and_speed_inside_the_limit(duty, speed):
    unlimited = MotorParams(max_torque=1e6)
    expected = unlimited.stall_torque * duty - unlimited.damping * speed
    assert float(unlimited.torque(duty, speed)) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@given(duty=st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4),
       speed=st.lists(st.floats(-30.0, 30.0), min_size=4, max_size=4))
def test_float_path_equals_the_array_path(duty, speed):
    np.testing.assert_allclose(MOTOR.torque_floats(duty, speed), MOTOR.torque(duty, speed),
                               rtol=1e-12, atol=1e-12)


@given(duty=st.floats(0.01, 1.0), fraction=st.floats(0.0, 1.0))
def test_motoring_never_makes_energy(duty, fraction):
    speed = fraction * duty * MOTOR.no_load_speed
    mechanical = float(MOTOR.torque(duty, speed)) * speed
    electric = float(MOTOR.electric_power(duty, speed))
    assert -1e-12 <= mechanical <= electric + 1e-12  # at no-load speed the moment rounds to +-1e-16


def test_vectorised_over_four_wheels():
    torques = MOTOR.torque([1.0, -1.0, 0.5, 0.0], [0.0, 0.0, MOTOR.no_load_speed / 2, 1.0])
    np.testing.assert_allclose(torques, [0.9, -0.9, 0.0, -MOTOR.damping], atol=1e-12)


def test_reflected_rotor_inertia():
    assert MOTOR.reflected_inertia == 0.0
    assert MotorParams(rotor_inertia=1e-7).reflected_inertia == pytest.approx(64 ** 2 * 1e-7)


@pytest.mark.parametrize('field', ['voltage', 'resistance', 'gear_ratio', 'efficiency', 'max_torque'])
@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan, math.inf])
def test_bad_parameters_are_refused(field, bad):
    with pytest.raises(ValueError):
        MotorParams(**{field: bad})


def test_efficiency_above_one_is_refused():
    with pytest.raises(ValueError):
        MotorParams(efficiency=1.2)


@given(st.floats(0.05, 50.0), st.floats(1e-3, 10.0))
def test_the_identified_wheel_constants_are_the_motor_they_build(stall, damping):
    """sim_node's motor_stall_torque (G_u) and motor_damping (G_e): M = G_u u - G_e w (unlimited)."""
    motor = MotorParams(max_torque=1e6).with_wheel_constants(stall, damping)
    assert motor.stall_torque == pytest.approx(stall, rel=1e-9)
    assert motor.damping == pytest.approx(damping, rel=1e-9)
    for duty, speed in ((1.0, 0.0), (0.3, 2.0), (-0.5, -1.0)):
        assert motor.torque(duty, speed) == pytest.approx(stall * duty - damping * speed, rel=1e-9, abs=1e-9)
    assert MOTOR.with_wheel_constants(MOTOR.stall_torque, MOTOR.damping).torque(0.4, 3.0) == pytest.approx(
        MOTOR.torque(0.4, 3.0), rel=1e-12)
