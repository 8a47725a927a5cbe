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

from nexus_driver.node import DriverNode

from .stacks import run_beside_kinematics


def main(args: list[str] | None = None) -> None:
    # on shutdown the I/O thread sends the board a last zero command; close() again afterwards in
    # case the context was gone before the shutdown hook could run (it is idempotent)
    driver = run_beside_kinematics(DriverNode, 'driver_node', on_shutdown=DriverNode.close, args=args)
    driver.close()


if __name__ == '__main__':
    main()
