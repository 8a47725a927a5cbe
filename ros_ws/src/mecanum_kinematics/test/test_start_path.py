"""The start path every node shares (mecanum_ros_common.start), run as the real entry points.

A start error is one ``cannot start:`` line and exit status 2, never a traceback; an integer for a
float parameter means that float; a parameter no node of the process declares is named in a warning.
"""

import time

import pytest

pytestmark = pytest.mark.ros

# Each entry point with a float parameter it declares and arguments that keep it off real hardware.
NODES = {
    'kinematics_node': ('wheel_radius', []),
    'sim_node': ('m0', []),
    'driver_node': ('wheel_radius', ['-p', 'port:=/nonexistent']),
    'sim_stack': ('wheel_radius', []),
    'hardware_stack': ('wheel_radius', ['-p', 'port:=/nonexistent']),
    'mocap_node': ('offset_window', ['-p', 'port:=0']),
}
# What each logs once it runs.
RUNNING = {'driver_node': 'driving the board', 'mocap_node': 'named bodies'}


def start_log(processes, executable, *args):
    process = processes.start(executable, '--ros-args', *args)
    return process, processes.started[-1][1]


def assert_refused(process, log, *named):
    assert process.wait(90) == 2
    text = log.read_text()
    assert text.count('cannot start:') == 1, text
    assert 'Traceback' not in text, text
    for name in named:
        assert name in text, text


def wait_for_log(log, text, timeout=90.0):
    deadline = time.monotonic() + timeout
    while text not in log.read_text():
        assert time.monotonic() < deadline, f'no {text!r} in the log:\n{log.read_text()}'
        time.sleep(0.1)
    return log.read_text()


def yaml_file(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text('/**:\n  ros__parameters:\n' + text)
    return str(path)


@pytest.mark.parametrize('executable', sorted(NODES))
@pytest.mark.parametrize('value', ['abc', '[1.0, 2.0]'])
def test_a_parameter_of_the_wrong_type_is_one_line_and_exit_2(processes, executable, value):
    name, extra = NODES[executable]
    process, log = start_log(processes, executable, '-p', f'{name}:={value}', *extra)
    assert_refused(process, log, name)


@pytest.mark.parametrize('executable', sorted(NODES))
def test_a_subnormal_in_yaml_is_one_line_and_exit_2(processes, tmp_path, executable):
    name, extra = NODES[executable]
    process, log = start_log(processes, executable, '--params-file',
                             yaml_file(tmp_path, f'    {name}: 1e-320\n'), *extra)
    assert_refused(process, log, name, 'subnormal')


@pytest.mark.parametrize('executable', sorted(NODES))
def test_a_missing_params_file_is_one_line_and_exit_2(processes, tmp_path, executable):
    process, log = start_log(processes, executable, '--params-file', str(tmp_path / 'missing.yaml'),
                             *NODES[executable][1])
    assert_refused(process, log, 'missing.yaml')


@pytest.mark.parametrize('kind', ['unparsable', 'directory', 'not a mapping'])
def test_a_params_file_rcl_cannot_read_is_one_line_and_exit_2(processes, tmp_path, kind):
    if kind == 'directory':
        path = tmp_path / 'params.yaml'
        path.mkdir()
        path = str(path)
    elif kind == 'unparsable':
        path = yaml_file(tmp_path, '    wheel_radius: [0.05, 0.06\n')
    else:
        path = str(tmp_path / 'list.yaml')
        (tmp_path / 'list.yaml').write_text('- 1\n- 2\n')
    process, log = start_log(processes, 'kinematics_node', '--params-file', path)
    assert_refused(process, log, 'params.yaml' if kind != 'not a mapping' else 'list.yaml')


@pytest.mark.parametrize('value', ['""', 'true', '7'])
def test_every_wrong_type_of_a_float_parameter_is_one_line_and_exit_2(processes, value):
    """An empty string, a bool; and an int where an int cannot mean a float (a string parameter)."""
    name = 'wheel_radius' if value != '7' else 'odom_frame_id'
    process, log = start_log(processes, 'kinematics_node', '-p', f'{name}:={value}')
    assert_refused(process, log, name)


@pytest.mark.parametrize('executable', sorted(NODES))
def test_an_integer_for_a_float_parameter_means_that_float(processes, tmp_path, executable):
    """``-p wheel_radius:=1`` is what a user means by 1.0; so is a YAML ``1`` and a list of ints."""
    name, extra = NODES[executable]
    args = ['-p', f'{name}:=1', *extra]
    if executable != 'mocap_node':
        args += ['--params-file', yaml_file(tmp_path, '    roller_angles: [1, 1, 1, 1]\n')]
    process, log = start_log(processes, executable, *args)
    text = wait_for_log(log, RUNNING.get(executable, 'ready'))
    assert process.poll() is None and 'cannot start' not in text
    if executable == 'kinematics_node':
        assert 'wheel_radius=1.0' in text and 'roller_angles=(1.0, 1.0, 1.0, 1.0)' in text


@pytest.mark.parametrize('executable', sorted(NODES))
def test_each_start_parameter_no_node_declares_is_named(processes, tmp_path, executable):
    """A typo (wheel_radus) and a parameter of no node (rider_weight): one warning each, by name,
    from the -p line and from a params file; a stack's parameters of its other node are not named."""
    extra = NODES[executable][1]
    params = yaml_file(tmp_path, '    rider_weight: 80.0\n')
    process, log = start_log(processes, executable, '-p', 'wheel_radus:=0.07', '-p', 'cmd_timeout:=0.5',
                             '-p', 'm0:=20.0', '--params-file', params, *extra)
    text = wait_for_log(log, "'wheel_radus'")
    text = wait_for_log(log, "'rider_weight'")
    assert process.poll() is None
    assert "did you mean 'wheel_radius'" in text or executable == 'mocap_node'
    assert ("'cmd_timeout'" in text) == (executable == 'mocap_node')
    assert ("'m0'" in text) == (executable not in ('sim_node', 'sim_stack'))


@pytest.mark.parametrize(('executable', 'parameter'), [
    ('kinematics_node', 'publish_rate:=0.1'), ('sim_node', 'physics_rate:=1e12'),
    ('sim_stack', 'wheel_radius:=2.0'), ('hardware_stack', 'cmd_timeout:=1e-9')])
def test_a_start_value_out_of_its_range_names_the_parameter_and_the_range(processes, executable, parameter):
    name = parameter.split(':=')[0]
    process, log = start_log(processes, executable, '-p', parameter, '-p', 'port:=/nonexistent')
    assert_refused(process, log, name)
    assert 'Min:' in log.read_text() or 'must lie in' in log.read_text()
