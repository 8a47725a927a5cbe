"""`colcon build` of ros_ws produces install/<pkg>/lib/<pkg>/<executable> for every entry point.

What a stock ROS 2 Jazzy user does (docker/Dockerfile too), with colcon from the venv and every base
directory in a temporary folder, so the source tree stays clean.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from syslib import REPO_ROOT, SRC, packages


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp('colcon')
    colcon = Path(sys.executable).with_name('colcon')
    result = subprocess.run(
        [str(colcon), '--log-base', str(base / 'log'), 'build', '--base-paths', str(SRC),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
         '--event-handlers', 'console_direct-'],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, 'PYTHONDONTWRITEBYTECODE': '1'})
    assert result.returncode == 0, f'colcon build failed:\n{result.stdout}\n{result.stderr}'
    return base / 'install'


@pytest.mark.slow
def test_every_package_is_built(colcon_install):
    for package in packages():
        share = colcon_install / package.name / 'share' / package.name
        assert (share / 'package.xml').is_file(), package.name
        marker = colcon_install / package.name / 'share' / 'ament_index' / 'resource_index' / 'packages'
        assert (marker / package.name).is_file(), f'{package.name}: no ament index marker'
        for config in sorted((package.path / 'config').glob('*.yaml')):  # params files, for --params-file
            assert (share / 'config' / config.name).is_file(), f'{package.name}: {config.name} not installed'


# Libraries only: the shared ROS layer has no executable of its own.
LIBRARIES = {'mecanum_ros_common'}


@pytest.mark.slow
@pytest.mark.parametrize('package', packages(), ids=lambda p: p.name)
def test_every_console_script_is_installed_where_ros2_run_looks(colcon_install, package):
    scripts = package.console_scripts()
    if package.name in LIBRARIES:
        assert not scripts, f'{package.name} is a library: its executables belong to other packages'
        return
    assert scripts, f'{package.name} has no console_scripts'
    for script in scripts:
        exe = colcon_install / package.name / 'lib' / package.name / script
        assert exe.is_file(), f'missing {exe} (setup.cfg script_dir/install_scripts?)'
        assert os.access(exe, os.X_OK), f'{exe} is not executable'


@pytest.mark.slow
def test_an_installed_entry_point_runs_from_the_colcon_install(colcon_install):
    """The installed script imports its modules from install/ (its own package and the ones it
    depends on, as a sourced install puts them on the path), not from the source tree."""
    sites = [next((colcon_install / name / 'lib').glob('python3*/site-packages'))
             for name in ('mecanum_bringup', 'mecanum_ros_common')]
    exe = colcon_install / 'mecanum_bringup' / 'lib' / 'mecanum_bringup' / 'bag_record'
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(map(str, sites))}
    result = subprocess.run([sys.executable, str(exe), '--help'], capture_output=True, text=True,
                            timeout=60, env=env, cwd=colcon_install)
    assert result.returncode == 0, result.stderr
    assert 'bag_record' in result.stdout
