"""Speed PID with PID_Beta6 semantics: reaches the set speed, no windup, no derivative kick."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mecanum_dynamics_sim.control import WHEEL_SPEED_SPAN, PidGains, SpeedPID
from mecanum_dynamics_sim.motor import MotorParams

MOTOR = MotorParams()


def run_wheel(pid, targets, inertia=0.0127, load=0.0, steps=300, motor=MOTOR, dt=1e-3):
    """One wheel carrying a quarter of the vehicle (explicit Euler at 1 ms, PID every 10 ms)."""
    speed = np.zeros(pid.n)
    ratio = round(pid.period / dt)
    history = []
    duty = np.zeros(pid.n)
    for k in range(steps * ratio):
        if k % ratio == 0:
            duty = pid.update(targets, speed)
        speed = speed + dt * (motor.torque(duty, speed) - load) / inertia
        history.append(speed.copy())
    return np.array(history), duty


def test_vendor_gains_conversion():
    gains = PidGains.from_vendor(0.31, 0.01, 0.002)
    assert gains.kp == pytest.approx(0.31 / WHEEL_SPEED_SPAN)
    assert gains.ki == pytest.approx(31.0 / WHEEL_SPEED_SPAN)
    assert gains.kd == pytest.approx(0.31 * 0.002 / WHEEL_SPEED_SPAN)
    assert PidGains.from_vendor(1.0, 0.0, 0.0).ki == 0.0


def test_reaches_the_set_speed_against_a_load():
    pid = SpeedPID()
    targets = np.array([5.0, -5.0, 2.0, 8.0])
    history, _ = run_wheel(pid, targets, load=np.array([0.2, -0.2, 0.0, 0.3]), steps=300)
    np.testing.assert_allclose(history[-1], targets, atol=1e-3)  # integral action: no offset
    assert np.max(np.abs(history[-500:] - targets)) < 1e-2


def test_targets_beyond_the_span_are_clamped():
    pid = SpeedPID(speed_limit=10.0)
    pid.update(np.full(4, 100.0), np.full(4, 10.0))
    assert np.all(pid.integral == 0.0)  # error measured against the clamped set point


def test_conditional_integration_prevents_windup():
    pid = SpeedPID()
    wanted = np.full(4, 12.0)  # the loaded wheel cannot get there: the output pegs at +1
    _, duty = run_wheel(pid, wanted, load=0.6, steps=200)
    assert np.all(duty == 1.0)
    frozen = pid.integral.copy()
    run_wheel(pid, wanted, load=0.6, steps=100)
    np.testing.assert_array_equal(pid.integral, frozen)  # no growth while saturated
    # A naive integrator would have kept accumulating the whole time.
    assert frozen[0] < 0.3 * 12.0 * 3.0


def test_recovers_quickly_after_saturation():
    pid = SpeedPID()
    run_wheel(pid, np.full(4, 12.0), load=0.6, steps=200)
    # Now ask for a reachable speed: the output leaves the limit within a few samples.
    speed = np.full(4, 10.0)
    outputs = [pid.update(np.full(4, 5.0), speed)[0] for _ in range(3)]
    assert outputs[0] < 1.0


def test_derivative_on_measurement_has_no_set_point_kick():
    pid = SpeedPID(PidGains(kp=0.0, ki=0.0, kd=0.5))
    speed = np.full(4, 3.0)
    pid.update(np.zeros(4), speed)
    assert np.all(pid.update(np.full(4, 10.0), speed) == 0.0)
    assert np.all(pid.update(np.full(4, 10.0), speed + 0.01) < 0.0)  # reacts to the measurement


def test_gain_change_is_bumpless():
    pid = SpeedPID()
    speed = np.full(4, 2.0)
    for _ in range(5):
        before = pid.update(np.full(4, 3.0), speed)
    pid.set_gains(PidGains(kp=pid.gains.kp, ki=pid.gains.ki * 3.0))
    after = pid.update(np.full(4, 3.0), speed)
    # Only one more sample of integration separates the two outputs.
    np.testing.assert_allclose(after - before, 3.0 * PidGains.from_vendor().ki * 1.0 * 0.01, rtol=1e-9)


@given(target=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4),
       measured=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4))
def test_output_always_within_the_limits(target, measured):
    pid = SpeedPID(PidGains(kp=5.0, ki=50.0, kd=0.1))
    for _ in range(3):
        out = pid.update(target, measured)
        assert np.all(np.abs(out) <= 1.0)


def test_bad_gains_and_periods_are_refused():
    with pytest.raises(ValueError):
        PidGains(kp=-1.0)
    with pytest.raises(ValueError):
        PidGains(kp=math.nan)
    with pytest.raises(ValueError):
        SpeedPID(period=0.0)
    with pytest.raises(ValueError):
        SpeedPID().update(np.zeros(3), np.zeros(3))
