"""The node's params YAML read without ROS: body names for the --names of mocap_to_bag and of
wheelchair_propulsion's mocap_analyze (pure: importing it pulls in neither rclpy nor the bag writer).
The file is read as the node reads it (``mecanum_ros_common.params_file``: rcl's entries, wildcards,
order and value types), or is a bare mapping of the node's parameters."""

from __future__ import annotations

from pathlib import Path

from mecanum_ros_common.params_file import fully_qualified, parameters_for
from mocap_bridge.recording import MocapFileError

NODE = fully_qualified('mocap_node')


def params_of(path: Path, node: str = NODE) -> dict:
    """The parameters the node ``node`` (fully qualified) takes from a params YAML, or those of a
    bare mapping; MocapFileError naming the file for anything else (no entry for the node too)."""
    try:
        data = parameters_for(path, node, bare_mapping=True, require_entry=True).parameters
    except ValueError as exc:
        raise MocapFileError(str(exc)) from None
    names = data.get('body_names', [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise MocapFileError(f'{path}: body_names must be a list of strings')
    return data


def is_params_file(path: Path) -> bool:
    """Whether --names means a file: it exists, or looks like a YAML path (a missing one is an error,
    not a list of one odd name)."""
    return path.exists() or path.suffix.lower() in ('.yaml', '.yml')


def load_names(spec: str, node: str = NODE) -> dict[int, str]:
    """Body names from a params YAML (body_names list, as the node ``node`` takes it) or
    'name0,name1,...'."""
    if not spec:
        return {}
    path = Path(spec)
    names = params_of(path, node).get('body_names', []) if is_params_file(path) else spec.split(',')
    return {i: n.strip() for i, n in enumerate(names) if n and n.strip()}
