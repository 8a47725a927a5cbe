"""The pure parts: excitation signals, the differentiating filter, the regressor against the model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mecanum_calibration.excitation import multisine, prbs
from mecanum_calibration.regressor import Signals, parameter_names, regressor
from mecanum_calibration.signals import derivatives, excitation_cutoff, zoh_average
from mecanum_dynamics_sim import Body, MotorParams, VehicleParams
from mecanum_dynamics_sim.suggested import SuggestedModel
from mecanum_kinematics import MecanumGeometry


@given(st.floats(0.05, 1.0), st.floats(0.0, 1.0), st.floats(0.5, 5.0), st.integers(0, 1000))
def test_multisine_keeps_its_peak_and_its_power_inside_the_band(amplitude, low, width, seed):
    band = (low, low + width)
    signal = multisine(amplitude, band, 20.0, 100.0, seed=seed)
    assert signal.shape == (2000, 4)
    np.testing.assert_allclose(np.abs(signal).max(axis=0), amplitude)
    power = np.abs(np.fft.rfft(signal, axis=0)) ** 2
    freqs = np.fft.rfftfreq(2000, 0.01)
    outside = (freqs < band[0] - 1e-9) | (freqs > band[1] + 1e-9)
    assert power[outside].sum() < 1e-12 * power.sum()
    # the same seed gives the same signal, the channels differ
    np.testing.assert_array_equal(signal, multisine(amplitude, band, 20.0, 100.0, seed=seed))
    assert not np.allclose(signal[:, 0], signal[:, 1])


def test_prbs_is_two_valued_and_held_per_bit():
    signal = prbs(0.3, (0.0, 2.0), 10.0, 100.0, seed=4)
    assert set(np.unique(signal)) == {-0.3, 0.3}
    assert np.all(signal[::50] == signal[49::50])  # 50 samples = 1 / 2 Hz per bit


@pytest.mark.parametrize('bad', [dict(amplitude=0.0), dict(band=(2.0, 1.0)), dict(band=(0.0, 80.0)),
                                 dict(duration=math.nan), dict(band=(0.01, 0.02))])
def test_bad_excitation_settings_are_refused(bad):
    args = dict(amplitude=0.2, band=(0.1, 2.0), duration=10.0, rate=100.0) | bad
    with pytest.raises(ValueError):
        multisine(**args)


def test_the_filter_recovers_speed_and_acceleration_from_quantised_counts():
    rate, step = 100.0, 2 * math.pi / 3072
    t = np.arange(3000) / rate
    true = 3.0 * np.sin(2 * math.pi * 0.4 * t)[:, None] * np.ones(4)
    angle = np.cumsum(true, axis=0) / rate
    counts = np.floor(angle / step) * step
    speed, accel = derivatives(counts, 1.0, rate)
    inner = slice(300, -300)
    naive = np.gradient(np.gradient(counts, 1 / rate, axis=0), 1 / rate, axis=0)
    true_accel = np.gradient(true, 1 / rate, axis=0)
    assert np.abs(speed - true)[inner].max() < 0.02 * 3.0
    assert np.abs(accel - true_accel)[inner].max() < 0.05 * np.abs(true_accel).max()
    assert np.abs(naive - true_accel)[inner].max() > np.abs(true_accel).max()  # raw differences: noise


def test_cutoff_follows_the_excitation_band():
    slow = multisine(0.2, (0.05, 0.6), 60.0, 100.0)
    fast = multisine(0.2, (0.05, 3.0), 60.0, 100.0)
    assert 2.2 <= excitation_cutoff(slow, 100.0) <= 2.6  # 4 times the band: its speed products pass
    assert 11.0 <= excitation_cutoff(fast, 100.0) <= 13.0


def test_held_commands_are_averaged_over_each_sample():
    t = np.arange(5) * 0.01
    commands_t = np.array([0.0, 0.02])
    commands = np.array([[1.0] * 4, [3.0] * 4])
    out = zoh_average(commands_t, commands, t)[:, 0]
    # sample 0 covers [-5, 5] ms: half before the first command (0), half at 1
    np.testing.assert_allclose(out, [0.5, 1.0, 2.0, 3.0, 3.0])


@given(st.floats(20.0, 150.0), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.5, 8.0),
       st.integers(0, 100))
def test_the_regressor_with_the_true_parameters_is_the_suggested_model(mass, cx, cy, inertia, seed):
    """Phi(theta_true) = rhs to round-off on states and duties the model itself produced."""
    vehicle = VehicleParams(payload=Body(mass, cx, cy, inertia))
    motor = MotorParams(resistance=2.5)
    model = SuggestedModel(vehicle)
    rng = np.random.default_rng(seed)
    twist = rng.normal(size=(30, 3))
    duty = rng.uniform(-0.3, 0.3, (30, 4))
    speeds = twist @ model.wheel_rates.T
    moments = motor.stall_torque * duty - motor.damping * speeds
    accel = model.body_acceleration(twist, moments) @ model.wheel_rates.T
    phi, rhs = regressor(Signals(100.0, 5.0, speeds, accel, duty, 'duty'), MecanumGeometry())
    mp = model.mass_properties
    theta = dict(mass=mp.mass, first_moment_x=mp.first_moment[0], first_moment_y=mp.first_moment[1],
                 yaw_inertia_origin=mp.yaw_inertia_at_origin, wheel_inertia=mp.wheel_inertia,
                 motor_gain=motor.stall_torque)
    theta |= {f'damping_{w}': motor.damping for w in ('FL', 'FR', 'RL', 'RR')}
    vector = np.array([theta.get(n, 0.0) for n in parameter_names('duty')])  # no dry friction here
    scale = np.abs(phi * vector).max()
    assert np.abs(phi @ vector - rhs).max() < 1e-10 * scale
