"""System test of the stop through the board emulator: hardware_stack (kinematics_node's stop
profile -> driver_node -> the serial protocol on a real pty) and nexus_emulator (the firmware's
10 ms speed PID, the motors and the vehicle, in real time), for the 20 kg platform and with a 100 kg
rider 0.1 m ahead and 0.08 m left of base_link. From 0.5 m/s straight ahead: the stop when the
commands end (cmd_timeout) and the e-stop (``e_stop`` true while the drive command goes on). With
the rider too the drive ramps up at kinematics_node's default 1.0 m/s^2: its wheels fall behind at
the current limit, which the firmware's runaway guard tells from a runaway (it judges the speed).

Stated limits: reverse travel <= 1 mm; peak deceleration (mean over 20 ms) <= the configured limit
+ 10 % (stop_decel 1.0 m/s^2, e_stop_decel 2.5 m/s^2: kinematics_node's defaults), with and
without the rider.

Judged on the emulator's ground truth (its control socket's ``state``: the simulated vehicle's
true pose and body twist on board time), not on driver_node's odom: odom is the encoders'
dead reckoning at the feedback rate, speeds measured over the firmware's 40 ms count window, which
would smooth a jolt or a roll-back away, and it would judge the driver by its own numbers. The
board's clock skips the emulator's stalls, so a loaded machine only thins the samples (the mean
deceleration is then over longer spans) and the roll-back is read from the true position, which
sparse samples do not lose.
"""

from __future__ import annotations

import pytest
from syslib import session

from mecanum_control.evaluation import OFF_CENTRE_RIDER
from mecanum_kinematics.command import CommandLimits

LOADS = {'20kg': None, 'rider100kg_off_centre': OFF_CENTRE_RIDER}
LIMITS = {'cmd_timeout': CommandLimits().stop.linear_decel, 'e_stop': CommandLimits().e_stop.linear_decel}
SPEED = 0.5  # m/s


@pytest.fixture(scope='module', params=list(LOADS))
def stops(request, tmp_path_factory):
    from mecanum_bringup.stop_trial import StopTrials, start_loaded_stack

    with session(tmp_path_factory.mktemp(f'stop-{request.param}')) as (processes, probe, tmp):
        board = start_loaded_stack(processes, tmp / 'board', LOADS[request.param])
        trials = StopTrials(probe.node, board.control_path)
        try:
            trials.wait_ready()
            yield {kind: trials.run(SPEED, kind) for kind in LIMITS}
        finally:
            trials.close()


@pytest.mark.ros
@pytest.mark.parametrize('kind', list(LIMITS))
def test_a_stop_through_the_emulator_never_reverses(stops, kind):
    trial = stops[kind]
    result = trial.result
    assert trial.samples > 50, 'too few ground-truth samples over the stop'
    assert result.speed == pytest.approx(SPEED, abs=0.03), 'the drive did not reach 0.5 m/s'
    assert result.reverse_travel <= 1e-3, f'{kind}: {result.reverse_travel * 1e3:.2f} mm backwards'
    assert 0.0 < result.distance < 1.5 and result.duration < 5.0


# The board's set point ramps from one command to the next (firmware main.c ramp_command, the
# emulator's SetpointRamp): kinematics_node's ticks and DDS delivery bunch the profile's commands in
# time under load, and a board that took each as a step followed that staircase and braked the
# 20 kg vehicle at up to 1.14 m/s^2 (0.93-1.03 in 11 of 12 stops; with the rider the motors' current
# limit keeps it near 0.6). Offline and exact: nexus_emulator/test/test_stop_through_board.py.
@pytest.mark.ros
@pytest.mark.parametrize('kind', list(LIMITS))
def test_a_stop_through_the_emulator_brakes_within_the_limit(stops, kind):
    result = stops[kind].result
    assert result.peak_decel <= LIMITS[kind] * 1.1, f'{kind}: peak {result.peak_decel:.2f} m/s^2'
