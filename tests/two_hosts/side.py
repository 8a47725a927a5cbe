"""The two-hosts test's small processes, one rclpy node each (tests/test_system_two_hosts.py).

- ``side.py teleop FLAG VX`` (operator side): a teleop stand-in, a forward Twist on cmd_vel at 20 Hz
  while the file FLAG exists. The test creates and removes FLAG (the operator holding or releasing
  the stick); while it is absent nothing is published, so a command after that is a fresh one.
- ``side.py watch TOPIC`` (robot side): prints the vehicle's speed from nav_msgs/Odometry on TOPIC,
  one flushed line per message; the test process lives in neither namespace and reads this.
"""

import math
import sys
from pathlib import Path

import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException


def teleop(node, flag: str, vx: str) -> None:
    publisher = node.create_publisher(Twist, 'cmd_vel', 10)
    msg = Twist()
    msg.linear.x = float(vx)

    def tick() -> None:
        if Path(flag).exists():
            publisher.publish(msg)

    node.create_timer(0.05, tick)


def watch(node, topic: str) -> None:
    def show(msg: Odometry) -> None:
        twist = msg.twist.twist
        print(f'speed {math.hypot(twist.linear.x, twist.linear.y):.4f}', flush=True)

    node.create_subscription(Odometry, topic, show, 10)


def main() -> None:
    role, args = sys.argv[1], sys.argv[2:]
    rclpy.init()
    node = rclpy.create_node(f'two_hosts_{role}')
    {'teleop': teleop, 'watch': watch}[role](node, *args)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
