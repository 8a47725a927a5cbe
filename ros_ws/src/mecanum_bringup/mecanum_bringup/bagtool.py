"""What bag_record and bag_play share (ROS glue): one main, the one Ctrl-C/SIGTERM path, the matching QoS.

A bag tool's main prepares what it needs without ROS (opens the bag or the writer), so a bad bag or
output ends it before rclpy starts: one ``<tool>: <refusal>: <reason>`` line, exit 2. Then one node
named after the tool runs a session until it is done, Ctrl-C or SIGTERM, and the session's summary
line is printed however it ended.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from mecanum_ros_common.bagio import BagError, MatchingQos
from mecanum_ros_common.start import stop_signals

Prepared = TypeVar('Prepared')
# what a tool's prepare step may raise for a bad bag, output or type: refused in one line
REFUSED = (OSError, BagError, LookupError, ValueError)


@dataclass(frozen=True)
class Session:
    run: Callable[[threading.Event], None]  # until done or the event (Ctrl-C, SIGTERM) is set
    finish: Callable[[], str]  # closes what the session holds; the summary line


def qos_profile(matching: MatchingQos, depth: int = 100) -> QoSProfile:
    """The rclpy profile of a matching QoS (keep last ``depth``)."""
    reliability = ReliabilityPolicy.BEST_EFFORT if matching.best_effort else ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.TRANSIENT_LOCAL if matching.transient_local else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def run_bag_tool(name: str, argv: Sequence[str] | None,
                 parse_args: Callable[[Sequence[str]], argparse.Namespace],
                 prepare: Callable[[argparse.Namespace], Prepared],
                 refusal: Callable[[argparse.Namespace], str],
                 start: Callable[[Node, argparse.Namespace, Prepared], Session]) -> int:
    """The main of a bag tool: 0 when it ran (however it was stopped), 2 when ``prepare`` refused."""
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        prepared = prepare(args)
    except REFUSED as error:
        print(f'{name}: {refusal(args)}: {error}', file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name)
    session = start(node, args, prepared)
    # Ctrl-C/SIGTERM only set the event the session's loops check: the bag is closed whole
    with stop_signals(restore=False) as stop:
        try:
            session.run(stop)
        except ExternalShutdownException:
            pass
        finally:
            print(f'{name}: {session.finish()}', flush=True)
            node.destroy_node()
            rclpy.try_shutdown()
    return 0
