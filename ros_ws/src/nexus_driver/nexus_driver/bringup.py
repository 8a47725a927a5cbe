"""hardware_stack: kinematics_node + driver_node in one process, for the real vehicle.

    hardware_stack --ros-args -p port:=/dev/ttyUSB0 --params-file nexus_10011.yaml

Both nodes see the same parameters (``--ros-args -p`` / ``--params-file`` apply to every node of
the process), so the geometry is given once. kinematics_node's own odometry is switched off: the
driver integrates the encoders and is the one publisher of ``odom``.
"""

from __future__ import annotations

import rclpy
from mecanum_kinematics.node import KinematicsNode, run_until_shutdown
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from .node import DriverNode


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    kinematics = KinematicsNode(parameter_overrides=[Parameter('publish_odom', value=False)])
    driver = DriverNode()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(kinematics)
    executor.add_node(driver)

    def shutdown() -> None:
        kinematics.publish_zero()
        driver.close()  # the I/O thread sends the board a last zero command

    run_until_shutdown(executor.spin, shutdown)
    driver.close()


if __name__ == '__main__':
    main()
