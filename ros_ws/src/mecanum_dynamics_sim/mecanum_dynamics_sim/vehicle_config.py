"""The simulated vehicle from named parameters: the names sim_node declares and mecanum_identify writes.

One mapping from such a parameter set (geometry, chassis and wheel masses, whole mass properties,
payload, bearing losses, motor constants, slope) to the simulator's values, used by sim_node and by
the board emulator's ``--params-file``, so a calibrated file means the same vehicle in both. Pure: no
ROS; the ranges are the ones sim_node checks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from mecanum_kinematics import PARAMETER_RANGES, MecanumGeometry
from mecanum_ros_common.ranges import Range

from .motor import MotorParams
from .params import Body, MassProperties, Slope, VehicleParams

PAYLOAD_PARAMETERS = ('payload_mass', 'payload_x', 'payload_y', 'payload_yaw_inertia')
# The vehicle the identification writes; each default is the Table 4.2 vehicle's.
MASS_PARAMETERS = ('mass', 'com_x', 'com_y', 'yaw_inertia', 'wheel_inertia')
GEOMETRY_PARAMETERS = tuple(name for name in ('rho_front', 'rho_rear', 'half_track', 'wheel_radius',
                                              'roller_angles'))

VEHICLE_RANGES: dict[str, Range] = {
    **{name: PARAMETER_RANGES[name] for name in GEOMETRY_PARAMETERS},
    'm0': Range(0.1, 1000.0, 'kg'),
    'm1': Range(0.001, 100.0, 'kg'),
    'max_wheel_torque': Range(0.001, 100.0, 'N m'),
    'payload_mass': Range(0.0, 500.0, 'kg'),
    'payload_x': Range(-5.0, 5.0, 'm'),
    'payload_y': Range(-5.0, 5.0, 'm'),
    'payload_yaw_inertia': Range(0.0, 500.0, 'kg m^2'),
    'mass': Range(0.1, 2000.0, 'kg'),
    'com_x': Range(-5.0, 5.0, 'm'),
    'com_y': Range(-5.0, 5.0, 'm'),
    'yaw_inertia': Range(0.0, 1000.0, 'kg m^2'),
    'wheel_inertia': Range(0.0, 1.0, 'kg m^2'),
    'viscous_friction': Range(0.0, 100.0, 'N m s/rad', per_element=True),
    'dry_friction': Range(0.0, 100.0, 'N m', per_element=True),
    'motor_stall_torque': Range(0.01, 1000.0, 'N m'),
    'motor_damping': Range(1e-4, 1000.0, 'N m s/rad'),
    'slope_angle': Range(0.0, 30.0, 'deg'),
    'slope_direction': Range(-1e3, 1e3, 'rad'),
}

_RATED = MotorParams()
_TABLE = VehicleParams().mass_properties  # of the default m0, m1 and geometry
_GEOMETRY = MecanumGeometry()
VEHICLE_DEFAULTS: dict[str, object] = {
    **{name: list(getattr(_GEOMETRY, name)) if name == 'roller_angles' else getattr(_GEOMETRY, name)
       for name in GEOMETRY_PARAMETERS},
    'm0': VehicleParams().m0, 'm1': VehicleParams().m1, 'max_wheel_torque': _RATED.max_torque,
    **dict.fromkeys(PAYLOAD_PARAMETERS, 0.0),
    **{name: getattr(_TABLE, name) for name in MASS_PARAMETERS},
    'viscous_friction': [0.0], 'dry_friction': [0.0],
    'motor_stall_torque': _RATED.stall_torque, 'motor_damping': _RATED.damping,
    'slope_angle': 0.0, 'slope_direction': 0.0,
}


@dataclass(frozen=True)
class VehicleSetup:
    """What the simulator needs of a parameter set: the vehicle (geometry, m0/m1, losses), the motor,
    the mass properties without payload, the payload, the ground."""

    vehicle: VehicleParams
    motor: MotorParams
    unloaded: MassProperties
    payload: Body
    slope: Slope

    @property
    def loaded(self) -> MassProperties:
        """The whole vehicle with its payload, the motors' rotor inertia in the wheel's (N^2 J_r)."""
        return self.with_payload(self.payload)

    def with_payload(self, payload: Body) -> MassProperties:
        """The whole vehicle carrying ``payload`` (a rider sitting down or leaning at run time)."""
        whole = self.unloaded.with_payload(payload)
        return replace(whole, wheel_inertia=whole.wheel_inertia + self.motor.reflected_inertia)


def _losses(name: str, values: object) -> float | tuple[float, ...]:
    """One value for all four wheels, or one per wheel (FL FR RL RR)."""
    values = [values] if isinstance(values, (int, float)) else list(values)
    if len(values) not in (1, 4):
        raise ValueError(f'{name} must hold 1 value or 4 (FL FR RL RR), got {len(values)}')
    return float(values[0]) if len(values) == 1 else tuple(float(v) for v in values)


def payload_of(values: Mapping[str, object]) -> Body:
    """The payload (rider) of the four payload parameters."""
    return Body(*(float(values[name]) for name in PAYLOAD_PARAMETERS))


def vehicle_setup(given: Mapping[str, object]) -> VehicleSetup:
    """The simulated vehicle of a parameter set; a name not given takes its default, names this
    module does not know are ignored (the caller decides about them). ValueError names a value out
    of its range or a vehicle that cannot exist.

    Mass properties: each of ``MASS_PARAMETERS`` given (not at its Table 4.2 default) wins; one left
    at its default is the Table 4.2 vehicle's of the m0, m1 and geometry given (eqs. 4.1-4.3)."""
    values = {**VEHICLE_DEFAULTS, **{k: v for k, v in given.items() if k in VEHICLE_DEFAULTS}}
    for name, value in values.items():
        VEHICLE_RANGES[name].check(name, value)
    vehicle = VehicleParams(
        m0=float(values['m0']), m1=float(values['m1']),
        geometry=MecanumGeometry.from_parameters(values),
        viscous_friction=_losses('viscous_friction', values['viscous_friction']),
        dry_friction=_losses('dry_friction', values['dry_friction']))
    motor = MotorParams(max_torque=float(values['max_wheel_torque'])).with_wheel_constants(
        float(values['motor_stall_torque']), float(values['motor_damping']))
    table = vehicle.mass_properties
    unloaded = MassProperties(**{
        name: float(values[name]) if values[name] != getattr(_TABLE, name) else getattr(table, name)
        for name in MASS_PARAMETERS})
    return VehicleSetup(vehicle, motor, unloaded, payload_of(values),
                        Slope.degrees(float(values['slope_angle']), float(values['slope_direction'])))
