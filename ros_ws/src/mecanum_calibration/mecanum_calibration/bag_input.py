"""A recorded run read from a rosbag2 bag (the only module that touches the bag library).

Topics (leading slash optional): ``joint_states`` sensor_msgs/JointState, wheel angles (rad) in
``position`` by joint name; the input, ``wheel_duty`` (duty fraction in [-1, 1] in ``effort``) or
``wheel_efforts`` (wheel moments, N m, in ``effort``); where the bag holds ``wheel_duty_applied``
(driver_node: the SET_PWMs the board ACKed, stamped when the board got them) that is the duty
input instead of the requested ``wheel_duty``; optional ground truth ``ground_truth`` or
``mocap/vehicle/odom`` nav_msgs/Odometry. Times are the header stamps (the bag's receive times on a
topic whose stamps are all zero). A message that is unusable (a joint missing, NaN or inf, a duty
outside [-1, 1], a stamp not after the previous one) is left out and counted per topic and reason:
the run is judged on what is left, and the count is printed.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mecanum_ros_common.bagio import BagError, BagMessage, bag_topics, read_bag, write_bag

from .regressor import InputKind

__all__ = ['JOINTS', 'BagError', 'BagMessage', 'Recording', 'read_recording', 'write_bag']

JOINTS = ('front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
          'rear_right_wheel_joint')
INPUT_TOPICS: dict[InputKind, str] = {'duty': 'wheel_duty', 'effort': 'wheel_efforts'}
TRUTH_TOPICS = ('ground_truth', 'mocap/vehicle/odom')
APPLIED_DUTY_TOPIC = 'wheel_duty_applied'  # what the board obeyed, when: preferred over wheel_duty
MAX_EFFORT = 5.0  # N m, sim_node's max_command_effort: larger commanded moments are not real


@dataclass(frozen=True)
class Recording:
    t: NDArray[np.float64]                  # (N,) joint_states times (s from the first sample)
    angles: NDArray[np.float64]             # (N, 4) rad
    kind: InputKind
    command_t: NDArray[np.float64]          # (K,) s, same origin
    commands: NDArray[np.float64]           # (K, 4) duty or N m
    truth_t: NDArray[np.float64] | None     # (M,) s
    truth: NDArray[np.float64] | None       # (M, 3) x, y, yaw (unwrapped)
    rejected: Counter = field(default_factory=Counter)  # (topic, reason) -> count


def _normal(topic: str) -> str:
    return topic.lstrip('/')


def _header_ns(message: object) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _wheel_values(message: object, field_name: str) -> NDArray[np.float64] | str:
    """The four wheels' values of a JointState field by joint name, or why not."""
    names = list(message.name)
    values = list(getattr(message, field_name))
    if len(values) != len(names):
        return f'{len(names)} names but {len(values)} {field_name} values'
    index = {n: i for i, n in enumerate(names)}
    missing = [j for j in JOINTS if j not in index]
    if missing:
        return 'joint ' + missing[0] + ' missing'
    out = np.array([values[index[j]] for j in JOINTS], dtype=float)
    if not np.all(np.isfinite(out)):
        return f'{field_name} not finite'
    return out


def _yaw(q: object) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class _Series:
    """Accepted (stamp, value) pairs of one topic, strictly increasing in time."""

    def __init__(self, topic: str, rejected: Counter) -> None:
        self.topic, self.rejected = topic, rejected
        self.stamps: list[int] = []
        self.values: list[NDArray[np.float64]] = []

    def add(self, stamp: int, value: NDArray[np.float64] | str) -> None:
        if isinstance(value, str):
            self.rejected[(self.topic, value)] += 1
        elif self.stamps and stamp <= self.stamps[-1]:
            self.rejected[(self.topic, 'stamp not after the previous one')] += 1
        else:
            self.stamps.append(stamp)
            self.values.append(value)


def _pick_input(topics: dict[str, str], wanted: str) -> InputKind:
    present = [k for k, name in INPUT_TOPICS.items() if name in topics]
    if wanted != 'auto':
        kind: InputKind = 'effort' if wanted in ('effort', 'efforts') else 'duty'
        if INPUT_TOPICS[kind] not in topics:
            raise BagError(f'the bag has no {INPUT_TOPICS[kind]} topic (topics: {sorted(topics)})')
        return kind
    if not present:
        raise BagError(f'the bag has no input topic (wheel_duty or wheel_efforts); topics: {sorted(topics)}')
    if len(present) > 1:
        raise BagError('the bag has both wheel_duty and wheel_efforts: choose one with --input')
    return present[0]


def read_recording(path: Path | str, wanted_input: str = 'auto') -> Recording:
    """The run in the bag at ``path``; BagError for a bag that cannot give one."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    raw_topics = bag_topics(path)
    topics = {_normal(t): (t, kind) for t, kind in raw_topics.items()}
    if 'joint_states' not in topics:
        raise BagError(f'the bag has no joint_states topic (topics: {sorted(topics)})')
    kind = _pick_input({t: k for t, (_, k) in topics.items()}, wanted_input)
    applied = kind == 'duty' and APPLIED_DUTY_TOPIC in topics
    input_topic = APPLIED_DUTY_TOPIC if applied else INPUT_TOPICS[kind]
    truth_topic = next((t for t in TRUTH_TOPICS if t in topics), None)
    expected = {'joint_states': 'sensor_msgs/msg/JointState', input_topic: 'sensor_msgs/msg/JointState'}
    if truth_topic is not None:
        expected[truth_topic] = 'nav_msgs/msg/Odometry'
    for name, msgtype in expected.items():
        if topics[name][1] != msgtype:
            raise BagError(f'{name} carries {topics[name][1]}, not {msgtype}')
    rejected: Counter = Counter()
    series = {name: _Series(name, rejected) for name in expected}
    classes = {'sensor_msgs/msg/JointState': JointState, 'nav_msgs/msg/Odometry': Odometry}
    received = []
    for message in read_bag(path, [topics[n][0] for n in expected]):
        name = _normal(message.topic)
        try:
            received.append((name, deserialize_message(message.data, classes[message.msgtype]),
                             message.stamp_ns))
        except Exception:  # a corrupt record: count it, keep the rest
            rejected[(name, 'not deserializable')] += 1
    # A topic whose stamps are all zero is unstamped: its receive times stand in. On a stamped one a
    # zero is a time (sim_node's clock starts at 0), or its first sample and all after it were lost.
    stamped = {name for name, msg, _ in received if _header_ns(msg) > 0}
    for name, msg, bag_ns in received:
        stamp = _header_ns(msg) if name in stamped else bag_ns
        if name == 'joint_states':
            series[name].add(stamp, _wheel_values(msg, 'position'))
        elif name == truth_topic:
            p = msg.pose.pose
            pose = np.array([p.position.x, p.position.y, _yaw(p.orientation)])
            series[name].add(stamp, pose if np.all(np.isfinite(pose)) else 'pose not finite')
        else:
            series[name].add(stamp, _command(msg, kind))
    joints, commands = series['joint_states'], series[input_topic]
    if not joints.stamps:
        raise BagError('joint_states holds no usable message' + _reasons(rejected, 'joint_states'))
    if not commands.stamps:
        raise BagError(f'{input_topic} holds no usable message' + _reasons(rejected, input_topic))
    origin = joints.stamps[0]

    def seconds(stamps: list[int]) -> NDArray[np.float64]:
        return (np.array(stamps, dtype=np.int64) - origin) / 1e9

    truth_t = truth = None
    if truth_topic is not None and len(series[truth_topic].stamps) >= 2:
        truth_t = seconds(series[truth_topic].stamps)
        truth = np.array(series[truth_topic].values)
        truth[:, 2] = np.unwrap(truth[:, 2])
    return Recording(seconds(joints.stamps), np.unwrap(np.array(joints.values), axis=0), kind,
                     seconds(commands.stamps), np.array(commands.values), truth_t, truth, rejected)


def _command(msg: object, kind: InputKind) -> NDArray[np.float64] | str:
    values = _wheel_values(msg, 'effort')
    if isinstance(values, str):
        return values
    limit = 1.0 if kind == 'duty' else MAX_EFFORT
    if np.any(np.abs(values) > limit):
        return f'effort outside [-{limit:g}, {limit:g}]'
    return values


def _reasons(rejected: Counter, topic: str) -> str:
    found = [f'{count} {reason}' for (t, reason), count in rejected.items() if t == topic]
    return f' ({", ".join(found)})' if found else ''
