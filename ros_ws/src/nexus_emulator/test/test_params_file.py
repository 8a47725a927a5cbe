"""nexus_emulator --params-file: the board's vehicle in sim_node's parameter names."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from nexus_emulator.cli import vehicle_parameters
from nexus_emulator.plant import make_vehicle

CALIBRATED = """\
# written by mecanum_identify
/**:
  ros__parameters:
    mass: 101.2
    com_x: 0.045
    dry_friction: [0.03, 0.045, 0.05, 0.035]
    pid_kp: 0.5
other_node:
  ros__parameters:
    mass: 5.0
/robot1/sim_node:
  ros__parameters:
    payload_mass: 10.0
"""


def test_the_entries_for_every_node_and_for_sim_node_apply_in_file_order(tmp_path):
    path = tmp_path / 'calibrated.yaml'
    path.write_text(CALIBRATED)
    vehicle, ignored = vehicle_parameters(path, '/robot1/sim_node')
    assert vehicle == {'mass': 101.2, 'com_x': 0.045, 'dry_friction': [0.03, 0.045, 0.05, 0.035],
                       'payload_mass': 10.0}
    assert ignored == ['pid_kp']


def test_the_emulator_takes_what_sim_node_would_take_from_the_file(tmp_path):
    """rcl's rules (the old reader applied a namespaced sim_node's entry to every sim_node, ignored
    /ns/*, read 1e3 as a string and took a list of mixed types that sim_node cannot start with)."""
    path = tmp_path / 'calibrated.yaml'
    path.write_text(CALIBRATED + "/robot2/*:\n  ros__parameters:\n    payload_mass: 1e2\n")
    assert vehicle_parameters(path)[0] == {'mass': 101.2, 'com_x': 0.045,
                                           'dry_friction': [0.03, 0.045, 0.05, 0.035]}
    assert vehicle_parameters(path, '/robot2/sim_node')[0]['payload_mass'] == 100.0
    path.write_text('sim_node:\n  ros__parameters:\n    dry_friction: [0.03, 0, 0.05, 0.035]\n')
    with pytest.raises(ValueError, match='mixes types'):
        vehicle_parameters(path)


def test_the_entries_for_other_nodes_are_named_at_start(tmp_path):
    path = tmp_path / 'calibrated.yaml'
    path.write_text(CALIBRATED)
    with subprocess.Popen([sys.executable, '-m', 'nexus_emulator.cli', '--params-file', str(path),
                           '--namespace', 'robot1'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as board:
        try:
            assert board.stdout.readline().startswith('/dev/')  # the pty: started
        finally:
            board.terminate()
        err = board.communicate(timeout=60)[1]
    assert 'entries not for /robot1/sim_node, ignored: other_node' in err
    assert "not the vehicle's, ignored: pid_kp" in err and 'Traceback' not in err


@pytest.mark.parametrize('text', ['{', '[1, 2]', 'other_node: {ros__parameters: {mass: 5.0}}',
                                  'sim_node: [1]', '\udcff',
                                  '/robot1/sim_node: {ros__parameters: {mass: 5.0}}',
                                  'sim_node: {ros__parameters: {mass: 5.0, mass: 6.0}}'])
def test_a_broken_or_foreign_file_is_refused(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_bytes(text.encode('utf-8', 'surrogateescape'))
    with pytest.raises(ValueError, match=r'bad\.yaml'):
        vehicle_parameters(path)


def _speeds_after_a_duty_step(vehicle) -> np.ndarray:
    vehicle.set_duty([0.3, 0.3, 0.3, 0.3])
    vehicle.advance(0.05)
    return np.asarray(vehicle.state.wheel_speeds)


def test_a_heavier_vehicle_answers_the_same_duty_more_slowly():
    """The plant really is the file's vehicle: 100 kg more mass, the same 50 ms duty step, slower wheels
    (the motor's moment accelerates m + 4 J1/R^2 in translation)."""
    light = _speeds_after_a_duty_step(make_vehicle())
    heavy = _speeds_after_a_duty_step(make_vehicle(parameters={'payload_mass': 100.0}))
    assert np.all(light > 0.0) and np.all(heavy > 0.0)
    assert np.all(heavy < 0.5 * light)


def test_a_value_out_of_range_ends_the_start_with_one_line(tmp_path):
    path = tmp_path / 'v.yaml'
    path.write_text('sim_node:\n  ros__parameters:\n    payload_mass: -80.0\n')
    run = subprocess.run([sys.executable, '-m', 'nexus_emulator.cli', '--params-file', str(path)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines()[-1].startswith('cannot start:')
    assert 'payload_mass' in run.stderr and 'Traceback' not in run.stderr


@pytest.mark.parametrize(('text', 'args', 'reason'), [
    ('sim_node:\n  ros__parameters:\n    dry_friction: [0.03, 0, 0.05, 0.035]\n', [], 'mixes types'),
    ('/robot1/sim_node:\n  ros__parameters:\n    mass: 90.0\n', [], 'no entry for /sim_node'),
    ('sim_node: {ros__parameters: {mass: 90.0}}', ['--namespace', 'a b'], 'not a fully qualified')])
def test_a_file_sim_node_would_not_take_ends_the_start_with_one_line(tmp_path, text, args, reason):
    path = tmp_path / 'v.yaml'
    path.write_text(text)
    run = subprocess.run([sys.executable, '-m', 'nexus_emulator.cli', '--params-file', str(path), *args],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and run.stderr.count('\n') == 1, run.stderr
    assert run.stderr.startswith('cannot start:') and reason in run.stderr
