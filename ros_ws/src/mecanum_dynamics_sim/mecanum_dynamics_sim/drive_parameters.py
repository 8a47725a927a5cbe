"""The drive's parameters as specs (pure: no rclpy): the wheel speed PID's gains and the motor's
constants at the wheel.

One set of names, defaults (the Nexus board's vendor PID, the kit's motor), ranges and meanings for
every node that runs the drive (sim_node) or models it (trajectory_follower's computed_torque_speed
feed-forward), so the model cannot drift from the drive it commands.
"""

from __future__ import annotations

from mecanum_ros_common.parameter_spec import ParameterSpec
from mecanum_ros_common.ranges import Range

from .control import VENDOR_KC, VENDOR_TAU_D, VENDOR_TAU_I, PidGains
from .vehicle_config import VEHICLE_DEFAULTS, VEHICLE_RANGES

PID_RANGES: dict[str, Range] = {
    'pid_kp': Range(0.0, 1000.0, 'duty per rad/s'),
    'pid_ki': Range(0.0, 1000.0, 'duty per rad'),
    'pid_kd': Range(0.0, 1000.0, 'duty s per rad'),
}
_VENDOR = PidGains.from_vendor()
_MOTOR_TEXTS = {
    'motor_stall_torque': 'G_u: wheel moment at full duty and standstill (N m), before the current limit',
    'motor_damping': 'G_e: back-EMF damping at the wheel (N m s/rad)',
}


def pid_parameter_specs(derivative: bool = True) -> list[ParameterSpec]:
    """The speed PID's gains (changeable at run time). Without ``derivative`` only kp and ki: for a
    model of the drive as the PI it is by default (vendor TauD 0)."""
    specs = [
        ParameterSpec('pid_kp', _VENDOR.kp, f'speed PID kp (duty per rad/s); vendor Kc {VENDOR_KC:g}',
                      PID_RANGES['pid_kp']),
        ParameterSpec('pid_ki', _VENDOR.ki, f'speed PID ki (duty per rad); vendor TauI {VENDOR_TAU_I:g} s',
                      PID_RANGES['pid_ki']),
        ParameterSpec('pid_kd', _VENDOR.kd, f'speed PID kd (duty s per rad); vendor TauD {VENDOR_TAU_D:g}',
                      PID_RANGES['pid_kd']),
    ]
    return specs if derivative else specs[:2]


def motor_parameter_specs() -> list[ParameterSpec]:
    """The motor at the wheel, M = G_u duty - G_e w (fixed at start: the simulated vehicle is built
    with them); defaults and ranges are the vehicle parameter set's (sim_node's, the emulator's)."""
    return [ParameterSpec(name, VEHICLE_DEFAULTS[name], text, VEHICLE_RANGES[name], read_only=True)
            for name, text in _MOTOR_TEXTS.items()]
