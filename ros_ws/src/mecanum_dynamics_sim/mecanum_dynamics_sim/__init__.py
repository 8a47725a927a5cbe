"""Dynamics of the thesis's Mecanum vehicle and wheelchair (pure numpy/scipy core; ROS glue in node.py).

Models: ``suggested`` (Maggi form, fast), ``suggested_kkt`` (Lagrange multipliers, the reference),
``approximation`` / ``approximation_rotated`` (sec. 3.4) and the two-wheeled ``wheelchair``.
"""

from .params import VehicleParams, WheelchairParams
from .state import VehicleState
from .stepper import VehicleSimulator

__all__ = ['VehicleParams', 'VehicleSimulator', 'VehicleState', 'WheelchairParams']
