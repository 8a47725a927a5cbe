"""The roller constraints against the thesis's equations and the published ros2_controllers formula."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mecanum_kinematics import (
    MecanumGeometry,
    UncontrollableGeometryError,
    approximation_matrix,
    check_controllability,
)

lengths = st.floats(0.01, 1.0)
angles = st.floats(0.2, math.pi - 0.2).filter(lambda a: abs(a - math.pi / 2) > 0.05)
speeds = st.floats(-3.0, 3.0)


@st.composite
def geometries(draw):
    return MecanumGeometry(
        wheel_radius=draw(st.floats(0.01, 0.5)),
        half_track=draw(lengths),
        rho_front=draw(lengths),
        rho_rear=draw(lengths),
        roller_angles=tuple(draw(angles) for _ in range(4)),
    )


@settings(max_examples=300, deadline=None)
@given(geometries(), speeds, speeds, speeds)
def test_forward_inverts_inverse_for_any_valid_geometry(geometry, vx, vy, wz):
    wheels = geometry.inverse(vx, vy, wz)
    assert wheels.shape == (4,)
    np.testing.assert_allclose(geometry.forward(wheels), [vx, vy, wz], atol=1e-9)
    np.testing.assert_allclose(geometry.residual(wheels), 0.0, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(geometries(), speeds, speeds, speeds)
def test_inverse_satisfies_the_general_constraints(geometry, vx, vy, wz):
    # Residuals of (3.78), (3.82), (3.85), (3.88) written as printed, at psi = 0 (so xdot = vx).
    R, l, r2, r1 = geometry.wheel_radius, geometry.half_track, geometry.rho_front, geometry.rho_rear
    d1, d2, d3, d4 = geometry.roller_angles
    p1, p2, p3, p4 = geometry.inverse(vx, vy, wz)
    sin, cos = math.sin, math.cos
    c1 = -(vx - l * wz - R * p1) * sin(d1) + (vy + r2 * wz) * cos(d1)
    c2 = (vx + l * wz - R * p2) * sin(d2) + (vy + r2 * wz) * cos(d2)
    c3 = (vx - l * wz - R * p3) * sin(d3) + (vy - r1 * wz) * cos(d3)
    c4 = -(vx + l * wz - R * p4) * sin(d4) + (vy - r1 * wz) * cos(d4)
    np.testing.assert_allclose([c1, c2, c3, c4], 0.0, atol=1e-10)


@given(speeds, speeds, speeds)
def test_45_degree_forms_with_the_centre_of_mass_off_the_middle(vx, vy, wz):
    geometry = MecanumGeometry(wheel_radius=0.05, half_track=0.18, rho_front=0.12, rho_rear=0.28)
    l, r2, r1 = 0.18, 0.12, 0.28
    expected = np.array([
        vx - vy - (l + r2) * wz,  # (3.81)
        vx + vy + (l + r2) * wz,  # (3.84)
        vx + vy - (l + r1) * wz,  # (3.87)
        vx - vy + (l + r1) * wz,  # (3.91)
    ]) / 0.05
    np.testing.assert_allclose(geometry.inverse(vx, vy, wz), expected, atol=1e-9)


@given(speeds, speeds, speeds)
def test_symmetric_robot_matches_the_ros2_controllers_mecanum_formula(vx, vy, wz):
    R, l, rho = 0.05, 0.18, 0.2
    geometry = MecanumGeometry(wheel_radius=R, half_track=l, rho_front=rho, rho_rear=rho)
    k = l + rho
    expected = np.array([vx - vy - k * wz, vx + vy + k * wz, vx + vy - k * wz, vx - vy + k * wz]) / R
    np.testing.assert_allclose(geometry.inverse(vx, vy, wz), expected, atol=1e-9)


def test_shapes_of_batch_calls():
    geometry = MecanumGeometry()
    vx = np.linspace(-1, 1, 7)
    wheels = geometry.inverse(vx, 0.3, -0.2)
    assert wheels.shape == (7, 4)
    twist = geometry.forward(wheels)
    assert twist.shape == (7, 3)
    np.testing.assert_allclose(twist[:, 0], vx)
    with pytest.raises(ValueError, match='shape'):
        geometry.forward(np.zeros(3))


def test_pure_motions_have_the_expected_wheel_patterns():
    geometry = MecanumGeometry()
    np.testing.assert_allclose(geometry.inverse(0.5, 0, 0), [10, 10, 10, 10])
    # Strafing left: FL and RR backwards, FR and RL forwards.
    np.testing.assert_allclose(np.sign(geometry.inverse(0, 0.5, 0)), [-1, 1, 1, -1])
    # Turning left (counter-clockwise): the left wheels backwards, the right ones forwards.
    np.testing.assert_allclose(np.sign(geometry.inverse(0, 0, 1.0)), [-1, 1, -1, 1])


def test_residual_measures_disagreeing_wheels():
    geometry = MecanumGeometry()
    consistent = geometry.inverse(0.2, -0.1, 0.3)
    slipping = consistent + np.array([1.0, 0.0, 0.0, 0.0])
    assert np.linalg.norm(geometry.residual(consistent)) < 1e-12
    residual = geometry.residual(slipping)
    # The symmetric 45-degree matrix has the one-dimensional left null space (1, 1, -1, -1)/2:
    # the residual is the projection of the disturbance onto it.
    np.testing.assert_allclose(residual, 0.25 * np.array([1, 1, -1, -1]), atol=1e-12)


def test_approximation_matrix_equals_exact_at_45_degrees():
    geometry = MecanumGeometry(rho_front=0.15, rho_rear=0.25)
    np.testing.assert_allclose(approximation_matrix(geometry), geometry.jacobian, atol=1e-12)


def test_approximation_matrix_measures_delta_from_the_other_side():
    delta = math.radians(30.0)
    approx = approximation_matrix(MecanumGeometry(roller_angles=(delta,) * 4))
    exact_same_angle = MecanumGeometry(roller_angles=(delta,) * 4).jacobian
    exact_complement = MecanumGeometry(roller_angles=(math.pi / 2 - delta,) * 4).jacobian
    assert not np.allclose(approx, exact_same_angle)
    np.testing.assert_allclose(approx, exact_complement, atol=1e-12)
    # Row 1 as printed in (3.195): [1, -tan d1, -(l + rho2 tan d1)].
    np.testing.assert_allclose(approx[0], [1, -math.tan(delta), -(0.18 + 0.2 * math.tan(delta))])


@pytest.mark.parametrize(
    ('field', 'value', 'message'),
    [
        ('wheel_radius', 0.0, 'wheel_radius must be positive'),
        ('wheel_radius', -0.05, 'wheel_radius must be positive'),
        ('half_track', math.nan, 'half_track must be finite'),
        ('rho_front', math.inf, 'rho_front must be finite'),
        ('rho_rear', -0.1, 'rho_rear must be non-negative'),
        ('wheel_radius', 'abc', 'wheel_radius must be a number'),
        ('roller_angles', (0.0, 0.7, 0.7, 0.7), r'roller_angles\[0\]'),
        ('roller_angles', (0.7, 0.7, 0.7), 'must hold 4 angles'),
    ],
)
def test_invalid_values_are_refused_with_the_reason(field, value, message):
    with pytest.raises(ValueError, match=message):
        MecanumGeometry(**{field: value})


def test_parallel_rollers_are_refused():
    with pytest.raises(UncontrollableGeometryError, match=r'\(b\)'):
        MecanumGeometry(roller_angles=(math.pi / 2,) * 4)


def test_collinear_wheels_are_refused():
    points = [[0.0, 0.2], [0.0, 0.0], [0.0, -0.2]]
    directions = [[1.0, 1.0], [1.0, -1.0], [1.0, 0.3]]
    with pytest.raises(UncontrollableGeometryError, match=r'\(c\)'):
        check_controllability(points, directions)
    with pytest.raises(UncontrollableGeometryError, match=r'\(c\)'):
        MecanumGeometry(rho_front=0.0, rho_rear=0.0)


def test_too_few_wheels_are_refused():
    with pytest.raises(UncontrollableGeometryError, match=r'\(a\)'):
        check_controllability([[0.1, 0.1], [0.1, -0.1]], [[1, 1], [1, -1]])


def test_three_wheel_omni_arrangement_is_controllable():
    # A classic three-wheeled omni base: contact points on a circle, drive directions tangential.
    bearings = np.radians([90.0, 210.0, 330.0])
    points = 0.2 * np.column_stack([np.cos(bearings), np.sin(bearings)])
    directions = np.column_stack([-np.sin(bearings), np.cos(bearings)])
    check_controllability(points, directions)
