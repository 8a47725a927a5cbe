"""hardware_stack: kinematics_node + driver_node in one process, for the real vehicle.

    hardware_stack --ros-args -p port:=/dev/ttyUSB0 --params-file nexus_10011.yaml

Both nodes see the same parameters (``--ros-args -p`` / ``--params-file`` apply to every node of
the process), so the geometry is given once. kinematics_node's own odometry is switched off: the
driver integrates the encoders and is the one publisher of ``odom``.

Executor: one SingleThreadedExecutor for both nodes, not a MultiThreadedExecutor. The driver serves
the serial port from its own thread, so no callback needs a second executor thread, and rclpy's
MultiThreadedExecutor (7.1.x) busy-loops while a callback is queued (ros2/rclpy#1452, fixed by
ros2/rclpy#1547): measured here it took 100 % of a core and starved the serial thread of the GIL,
253 instead of 750 commands in 15 s and 5 board watchdog trips, against 22 % CPU and none with the
single-threaded one.
"""

from __future__ import annotations

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from mecanum_kinematics.node import KinematicsNode, construct_or_exit, run_until_shutdown

from .node import DriverNode


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    kinematics = construct_or_exit(
        lambda: KinematicsNode(parameter_overrides=[Parameter('publish_odom', value=False)]),
        'kinematics_node')
    driver = construct_or_exit(DriverNode, 'driver_node')
    executor = SingleThreadedExecutor()
    executor.add_node(kinematics)
    executor.add_node(driver)

    def shutdown() -> None:
        kinematics.publish_zero()
        driver.close()  # the I/O thread sends the board a last zero command

    run_until_shutdown(executor, shutdown)
    driver.close()


if __name__ == '__main__':
    main()
