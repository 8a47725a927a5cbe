"""Mecanum kinematics: the pure core (numpy only). The ROS node lives in ``mecanum_kinematics.node``."""

from .geometry import (
    ROLLER_SIGNS,
    WHEEL_NAMES,
    MecanumGeometry,
    UncontrollableGeometryError,
    approximation_matrix,
    check_controllability,
)
from .limits import (
    PARAMETER_RANGES,
    Range,
    check_ranges,
    limit_body_acceleration,
    limit_wheel_speeds,
)
from .odometry import OdometryState, WheelOdometry, se2_exp

__all__ = [
    'PARAMETER_RANGES',
    'ROLLER_SIGNS',
    'WHEEL_NAMES',
    'MecanumGeometry',
    'OdometryState',
    'Range',
    'UncontrollableGeometryError',
    'WheelOdometry',
    'approximation_matrix',
    'check_controllability',
    'check_ranges',
    'limit_body_acceleration',
    'limit_wheel_speeds',
    'se2_exp',
]
