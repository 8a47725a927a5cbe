"""The package's public API is importable from its top level, as the README uses it."""

import numpy as np

import mecanum_dynamics_sim
from mecanum_dynamics_sim import VehicleParams, simulate, simulate_batch, thesis_ramp


def test_every_public_name_is_exported():
    for name in mecanum_dynamics_sim.__all__:
        assert getattr(mecanum_dynamics_sim, name) is not None, name


def test_top_level_simulate_and_batch_agree():
    params, ramp = VehicleParams(), thesis_ramp([0.1, 0.1, 0.1, 0.1])
    one = simulate(params, ramp, 0.5)
    batch = simulate_batch(params, lambda t: np.array([ramp(t), ramp(t)]), 0.5)  # two vehicles
    assert one.x[-1] > 0.0
    np.testing.assert_allclose(np.asarray(batch.x)[-1], [one.x[-1]] * 2, rtol=1e-9)
