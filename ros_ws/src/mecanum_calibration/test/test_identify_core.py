"""The identification core on runs that push the motors into their current limit."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from calibration_runs import HIDDEN_MOTOR, HIDDEN_VEHICLE, RATE, record_run

from mecanum_calibration.bag_input import Recording
from mecanum_calibration.calibration import estimates, sim_parameters
from mecanum_calibration.excitation import multisine
from mecanum_calibration.identify import IdentificationError, Options, identify
from mecanum_calibration.pipeline import prepare
from mecanum_kinematics import MecanumGeometry

pytestmark = pytest.mark.slow

KNOWN = {'mass': HIDDEN_VEHICLE.mass, 'wheel_inertia': float(HIDDEN_VEHICLE.J1)}


@pytest.fixture(scope='module')
def saturating():
    """Peak duty 0.9 up to 1.5 Hz: about a third of the samples have a motor at its 0.9 N m limit."""
    run = record_run(multisine(0.9, (0.03, 1.5), 40.0, RATE, seed=21), seed=6)
    recording = Recording(run.t, run.angles, 'duty', run.t, run.duty, None, None, Counter())
    return prepare(recording)


def _fit(prepared, **options):
    return identify(prepared.signals, MecanumGeometry(), KNOWN, Options(**options))


def test_samples_at_the_current_limit_are_left_out_and_counted(saturating):
    fit = _fit(saturating)
    assert fit.excluded_at_limit > 0.2 * fit.samples_total
    params = sim_parameters(estimates(fit))
    truth = HIDDEN_VEHICLE.mass_properties
    assert abs(params['com_x'] - truth.com_x) < 0.01 and abs(params['com_y'] - truth.com_y) < 0.01
    assert params['motor_stall_torque'] == pytest.approx(HIDDEN_MOTOR.stall_torque, rel=0.05)
    total = np.array(params['viscous_friction']) + params['motor_damping']
    wanted = HIDDEN_MOTOR.damping + np.asarray(HIDDEN_VEHICLE.viscous_friction)
    np.testing.assert_allclose(total, wanted, rtol=0.05)


def test_fitting_through_the_limit_would_bias_the_motor_gain(saturating):
    """The reason for the exclusion: with the limit ignored the gain comes out wrong."""
    blind = sim_parameters(estimates(_fit(saturating, max_torque=1e6)))
    gain = blind.get('motor_stall_torque', 0.0)
    assert abs(gain / HIDDEN_MOTOR.stall_torque - 1.0) > 0.1


def test_a_duty_run_without_mass_or_motor_gain_is_refused(saturating):
    with pytest.raises(IdentificationError, match='common scale'):
        identify(saturating.signals, MecanumGeometry(), {'wheel_inertia': 1e-3})
