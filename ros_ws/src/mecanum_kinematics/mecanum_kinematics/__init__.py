"""Mecanum kinematics: the pure core (numpy only). The ROS node lives in ``mecanum_kinematics.node``."""

from .geometry import (
    ROLLER_SIGNS,
    WHEEL_NAMES,
    MecanumGeometry,
    UncontrollableGeometryError,
    approximation_matrix,
    check_controllability,
)
from .limits import limit_body_acceleration, limit_wheel_speeds
from .odometry import OdometryState, WheelOdometry, se2_exp

__all__ = [
    'ROLLER_SIGNS',
    'WHEEL_NAMES',
    'MecanumGeometry',
    'OdometryState',
    'UncontrollableGeometryError',
    'WheelOdometry',
    'approximation_matrix',
    'check_controllability',
    'limit_body_acceleration',
    'limit_wheel_speeds',
    'se2_exp',
]
