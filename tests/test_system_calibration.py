"""System test of the calibration loop: sim_node with a hidden vehicle -> mecanum_excite (duty) ->
bag -> mecanum_identify -> sim_node params file.

The hidden vehicle (sim_node's parameters, never told to the identification): an 80 kg rider off the
centre line (0.06 m ahead, 0.04 m right, 4 kg m^2 of his own), per-wheel dry friction, viscous
friction, a motor unlike the rated one (armature 2.6 Ohm), encoders of 3072 counts per turn as the
real board's. The identification is told the weighed total mass only.
Stated tolerances: yaw inertia within 5 %, the centre of mass within 1 cm, the motor gain G_u within
5 %, per wheel the speed damping G_e + D_i within 10 % and the dry friction within 0.015 N m; the
calibrated model tracks a second, different run (other seed and band) at least 3 times better than
the uncalibrated one (mecanum_identify's own validation on that bag).

Every parameter must come out determined at mecanum_identify's own standard-error rule (exit 0, no
--tolerance-factor). History: this test was an xfail while the identification was biased on
sim_node bags (com (0.052, -0.029) m for (0.047, -0.032), G_u 2.22 N m for 2.93, tracking 1.5 times
better). Three causes: the bag reader dropped every sample after a zero stamp (sim_node's clock
starts at 0); the differentiating filter's cut-off sat at 1.5 times the excitation band (0.9 Hz
here) and cut the Coriolis columns, products of two speeds reaching twice the band, on one side of
the equation only (yaw inertia 5 % high, the centre of mass 2-3 mm off); and under load sim_node
simulated a burst of periods past the duties still in flight (mecanum_excite's lead is 0.2 s), so
those acted late while the bag said at their stamps (one such run: G_u 30 % low, nothing
determined); a stamped duty stream now holds the simulation.
At 4 times the band (2.4 Hz) a run measured: every value within 0.1 %, 0.3 mm and 2 %
(dry friction), 38 times better tracking.
"""

from __future__ import annotations

import pytest
from syslib import identify

from mecanum_dynamics_sim import Body, MotorParams, VehicleParams

pytestmark = pytest.mark.ros

RIDER = Body(80.0, x=0.06, y=-0.04, yaw_inertia=4.0)
DRY = [0.03, 0.045, 0.05, 0.035]
VISCOUS = 0.02
MOTOR = MotorParams(resistance=2.6)
TRUE = VehicleParams().mass_properties.with_payload(RIDER)


def hidden_vehicle(namespace: str) -> list[str]:
    values = {'payload_mass': RIDER.mass, 'payload_x': RIDER.x, 'payload_y': RIDER.y,
              'payload_yaw_inertia': RIDER.yaw_inertia, 'viscous_friction': f'[{VISCOUS}]',
              'dry_friction': '[' + ','.join(map(str, DRY)) + ']',
              'motor_stall_torque': MOTOR.stall_torque, 'motor_damping': MOTOR.damping,
              'encoder_counts_per_rev': 3072, 'cmd_timeout': 1.0}
    args = ['--ros-args', '-r', f'__ns:=/{namespace}']
    for name, value in values.items():
        args += ['-p', f'{name}:={value}']
    return args


def excite(processes, namespace, bag, seed, band, duration):
    run = processes.start('mecanum_excite', '--target', 'sim', '--mode', 'duty', '--signal', 'multisine',
                          '--amplitude', '0.28', '--band', *map(str, band), '--duration', str(duration),
                          '--seed', str(seed), '--speed-limit', '12', '--output', str(bag),
                          '--ros-args', '-r', f'__ns:=/{namespace}')
    assert run.wait(timeout=duration * 4 + 120) == 0, processes.logs()[-3000:]


def test_identification_from_an_excitation_run_recovers_the_hidden_vehicle(processes, tmp_path):
    processes.start('sim_node', *hidden_vehicle('hidden'))
    fit_bag, other_bag = tmp_path / 'fit', tmp_path / 'other'
    excite(processes, 'hidden', fit_bag, seed=3, band=(0.03, 0.6), duration=60)
    excite(processes, 'hidden', other_bag, seed=11, band=(0.05, 0.8), duration=30)
    run = identify(processes, fit_bag, other_bag, TRUE.mass, tmp_path / 'calibrated.yaml')
    report = run.report
    assert run.code == 0, report  # every parameter determined
    found = run.found
    assert found['com_x'] == pytest.approx(TRUE.com_x, abs=0.01), report
    assert found['com_y'] == pytest.approx(TRUE.com_y, abs=0.01), report
    assert found['yaw_inertia'] == pytest.approx(TRUE.yaw_inertia, rel=0.05), report
    assert found['motor_stall_torque'] == pytest.approx(MOTOR.stall_torque, rel=0.05), report
    damping = [found['motor_damping'] + d for d in found['viscous_friction']]
    assert damping == pytest.approx([MOTOR.damping + VISCOUS] * 4, rel=0.10), report
    assert found['dry_friction'] == pytest.approx(DRY, abs=0.015), report
    better = run.times_better
    assert better and better[0] >= 3.0, report
