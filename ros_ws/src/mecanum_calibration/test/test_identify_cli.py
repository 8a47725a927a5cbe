"""mecanum_identify on real rosbag2 bags of simulated runs with a hidden vehicle.

The hidden vehicle (calibration_runs): a rider of 80 kg at (6, -4) cm, bearing losses per wheel, a
motor 19 % weaker than the rated one with a rotor inertia; encoders of 3072 counts per turn with
noise. The CLI is given the weighed mass only; the wheel inertia is the thesis's default (the
rotor's part is unknown to it), so mass-like results carry that percent-level error.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest
import yaml
from calibration_runs import HIDDEN_MOTOR, HIDDEN_VEHICLE, RATE, bag_messages, record_run, write_run_bag

from mecanum_calibration.bag_input import read_recording, write_bag
from mecanum_calibration.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_PARTIAL, main
from mecanum_calibration.excitation import multisine
from mecanum_calibration.pipeline import prepare
from mecanum_calibration.validate import ModelParams, simulate
from mecanum_kinematics import MecanumGeometry

pytestmark = pytest.mark.slow

TRUTH = HIDDEN_VEHICLE.mass_properties
MASS = f'{HIDDEN_VEHICLE.mass:.1f}'


@pytest.fixture(scope='module')
def identified(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp('identified') / 'calibrated.yaml'
    code = main([str(bags['fit']), '-o', str(out), '--mass', MASS, '--validate', str(bags['other'])])
    return code, out


def test_the_hidden_parameters_are_recovered_within_the_stated_tolerances(identified):
    code, out = identified
    assert code == EXIT_OK
    document = yaml.safe_load(out.read_text())
    assert list(document) == ['/**'] and list(document['/**']) == ['ros__parameters']  # any node name
    p = document['/**']['ros__parameters']
    assert p['mass'] == pytest.approx(HIDDEN_VEHICLE.mass)
    assert abs(p['com_x'] - TRUTH.com_x) < 0.01          # within a centimetre
    assert abs(p['com_y'] - TRUTH.com_y) < 0.01
    assert p['yaw_inertia'] == pytest.approx(TRUTH.yaw_inertia, rel=0.10)
    assert p['motor_stall_torque'] == pytest.approx(HIDDEN_MOTOR.stall_torque, rel=0.05)
    # a duty run determines G_e + D_i per wheel
    total = np.array(p['viscous_friction']) + p['motor_damping']
    wanted = HIDDEN_MOTOR.damping + np.asarray(HIDDEN_VEHICLE.viscous_friction)
    np.testing.assert_allclose(total, wanted, rtol=0.05)
    np.testing.assert_allclose(p['dry_friction'], HIDDEN_VEHICLE.dry_friction, rtol=0.15)
    assert len(p['viscous_friction']) == len(p['dry_friction']) == 4
    header = out.read_text().split('/**:')[0]
    assert '+-' in header and 'only their sum per wheel' in header  # standard errors, the split
    assert out.with_suffix('.png').stat().st_size > 10_000


def test_the_calibrated_simulator_tracks_a_different_run_several_times_better(identified, bags):
    _, out = identified
    params = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    geometry = MecanumGeometry()
    prepared = prepare(read_recording(bags['other']))
    segment = prepared.segment(0, len(prepared.t))
    before = simulate(ModelParams.defaults(geometry), geometry, segment)
    after = simulate(ModelParams.defaults(geometry).with_values(params), geometry, segment)
    assert after.speed_rms * 3.0 < before.speed_rms
    assert after.position_rms * 3.0 < before.position_rms


def test_a_run_exciting_only_forward_motion_says_what_it_cannot_determine(forward_run, tmp_path, capsys):
    bag = write_run_bag(tmp_path / 'forward', forward_run)
    out = tmp_path / 'forward.yaml'
    assert main([str(bag), '-o', str(out), '--mass', MASS]) == EXIT_PARTIAL
    printed = capsys.readouterr().out
    params = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    # No yaw is commanded, so the yaw inertia and the CoM's x (its lever on the yaw rate) are not
    # determined. The CoM's y is: a forward push on an off-centre mass needs a yaw moment, which
    # the kinematically coupled wheels must supply, and the yaw row sees it.
    assert abs(params['com_y'] - TRUTH.com_y) < 0.01
    for name in ('com_x', 'yaw_inertia'):
        assert name not in params
        line = next(line for line in printed.splitlines() if line.strip().startswith(name))
        before_verdict = line.split('NOT DETERMINED')[0].strip()[len(name):]
        assert 'NOT DETERMINED' in line and not any(c.isdigit() for c in before_verdict)  # no number
    assert params['motor_stall_torque'] == pytest.approx(HIDDEN_MOTOR.stall_torque, rel=0.05)


def test_a_duty_run_without_a_known_quantity_is_refused_and_the_mass_sets_the_scale(bags, tmp_path, capsys):
    out = tmp_path / 'x.yaml'
    assert main([str(bags['fit']), '-o', str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('cannot start:') and '--mass' in err[0]
    assert not out.exists()
    # ten percent more mass: the gains and inertias follow (up to the fixed wheel inertia), the CoM not
    main([str(bags['fit']), '-o', str(out), '--mass', f'{1.1 * HIDDEN_VEHICLE.mass:.2f}'])
    heavier = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    assert heavier['motor_stall_torque'] == pytest.approx(1.1 * HIDDEN_MOTOR.stall_torque, rel=0.06)
    assert abs(heavier['com_x'] - TRUTH.com_x) < 0.01


def test_a_moment_run_needs_no_known_mass_and_separates_viscous_friction(tmp_path, capsys):
    """wheel_efforts (sim only, motors bypassed): the moments set the scale, D_i is measured alone."""
    moments = multisine(0.7, (0.03, 0.6), 40.0, RATE, seed=8)
    bag = write_run_bag(tmp_path / 'moments', record_run(moments, moments=True, seed=4),
                        input_topic='wheel_efforts')
    out = tmp_path / 'moments.yaml'
    assert main([str(bag), '-o', str(out)]) in (EXIT_OK, EXIT_PARTIAL)
    params = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    assert params['mass'] == pytest.approx(HIDDEN_VEHICLE.mass, rel=0.03)
    assert abs(params['com_x'] - TRUTH.com_x) < 0.01 and abs(params['com_y'] - TRUTH.com_y) < 0.01
    np.testing.assert_allclose(params['viscous_friction'], HIDDEN_VEHICLE.viscous_friction, atol=0.006)
    assert 'motor_stall_torque' not in params and 'motor_damping' not in params  # no duty, no motor


def test_a_known_motor_damping_separates_it_from_the_viscous_friction(bags, tmp_path):
    out = tmp_path / 'split.yaml'
    main([str(bags['fit']), '-o', str(out), '--mass', MASS, '--motor-damping', f'{HIDDEN_MOTOR.damping:.4f}'])
    params = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    np.testing.assert_allclose(params['viscous_friction'], HIDDEN_VEHICLE.viscous_friction, atol=0.006)
    assert 'only their sum' not in out.read_text()


def _messages_without(run, topic):
    return [m for m in bag_messages(run) if m.topic != topic]


def _hostile(kind, run, path):
    if kind == 'no input topic':
        return write_bag(path, _messages_without(run, '/wheel_duty'))
    if kind == 'no joint_states':
        return write_bag(path, _messages_without(run, '/joint_states'))
    if kind == 'all angles NaN':
        nan_run = type(run)(run.t, np.full_like(run.angles, math.nan), run.duty, run.pose, run.speeds)
        return write_run_bag(path, nan_run)
    if kind == 'too short':
        cut = 500  # 5 s
        short = type(run)(run.t[:cut], run.angles[:cut], run.duty[:cut], run.pose[:cut], run.speeds[:cut])
        return write_run_bag(path, short)
    if kind == 'long gap':
        keep = np.r_[0:2000, 2200:len(run.t)]
        gap = type(run)(run.t[keep], run.angles[keep], run.duty[keep], run.pose[keep], run.speeds[keep])
        return write_run_bag(path, gap)
    if kind == 'no excitation':
        return write_run_bag(path, run, inputs=np.zeros_like(run.duty))
    if kind == 'not a bag':
        path.mkdir()
        (path / 'metadata.yaml').write_text('this: is not a bag\n')
        return path
    return path  # missing


@pytest.mark.parametrize('kind', ['no input topic', 'no joint_states', 'all angles NaN', 'too short',
                                  'long gap', 'no excitation', 'not a bag', 'missing'])
def test_hostile_bags_give_one_line_and_exit_2(kind, other_run, tmp_path, capsys):
    bag = _hostile(kind, other_run, tmp_path / 'bag')
    out = tmp_path / 'out.yaml'
    assert main([str(bag), '-o', str(out), '--mass', MASS]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('cannot start: ')
    assert not out.exists()


def test_bad_messages_are_left_out_counted_and_the_rest_is_used(other_run, tmp_path, capsys):
    angles = other_run.angles.copy()
    angles[[700, 1500, 2100], 1] = math.nan          # three joint_states with a NaN
    duty = other_run.duty.copy()
    duty[900, 0] = 7.0                                # a duty outside [-1, 1]
    run = type(other_run)(other_run.t, angles, duty, other_run.pose, other_run.speeds)
    bag = write_run_bag(tmp_path / 'bag', run, inputs=duty)
    out = tmp_path / 'out.yaml'
    assert main([str(bag), '-o', str(out), '--mass', MASS]) in (EXIT_OK, EXIT_PARTIAL)
    printed = capsys.readouterr().out
    assert '3 joint_states messages left out: position not finite' in printed
    assert '1 wheel_duty messages left out: effort outside [-1, 1]' in printed
    assert '3 missing joint_states samples bridged' in printed


def test_the_entry_point_runs_as_a_process(bags, tmp_path):
    exe = shutil.which('mecanum_identify')
    assert exe is not None
    done = subprocess.run([exe, str(bags['other']), '-o', str(tmp_path / 'c.yaml')], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == EXIT_BAD_INPUT and done.stderr.startswith('cannot start: ')
