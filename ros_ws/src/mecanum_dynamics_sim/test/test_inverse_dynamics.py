"""Inverse dynamics round trip: the moments it returns, fed forward, give the wanted motion."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mecanum_dynamics_sim.inverse_dynamics import InverseDynamics, inverse_dynamics
from mecanum_dynamics_sim.params import VehicleParams
from mecanum_dynamics_sim.state import VehicleState
from mecanum_dynamics_sim.stepper import VehicleSimulator
from scipy.linalg import null_space

finite = st.floats(-2.0, 2.0)


def world_acceleration(model, state, moments):
    """(xdd, ydd, psidd) from the forward model's body accelerations at ``state``."""
    vxd, vyd, wzd = model.body_acceleration(state.twist, np.asarray(moments))
    c, s = math.cos(state.psi), math.sin(state.psi)
    vx, vy, wz = state.vx, state.vy, state.wz
    return np.array([c * vxd - s * vyd - wz * (s * vx + c * vy),
                     s * vxd + c * vyd + wz * (c * vx - s * vy), wzd])


@settings(max_examples=60, deadline=None)
@given(psi=st.floats(-4, 4), vx=finite, vy=finite, wz=finite, xdd=finite, ydd=finite, psidd=finite,
       rho_front=st.floats(0.05, 0.35), rho_rear=st.floats(0.05, 0.35))
def test_round_trip_through_the_forward_model(psi, vx, vy, wz, xdd, ydd, psidd, rho_front, rho_rear):
    params = VehicleParams(rho_front=rho_front, rho_rear=rho_rear)
    inverse = InverseDynamics(params)
    state = VehicleState(psi=psi, vx=vx, vy=vy, wz=wz)
    moments = inverse.moments(state, xdd, ydd, psidd)
    np.testing.assert_allclose(world_acceleration(inverse.model, state, moments), [xdd, ydd, psidd],
                               atol=1e-9)
    # Least norm: nothing in the null space of J^T (moments that cancel out).
    squeeze = null_space(params.geometry.jacobian.T)
    np.testing.assert_allclose(squeeze.T @ moments, 0.0, atol=1e-9)


def test_least_norm_beats_any_other_solution():
    params = VehicleParams()
    state = VehicleState(vx=0.3, wz=0.5)
    moments = inverse_dynamics(params, state, 0.5, -0.2, 1.0)
    squeeze = null_space(params.geometry.jacobian.T)[:, 0]
    model = InverseDynamics(params).model
    for k in (-0.3, 0.1, 0.7):
        other = moments + k * squeeze
        np.testing.assert_allclose(world_acceleration(model, state, other),
                                   world_acceleration(model, state, moments), atol=1e-9)
        assert np.linalg.norm(other) > np.linalg.norm(moments)


def test_symmetric_vehicle_forward_acceleration_needs_equal_moments():
    params = VehicleParams()
    moments = inverse_dynamics(params, VehicleState(), 1.0, 0.0, 0.0)
    np.testing.assert_allclose(moments, moments[0])
    # Kinetic energy 1/2 (m + 4 J1 / R^2) vx^2 for pure translation: M = (m R / 4 + J1 / R) a.
    expected = params.mass * params.wheel_radius / 4 + params.J1 / params.wheel_radius
    assert moments[0] == pytest.approx(expected, rel=1e-12)


def test_feed_forward_follows_a_wanted_trajectory_in_the_simulator():
    # Wanted: C on a circle of radius 0.5 m at 0.5 rad/s while the body spins at 1 rad/s^2.
    params = VehicleParams(rho_front=0.15, rho_rear=0.25)
    inverse = InverseDynamics(params)
    radius, rate, spin = 0.5, 0.5, 1.0

    def wanted(t):
        return (radius * math.cos(rate * t), radius * math.sin(rate * t), 0.5 * spin * t * t)

    def wanted_acc(t):
        return (-radius * rate ** 2 * math.cos(rate * t), -radius * rate ** 2 * math.sin(rate * t), spin)

    # Start on the trajectory with its velocity (world (0, r w), body frame at psi = 0).
    start = VehicleState(x=radius, vy=radius * rate)
    sim = VehicleSimulator(params, dt=1e-3, initial_state=start)
    state = sim.state
    for _ in range(3000):
        # moments at the mid-step time: a midpoint hold, second order in dt
        state = sim.step(inverse.moments(state, *wanted_acc(state.t + 0.5e-3)))
    x, y, psi = wanted(state.t)
    assert state.x == pytest.approx(x, abs=5e-4)
    assert state.y == pytest.approx(y, abs=5e-4)
    assert state.psi == pytest.approx(psi, abs=5e-4)


def test_non_finite_wanted_acceleration_is_refused():
    with pytest.raises(ValueError):
        InverseDynamics().body_moments(VehicleState(), [math.nan, 0.0, 0.0])
