"""mecanum_identify's output loads into a namespaced or renamed sim_node (real rcl params-file
parsing, real sim_node process, parameters read back over its get_parameters service)."""

from __future__ import annotations

import pytest

from mecanum_calibration.cli import params_file

pytestmark = pytest.mark.ros

CALIBRATED = {'mass': 101.2, 'com_x': 0.047, 'com_y': -0.031, 'yaw_inertia': 4.7,
              'dry_friction': [0.03, 0.045, 0.05, 0.035], 'motor_stall_torque': 2.93}


def _read_back(ros_probe, node: str, names: list[str]) -> list:
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = ros_probe.node.create_client(GetParameters, f'{node}/get_parameters')
    assert client.wait_for_service(timeout_sec=30.0), f'{node} did not come up'
    future = client.call_async(GetParameters.Request(names=names))
    ros_probe.wait_for(future.done, timeout=30.0, what=f'parameters of {node}')
    return [parameter_value_to_python(v) for v in future.result().values]


RENAMED = ['-r', '__ns:=/fleet/a', '-r', '__node:=calibrated_sim']


@pytest.mark.parametrize('remap', [['-r', '__ns:=/x'], RENAMED])
def test_the_calibrated_file_applies_to_sim_node_under_any_namespace_and_name(remap, processes, ros_probe,
                                                                              tmp_path):
    path = tmp_path / 'calibrated.yaml'
    path.write_text(params_file(CALIBRATED, ['identified by a test']))
    processes.start('sim_node', '--ros-args', *remap, '--params-file', str(path))
    namespace = remap[1].split(':=')[1]
    name = remap[3].split(':=')[1] if len(remap) > 2 else 'sim_node'
    values = _read_back(ros_probe, f'{namespace}/{name}', list(CALIBRATED))
    for (key, wanted), value in zip(CALIBRATED.items(), values, strict=True):
        assert value == pytest.approx(wanted), key
