"""Each node's parameters are declared once, in its spec list: the package README's table is the
rendered list, every shipped params file names only parameters of its node with values the node
takes, a file that says it holds the defaults holds them, and the geometry is read-only everywhere."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from syslib import REPO_ROOT

from mecanum_control.node import FOLLOWER_PARAMETERS
from mecanum_dynamics_sim.drive_parameters import motor_parameter_specs, pid_parameter_specs
from mecanum_dynamics_sim.node import SIM_PARAMETERS
from mecanum_kinematics import MecanumGeometry
from mecanum_kinematics.command import stop_parameter_specs
from mecanum_kinematics.node import KINEMATICS_PARAMETERS
from mecanum_ros_common.parameter_spec import check_values, defaults, markdown_table
from mecanum_ros_common.params_file import parameters_for
from mocap_bridge.node import MOCAP_PARAMETERS
from nexus_driver.node import DRIVER_PARAMETERS

SRC = REPO_ROOT / 'ros_ws' / 'src'
# package -> the spec list of its node (each package has one node with parameters)
NODE_SPECS = {
    'mecanum_kinematics': KINEMATICS_PARAMETERS,
    'mecanum_dynamics_sim': SIM_PARAMETERS,
    'nexus_driver': DRIVER_PARAMETERS,
    'mocap_bridge': MOCAP_PARAMETERS,
    'mecanum_control': FOLLOWER_PARAMETERS,
}
CONFIG_FILES = sorted((package, path) for package in NODE_SPECS
                      for path in (SRC / package / 'config').glob('*.yaml'))


@pytest.mark.parametrize('package', sorted(NODE_SPECS))
def test_the_readme_table_is_the_rendered_spec_list(package):
    readme = (SRC / package / 'README.md').read_text()
    assert markdown_table(NODE_SPECS[package]) in readme, (
        f'{package}/README.md: regenerate its parameter table from the spec list (markdown_table)')


@pytest.mark.parametrize('package', sorted(NODE_SPECS))
def test_every_parameter_is_declared_once(package):
    names = [spec.name for spec in NODE_SPECS[package]]
    assert len(names) == len(set(names))


@pytest.mark.parametrize('package', sorted(NODE_SPECS))
def test_every_default_passes_its_own_spec(package):
    check_values(NODE_SPECS[package], defaults(NODE_SPECS[package]))


def test_the_geometry_is_read_only_in_every_node_that_has_it():
    """The kinematics and driver nodes let wheel_radius change at run time while the simulator
    refused: the commands and the physics of sim_stack could silently disagree."""
    geometry = {spec.name for spec in MecanumGeometry.parameter_specs()}
    for package, specs in NODE_SPECS.items():
        present = [spec for spec in specs if spec.name in geometry]
        assert not present or {spec.name for spec in present} == geometry, package
        assert all(spec.read_only for spec in present), package


def _the_same_type(value: object, default: object) -> bool:
    """As the node reads it: an integer for a float is that float (IntAsFloatNode)."""
    if isinstance(default, bool) or isinstance(value, bool):
        return type(value) is type(default)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    if isinstance(default, list):
        return isinstance(value, list) and all(_the_same_type(v, default[0]) for v in value)
    return type(value) is type(default)


def _ros_parameters(path: Path) -> dict[str, object]:
    document = yaml.safe_load(path.read_text())
    assert list(document) == ['/**'], f'{path}: one /** section (every node of the process)'
    return dict(parameters_for(path, '/any_node').parameters)  # as rcl types the values


@pytest.mark.parametrize(('package', 'path'), CONFIG_FILES, ids=[p.name for _, p in CONFIG_FILES])
def test_a_shipped_params_file_names_only_its_nodes_parameters_with_valid_values(package, path):
    specs = {spec.name: spec for spec in NODE_SPECS[package]}
    values = _ros_parameters(path)
    unknown = sorted(set(values) - set(specs))
    assert not unknown, f'{path.name}: not parameters of the {package} node: {unknown}'
    for name, value in values.items():
        assert _the_same_type(value, specs[name].default), (path.name, name, value)
        specs[name].validate(value)


@pytest.mark.parametrize(('package', 'path'), CONFIG_FILES, ids=[p.name for _, p in CONFIG_FILES])
def test_a_params_file_that_says_it_holds_the_defaults_holds_them(package, path):
    if 'default' not in path.read_text().split('/**:')[0]:
        pytest.skip('does not claim to hold the defaults')
    wanted = defaults(NODE_SPECS[package])
    for name, value in _ros_parameters(path).items():
        default = wanted[name]
        if isinstance(default, float):
            assert math.isclose(value, default, rel_tol=1e-7), (name, value, default)
        else:
            assert value == default, (name, value, default)


# The nodes whose specs trajectory_follower shares: the drive it models (computed_torque_speed's
# set points go to sim_node's or the board's PI) and the stop limits it plays on wheel-level outputs.
FOLLOWER_SHARES = {'mecanum_dynamics_sim': [*pid_parameter_specs(derivative=False), *motor_parameter_specs()],
                   'mecanum_kinematics': [*stop_parameter_specs(), *stop_parameter_specs(e_stop=True)]}


@pytest.mark.parametrize('package', sorted(FOLLOWER_SHARES))
def test_the_follower_declares_the_drive_and_stop_specs_of_the_nodes_it_models(package):
    """One definition of each: the owning node declares the shared spec itself, and the follower the
    same spec (name, default, range, check, meaning), only fixed at start and its meaning prefixed with
    why it has it. A copy of a name, default or range in the follower could drift from the drive."""
    owner = NODE_SPECS[package]
    follower = {spec.name: spec for spec in FOLLOWER_PARAMETERS}
    for spec in FOLLOWER_SHARES[package]:
        assert spec in owner, (package, spec.name)
        mine = follower[spec.name]
        assert mine.read_only and mine.description.endswith(f': {spec.description}'), mine
        assert replace(mine, read_only=spec.read_only, description=spec.description) == spec


@pytest.mark.parametrize('package', sorted(FOLLOWER_SHARES))
def test_every_parameter_the_follower_names_like_a_node_it_models_is_that_nodes_spec(package):
    """A name the follower shares with sim_node or kinematics_node means what it means there."""
    owner = {spec.name: spec for spec in NODE_SPECS[package]}
    for mine in (spec for spec in FOLLOWER_PARAMETERS if spec.name in owner):
        spec = owner[mine.name]
        assert replace(mine, read_only=spec.read_only, description=spec.description) == spec
