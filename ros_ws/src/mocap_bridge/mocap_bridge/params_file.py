"""The node's params YAML read without ROS: body names for the --names of mocap_to_bag and of
wheelchair_propulsion's mocap_analyze (pure: importing it pulls in neither rclpy nor the bag writer)."""

from __future__ import annotations

from pathlib import Path

import yaml

from mocap_bridge.recording import MocapFileError


def params_of(path: Path) -> dict:
    """The parameters of a params YAML (``node: ros__parameters: {...}``) or a flat mapping;
    MocapFileError naming the file for anything else."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeError, yaml.YAMLError) as exc:
        raise MocapFileError(f'{path}: not a readable params YAML ({type(exc).__name__})') from None
    if isinstance(data, dict) and 'body_names' not in data and len(data) == 1:
        data = next(iter(data.values()))
        data = data.get('ros__parameters') if isinstance(data, dict) else None
    if not isinstance(data, dict):
        raise MocapFileError(f'{path}: not a params YAML (node: ros__parameters: {{...}}, or a mapping)')
    names = data.get('body_names', [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise MocapFileError(f'{path}: body_names must be a list of strings')
    return data


def is_params_file(path: Path) -> bool:
    """Whether --names means a file: it exists, or looks like a YAML path (a missing one is an error,
    not a list of one odd name)."""
    return path.exists() or path.suffix.lower() in ('.yaml', '.yml')


def load_names(spec: str) -> dict[int, str]:
    """Body names from a params YAML (body_names list, as the node takes it) or 'name0,name1,...'."""
    if not spec:
        return {}
    path = Path(spec)
    names = params_of(path).get('body_names', []) if is_params_file(path) else spec.split(',')
    return {i: n.strip() for i, n in enumerate(names) if n and n.strip()}
