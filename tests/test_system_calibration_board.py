"""System test of the calibration loop on the board: the Nexus board emulator (a real pty, its
firmware model decoding 3072-count encoders, FEEDBACK streaming at 50 Hz) driving a hidden vehicle
from a params file -> driver_node on that pty -> mecanum_excite --target board --mode duty (SET_PWM)
-> bag -> mecanum_identify -> the identified params file loaded back into the emulator.

The hidden vehicle (the sim test's, as the emulator's --params-file in sim_node's parameter names,
never told to the identification): an 80 kg rider off the centre line (0.06 m ahead, 0.04 m right,
4 kg m^2 of his own), per-wheel dry friction, viscous friction, a motor unlike the rated one
(armature 2.6 Ohm). The identification is told the weighed total mass only.
Stated tolerances: yaw inertia within 5 %, the centre of mass within 1 cm, the motor gain G_u within
5 %, per wheel the speed damping G_e + D_i within 10 % and the dry friction within 0.015 N m; the
calibrated model tracks a second, different run (other seed and band) at least 3 times better than
the uncalibrated one (mecanum_identify's own validation on that bag). The identified file, given to
the emulator, makes a vehicle whose parameters are the identified ones.
Run time: about 60 + 30 s of excitation, plus start-up and the identification (2-3 min in all; a
run broken by a gap is recorded again, up to 3 times).

Strict, all of it: two unbroken runs through driver_node, mecanum_identify ends with 0 or 3, its
file read by the emulator makes exactly the identified vehicle, and every stated tolerance holds.
What it took: driver_node stamps joint_states with the board's sample times and publishes the duties
the board ACKed (wheel_duty_applied), which mecanum_excite records as the input (before, the
identification refused the bags for gaps, or found no motor at all: G_u 0.04 N m, the recorded duty
acting up to 2 s after its stamp on a loaded host); the emulator catches up short stalls of its
process; the identification's low-pass passes twice the excitation band (the Coriolis products),
which also ended the bias the sim test showed. A run in the full suite: com (0.0471, -0.0314) m for
(0.0474, -0.0316), yaw inertia 4.73 for 4.66 kg m^2, G_u 2.910 for 2.932 N m, dry friction within
2 %, 40 times better on the other run.
"""

from __future__ import annotations

import pytest
import yaml
from syslib import identify, wait_until
from test_system_calibration import DRY, MOTOR, RIDER, TRUE, VISCOUS  # the sim test's hidden vehicle

from nexus_driver.emulator_harness import control_request

pytestmark = pytest.mark.ros


def hidden_vehicle_file(path):
    values = {'payload_mass': RIDER.mass, 'payload_x': RIDER.x, 'payload_y': RIDER.y,
              'payload_yaw_inertia': RIDER.yaw_inertia, 'viscous_friction': [VISCOUS],
              'dry_friction': DRY, 'motor_stall_torque': MOTOR.stall_torque,
              'motor_damping': MOTOR.damping}
    path.write_text(yaml.safe_dump({'sim_node': {'ros__parameters': values}}))
    return path


def excite(processes, bag, seed, band, duration, tries=3):
    """One unbroken excitation run into ``bag`` (or ``bag``-2, -3: a run mecanum_excite stopped at a gap
    in joint_states is kept and recorded again; on a loaded host the emulator's process can stall
    beyond driver_node's 0.3 s feedback timeout, and the re-handshake leaves a gap)."""
    for k in range(tries):
        path = bag if k == 0 else bag.with_name(f'{bag.name}-{k + 1}')
        run = processes.start('mecanum_excite', '--target', 'board', '--mode', 'duty',
                              '--signal', 'multisine', '--amplitude', '0.28', '--band', *map(str, band),
                              '--duration', str(duration), '--seed', str(seed), '--speed-limit', '12',
                              '--output', str(path))
        code = run.wait(timeout=duration * 4 + 120)
        if code == 0:
            return path
        assert code == 4 and 'gap' in processes.started[-1][1].read_text(), processes.logs()[-3000:]
    raise AssertionError(f'{tries} runs broken by gaps in joint_states: {processes.logs()[-3000:]}')


def assert_the_emulator_takes(path, found: dict) -> None:
    """The identified file, as the emulator reads it (--params-file), makes a vehicle with exactly the
    identified parameters (the motors' rotor inertia comes on top of the wheel inertia, as in sim_node)."""
    from mecanum_dynamics_sim.vehicle_config import vehicle_setup
    from nexus_emulator.cli import vehicle_parameters
    from nexus_emulator.plant import make_vehicle

    parameters, ignored = vehicle_parameters(path)
    assert not ignored and parameters == found
    vehicle = make_vehicle(parameters=parameters)
    loaded = vehicle.simulator.model.mass_properties
    for name in ('mass', 'com_x', 'com_y', 'yaw_inertia'):
        if name in found:
            assert getattr(loaded, name) == pytest.approx(found[name], rel=1e-12), name
    if 'wheel_inertia' in found:
        assert loaded.wheel_inertia == pytest.approx(found['wheel_inertia'] + vehicle.motor.reflected_inertia)
    motor = {'motor_stall_torque': vehicle.motor.stall_torque, 'motor_damping': vehicle.motor.damping}
    for name, value in motor.items():
        if name in found:
            assert value == pytest.approx(found[name], rel=1e-12), name
    for name in ('viscous_friction', 'dry_friction'):
        if name in found:
            assert list(getattr(vehicle.vehicle, name)) == pytest.approx(found[name], rel=1e-12), name
    assert vehicle_setup(parameters).loaded == loaded


def test_identification_through_driver_node_recovers_the_emulated_vehicle(processes, tmp_path):
    link, control = tmp_path / 'nexus', tmp_path / 'nexus.ctl'
    processes.start('nexus_emulator', '--link', str(link), '--control', str(control),
                    '--params-file', str(hidden_vehicle_file(tmp_path / 'hidden.yaml')))
    wait_until(lambda: link.exists() and control.exists(), 60, 'the emulator pty link')
    processes.start('driver_node', '--ros-args', '-p', f'port:={link}')
    fit_bag = excite(processes, tmp_path / 'fit', seed=3, band=(0.03, 0.6), duration=60)
    other_bag = excite(processes, tmp_path / 'other', seed=11, band=(0.05, 0.8), duration=30)
    print('emulator:', control_request(control, 'stats'))
    run = identify(processes, fit_bag, other_bag, TRUE.mass, tmp_path / 'calibrated.yaml',
                   '--tolerance-factor', '25')
    assert run.code in (0, 3)
    found = run.found
    print(run.report)
    assert_the_emulator_takes(run.params_file, found)
    missed = [f'{name} {got} for {want}' for name, got, want, ok in judged(found, run.times_better) if not ok]
    assert not missed, 'not within the stated tolerances: ' + '; '.join(missed)


def judged(found: dict, better: list[float]) -> list[tuple[str, object, object, bool]]:
    """(name, identified, true, within the stated tolerance) for every stated tolerance; ``better``:
    how many times better the calibrated model tracked the other run (Identification.times_better)."""
    missing = object()
    get = lambda name: found.get(name, missing)  # noqa: E731 (not determined: not in the file)
    damping = ([get('motor_damping') + d for d in get('viscous_friction')]
               if get('motor_damping') is not missing and get('viscous_friction') is not missing else missing)
    rows = [('com_x', get('com_x'), TRUE.com_x, pytest.approx(TRUE.com_x, abs=0.01)),
            ('com_y', get('com_y'), TRUE.com_y, pytest.approx(TRUE.com_y, abs=0.01)),
            ('yaw_inertia', get('yaw_inertia'), TRUE.yaw_inertia, pytest.approx(TRUE.yaw_inertia, rel=0.05)),
            ('motor_stall_torque', get('motor_stall_torque'), MOTOR.stall_torque,
             pytest.approx(MOTOR.stall_torque, rel=0.05)),
            ('G_e + D_i', damping, [MOTOR.damping + VISCOUS] * 4,
             pytest.approx([MOTOR.damping + VISCOUS] * 4, rel=0.10)),
            ('dry_friction', get('dry_friction'), DRY, pytest.approx(DRY, abs=0.015))]
    out = [(name, got, want, got is not missing and got == tolerance) for name, got, want, tolerance in rows]
    return [*out, ('times better on the other run', better[:1], '>= 3', bool(better) and better[0] >= 3.0)]
