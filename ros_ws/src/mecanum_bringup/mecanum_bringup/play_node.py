"""bag_play: publish a rosbag2 bag's serialized messages with the recorded timing (ROS glue).

One publisher per topic with the message class imported by name and the recorded QoS
(reliability/durability of the first offered profile); the stored CDR bytes are published as they
are (publish of bytes = rmw publish_serialized). Message k goes out (t_k - t_0 - start_offset)/rate
seconds after the start of a pass.

    bag_play BAG [-r RATE] [-l] [--start-offset S] [--remap old:=new ...] [--topics T ...]
             [--wait-for-subscribers SECONDS [--min-subscribers N] [--settle SECONDS]]
             [--delay SECONDS] [--ros-args ...]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile

from mecanum_ros_common.bagio import BagError, read_bag, recorded_qos, recover_bag
from mecanum_ros_common.msgtypes import import_message

from .bagtool import Session, qos_profile, run_bag_tool
from .playback import DEFAULT_SETTLE_S, Scheduled, SubscriberWait, check_rate, parse_remaps, passes, schedule


def publishing_qos(path: str) -> dict[str, QoSProfile]:
    """topic → the QoS to publish it with, from the bag's offered_qos_profiles."""
    return {topic: qos_profile(matching) for topic, matching in recorded_qos(path).items()}


class Player:
    """Publishers for a playback plan and the loop that sends it on time."""

    def __init__(self, node: Node, plan: Sequence[Scheduled], qos: dict[str, QoSProfile]) -> None:
        self.node = node
        self.plan = plan
        self.publishers = {}
        for item in plan:
            if item.topic not in self.publishers:
                cls = import_message(item.message.msgtype)
                profile = qos.get(item.message.topic, QoSProfile(depth=100))
                self.publishers[item.topic] = node.create_publisher(cls, item.topic, profile)
        self.published = 0

    def wait_for_subscribers(self, timeout: float, count: int = 1, settle: float = DEFAULT_SETTLE_S) -> bool:
        """Bounded: True once every topic has ``count`` subscribers and has kept them ``settle`` s
        (``SubscriberWait``: the subscribers' side of the match comes a moment later)."""
        wait = SubscriberWait(count, settle)
        deadline = time.monotonic() + timeout + settle
        while (now := time.monotonic()) < deadline:
            if wait.ready(now, [p.get_subscription_count() for p in self.publishers.values()]):
                return True
            time.sleep(0.05)
        return False

    def play(self, loop: bool = False, stop: threading.Event | None = None) -> None:
        stop = threading.Event() if stop is None else stop
        for one_pass in passes(self.plan, loop):
            start = time.monotonic()
            for item in one_pass:
                delay = start + item.due_s - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
                if stop.is_set() or not rclpy.ok():
                    return
                self.publishers[item.topic].publish(item.message.data)
                self.published += 1


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='bag_play', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='rosbag2 bag directory (sqlite3 or mcap)')
    parser.add_argument('-r', '--rate', type=float, default=1.0, help='playback speed factor')
    parser.add_argument('-l', '--loop', action='store_true', help='play again and again')
    parser.add_argument('--start-offset', type=float, default=0.0, help='skip the first S seconds of the bag')
    parser.add_argument('--remap', nargs='*', default=[], metavar='OLD:=NEW', help='rename topics')
    parser.add_argument('--topics', nargs='*', default=None, help='play only these topics')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                        help='before playing, wait (bounded) until every topic has a subscriber')
    parser.add_argument('--min-subscribers', type=int, default=1, metavar='N',
                        help='with --wait-for-subscribers: wait for N subscribers per topic')
    parser.add_argument('--settle', type=float, default=DEFAULT_SETTLE_S, metavar='SECONDS',
                        help='with --wait-for-subscribers: play once they have been matched this long '
                             '(a subscriber matches a moment after the publisher does; a best-effort one '
                             'loses what comes before)')
    parser.add_argument('--delay', type=float, default=0.0, help='sleep before playing (s)')
    args = parser.parse_args(argv)
    try:
        check_rate(args.rate)
        SubscriberWait(args.min_subscribers, args.settle)
        args.remaps = parse_remaps(args.remap)
    except ValueError as error:
        parser.error(str(error))
    return args


def load_plan(args: argparse.Namespace) -> tuple[list[Scheduled], dict[str, QoSProfile]]:
    """The playback plan and QoS; BagError/LookupError/ValueError say why there is nothing to play."""
    for note in recover_bag(args.bag):
        print(f'bag_play: {args.bag} was not closed (killed recording): {note}', file=sys.stderr, flush=True)
    topics = None if args.topics is None else ['/' + t.lstrip('/') for t in args.topics]
    plan = schedule(read_bag(args.bag, topics), rate=args.rate, start_offset=args.start_offset,
                    remaps=args.remaps)
    if not plan:
        raise BagError('nothing to play: the bag has no messages')
    missing = sorted(set(topics or ()) - {item.message.topic for item in plan})
    if missing:
        print(f'bag_play: not in the bag (not played): {", ".join(missing)}', file=sys.stderr, flush=True)
    for msgtype in {item.message.msgtype for item in plan}:
        import_message(msgtype)
    return plan, publishing_qos(args.bag)


def start_playing(node: Node, args: argparse.Namespace,
                  loaded: tuple[list[Scheduled], dict[str, QoSProfile]]) -> Session:
    player = Player(node, *loaded)

    def run(stop: threading.Event) -> None:
        if args.wait_for_subscribers > 0 and not player.wait_for_subscribers(
                args.wait_for_subscribers, args.min_subscribers, args.settle):
            node.get_logger().warning('not every topic has a subscriber; playing anyway')
        stop.wait(max(0.0, args.delay))
        player.play(args.loop, stop)
        time.sleep(0.5)  # let reliable transports deliver the last messages

    return Session(run, lambda: f'published {player.published} messages from {args.bag}')


def main(argv: Sequence[str] | None = None) -> int:
    # a missing or damaged bag, or a type not importable here: one line, exit 2
    return run_bag_tool('bag_play', argv, parse_args, load_plan, lambda args: f'cannot play {args.bag}',
                        start_playing)


if __name__ == '__main__':
    sys.exit(main())
