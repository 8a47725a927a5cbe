"""Message types by name: the Python class, the rosbag2 message definition and the type hash.

Pure core (no rclpy import). A type is named as in the ROS graph and in rosbag2, 'pkg/msg/Type'.
The class comes from importlib (what rosidl_runtime_py.utilities.get_message does); the definition
text that rosbag2 stores with each topic (the .msg with its dependencies appended, 'ros2msg' format)
comes from the rosbags typestore, extended from the package's installed share/<pkg>/msg/*.msg for
types the stock Jazzy store does not know; the RIHS01 hash is read from the share/<pkg>/msg/<Type>.json
that rosidl installs, else computed by rosbags.
"""

from __future__ import annotations

import importlib
import json
import re
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError

_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Za-z][A-Za-z0-9_]*)$')
_UNKNOWN = re.compile(r"Type '([^']+)' is unknown")


@dataclass(frozen=True)
class MessageType:
    """What a bag needs to know about a message type."""

    name: str        # 'geometry_msgs/msg/Twist'
    definition: str  # rosbag2 'ros2msg' definition (dependencies appended)
    rihs01: str      # 'RIHS01_<sha256>'


def split_type(name: str) -> tuple[str, str, str]:
    """'pkg/msg/Type' → ('pkg', 'msg', 'Type'); 'pkg/Type' is accepted as a msg. ValueError otherwise."""
    if name.count('/') == 1:
        pkg, _, typ = name.partition('/')
        name = f'{pkg}/msg/{typ}'
    match = _TYPE_NAME.match(name)
    if match is None:
        raise ValueError(f'not a ROS message type name (want pkg/msg/Type): {name!r}')
    return match.group(1), match.group(2), match.group(3)


def normalize_type(name: str) -> str:
    return '/'.join(split_type(name))


def import_message(name: str) -> type:
    """The Python class of a message type, e.g. 'nav_msgs/msg/Odometry' → nav_msgs.msg.Odometry."""
    pkg, kind, typ = split_type(name)
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        cls = getattr(module, typ)
    except (ImportError, AttributeError) as error:
        raise LookupError(f'message type {name!r} is not importable here: {error}') from error
    if not hasattr(cls, 'get_fields_and_field_types'):
        raise LookupError(f'{name!r} is not a ROS message class')
    return cls


def _share_directory(pkg: str) -> Path | None:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(pkg))
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        pass
    # Fall back to the message package's own Python location (wheel installs put share/ next to it).
    try:
        module = importlib.import_module(pkg)
    except ImportError:
        return None
    for parent in Path(module.__file__).resolve().parents:
        candidate = parent / 'share' / pkg
        if candidate.is_dir():
            return candidate
    return None


def _interface_file(name: str, suffix: str) -> Path | None:
    pkg, kind, typ = split_type(name)
    share = _share_directory(pkg)
    if share is None:
        return None
    path = share / kind / f'{typ}{suffix}'
    return path if path.is_file() else None


@lru_cache(maxsize=1)
def _typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _register_from_share(name: str) -> None:
    path = _interface_file(name, '.msg')
    if path is None:
        raise LookupError(f'no installed definition (.msg) found for {name!r}')
    _typestore().register(get_types_from_msg(path.read_text(), name))


def _definition(name: str) -> str:
    store = _typestore()
    for _ in range(200):  # each round registers one missing (nested) type
        try:
            return store.generate_msgdef(name, ros_version=2)[0]
        except TypesysError as error:
            missing = _UNKNOWN.search(str(error))
            if missing is None:
                raise
            _register_from_share(normalize_type(missing.group(1)))
    raise LookupError(f'could not resolve the definition of {name!r}')


def _hash(name: str) -> str:
    path = _interface_file(name, '.json')
    if path is not None:
        for entry in json.loads(path.read_text()).get('type_hashes', []):
            if entry.get('type_name') == name:
                return str(entry['hash_string'])
    return _typestore().hash_rihs01(name)


@cache
def message_type(name: str) -> MessageType:
    """Definition and hash of a message type (LookupError when the environment lacks it)."""
    name = normalize_type(name)
    return MessageType(name=name, definition=_definition(name), rihs01=_hash(name))
