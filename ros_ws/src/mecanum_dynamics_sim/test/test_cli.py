"""mecanum_sim: every scenario runs, prints the thesis's figure boxes, writes PNG and CSV."""

import csv
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mecanum_dynamics_sim.cli import CSV_COLUMNS, main
from mecanum_dynamics_sim.scenarios import SCENARIOS, get_scenario


def boxes(text):
    """{model title: {'Xc': .., 'Yc': .., 'psi_c': .., 'M1': ..}} parsed from the printed boxes."""
    result, current = {}, None
    for line in text.splitlines():
        if line.endswith('Model'):
            current = result.setdefault(line, {})
        match = re.match(r'(Xc|Yc|psi_c|M\d) : (-?[\d.]+)', line)
        if match and current is not None:
            current[match.group(1)] = float(match.group(2))
    return result


def test_list_names_every_scenario(capsys):
    assert main(['list']) == 0
    out = capsys.readouterr().out
    for name in SCENARIOS:
        assert re.search(rf'^{name}\s', out, re.MULTILINE)
    assert len(SCENARIOS) == 13  # Table 4.1, the complex run of Fig. 4.19 and the 9 deg ramp


@pytest.mark.parametrize('name', list(SCENARIOS))
def test_every_scenario_runs_and_prints_both_boxes(name, capsys):
    assert main(['scenario', name, '--duration', '1.0']) == 0
    printed = boxes(capsys.readouterr().out)
    assert set(printed) == {'Suggested Model', 'Approximated Model'}
    moments = SCENARIOS[name].moments
    for box in printed.values():
        assert set(box) == {'Xc', 'Yc', 'psi_c', 'M1', 'M2', 'M3', 'M4'}
        # At 1 s the Fig. 4.1 ramp is half-way to the held moments.
        half = np.multiply(moments, 0.5)
        np.testing.assert_allclose([box[f'M{i}'] for i in range(1, 5)], half, atol=0.006)


def test_complex_run_writes_csv_and_png_that_match_the_box(tmp_path, capsys):
    png, table = tmp_path / 'complex.png', tmp_path / 'complex.csv'
    assert main(['scenario', 'complex', '--plot', str(png), '--csv', str(table)]) == 0
    printed = boxes(capsys.readouterr().out)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000
    with table.open() as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == CSV_COLUMNS
    steps = round(get_scenario('complex').duration / 1e-3) + 1
    assert len(rows) == 1 + 2 * steps
    last = {model: [r for r in rows[1:] if r[0] == model][-1] for model in ('suggested', 'approximation')}
    box = printed['Suggested Model']
    assert float(last['suggested'][2]) == pytest.approx(box['Xc'], abs=0.006)
    assert float(last['suggested'][3]) == pytest.approx(box['Yc'], abs=0.006)
    assert math.degrees(float(last['suggested'][4])) == pytest.approx(box['psi_c'], abs=0.006)
    # The thesis's description of Fig. 4.19: about 5 m towards -x, 3 m towards -y, 6 turns.
    assert -7.0 < box['Xc'] < -5.0 and -4.0 < box['Yc'] < -3.0
    assert 5.0 < -box['psi_c'] / 360.0 < 6.5


def test_boxes_of_figs_4_17_and_4_18_at_6_745_s(capsys):
    # docs/models.md: the thesis's runs pass through its printed boxes at t = 6.745 s (not 8 s);
    # Fig. 4.17's unprinted mass shift fits rho1 = 0.3, rho2 = 0.1.
    assert main(['scenario', 'lateral_arc', '--duration', '6.745']) == 0
    printed = boxes(capsys.readouterr().out)
    suggested, approximated = printed['Suggested Model'], printed['Approximated Model']
    assert suggested['psi_c'] == pytest.approx(-19885.38, abs=5.0)
    assert suggested['Xc'] == pytest.approx(-0.51, abs=0.02)
    assert suggested['Yc'] == pytest.approx(0.05, abs=0.05)
    assert approximated['Xc'] == pytest.approx(0.00, abs=0.01)
    assert approximated['Yc'] == pytest.approx(-27.52, abs=0.05)
    assert main(['scenario', 'curve', '--model', 'suggested', '--rho-rear', '0.3', '--rho-front', '0.1',
                 '--duration', '6.745']) == 0
    curve = boxes(capsys.readouterr().out)['Suggested Model']
    assert curve['Xc'] == pytest.approx(0.09, abs=0.02)
    assert curve['Yc'] == pytest.approx(-0.87, abs=0.05)
    assert curve['psi_c'] == pytest.approx(-13572.09, abs=5.0)
    assert [curve[f'M{i}'] for i in range(1, 5)] == [0.9, 0.27, 0.9, 0.27]


def test_one_model_and_shifted_mass(capsys):
    assert main(['scenario', 'left', '--model', 'suggested', '--rho-front', '0.15', '--rho-rear', '0.25',
                 '--duration', '3']) == 0
    out = capsys.readouterr().out
    assert 'rho_front = 0.150 m, rho_rear = 0.250 m' in out
    printed = boxes(out)
    assert set(printed) == {'Suggested Model'}
    # sec. 4.3.1: mass nearer the front axle (rho_rear > rho_front) and "left": forward-left.
    assert printed['Suggested Model']['Xc'] > 0.0 and printed['Suggested Model']['Yc'] > 0.0


@pytest.mark.parametrize('argv', [['scenario', 'sideways'], ['scenario', 'left', '--duration', '-1'],
                                  ['scenario', 'left', '--rho-front', '-0.1'],
                                  ['scenario', 'left', '--dt', '0'],
                                  ['scenario', 'left', '--duration', '0.0105'],
                                  ['scenario', 'left', '--slope', '90'],
                                  ['scenario', 'left', '--slope', 'nan'],
                                  ['ramp', '--slope', '-1'], ['ramp', '--rider-mass', 'inf']])
def test_bad_arguments_exit_with_2(argv, capsys):
    assert main(argv) == 2
    assert 'mecanum_sim:' in capsys.readouterr().err


def test_slope_option_and_the_ramp_scenario(capsys):
    assert main(['scenario', 'ramp', '--duration', '4.0', '--model', 'suggested']) == 0
    out = capsys.readouterr().out
    assert 'slope 9 deg' in out and boxes(out)['Suggested Model']['Xc'] > 0.0   # the empty vehicle climbs
    assert main(['scenario', 'forward', '--duration', '4.0', '--model', 'suggested', '--slope', '20.5']) == 0
    out = capsys.readouterr().out
    assert 'slope 20.5 deg' in out and boxes(out)['Suggested Model']['Xc'] < 0.0  # beyond 20.3 deg: back


def test_ramp_command_prints_the_holding_moments(capsys):
    assert main(['ramp']) == 0
    out = capsys.readouterr().out
    assert 'M = (+0.407, +0.407, +0.407, +0.407) N m: holds' in out
    assert 'M = (+2.325, +2.325, +2.325, +2.325) N m: cannot hold' in out
    assert 'steepest slope it holds facing uphill: 3.47 deg' in out


def test_console_script_is_installed():
    script = Path(sys.executable).with_name('mecanum_sim')
    result = subprocess.run([str(script), 'scenario', 'rotation', '--duration', '0.5'], capture_output=True,
                            text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert 'Suggested Model' in result.stdout and 'psi_c' in result.stdout
