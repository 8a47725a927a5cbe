"""Operator side's teleop stand-in: publishes a forward Twist on cmd_vel at 20 Hz while a flag file exists.

Usage: teleop.py FLAG VX. The test creates and removes FLAG (the operator holding or releasing the
stick); while it is absent nothing is published, so a command after that is a fresh one.
"""

import sys
from pathlib import Path

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import ExternalShutdownException


def main() -> None:
    flag, vx = Path(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('operator_teleop')
    publisher = node.create_publisher(Twist, 'cmd_vel', 10)
    msg = Twist()
    msg.linear.x = vx

    def tick() -> None:
        if flag.exists():
            publisher.publish(msg)

    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
