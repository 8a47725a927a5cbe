"""Mecanum roller-constraint kinematics of the thesis's four-wheeled vehicle (sec. 3.3.1).

Wheel order everywhere: front_left, front_right, rear_left, rear_right = thesis wheels 1, 2, 3, 4.
Wheels 1, 2 sit on the front axle at +rho2 (``rho_front``), wheels 3, 4 on the rear axle at -rho1
(``rho_rear``), wheels 1 and 3 at +l (left), eqs. (3.55)-(3.62). Body twist xi = (vx, vy, wz) is the
velocity of the centre of mass C in the body frame (3.77) and the yaw rate.

Roller angle convention (the thesis's, Fig. 3.9 and (3.71)): delta_i is the angle between the roller
axis (the direction E2' along which the contact point cannot slide) and the wheel's axle, so that the
exact constraints (3.78)-(3.88) carry cot(delta_i). The mirrored roller pattern of a standard Mecanum
set is in the signs of (3.78)-(3.88), not in delta: all four angles are pi/4 for the usual wheels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_ros_common.parameter_spec import ParameterSpec
from mecanum_ros_common.ranges import Range

WHEEL_NAMES: Final = ('front_left', 'front_right', 'rear_left', 'rear_right')

# Handedness of each wheel's rollers as it enters (3.78), (3.82), (3.85), (3.88):
# R phid_i = (vx - y_i wz) - ROLLER_SIGNS[i] * cot(delta_i) * (vy + x_i wz).
ROLLER_SIGNS: Final = np.array([1.0, -1.0, -1.0, 1.0])


class UncontrollableGeometryError(ValueError):
    """The wheel arrangement cannot realise every planar motion of the centre of mass."""


def check_controllability(contact_points: ArrayLike, drive_directions: ArrayLike) -> None:
    """Refuse wheel arrangements that fail the conditions of sec. 3.1.2 (after [14]).

    ``contact_points`` (n, 2) are the wheel contact points in the body frame, ``drive_directions``
    (n, 2) the directions e_tau along which each wheel's rotation moves its contact point. Any
    planar motion of C can be commanded iff (a) n >= 3, (b) not all e_tau are parallel and
    (c) the contact points are not on one line; the rank of the resulting n x 3 map is checked too.
    Raises UncontrollableGeometryError naming the condition that fails.
    """
    points = np.asarray(contact_points, dtype=float)
    directions = np.asarray(drive_directions, dtype=float)
    n = points.shape[0]
    if n < 3:
        raise UncontrollableGeometryError(f'controllability (a): need n >= 3 wheels, got {n}')
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    cross = unit[:, 0] * unit[0, 1] - unit[:, 1] * unit[0, 0]
    if np.all(np.abs(cross) < 1e-9):
        raise UncontrollableGeometryError(
            'controllability (b): all roller drive directions are parallel, so the motion across '
            'them cannot be commanded (a roller angle of 90 deg does this)')
    offsets = points - points[0]
    scale = max(float(np.max(np.abs(points))), 1e-12)
    if np.linalg.matrix_rank(offsets / scale, tol=1e-9) < 2:
        raise UncontrollableGeometryError(
            'controllability (c): all wheel contact points lie on one line')
    rows = np.column_stack([unit, unit[:, 1] * points[:, 0] - unit[:, 0] * points[:, 1]])
    if np.linalg.matrix_rank(rows, tol=1e-9) < 3:
        raise UncontrollableGeometryError(
            'controllability: the wheels constrain fewer than 3 degrees of freedom (rank < 3)')


def _validated_length(name: str, value: float, *, allow_zero: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {number}')
    if number < 0.0 or (number == 0.0 and not allow_zero):
        need = 'non-negative' if allow_zero else 'positive'
        raise ValueError(f'{name} must be {need} (a length in metres), got {number}')
    return number


# The parameters of every node that has the geometry: bounds that keep the inverse kinematics finite
# (R >= 5 mm, roller angles 5..175 deg), and what each one is in the thesis's notation.
GEOMETRY_RANGES: Final[dict[str, Range]] = {
    'wheel_radius': Range(0.005, 1.0, 'm'),
    'half_track': Range(0.005, 5.0, 'm'),
    'rho_front': Range(0.0, 5.0, 'm'),
    'rho_rear': Range(0.0, 5.0, 'm'),
    'roller_angles': Range(math.radians(5.0), math.radians(175.0), 'rad', per_element=True),
}
GEOMETRY_DESCRIPTIONS: Final[dict[str, str]] = {
    'wheel_radius': 'wheel radius R (m), Table 4.2',
    'half_track': 'l: centre of mass to each wheel plane (m)',
    'rho_front': 'rho2: centre of mass to the front axle (m)',
    'rho_rear': 'rho1: centre of mass to the rear axle (m)',
    'roller_angles': 'delta1..delta4 (rad): roller axis to wheel axle, FL FR RL RR',
}


@dataclass(frozen=True)
class MecanumGeometry:
    """Geometry of the four-wheeled Mecanum vehicle; defaults are Table 4.2 (Nexus 10011 thesis platform).

    wheel_radius R, half_track l (C to each wheel's plane), rho_front = rho2 (C to the front axle),
    rho_rear = rho1 (C to the rear axle), roller_angles delta1..delta4 in rad (see module docstring).
    """

    wheel_radius: float = 0.05
    half_track: float = 0.18
    rho_front: float = 0.2
    rho_rear: float = 0.2
    roller_angles: tuple[float, float, float, float] = (math.pi / 4,) * 4
    _jacobian: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _pinv: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, 'wheel_radius', _validated_length('wheel_radius', self.wheel_radius))
        set_field(self, 'half_track', _validated_length('half_track', self.half_track))
        # rho may be 0: the centre of mass right above an axle is a real load case (sec. 3.5's shifted
        # masses); the controllability check still refuses contact points on one line
        set_field(self, 'rho_front', _validated_length('rho_front', self.rho_front, allow_zero=True))
        set_field(self, 'rho_rear', _validated_length('rho_rear', self.rho_rear, allow_zero=True))
        angles = tuple(float(a) for a in np.asarray(self.roller_angles, dtype=float).ravel())
        if len(angles) != 4:
            raise ValueError(f'roller_angles must hold 4 angles (rad), got {len(angles)}')
        for i, angle in enumerate(angles):
            if not math.isfinite(angle) or not 0.0 < angle < math.pi:
                raise ValueError(
                    f'roller_angles[{i}] ({WHEEL_NAMES[i]}) must lie strictly between 0 and pi rad, '
                    f'got {angle}: at 0 the roller axis is the axle and the wheel cannot drive')
        set_field(self, 'roller_angles', angles)
        check_controllability(self.contact_points, self.drive_directions)
        jacobian = self._constraint_matrix()
        set_field(self, '_jacobian', jacobian)
        set_field(self, '_pinv', np.linalg.pinv(jacobian))

    @classmethod
    def parameter_specs(cls) -> list[ParameterSpec]:
        """The geometry parameters of a node, defaults from this class; read-only in every node, so
        the commands of one node and the physics or odometry of another never disagree."""
        return [ParameterSpec(f.name, list(f.default) if isinstance(f.default, tuple) else f.default,
                              GEOMETRY_DESCRIPTIONS[f.name], GEOMETRY_RANGES[f.name], read_only=True)
                for f in fields(cls) if f.init]

    @classmethod
    def from_parameters(cls, values: Mapping[str, object]) -> MecanumGeometry:
        """The geometry of a node's parameter values (other names are ignored)."""
        return cls(**{name: tuple(v) if name == 'roller_angles' else v
                      for name, v in values.items() if name in GEOMETRY_RANGES})

    @property
    def contact_points(self) -> NDArray[np.float64]:
        """(4, 2) wheel centres (x_i, y_i) relative to C in the body frame, eqs. (3.55)-(3.62)."""
        l, rf, rr = self.half_track, self.rho_front, self.rho_rear
        return np.array([[rf, l], [rf, -l], [-rr, l], [-rr, -l]])

    @property
    def drive_directions(self) -> NDArray[np.float64]:
        """(4, 2) body-frame directions in which each wheel's rotation drives its contact point."""
        delta = np.asarray(self.roller_angles)
        return np.column_stack([np.sin(delta), -ROLLER_SIGNS * np.cos(delta)])

    def _constraint_matrix(self) -> NDArray[np.float64]:
        # (3.78), (3.82), (3.85), (3.88) solved for R phid_i:
        #   R phid_i = (vx - y_i wz) - s_i cot(delta_i) (vy + x_i wz)
        cot = 1.0 / np.tan(np.asarray(self.roller_angles))
        x, y = self.contact_points.T
        k = ROLLER_SIGNS * cot
        return np.column_stack([np.ones(4), -k, -y - k * x])

    @property
    def jacobian(self) -> NDArray[np.float64]:
        """The 4x3 matrix J with R * phid = J @ (vx, vy, wz), from the exact roller constraints."""
        return self._jacobian.copy()

    def inverse(self, vx: ArrayLike, vy: ArrayLike, wz: ArrayLike) -> NDArray[np.float64]:
        """Wheel speeds [FL, FR, RL, RR] in rad/s for a body twist, eqs. (3.78)-(3.88).

        Scalars give shape (4,); arrays of shape (N,) give (N, 4).
        """
        twist = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (vx, vy, wz))), axis=-1)
        return twist @ self._jacobian.T / self.wheel_radius

    def forward(self, wheel_speeds: ArrayLike) -> NDArray[np.float64]:
        """Body twist (vx, vy, wz) from wheel speeds by least squares, the pseudo-inverse of (3.196).

        (4,) gives (3,); (N, 4) gives (N, 3). Exact when the wheels agree (no slip).
        """
        speeds = self._as_wheel_array(wheel_speeds)
        return self.wheel_radius * speeds @ self._pinv.T

    def residual(self, wheel_speeds: ArrayLike) -> NDArray[np.float64]:
        """Wheel-speed residual (rad/s) of the least-squares fit: how far the four wheels disagree.

        Zero for speeds consistent with one rigid-body twist; a non-zero residual means slip (or
        a bad encoder). Same shape as the input.
        """
        speeds = self._as_wheel_array(wheel_speeds)
        return speeds - self.forward(speeds) @ self._jacobian.T / self.wheel_radius

    @staticmethod
    def _as_wheel_array(wheel_speeds: ArrayLike) -> NDArray[np.float64]:
        speeds = np.asarray(wheel_speeds, dtype=float)
        if speeds.shape[-1:] != (4,) or speeds.ndim > 2:
            raise ValueError(f'wheel speeds must have shape (4,) or (N, 4), got {speeds.shape}')
        return speeds


def approximation_matrix(geometry: MecanumGeometry) -> NDArray[np.float64]:
    """The approximation model's 4x3 matrix of (3.195), R * phid = J_approx @ (vx, vy, wz).

    It is written with tan(delta): the thesis's sec. 3.4 measures the roller angle from the wheel's
    plane (rolling direction), while the exact constraints (3.78)-(3.88) measure it from the axle and
    carry cot(delta). Both agree at 45 deg; for other angles, (3.195) with delta equals the exact
    matrix with pi/2 - delta. Here ``geometry.roller_angles`` is taken as the (3.195) angle as printed.
    """
    tan = np.tan(np.asarray(geometry.roller_angles))
    x, y = geometry.contact_points.T
    k = ROLLER_SIGNS * tan
    return np.column_stack([np.ones(4), -k, -y - k * x])
