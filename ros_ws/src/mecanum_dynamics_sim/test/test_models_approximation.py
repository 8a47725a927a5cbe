"""Approximation model (sec. 3.4), sec. 3.5's comparison, sec. 4.3.1, wheelchair and parameters."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mecanum_dynamics_sim.approximation import ApproximationModel, approximation_inertia
from mecanum_dynamics_sim.losses import effective_moments
from mecanum_dynamics_sim.params import VehicleParams, WheelchairParams
from mecanum_dynamics_sim.scenarios import SCENARIOS
from mecanum_dynamics_sim.simulate import simulate, thesis_ramp
from mecanum_dynamics_sim.wheelchair import simulate_wheelchair


def run(name, model, params=None, duration=4.0, method='rk4'):
    return simulate(params or VehicleParams(), thesis_ramp(SCENARIOS[name].moments), duration,
                    model=model, method=method)


def test_inertia_matrix_is_3222_with_h1_h2():
    p = VehicleParams()
    m, R, l, rho, J1 = p.mass, p.wheel_radius, p.half_track, p.rho_front, p.J1
    jc = p.J1 * 2 + (p.m0 / 3 + 4 * p.m1) * (l**2 + rho**2)  # (3.204): m1 R^2 + (m0/3 + 4 m1)(l^2 + rho^2)
    h1, h2 = m * R**2 / 8, jc * R**2 / (16 * (l + rho) ** 2)
    n = np.array([[h1 + h2 + J1, -h2, h2, h1 - h2], [-h2, h1 + h2 + J1, h1 - h2, h2],
                  [h2, h1 - h2, h1 + h2 + J1, -h2], [h1 - h2, h2, -h2, h1 + h2 + J1]])
    np.testing.assert_allclose(approximation_inertia(p), n, rtol=1e-12)


def test_pseudo_inverse_is_3199_with_l_plus_rho_not_1_plus_rho():
    p = VehicleParams()
    model = ApproximationModel(p)
    R, l, rho = p.wheel_radius, p.half_track, p.rho_front
    printed = R / 4 * np.array([[1, 1, 1, 1], [-1, 1, 1, -1], [-1, 1, -1, 1]], dtype=float)
    corrected = printed.copy()
    corrected[2] /= l + rho
    np.testing.assert_allclose(model.twist_from_wheels, corrected, rtol=1e-12)
    assert not np.allclose(model.twist_from_wheels[2], printed[2] / (1 + rho))


@pytest.mark.parametrize('name', ['forward', 'backward', 'left', 'right', 'forward_left',
                                  'backward_left', 'forward_right', 'backward_right', 'rotation'])
def test_sec_3_5_translation_or_rotation_gives_identical_results(name):
    sugg = run(name, 'suggested')
    for variant in ('approximation', 'approximation_rotated'):
        approx = run(name, variant)
        for field in ('x', 'y', 'psi', 'vx', 'vy', 'wz'):
            np.testing.assert_allclose(getattr(approx, field), getattr(sugg, field), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(approx.wheel_speeds, sugg.wheel_speeds, rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize('name', ['curve', 'lateral_arc'])
def test_sec_3_5_curve_and_lateral_arc_differ(name):
    sugg = run(name, 'suggested')
    approx = run(name, 'approximation')
    rotated = run(name, 'approximation_rotated')
    for other in (approx, rotated):
        gap = np.hypot(other.x[-1] - sugg.x[-1], other.y[-1] - sugg.y[-1])
        assert gap > 0.1  # metres apart after 4 s
    # the thesis's integration runs off in a straight line: Fig. 4.18 (Yc -27.52 m, Xc 0)
    if name == 'lateral_arc':
        assert abs(approx.x[-1]) < 1e-9 and approx.y[-1] < -5.0
        # the undriven rear wheels turn in the approximation (the thesis's complaint, sec. 4.3.1)
        assert np.all(np.abs(approx.wheel_speeds[-1, 2:]) > 1.0)


def test_approximation_energy_balance():
    for name in ('curve', 'complex'):
        traj = run(name, 'approximation_rotated', VehicleParams(rho_front=0.1, rho_rear=0.3))
        change = traj.kinetic_energy - traj.kinetic_energy[0]
        assert np.max(np.abs(change - traj.work)) <= 1e-8 * np.max(np.abs(traj.work))


@pytest.mark.parametrize(('front', 'rear', 'forward'), [(0.15, 0.25, True), (0.25, 0.15, False),
                                                         (0.1, 0.3, True), (0.3, 0.1, False)])
def test_sec_4_3_1_left_pattern_bends_towards_the_heavier_axle(front, rear, forward):
    traj = run('left', 'suggested', VehicleParams(rho_front=front, rho_rear=rear), duration=3.0)
    assert traj.y[-1] > 0.5  # it goes left
    assert (traj.x[-1] > 0.1) if forward else (traj.x[-1] < -0.1)
    centred = run('left', 'suggested', VehicleParams(), duration=3.0)
    assert abs(centred.x[-1]) < 1e-9 and abs(centred.psi[-1]) < 1e-9


def test_bearing_losses_dissipate_and_balance():
    lossy = VehicleParams(viscous_friction=2e-3, dry_friction=0.02)
    traj = simulate(lossy, thesis_ramp(SCENARIOS['complex'].moments), 2.0, model='suggested')
    free = simulate(VehicleParams(), thesis_ramp(SCENARIOS['complex'].moments), 2.0)
    assert traj.dissipated[-1] > 0.0 and traj.kinetic_energy[-1] < free.kinetic_energy[-1]
    change = traj.kinetic_energy[-1] - traj.kinetic_energy[0]
    assert change == pytest.approx(traj.work[-1] - traj.dissipated[-1], rel=1e-4)


def test_viscous_friction_per_wheel_brakes_each_wheel_by_its_own_coefficient():
    """An identification gives one viscous coefficient per wheel: each wheel loses its own D_i w_i."""
    lossy = VehicleParams(viscous_friction=(0.01, 0.02, 0.03, 0.04), dry_friction=(0.0, 0.1, 0.0, 0.0))
    speeds = np.array([1.0, -2.0, 3.0, 0.0])
    lost = np.zeros(4) - effective_moments(lossy, np.zeros(4), speeds)
    np.testing.assert_allclose(lost, [0.01, -0.04 - 0.1, 0.09, 0.0])
    assert VehicleParams(viscous_friction=0.02).viscous_friction == (0.02,) * 4
    for bad in ((0.1, 0.1), (0.1, -0.1, 0.1, 0.1), (0.1, math.nan, 0.1, 0.1)):
        with pytest.raises(ValueError, match='viscous_friction'):
            VehicleParams(viscous_friction=bad)


def test_vehicle_params_defaults_and_validation():
    p = VehicleParams()
    assert pytest.approx(0.3 * 0.05**2 / 2) == p.J1 and pytest.approx(0.3 * 0.05**2 / 4) == p.J2
    assert pytest.approx(20 / 12 * (4 * 0.18**2 + 0.4**2)) == p.J0
    assert VehicleParams(J0=1.5).J0 == 1.5
    # dataclasses.replace recomputes the formula inertias for the new geometry, keeps given ones
    moved = dataclasses.replace(p, rho_front=0.1, rho_rear=0.1, m1=1.0)
    chassis, wheel = moved.J0, moved.J1
    assert chassis == pytest.approx(20 / 12 * (4 * 0.18**2 + 0.2**2))
    assert wheel == pytest.approx(0.05**2 / 2)
    assert dataclasses.replace(VehicleParams(J0=1.5), rho_front=0.1).J0 == 1.5
    assert p.geometry.half_track == 0.18 and p.mass == pytest.approx(21.2)
    for bad in ({'m0': -1}, {'m0': math.nan}, {'wheel_radius': 0}, {'rho_front': -0.1},
                {'roller_angles': (0.0, 1, 1, 1)}, {'J1': -1.0}, {'dry_friction': (1, 2)},
                {'viscous_friction': math.inf}, {'m1': 'heavy'}):
        with pytest.raises(ValueError):
            VehicleParams(**bad)
    with pytest.raises(ValueError):
        WheelchairParams(half_track=0)


def test_simulate_refuses_bad_input():
    p = VehicleParams()
    with pytest.raises(ValueError, match='whole number'):
        simulate(p, np.zeros((10, 4)), 0.0105)
    with pytest.raises(ValueError, match='shape'):
        simulate(p, np.zeros((3, 4)), 1.0)
    with pytest.raises(ValueError, match='finite'):
        simulate(p, np.full((11, 4), np.nan), 0.01)
    with pytest.raises(ValueError, match='method'):
        simulate(p, np.zeros((11, 4)), 0.01, method='euler')


def test_wheelchair_straight_spin_and_energy():
    p = WheelchairParams()
    straight = simulate_wheelchair(p, lambda t: np.array([5.0, 5.0]) * min(t, 1.0), 3.0)
    assert np.max(np.abs(straight.psi)) == 0.0 and np.max(np.abs(straight.y)) == 0.0
    assert straight.x[-1] > 0.5
    via_simulate = simulate(p, lambda t: np.array([5.0, 5.0]) * min(t, 1.0), 3.0, model='wheelchair')
    np.testing.assert_array_equal(via_simulate.x, straight.x)
    with pytest.raises(ValueError, match='wheelchair'):
        simulate(VehicleParams(), thesis_ramp([1.0, 1.0]), 1.0, model='wheelchair')
    centred = WheelchairParams(rho=0.0)
    spin = simulate_wheelchair(centred, lambda t: np.array([5.0, -5.0]) * min(t, 1.0), 3.0)
    assert np.max(np.abs(spin.x0)) < 1e-12 and np.max(np.abs(spin.y0)) < 1e-12
    assert spin.psi[-1] < -1.0  # left wheel forward, right backward: clockwise
    # with C ahead of the axle the centrifugal term m0 rho psid^2 of (3.52) pushes the axle forward
    offset = simulate_wheelchair(p, lambda t: np.array([5.0, -5.0]) * min(t, 1.0), 3.0)
    assert np.max(np.abs(offset.speed)) > 1e-3
    for method, tol in (('rk4', 1e-9), ('adaptive', 1e-10)):
        traj = simulate_wheelchair(p, lambda t: np.array([3.0 * math.sin(t), 6.0]) * min(t, 1.0), 3.0,
                                   method=method)
        change = traj.kinetic_energy - traj.kinetic_energy[0]
        assert np.max(np.abs(change - traj.work)) <= tol * np.max(np.abs(traj.work))
