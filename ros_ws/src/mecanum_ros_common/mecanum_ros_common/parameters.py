"""Parameter descriptors and the checks of parameter updates that the nodes share.

Each check raises ValueError naming the parameter, so an on-set-parameters callback can refuse the
update with that reason.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node

from .geometry import MecanumGeometry
from .limits import PARAMETER_RANGES, Range, check_ranges

GEOMETRY_PARAMETERS = ('wheel_radius', 'half_track', 'rho_front', 'rho_rear', 'roller_angles')


def parameter_descriptor(text: str, low: float | None = None, high: float | None = None,
                         read_only: bool = False) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=text, read_only=read_only)
    if low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return descriptor


def ranged_descriptor(name: str, text: str, read_only: bool = False,
                      ranges: Mapping[str, Range] = PARAMETER_RANGES) -> ParameterDescriptor:
    """The descriptor of a parameter with a physical range (``ranges[name]``): rclpy refuses values
    outside it at start and on update, and ``ros2 param describe`` shows it."""
    bounds = ranges[name]
    text = f'{text}; {bounds.low:g}..{bounds.high:g} {bounds.unit}'
    if bounds.per_element:  # rclpy applies ranges to scalars only: the node's check does the rest
        return parameter_descriptor(text, read_only=read_only)
    return parameter_descriptor(text, bounds.low, bounds.high, read_only)


def _finite_number(value: object) -> bool:
    return isinstance(value, float) and math.isfinite(value)


def check_positive(updates: Mapping[str, object], names: Iterable[str]) -> None:
    for name in names:
        if name in updates and not (_finite_number(updates[name]) and updates[name] > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {updates[name]!r}')


def check_non_negative(updates: Mapping[str, object], names: Iterable[str]) -> None:
    for name in names:
        if name in updates and not (_finite_number(updates[name]) and updates[name] >= 0):
            raise ValueError(f'{name} must be a finite number >= 0, got {updates[name]!r}')


def check_wheel_and_odometry_parameters(updates: Mapping[str, object]) -> None:
    """wheel_joint_names (4 distinct) and the two odom covariance diagonals (6 variances >= 0)."""
    names = updates.get('wheel_joint_names')
    if names is not None and (len(names) != 4 or len(set(names)) != 4):
        raise ValueError('wheel_joint_names must be 4 distinct names (FL, FR, RL, RR)')
    for name in ('pose_covariance_diagonal', 'twist_covariance_diagonal'):
        values = updates.get(name)
        if values is not None and (len(values) != 6 or not all(math.isfinite(v) and v >= 0 for v in values)):
            raise ValueError(f'{name} must hold 6 finite variances >= 0')


def start_values(node: Node) -> dict[str, object]:
    """Every parameter's value at start (default, params file or command line), by name: the node
    checks them as it checks updates, so it never starts on a value it would refuse later."""
    return {name: parameter.value for name, parameter in node.get_parameters_by_prefix('').items()}


def geometry_from_parameters(node: Node, updates: Mapping[str, object]) -> MecanumGeometry:
    """The geometry of the node's parameters with ``updates`` applied; ValueError if invalid or
    outside the physical ranges (a 1e-320 m wheel radius would give infinite wheel speeds)."""
    values = {name: updates.get(name, node.get_parameter(name).value) for name in GEOMETRY_PARAMETERS}
    check_ranges(values)
    values['roller_angles'] = tuple(values['roller_angles'])
    return MecanumGeometry(**values)
