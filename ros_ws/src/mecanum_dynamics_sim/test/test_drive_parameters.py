"""drive_parameters: the speed PID's gains and the motor's constants as one set of specs."""

from __future__ import annotations

from mecanum_dynamics_sim import MotorParams, PidGains
from mecanum_dynamics_sim.control import RIDER_GAINS
from mecanum_dynamics_sim.drive_parameters import motor_parameter_specs, pid_parameter_specs
from mecanum_dynamics_sim.node import scheduled_gains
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


def test_sim_node_schedules_its_pid_gains_by_payload_mass():
    """pid_* are the empty vehicle's gains; a rider (payload_mass) moves them to RIDER_GAINS."""
    empty = {'pid_kp': 0.03, 'pid_ki': 2.0, 'pid_kd': 0.0}
    assert scheduled_gains({**empty, 'payload_mass': 0.0}) == PidGains(0.03, 2.0)
    assert scheduled_gains({**empty, 'payload_mass': 80.0}) == RIDER_GAINS
    assert 0.03 < scheduled_gains({**empty, 'payload_mass': 30.0}).kp < RIDER_GAINS.kp
