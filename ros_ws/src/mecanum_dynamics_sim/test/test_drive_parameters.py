"""drive_parameters: the speed PID's gains and the motor's constants as one set of specs."""

from __future__ import annotations

from mecanum_dynamics_sim import MotorParams, PidGains
from mecanum_dynamics_sim.drive_parameters import motor_parameter_specs, pid_parameter_specs
from mecanum_ros_common.parameter_spec import defaults


def test_the_gains_default_to_the_vendor_pid():
    gains = defaults(pid_parameter_specs())
    assert PidGains(gains['pid_kp'], gains['pid_ki'], gains['pid_kd']) == PidGains.from_vendor()
    assert all(not spec.read_only for spec in pid_parameter_specs())  # tuned at run time


def test_the_pi_is_the_pid_without_its_derivative():
    assert pid_parameter_specs(derivative=False) == pid_parameter_specs()[:2]
    assert [spec.name for spec in pid_parameter_specs()] == ['pid_kp', 'pid_ki', 'pid_kd']


def test_the_motor_constants_default_to_the_kits_motor():
    specs = motor_parameter_specs()
    assert all(spec.read_only for spec in specs)  # the simulated vehicle is built with them
    rated = MotorParams()
    assert defaults(specs) == {'motor_stall_torque': rated.stall_torque, 'motor_damping': rated.damping}
    for spec in specs:
        spec.validate(spec.default)
