"""Dynamics of the thesis's Mecanum vehicle and wheelchair (pure numpy/scipy core; ROS glue in node.py).

Models: ``suggested`` (Maggi form, fast), ``suggested_kkt`` (Lagrange multipliers, the reference),
``approximation`` / ``approximation_rotated`` (sec. 3.4) and the two-wheeled ``wheelchair``.
"""

from .control import PidGains, SpeedPID
from .drive import DrivenVehicle
from .inverse_dynamics import inverse_dynamics
from .motor import MotorParams
from .params import Body, MassProperties, Slope, VehicleParams, WheelchairParams
from .ramp import ramp_report
from .simulate import Trajectory, simulate, simulate_batch, thesis_ramp
from .state import VehicleState
from .stepper import VehicleSimulator

__all__ = ['Body', 'DrivenVehicle', 'MassProperties', 'MotorParams', 'PidGains', 'Slope', 'SpeedPID',
           'Trajectory', 'VehicleParams', 'VehicleSimulator', 'VehicleState', 'WheelchairParams',
           'inverse_dynamics', 'ramp_report', 'simulate', 'simulate_batch', 'thesis_ramp']
