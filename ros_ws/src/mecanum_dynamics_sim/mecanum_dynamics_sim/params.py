"""Vehicle parameter sets: the four-wheeled Mecanum vehicle (Table 4.2) and the two-wheeled wheelchair.

Nomenclature (eqs. 3.55-3.62, the equations rule over the prose of sec. 3.3): rho1 = ``rho_rear`` is
the distance from base_link's origin to the REAR axle, rho2 = ``rho_front`` to the FRONT axle; the
thesis puts base_link at the chassis's centre of mass C. Wheel order FL, FR, RL, RR = thesis wheels
1..4. Geometry (``MecanumGeometry``) and mass (``MassProperties``) are separate values: the centre
of mass may sit anywhere in the plane of base_link, and a model can be given new mass properties
with its state (base_link's pose and the wheel angles) unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mecanum_kinematics import MecanumGeometry

GRAVITY = 9.81  # m/s^2


class _FormulaValue(float):
    """A float computed from the thesis's inertia formula (not given by the user).

    ``dataclasses.replace(params, rho_front=...)`` copies every field; marking the computed inertias
    lets __post_init__ recompute them for the new geometry instead of keeping stale values.
    """


def _number(name: str, value: object, *, positive: bool = True, allow_zero: bool = False) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {number}')
    if positive and (number < 0.0 or (number == 0.0 and not allow_zero)):
        need = 'non-negative' if allow_zero else 'positive'
        raise ValueError(f'{name} must be {need}, got {number}')
    return number


def _four(name: str, value: object) -> tuple[float, float, float, float]:
    if isinstance(value, int | float):
        values = (float(value),) * 4
    else:
        try:
            values = tuple(float(v) for v in value)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise ValueError(f'{name} must be a number or 4 numbers, got {value!r}') from None
    if len(values) != 4:
        raise ValueError(f'{name} must hold 4 values (FL, FR, RL, RR), got {len(values)}')
    for i, v in enumerate(values):
        _number(f'{name}[{i}]', v, allow_zero=True)
    return values  # type: ignore[return-value]


@dataclass(frozen=True)
class Body:
    """A rigid body on the vehicle: mass (kg), centre (x, y) in ``base_link`` (m), yaw inertia (kg m^2)
    about the vertical through its own centre. A rider with a seat is one; so is the chassis."""

    mass: float
    x: float = 0.0
    y: float = 0.0
    yaw_inertia: float = 0.0

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, 'mass', _number('mass', self.mass, allow_zero=True))
        set_field(self, 'x', _number('x', self.x, positive=False))
        set_field(self, 'y', _number('y', self.y, positive=False))
        set_field(self, 'yaw_inertia', _number('yaw_inertia', self.yaw_inertia, allow_zero=True))


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of the whole vehicle (wheels included), apart from its geometry.

    mass (kg); centre of mass (com_x, com_y) in ``base_link`` (m), anywhere in the plane;
    yaw_inertia (kg m^2) about the vertical through the centre of mass, wheels' masses (taken at
    their contact points) and their inertias about the vertical included; wheel_inertia J1 (kg m^2)
    of one wheel about its axle (the wheel-spin term of the kinetic energy).
    """

    mass: float
    yaw_inertia: float
    wheel_inertia: float
    com_x: float = 0.0
    com_y: float = 0.0

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, 'mass', _number('mass', self.mass))
        set_field(self, 'yaw_inertia', _number('yaw_inertia', self.yaw_inertia, allow_zero=True))
        set_field(self, 'wheel_inertia', _number('wheel_inertia', self.wheel_inertia, allow_zero=True))
        set_field(self, 'com_x', _number('com_x', self.com_x, positive=False))
        set_field(self, 'com_y', _number('com_y', self.com_y, positive=False))

    @property
    def first_moment(self) -> tuple[float, float]:
        """(m com_x, m com_y): the coupling of the yaw rate with vy and -vx in the kinetic energy."""
        return self.mass * self.com_x, self.mass * self.com_y

    @property
    def yaw_inertia_at_origin(self) -> float:
        """Yaw inertia about the vertical through base_link's origin (parallel-axis theorem)."""
        return self.yaw_inertia + self.mass * (self.com_x**2 + self.com_y**2)

    @classmethod
    def combined(cls, bodies: Iterable[Body], wheel_inertia: float) -> MassProperties:
        """The mass properties of rigidly joined bodies: masses add, centres average by mass, yaw
        inertias about the common centre by the parallel-axis theorem."""
        parts = list(bodies)
        mass = math.fsum(b.mass for b in parts)
        if not mass > 0.0:
            raise ValueError(f'the total mass must be positive, got {mass}')
        cx = math.fsum(b.mass * b.x for b in parts) / mass
        cy = math.fsum(b.mass * b.y for b in parts) / mass
        inertia = math.fsum(b.yaw_inertia + b.mass * ((b.x - cx) ** 2 + (b.y - cy) ** 2) for b in parts)
        return cls(mass=mass, yaw_inertia=inertia, wheel_inertia=wheel_inertia, com_x=cx, com_y=cy)

    def with_payload(self, payload: Body) -> MassProperties:
        """These mass properties with ``payload`` (a rider, a load) added rigidly."""
        whole = Body(self.mass, self.com_x, self.com_y, self.yaw_inertia)
        return MassProperties.combined([whole, payload], self.wheel_inertia)


@dataclass(frozen=True)
class Slope:
    """An inclined plane: ``angle`` (rad, 0 <= angle < pi/2) and the ``direction`` (rad) in the odom
    frame in which the ground rises. The model stays planar on the plane; gravity's component along
    it, -m g sin(angle) (cos direction, sin direction), acts at the centre of mass."""

    angle: float = 0.0
    direction: float = 0.0

    def __post_init__(self) -> None:
        angle = _number('slope angle', self.angle, allow_zero=True)
        if angle >= math.pi / 2:
            raise ValueError(f'slope angle must be below pi/2 rad (90 deg), got {angle}')
        object.__setattr__(self, 'angle', angle)
        object.__setattr__(self, 'direction', _number('slope direction', self.direction, positive=False))

    @classmethod
    def degrees(cls, angle_deg: float, direction: float = 0.0) -> Slope:
        return cls(math.radians(_number('slope angle (deg)', angle_deg, allow_zero=True)), direction)

    def downhill_force(self, mass: float) -> tuple[float, float]:
        """Gravity's in-plane force (N, odom frame) on ``mass`` kg."""
        pull = -mass * GRAVITY * math.sin(self.angle)
        return pull * math.cos(self.direction), pull * math.sin(self.direction)

    def potential_energy(self, mass: float, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """m g h of a centre of mass at odom (x, y), h = 0 at the origin (J)."""
        fx, fy = self.downhill_force(mass)
        return -(fx * np.asarray(x, dtype=float) + fy * np.asarray(y, dtype=float))


FLAT = Slope()


_GEOMETRY_FIELDS = ('rho_front', 'rho_rear', 'half_track', 'wheel_radius', 'roller_angles')


@dataclass(frozen=True, init=False)
class VehicleParams:
    """Parameters of the four-wheeled Mecanum vehicle; defaults are Table 4.2 (Nexus 10011).

    ``geometry``: the wheel contact points and roller angles relative to ``base_link``
    (``MecanumGeometry``, the one place they are validated). The keywords rho_front = rho2,
    rho_rear = rho1, half_track, wheel_radius and roller_angles build or change it (they stay
    readable as attributes): ``VehicleParams(rho_front=0.3)``, ``dataclasses.replace(p, rho_rear=0.1)``.
    Mass, the thesis's way: m0 chassis mass (kg) with its centre at base_link's origin (the thesis's
    C), m1 mass of one wheel (kg) at its contact point; J1 = m1 R^2/2 (wheel about its axle),
    J2 = m1 R^2/4 (wheel about the vertical), J0 = m0/12 (4 l^2 + (rho1 + rho2)^2) (chassis about
    the vertical through C) default to the thesis's formulas (sec. 4.1, after (4.3)). ``payload``: a
    rider or load (``Body``) anywhere on the vehicle, added by the parallel-axis theorem.
    ``mass_properties`` is the whole (``MassProperties``), what the models use.
    Bearing losses, off by default: viscous coefficients ``viscous_friction`` D_phi (N m s/rad,
    dissipation function of (3.201)) and dry friction moments ``dry_friction`` fc_1..4 (N m, (3.202)),
    each one number for all wheels or four (FL, FR, RL, RR: an identification gives one per wheel).
    """

    geometry: MecanumGeometry
    m0: float
    m1: float
    J0: float
    J1: float
    J2: float
    payload: Body | None
    viscous_friction: tuple[float, float, float, float]
    dry_friction: tuple[float, float, float, float]
    _mass: MassProperties = field(init=False, repr=False, compare=False)

    def __init__(self, m0: float = 20.0, m1: float = 0.3, rho_front: float | None = None,
                 rho_rear: float | None = None, half_track: float | None = None,
                 wheel_radius: float | None = None,
                 roller_angles: tuple[float, float, float, float] | None = None,
                 J0: float | None = None, J1: float | None = None, J2: float | None = None,
                 viscous_friction: tuple[float, float, float, float] | float = 0.0,
                 dry_friction: tuple[float, float, float, float] | float = 0.0, *,
                 geometry: MecanumGeometry | None = None, payload: Body | None = None) -> None:
        set_field = object.__setattr__
        base = geometry if geometry is not None else MecanumGeometry()
        if not isinstance(base, MecanumGeometry):
            raise TypeError(f'geometry must be a MecanumGeometry, got {type(base).__name__}')
        given = {name: value for name, value in zip(
            _GEOMETRY_FIELDS, (rho_front, rho_rear, half_track, wheel_radius, roller_angles), strict=True)
            if value is not None}
        geometry = dataclasses.replace(base, **given) if given else base
        set_field(self, 'geometry', geometry)
        set_field(self, 'm0', _number('m0', m0))
        set_field(self, 'm1', _number('m1', m1, allow_zero=True))
        radius, l = geometry.wheel_radius, geometry.half_track
        defaults = {
            'J0': (J0, self.m0 / 12.0 * (4.0 * l**2 + (geometry.rho_rear + geometry.rho_front) ** 2)),
            'J1': (J1, self.m1 * radius**2 / 2.0),
            'J2': (J2, self.m1 * radius**2 / 4.0),
        }
        for name, (value, default) in defaults.items():
            # a _FormulaValue was computed, not given: recompute it (dataclasses.replace copies it)
            user = value is not None and not isinstance(value, _FormulaValue)
            set_field(self, name, _number(name, value, allow_zero=True) if user else _FormulaValue(default))
        if payload is not None and not isinstance(payload, Body):
            raise TypeError(f'payload must be a Body, got {type(payload).__name__}')
        set_field(self, 'payload', payload)
        set_field(self, 'viscous_friction', _four('viscous_friction', viscous_friction))
        set_field(self, 'dry_friction', _four('dry_friction', dry_friction))
        set_field(self, '_mass', self._mass_properties())

    def _mass_properties(self) -> MassProperties:
        # the closed forms of (3.102)/(3.171): chassis at the origin, the wheels at their contact points
        g, m1 = self.geometry, self.m1
        mass = self.m0 + 4.0 * m1
        at_origin = self.J0 + 4.0 * self.J2 + 2.0 * m1 * (
            g.rho_rear**2 + g.rho_front**2 + 2.0 * g.half_track**2)
        cx = 2.0 * m1 * (g.rho_front - g.rho_rear) / mass
        vehicle = MassProperties(mass=mass, yaw_inertia=at_origin - mass * cx**2,
                                 wheel_inertia=self.J1, com_x=cx)
        return vehicle if self.payload is None else vehicle.with_payload(self.payload)

    @property
    def mass_properties(self) -> MassProperties:
        """Mass, centre of mass, yaw and wheel inertias of the whole vehicle (payload included)."""
        return self._mass

    def with_payload(self, payload: Body | None) -> VehicleParams:
        """The same vehicle carrying ``payload`` (None: empty); geometry and base_link unchanged."""
        return dataclasses.replace(self, payload=payload)

    rho_front = property(lambda self: self.geometry.rho_front, doc='rho2: base_link to the front axle (m)')
    rho_rear = property(lambda self: self.geometry.rho_rear, doc='rho1: base_link to the rear axle (m)')
    half_track = property(lambda self: self.geometry.half_track, doc='l: base_link to a wheel plane (m)')
    wheel_radius = property(lambda self: self.geometry.wheel_radius, doc='R (m)')
    roller_angles = property(lambda self: self.geometry.roller_angles, doc='delta_1..4 (rad)')

    @property
    def mass(self) -> float:
        """m = m0 + 4 m1 (+ payload), the total mass."""
        return self._mass.mass

    @property
    def yaw_inertia(self) -> float:
        """Yaw inertia about base_link's origin; without payload (3.171): J0 + 4 J2 + 2 m1 (rho1^2 +
        rho2^2 + 2 l^2)."""
        return self._mass.yaw_inertia_at_origin

    @property
    def offset_coupling(self) -> float:
        """d = m com_x; without payload 2 m1 (rho2 - rho1): the coupling of vy and yaw rate (3.102)."""
        return self._mass.first_moment[0]

    @property
    def has_losses(self) -> bool:
        return any(f != 0.0 for f in self.viscous_friction + self.dry_friction)


@dataclass(frozen=True)
class WheelchairParams:
    """The two-wheeled wheelchair of sec. 3.2 (Fig. 3.4-3.7).

    m0 chassis (and user) mass, m1 mass of one driven wheel, rho the distance of the centre of mass
    C ahead of the axle midpoint O (x_C = x_0 + rho cos psi), half_track l (O to each wheel), wheel
    radius R. Inertias: J_yy = m1 R^2/2 (wheel about its axle), J_zz_wheel = m1 R^2/4 (wheel about
    the vertical), J_zz chassis about the vertical through C; defaults are illustrative (a manual
    wheelchair with user), not from the thesis, which gives no numbers for this model.
    """

    m0: float = 90.0
    m1: float = 2.0
    rho: float = 0.1
    half_track: float = 0.3
    wheel_radius: float = 0.3
    Jzz: float | None = None
    Jyy: float | None = None
    Jzz_wheel: float | None = None

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, 'm0', _number('m0', self.m0))
        set_field(self, 'm1', _number('m1', self.m1, allow_zero=True))
        set_field(self, 'rho', _number('rho', self.rho, positive=False))
        set_field(self, 'half_track', _number('half_track', self.half_track))
        set_field(self, 'wheel_radius', _number('wheel_radius', self.wheel_radius))
        defaults = {
            # a 0.6 m x 0.6 m box about its centre, an illustrative default
            'Jzz': self.m0 / 12.0 * (0.6**2 + 0.6**2),
            'Jyy': self.m1 * self.wheel_radius**2 / 2.0,
            'Jzz_wheel': self.m1 * self.wheel_radius**2 / 4.0,
        }
        for name, default in defaults.items():
            value = getattr(self, name)
            given = value is not None and not isinstance(value, _FormulaValue)
            set_field(self, name, _number(name, value, allow_zero=True) if given else _FormulaValue(default))

    @property
    def total_mass(self) -> float:
        """m_t = m0 + 2 m1 (before (3.48))."""
        return self.m0 + 2.0 * self.m1
