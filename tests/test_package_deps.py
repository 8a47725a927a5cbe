"""Every ROS package a module imports is declared in its package.xml, and every key resolves.

An AST scan of each package's Python files (the package's own modules against exec/depend keys,
its test/ folder against test_depend too) maps each imported top-level module to its rosdep key:
ROS packages by their own name, Python libraries by the rosdep key of Debian's python3-* package.
A few libraries have no rosdep key (pip only); those must be in the Dockerfile's pip install line.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest
from syslib import REPO_ROOT, Package, packages

# Python module → rosdep key (rosdistro's rosdep/python.yaml).
PYTHON_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'serial': 'python3-serial',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
    'setuptools': 'python3-setuptools',
}
# No rosdep key: installed with pip (docker/Dockerfile: pip install --break-system-packages).
PIP_ONLY = {'rosbags', 'c3d'}
# ROS packages of a stock Jazzy install that the PyPI wheels of this venv do not ship.
STOCK_ROS_ONLY = {'tf2_msgs', 'tf2_ros', 'teleop_twist_keyboard', 'ros2cli', 'rosbag2_py'}


def ros_packages() -> set[str]:
    index = Path(sys.prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
    known = {p.name for p in index.iterdir()} if index.is_dir() else set()
    return known | {p.name for p in packages()} | STOCK_ROS_ONLY


def _catches_import_error(node: ast.Try) -> bool:
    for handler in node.handlers:
        names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
        if any(isinstance(n, ast.Name) and n.id in ('ImportError', 'ModuleNotFoundError') for n in names):
            return True
    return False


def imported_modules(files: list[Path]) -> dict[str, tuple[Path, bool]]:
    """Top-level module name → (first file importing it, optional?) for absolute imports.

    An import is optional (feature-detected) when every import of it sits in the body of a
    ``try`` that catches ImportError/ModuleNotFoundError."""
    found: dict[str, tuple[Path, bool]] = {}
    for path in files:
        tree = ast.parse(path.read_text(), str(path))
        guarded = {id(n) for t in ast.walk(tree) if isinstance(t, ast.Try) and _catches_import_error(t)
                   for stmt in t.body for n in ast.walk(stmt)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                optional = id(node) in guarded
                first, was_optional = found.get(top, (path, True))
                found[top] = (first, was_optional and optional)
    return found


def required_keys(package: Package, files: list[Path]) -> dict[str, str]:
    """rosdep key → why (file) for the imports of ``files``; pip-only modules map to 'pip:<name>'.

    Feature-detected ROS packages (e.g. tf2_msgs, absent from the PyPI wheels) must still be
    declared: a stock install has them and the node uses them there."""
    ros = ros_packages()
    keys: dict[str, str] = {}
    for module, (path, optional) in imported_modules(files).items():
        where = str(path.relative_to(REPO_ROOT))
        if optional and module not in ros:
            continue  # feature-detected third-party library: may be absent
        if module in sys.stdlib_module_names or module == package.name or module == '__future__':
            continue
        if module in ros:
            keys[module] = where
        elif module in PYTHON_KEYS:
            keys[PYTHON_KEYS[module]] = where
        elif module in PIP_ONLY:
            keys[f'pip:{module}'] = where
        else:
            local = (path.parent / f'{module}.py').exists() or (path.parent / module).is_dir()
            if not local:  # test helpers next to the tests are fine
                keys[f'unknown:{module}'] = where
    return keys


def support_module_files(package: Package) -> list[Path]:
    """``<package>/testing.py``: support for its own tests and those of packages depending on it
    (it may import test dependencies; no runtime module imports it)."""
    return [p for p in [package.path / package.name / 'testing.py'] if p.exists()]


def source_files(package: Package) -> list[Path]:
    support = support_module_files(package)
    return [p for p in (package.path / package.name).rglob('*.py') if p not in support]


def files_of_tests(package: Package) -> list[Path]:
    tests = list((package.path / 'test').rglob('*.py')) if (package.path / 'test').is_dir() else []
    return tests + support_module_files(package)




PACKAGES = packages()


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: p.name)
def test_runtime_imports_are_declared(package):
    declared = package.dependencies('depend', 'exec_depend')
    needed = required_keys(package, source_files(package))
    unknown = {k: v for k, v in needed.items() if k.startswith('unknown:')}
    assert not unknown, f'{package.name}: imports with no known rosdep key: {unknown}'
    missing = {k: v for k, v in needed.items() if not k.startswith('pip:') and k not in declared}
    assert not missing, f'{package.name}/package.xml does not declare {missing}'


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: p.name)
def test_test_imports_are_declared(package):
    declared = package.dependencies('depend', 'exec_depend', 'test_depend')
    needed = required_keys(package, files_of_tests(package))
    missing = {k: v for k, v in needed.items()
               if not k.startswith(('pip:', 'unknown:')) and k not in declared}
    assert not missing, f'{package.name}/package.xml does not declare (test_)depend {missing}'


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: p.name)
def test_every_declared_key_is_a_ros_package_or_a_rosdep_key(package):
    """What rosdep install in docker/ must resolve: ROS packages and the python3-* keys we know."""
    allowed = ros_packages() | set(PYTHON_KEYS.values()) | {'ament_python', 'python3-pytest'}
    unknown = package.dependencies() - allowed
    assert not unknown, f'{package.name}: keys rosdep may not know: {sorted(unknown)}'


def test_pip_only_libraries_are_installed_by_the_dockerfile():
    dockerfile = (REPO_ROOT / 'docker' / 'Dockerfile').read_text()
    used = {k.removeprefix('pip:') for p in PACKAGES
            for k in required_keys(p, source_files(p)) if k.startswith('pip:')}
    pip_lines = [line for line in dockerfile.splitlines() if 'pip' in line and 'install' in line]
    assert pip_lines, 'docker/Dockerfile installs nothing with pip'
    for library in used:
        assert any(library in line for line in pip_lines), f'docker/Dockerfile does not pip install {library}'
    requirements = (REPO_ROOT / 'requirements.txt').read_text()
    for library in used:
        assert f'{library}==' in requirements, f'requirements.txt does not pin {library}'


def test_the_propulsion_analysis_sits_on_the_bridge_and_needs_no_other_ros_package():
    """wheelchair_propulsion imports ROS only as mocap_bridge (its recording readers); the bridge and
    the bag tools (mecanum_bringup, home of odom_eval) import nothing of the analysis, and no module
    of the analysis has a namesake left in the bridge."""
    by_name = {p.name: p for p in PACKAGES}
    analysis, bridge = by_name['wheelchair_propulsion'], by_name['mocap_bridge']
    ros = ros_packages()
    used = {k for k in required_keys(analysis, source_files(analysis)) if k in ros}
    assert used == {'mocap_bridge'}, f'wheelchair_propulsion imports ROS packages {sorted(used)}'
    assert 'rclpy' not in analysis.dependencies()
    for name in ('mocap_bridge', 'mecanum_bringup'):
        package = by_name[name]
        keys = required_keys(package, source_files(package) + files_of_tests(package))
        assert 'wheelchair_propulsion' not in keys, f'{name} imports the propulsion analysis'
    modules = {p.stem for p in source_files(analysis)} - {'__init__'}
    left = modules & {p.stem for p in source_files(bridge)}
    assert not left, f'propulsion modules still in mocap_bridge: {sorted(left)}'


def test_the_driver_needs_no_simulator_and_only_the_emulator_plant_imports_it():
    """A real robot runs nexus_driver alone: none of its runtime modules imports the simulator
    (scipy, numba) or the emulator, nor does its package.xml name them; in nexus_emulator only
    plant.py imports the simulator."""
    by_name = {p.name: p for p in PACKAGES}
    driver, emulator = by_name['nexus_driver'], by_name['nexus_emulator']
    for path in source_files(driver):
        used = set(imported_modules([path]))
        assert not used & {'mecanum_dynamics_sim', 'nexus_emulator', 'scipy', 'numba'}, path.name
    # no kind of dependency at all: nexus_emulator depends on the driver (colcon refuses a cycle)
    assert not driver.dependencies() & {'mecanum_dynamics_sim', 'nexus_emulator'}
    importers = {p.name for p in source_files(emulator) if 'mecanum_dynamics_sim' in imported_modules([p])}
    assert importers == {'plant.py'}, f'nexus_emulator modules importing the simulator: {sorted(importers)}'


def test_no_runtime_module_imports_a_test_support_module():
    support = {f'{p.name}.testing' for p in PACKAGES if support_module_files(p)}
    for package in PACKAGES:
        for path in source_files(package):
            tree = ast.parse(path.read_text(), str(path))
            names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
            names |= {f'{n.module}.{a.name}' if n.module else a.name for n in ast.walk(tree)
                      if isinstance(n, ast.ImportFrom) for a in n.names}
            names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
            assert not names & support, f'{path.relative_to(REPO_ROOT)} imports {sorted(names & support)}'
