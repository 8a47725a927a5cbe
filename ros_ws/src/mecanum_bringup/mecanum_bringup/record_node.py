"""bag_record: record topics of any importable message type into a rosbag2 bag (ROS glue).

Each wanted topic's type is taken from the graph (node.get_topic_names_and_types()), its class
imported by name, and a raw subscription (raw=True) hands the serialized CDR bytes to the rosbags
writer unchanged. Topics that appear later are picked up by a periodic discovery; the QoS of the
subscription follows the publishers' offered QoS (best effort if any publisher is best effort,
transient local if all are), and those offered profiles are stored in the bag. Each message is
stamped with the middleware's reception time (as rosbag2 since Jazzy), not with the time the
callback ran: a recorder that falls behind for a moment keeps the true arrival times.

The bag is synced to disk every --flush-interval seconds (default 1 s) with its metadata.yaml
rewritten, so a recorder killed outright (SIGKILL, power loss) leaves a readable bag with all but the
last interval.

    bag_record cmd_vel odom -o out/run1 [-s mcap|sqlite3] [--duration 10] [--all]
               [--flush-interval 1.0] [--ros-args ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from mecanum_ros_common.bagio import FLUSH_INTERVAL_S, STORAGES, BagWriter, make_qos, matching_qos
from mecanum_ros_common.msgtypes import import_message, message_type

from .bagtool import Session, qos_profile, run_bag_tool

IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events'})


def bag_qos(profile: QoSProfile):
    """The rosbag2 metadata entry of an rclpy QoS profile."""
    return make_qos(
        history=int(profile.history), depth=profile.depth, reliability=int(profile.reliability),
        durability=int(profile.durability), deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds, liveliness=int(profile.liveliness),
        liveliness_lease_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def subscription_qos(offered: Sequence[QoSProfile], depth: int = 100) -> QoSProfile:
    """A QoS that matches every offered profile (as ros2 bag record adapts it)."""
    return qos_profile(matching_qos(offered), depth)


def resolve_topic(node: Node, topic: str) -> str:
    """The fully qualified name of a (relative, ~ or remapped) topic name for this node."""
    try:
        return node.resolve_topic_name(topic)
    except (AttributeError, Exception):  # older rclpy or an invalid name: best effort
        if topic.startswith('/'):
            return topic
        namespace = node.get_namespace().rstrip('/')
        return f'{namespace}/{topic}'


def reception_stamp(info: dict | None, now_ns: int) -> int:
    """The bag stamp of a message: the middleware's reception time (system clock, ns), or ``now_ns``
    where the middleware gives none (0) or one from the future of ``now_ns``."""
    received = int((info or {}).get('received_timestamp') or 0)
    return received if 0 < received <= now_ns else now_ns


class Recorder:
    """Subscribes (raw) to the wanted topics as they appear and writes every message to a bag."""

    def __init__(self, node: Node, writer: BagWriter, topics: Sequence[str] = (), *,
                 record_all: bool = False, discovery_period: float = 0.2,
                 on_message: Callable[[str], None] | None = None) -> None:
        self.node = node
        self.writer = writer
        self.wanted = {resolve_topic(node, t) for t in topics}
        self.record_all = record_all
        self.subscriptions: dict[str, object] = {}
        # Topics seen so far only through subscribers: their bag connection waits for the first
        # message, when the publishers (and so the QoS profiles to store) are known.
        self._pending: dict[str, object] = {}
        self.on_message = on_message
        self.closed = False
        self._timer = node.create_timer(discovery_period, self.discover)
        # writes flush when due too; the timer covers a stream that stops (its tail reaches the disk)
        self._flush_timer = node.create_timer(writer.flush_interval / 4, writer.flush_if_due)
        self.discover()

    def discover(self) -> None:
        if self.closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or not types:
                continue
            if not (topic in self.wanted or (self.record_all and topic not in IGNORED_TOPICS)):
                continue
            self._subscribe(topic, types[0])

    def _subscribe(self, topic: str, typename: str) -> None:
        try:
            cls = import_message(typename)
            info = message_type(typename)
        except (LookupError, ValueError) as error:
            self.node.get_logger().warning(f'cannot record {topic} ({typename}): {error}',
                                           throttle_duration_sec=5.0)
            return
        offered = [p.qos_profile for p in self.node.get_publishers_info_by_topic(topic)]
        if offered:
            self.writer.add_topic(topic, info, [bag_qos(p) for p in offered])
        else:
            self._pending[topic] = info
        self.subscriptions[topic] = self.node.create_subscription(
            cls, topic, lambda data, info, t=topic: self._write(t, data, info), subscription_qos(offered),
            raw=True)
        self.node.get_logger().info(f'recording {topic} ({typename})')

    def _write(self, topic: str, data: bytes, info: dict | None = None) -> None:
        if self.closed:
            return
        if topic in self._pending:
            self._add_pending(topic)
        clock = self.node.get_clock()
        now = clock.now().nanoseconds
        # with use_sim_time the bag is stamped in simulated time, which the middleware does not know
        stamp = now if getattr(clock, 'ros_time_is_active', False) else reception_stamp(info, now)
        self.writer.write(topic, stamp, data)
        if self.on_message is not None:
            self.on_message(topic)

    def _add_pending(self, topic: str) -> None:
        offered = [p.qos_profile for p in self.node.get_publishers_info_by_topic(topic)]
        self.writer.add_topic(topic, self._pending.pop(topic), [bag_qos(p) for p in offered])

    def close(self) -> None:
        """Stop recording and finish the bag (metadata.yaml); safe to call twice."""
        if self.closed:
            return
        self.closed = True
        for topic in list(self._pending):  # never published: in the bag all the same, no messages
            self._add_pending(topic)
        self.node.destroy_timer(self._timer)
        self.node.destroy_timer(self._flush_timer)
        for subscription in self.subscriptions.values():
            self.node.destroy_subscription(subscription)
        self.writer.close()


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bag_record', description=__doc__.split('\n\n')[0])
    parser.add_argument('topics', nargs='*', help='topics to record (relative names use the namespace)')
    parser.add_argument('-o', '--output', required=True, help='bag directory to create (must not exist)')
    parser.add_argument('-s', '--storage', choices=sorted(STORAGES), default='mcap')
    parser.add_argument('-a', '--all', action='store_true',
                        help='record every topic (but rosout and parameter_events)')
    parser.add_argument('-d', '--duration', type=float, default=0.0,
                        help='stop after this many seconds (0: until Ctrl-C)')
    parser.add_argument('--flush-interval', type=float, default=FLUSH_INTERVAL_S, metavar='SECONDS',
                        help='sync the bag to disk this often: a killed recording loses at most this much')
    args = parser.parse_args(argv)
    if not (math.isfinite(args.flush_interval) and args.flush_interval > 0):
        parser.error(f'--flush-interval must be a positive number of seconds, not {args.flush_interval}')
    if not args.topics and not args.all:
        parser.error('name topics to record or pass --all')
    return args


def open_writer(args: argparse.Namespace) -> BagWriter:
    return BagWriter(args.output, args.storage, flush_interval=args.flush_interval)


def start_recording(node: Node, args: argparse.Namespace, writer: BagWriter) -> Session:
    recorder = Recorder(node, writer, args.topics, record_all=args.all)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + args.duration if args.duration > 0 else None

    def run(stop: threading.Event) -> None:
        while not stop.is_set() and rclpy.ok() and (end is None or time.monotonic() < end):
            executor.spin_once(timeout_sec=0.1)

    def finish() -> str:
        recorder.close()
        counts = ', '.join(f'{t}: {n}' for t, n in sorted(writer.counts.items())) or 'no messages'
        return f'wrote {args.output} ({counts})'

    return Session(run, finish)


def main(argv: Sequence[str] | None = None) -> int:
    # an output that cannot be written: one line, exit 2
    return run_bag_tool('bag_record', argv, parse_args, open_writer, lambda args: 'cannot start',
                        start_recording)


if __name__ == '__main__':
    sys.exit(main())
