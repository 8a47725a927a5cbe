"""The differentiating filter's cut-off against the regressor's products of speeds.

The Coriolis columns multiply two filtered speeds, so their spectrum reaches twice the excitation
band; a cut-off just above the band (1.5 times, as it was) attenuates those products on one side of
the equation only and biased a sim_node run's yaw inertia 5 % high."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from calibration_runs import HIDDEN_VEHICLE, RATE, record_run
from hypothesis import given
from hypothesis import strategies as st
from scipy.signal import butter, freqz

from mecanum_calibration.bag_input import Recording
from mecanum_calibration.calibration import estimates, sim_parameters
from mecanum_calibration.excitation import multisine
from mecanum_calibration.identify import Options, identify
from mecanum_calibration.pipeline import prepare
from mecanum_calibration.signals import FILTER_ORDER, excitation_cutoff
from mecanum_dynamics_sim import MotorParams
from mecanum_kinematics import MecanumGeometry

MOTOR = MotorParams(resistance=2.6)  # no rotor inertia: the fit's known J1 is then exact


def _zero_phase_gain(frequency: float, cutoff: float, rate: float) -> float:
    b, a = butter(FILTER_ORDER, cutoff / (rate / 2.0))
    _, response = freqz(b, a, worN=[frequency], fs=rate)
    return float(np.abs(response[0]) ** 2)  # forwards and backwards


@given(st.floats(0.0, 0.5), st.floats(0.2, 5.0), st.sampled_from([50.0, 100.0, 200.0]), st.integers(0, 100))
def test_the_cutoff_passes_twice_the_band_where_the_rate_allows(low, width, rate, seed):
    top = low + width
    inputs = multisine(0.3, (low, top), 40.0, rate, seed=seed)
    cutoff = excitation_cutoff(inputs, rate)
    if cutoff < 0.4 * rate:  # not capped by the sample rate
        assert _zero_phase_gain(2.0 * top, cutoff, rate) >= 0.99


@pytest.mark.slow
def test_a_narrow_band_run_gives_unbiased_mass_properties():
    """The system test's excitation (duty peak 0.28, 0.03-0.6 Hz) on exact-resolution encoders."""
    run = record_run(multisine(0.28, (0.03, 0.6), 60.0, RATE, seed=3), motor=MOTOR, noise_counts=0.0)
    prepared = prepare(Recording(run.t, run.angles, 'duty', run.t, run.duty, None, None, Counter()))
    known = {'mass': HIDDEN_VEHICLE.mass, 'wheel_inertia': float(HIDDEN_VEHICLE.J1)}
    found = sim_parameters(estimates(identify(prepared.signals, MecanumGeometry(), known, Options())))
    truth = HIDDEN_VEHICLE.mass_properties
    assert found['yaw_inertia'] == pytest.approx(truth.yaw_inertia, rel=0.02)
    assert abs(found['com_x'] - truth.com_x) < 0.002 and abs(found['com_y'] - truth.com_y) < 0.002
    assert found['motor_stall_torque'] == pytest.approx(MOTOR.stall_torque, rel=0.01)
