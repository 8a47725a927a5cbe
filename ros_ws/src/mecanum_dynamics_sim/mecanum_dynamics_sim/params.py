"""Vehicle parameter sets: the four-wheeled Mecanum vehicle (Table 4.2) and the two-wheeled wheelchair.

Nomenclature (eqs. 3.55-3.62, the equations rule over the prose of sec. 3.3): rho1 = ``rho_rear`` is
the distance from the centre of mass C to the REAR axle, rho2 = ``rho_front`` to the FRONT axle.
Wheel order FL, FR, RL, RR = thesis wheels 1..4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mecanum_kinematics import MecanumGeometry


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
class VehicleParams:
    """Parameters of the four-wheeled Mecanum vehicle; defaults are Table 4.2 (Nexus 10011).

    m0 chassis mass (kg), m1 mass of one wheel (kg), rho_front = rho2 and rho_rear = rho1 (m),
    half_track l (m), wheel_radius R (m), roller_angles delta_1..4 (rad, the exact constraints'
    convention of ``mecanum_kinematics``: pi/4 for standard wheels).
    Inertias default to the thesis's formulas (sec. 4.1, after (4.3)): J1 = m1 R^2/2 (wheel about
    its axle), J2 = m1 R^2/4 (wheel about the vertical), J0 = m0/12 (4 l^2 + (rho1 + rho2)^2)
    (chassis about the vertical through C).
    Bearing losses, off by default: viscous coefficient ``viscous_friction`` D_phi (N m s/rad,
    dissipation function of (3.201)) and dry friction moments ``dry_friction`` fc_1..4 (N m, (3.202)).
    """

    m0: float = 20.0
    m1: float = 0.3
    rho_front: float = 0.2
    rho_rear: float = 0.2
    half_track: float = 0.18
    wheel_radius: float = 0.05
    roller_angles: tuple[float, float, float, float] = (math.pi / 4,) * 4
    J0: float | None = None
    J1: float | None = None
    J2: float | None = None
    viscous_friction: float = 0.0
    dry_friction: tuple[float, float, float, float] | float = 0.0
    _geometry: MecanumGeometry = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, 'm0', _number('m0', self.m0))
        set_field(self, 'm1', _number('m1', self.m1, allow_zero=True))
        set_field(self, 'rho_front', _number('rho_front', self.rho_front, allow_zero=True))
        set_field(self, 'rho_rear', _number('rho_rear', self.rho_rear, allow_zero=True))
        set_field(self, 'half_track', _number('half_track', self.half_track))
        set_field(self, 'wheel_radius', _number('wheel_radius', self.wheel_radius))
        m1, radius = self.m1, self.wheel_radius
        defaults = {
            'J0': self.m0 / 12.0 * (4.0 * self.half_track**2 + (self.rho_rear + self.rho_front) ** 2),
            'J1': m1 * radius**2 / 2.0,
            'J2': m1 * radius**2 / 4.0,
        }
        for name, default in defaults.items():
            value = getattr(self, name)
            given = value is not None and not isinstance(value, _FormulaValue)
            set_field(self, name, _number(name, value, allow_zero=True) if given else _FormulaValue(default))
        set_field(self, 'viscous_friction', _number('viscous_friction', self.viscous_friction,
                                                    allow_zero=True))
        set_field(self, 'dry_friction', _four('dry_friction', self.dry_friction))
        # MecanumGeometry validates the roller angles and the controllability of the layout.
        geometry = MecanumGeometry(
            wheel_radius=self.wheel_radius, half_track=self.half_track, rho_front=self.rho_front,
            rho_rear=self.rho_rear, roller_angles=self.roller_angles)
        set_field(self, 'roller_angles', geometry.roller_angles)
        set_field(self, '_geometry', geometry)

    @property
    def geometry(self) -> MecanumGeometry:
        """The kinematic geometry (exact roller constraints (3.78)-(3.88)) of this vehicle."""
        return self._geometry

    @property
    def mass(self) -> float:
        """m = m0 + 4 m1, the total mass."""
        return self.m0 + 4.0 * self.m1

    @property
    def yaw_inertia(self) -> float:
        """Jc = J0 + 4 J2 + 2 m1 (rho1^2 + rho2^2 + 2 l^2) (3.171): chassis and wheels about C."""
        return self.J0 + 4.0 * self.J2 + 2.0 * self.m1 * (
            self.rho_rear**2 + self.rho_front**2 + 2.0 * self.half_track**2)

    @property
    def offset_coupling(self) -> float:
        """d = 2 m1 (rho2 - rho1): the kinetic-energy coupling of vy and yaw rate (3.102)."""
        return 2.0 * self.m1 * (self.rho_front - self.rho_rear)

    @property
    def has_losses(self) -> bool:
        return self.viscous_friction != 0.0 or any(f != 0.0 for f in self.dry_friction)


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
