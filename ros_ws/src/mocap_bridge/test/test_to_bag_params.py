"""mocap_to_bag's --names: a params YAML (node-keyed or flat) or a comma list."""

import pytest

from mocap_bridge.params_file import load_names
from mocap_bridge.to_bag import NODE_DEFAULTS, main, node_parameters


def test_names_and_node_parameters_from_a_params_yaml_flat_yaml_and_comma_list(tmp_path):
    nested = tmp_path / 'params.yaml'
    nested.write_text("/**:\n  ros__parameters:\n    body_names: ['chair', '', ' hand ']\n"
                      "    vehicle_body: chair\n    vehicle_child_frame: chair\n    twist_cutoff_hz: 5.0\n")
    flat = tmp_path / 'flat.yaml'
    flat.write_text("body_names: [a, b]\n")
    assert load_names(str(nested)) == {0: 'chair', 2: 'hand'}
    assert node_parameters(str(nested)) == NODE_DEFAULTS | {
        'vehicle_body': 'chair', 'vehicle_child_frame': 'chair', 'twist_cutoff_hz': 5.0}
    assert load_names(str(flat)) == {0: 'a', 1: 'b'}
    assert node_parameters(str(flat)) == NODE_DEFAULTS
    assert load_names('x,,y') == {0: 'x', 2: 'y'}
    assert node_parameters('x,,y') == NODE_DEFAULTS == node_parameters('') and load_names('') == {}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_an_output_that_exists_is_refused_in_one_line_and_left_alone(tmp_path, capsys, storage):
    """It raised rosbags' WriterError (a traceback) past the converter's FileExistsError handler."""
    output = tmp_path / 'bag'
    output.mkdir()
    (output / 'keep.txt').write_text('mine')
    log = tmp_path / 'run.dtrack'  # never read: the bag is refused first
    assert main([str(log), '-o', str(output), '--format', 'dtrack', '--storage', storage]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f'mocap_to_bag: {output} exists' and 'Traceback' not in err
    assert sorted(p.name for p in output.iterdir()) == ['keep.txt']
