"""mocap_to_bag's --names: a params YAML (node-keyed or flat) or a comma list."""

import pytest

from mocap_bridge.params_file import load_names
from mocap_bridge.recording import MocapFileError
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


def test_a_params_yaml_of_several_entries_gives_the_node_what_rcl_gives_it(tmp_path):
    """Entries for every node and for mocap_node merge in file order (it was read as one flat
    mapping: no names at all); a namespace picks its node's entries; another node's file is refused."""
    path = tmp_path / 'params.yaml'
    path.write_text("/**:\n  ros__parameters:\n    body_names: [chair, hand]\n    twist_cutoff_hz: 5.0\n"
                    "mocap_node:\n  ros__parameters:\n    vehicle_body: chair\n"
                    "/lab/*:\n  ros__parameters:\n    body_names: [a, b, c]\n")
    assert load_names(str(path)) == {0: 'chair', 1: 'hand'}
    assert node_parameters(str(path)) == NODE_DEFAULTS | {'vehicle_body': 'chair', 'twist_cutoff_hz': 5.0}
    assert load_names(str(path), '/lab/mocap_node') == {0: 'a', 1: 'b', 2: 'c'}
    path.write_text("other_node:\n  ros__parameters:\n    body_names: [chair]\n")
    with pytest.raises(MocapFileError, match=r'no entry for /mocap_node \(entries: other_node'):
        load_names(str(path))


@pytest.mark.parametrize('text', ['mocap_node: {ros__parameters: {body_names: [a, 1]}}',
                                  'mocap_node: {body_names: [a]}', '{',
                                  'body_names: [a, a]\nbody_names: [b]'])
def test_a_params_yaml_rcl_would_refuse_is_one_error_naming_the_file(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(MocapFileError, match=r'bad\.yaml'):
        load_names(str(path))


def test_mocap_to_bag_reads_the_entries_of_its_namespace(tmp_path, capsys):
    params = tmp_path / 'params.yaml'
    params.write_text("/lab/mocap_node:\n  ros__parameters:\n    twist_cutoff_hz: -1.0\n")
    log = tmp_path / 'run.dtrack'  # never read: the parameters are refused first
    assert main([str(log), '-o', str(tmp_path / 'bag'), '--names', str(params), '--namespace', 'lab']) == 2
    assert 'twist_cutoff_hz' in capsys.readouterr().err
    assert main([str(log), '-o', str(tmp_path / 'bag'), '--names', str(params)]) == 2
    assert 'no entry for /mocap_node' in capsys.readouterr().err
