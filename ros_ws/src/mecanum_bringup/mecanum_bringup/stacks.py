"""The stacks' shared set-up: kinematics_node beside one other node in one process.

``sim_stack`` (beside sim_node) and ``hardware_stack`` (beside driver_node) differ only in the
other node and what it must do on shutdown; everything else (start path, executor, the last zero
command) is here.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from mecanum_kinematics.node import KinematicsNode
from mecanum_kinematics.ros_start import NodeT, construct_or_exit, init_or_exit, run_until_shutdown


def run_beside_kinematics(factory: Callable[[], NodeT], name: str,
                          on_shutdown: Callable[[NodeT], None] = lambda node: None,
                          args: list[str] | None = None) -> NodeT:
    """A stack in one process (sim_stack, hardware_stack): kinematics_node, its odom off (the other
    node publishes odom), beside the node ``factory`` builds, on one SingleThreadedExecutor (rclpy
    7.1's MultiThreadedExecutor busy-loops, ros2/rclpy#1452). Ctrl-C/SIGTERM: a last zero wheel
    command, then ``on_shutdown(node)``. Returns the node once spinning has ended."""
    init_or_exit(args, name)
    kinematics = construct_or_exit(
        lambda: KinematicsNode(parameter_overrides=[Parameter('publish_odom', value=False)]),
        'kinematics_node')
    node = construct_or_exit(factory, name)
    executor = SingleThreadedExecutor()
    executor.add_node(kinematics)
    executor.add_node(node)

    def shutdown() -> None:
        # single-threaded: no callback is in flight once spin has returned
        kinematics.stop_for_shutdown(executor)
        on_shutdown(node)
        executor.shutdown(timeout_sec=2.0)

    run_until_shutdown(executor, shutdown)
    return node
