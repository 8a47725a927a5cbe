"""Checks of per-joint commands (JointState-like messages), shared by every node that moves wheels.

Pure (numpy only): a message is anything with a ``name`` list and the value list it is asked for
(``velocity``, ``effort``), so the check is tested without rclpy and used alike by the simulator
and the hardware driver.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

JOINT_NAMES = [  # FL, FR, RL, RR: the default wheel_joint_names of every node
    'front_left_wheel_joint',
    'front_right_wheel_joint',
    'rear_left_wheel_joint',
    'rear_right_wheel_joint',
]
# rad/s: a wheel command beyond this is nonsense (4x the Nexus motors' 120 rpm), not a fast wish;
# the default of sim_node's and driver_node's ``max_command_speed``
MAX_COMMAND_SPEED = 50.0


def checked_values(values: ArrayLike, field: str, limit: float) -> NDArray[np.float64] | str:
    """``values`` as floats, or the reason to reject them: any non-finite or beyond +-``limit``."""
    picked = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(picked)):
        return f'non-finite {field}'
    if np.any(np.abs(picked) > limit):
        return f'{field} beyond {limit:g}'
    return picked


def pick_joints(msg: Any, field: str, names: Sequence[str], limit: float) -> NDArray[np.float64] | str:
    """The values of ``field`` for ``names`` (by name, any order), or the reason to reject."""
    values = list(getattr(msg, field))
    if len(values) != len(msg.name):
        return f'{len(msg.name)} names but {len(values)} {field} values'
    index: dict[str, int] = {}
    for i, name in enumerate(msg.name):
        if name in index:
            return f'joint {name!r} appears twice'
        index[name] = i
    missing = [name for name in names if name not in index]
    if missing:
        return f'missing joints {missing}'
    return checked_values([values[index[name]] for name in names], field, limit)
