"""Recorded runs shared by the identification tests (generated once per session: each is a
DrivenVehicle simulation of tens of seconds)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # calibration_runs, the shared generator

from calibration_runs import RATE, record_run, write_run_bag

from mecanum_calibration.excitation import multisine


@pytest.fixture(scope='session')
def fit_run():
    """60 s of independent multisine duty per wheel, 0.03-1.5 Hz, peak 0.5 (rarely at the limit)."""
    return record_run(multisine(0.5, (0.03, 1.5), 60.0, RATE, seed=3), seed=1)


@pytest.fixture(scope='session')
def other_run():
    """A second, different run: 30 s, 0.05-0.8 Hz, peak 0.25, other phases and noise."""
    return record_run(multisine(0.25, (0.05, 0.8), 30.0, RATE, seed=11), seed=2)


@pytest.fixture(scope='session')
def forward_run():
    """15 s of the same duty on all four wheels: straight forward and back, no yaw commanded. Short:
    the rider's offset alone yaws the vehicle a little (5 mrad/s rms), and over 30 s that is just
    enough to determine the yaw inertia to 2 %."""
    one = multisine(0.28, (0.03, 0.6), 15.0, RATE, channels=1, seed=5)
    return record_run(np.repeat(one, 4, axis=1), seed=3)


@pytest.fixture(scope='session')
def bags(tmp_path_factory, fit_run, other_run):
    root = tmp_path_factory.mktemp('calibration_bags')
    return {'fit': write_run_bag(root / 'fit', fit_run), 'other': write_run_bag(root / 'other', other_run)}
