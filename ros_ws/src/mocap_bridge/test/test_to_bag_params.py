"""mocap_to_bag's --names: a params YAML (node-keyed or flat) or a comma list."""

from mocap_bridge.to_bag import load_names, vehicle_from


def test_names_and_vehicle_from_a_params_yaml_flat_yaml_and_comma_list(tmp_path):
    nested = tmp_path / 'params.yaml'
    nested.write_text("/**:\n  ros__parameters:\n    body_names: ['chair', '', ' hand ']\n"
                      "    vehicle_body: chair\n")
    flat = tmp_path / 'flat.yaml'
    flat.write_text("body_names: [a, b]\n")
    assert load_names(str(nested)) == {0: 'chair', 2: 'hand'}
    assert vehicle_from(str(nested)) == 'chair'
    assert load_names(str(flat)) == {0: 'a', 1: 'b'}
    assert vehicle_from(str(flat)) == ''
    assert load_names('x,,y') == {0: 'x', 2: 'y'}
    assert vehicle_from('x,,y') == '' and vehicle_from('') == '' and load_names('') == {}
